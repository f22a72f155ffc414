# expect: key 'operation.strategy': isoscallop lays its passes for a scallop height
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  strategy: isoscallop
  passes: [0.3]
