# expect: pipeline_operation_scalar.yaml:4, key 'operation': section must be a mapping
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation: 0.3
