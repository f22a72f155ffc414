# expect: pipeline_passes_null.yaml:5, key 'operation.passes': a value is required
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes:
