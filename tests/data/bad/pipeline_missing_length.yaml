# expect: pipeline_missing_length.yaml:3, key 'cutter.length': required key is missing
surface: ../pipeline_surface.json
cutter:
  radius: 0.3
operation: {passes: [0.3]}
