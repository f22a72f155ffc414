# expect: pipeline_on_infeasible.yaml:6, key 'operation.on_infeasible': 'ignore' is not allowed
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
  on_infeasible: ignore
