# expect: pipeline_max_iterations_float.yaml:6, key 'operation.max_iterations': expected an integer, got float 2.5
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
  max_iterations: 2.5
