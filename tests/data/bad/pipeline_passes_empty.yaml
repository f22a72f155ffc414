# expect: pipeline_passes_empty.yaml:5, key 'operation.passes': must be a non-empty list
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: []
