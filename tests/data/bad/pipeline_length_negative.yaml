# expect: pipeline_length_negative.yaml:3, key 'cutter.length': -3 is out of range; allowed: > 0
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: -3}
operation: {passes: [0.3]}
