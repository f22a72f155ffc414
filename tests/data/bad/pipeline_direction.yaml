# expect: pipeline_direction.yaml:6, key 'operation.direction': 'w' is not allowed; allowed: 'u', 'v'
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
  direction: w
