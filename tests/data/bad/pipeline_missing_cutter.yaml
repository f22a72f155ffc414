# expect: pipeline_missing_cutter.yaml:3, key 'cutter': required section is missing
surface: ../pipeline_surface.json
cutter:
operation: {passes: [0.3]}
