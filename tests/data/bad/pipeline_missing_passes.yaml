# expect: pipeline_missing_passes.yaml:4, key 'operation.passes': required key is missing
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  lead: 5
