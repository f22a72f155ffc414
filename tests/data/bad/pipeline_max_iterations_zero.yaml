# expect: pipeline_max_iterations_zero.yaml:6, key 'operation.max_iterations': 0 is out of range; allowed: integers 1 to
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
  max_iterations: 0
