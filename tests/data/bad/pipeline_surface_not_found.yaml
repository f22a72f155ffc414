# expect: key 'surface': surface file not found:
surface: ../nope.json
cutter: {radius: 0.3, length: 3.0}
operation: {passes: [0.3]}
