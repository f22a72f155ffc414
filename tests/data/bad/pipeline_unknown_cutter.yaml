# expect: pipeline_unknown_cutter.yaml:5, key 'cutter.raduis': unknown key; did you mean 'radius'?
surface: ../pipeline_surface.json
cutter:
  length: 3.0
  raduis: 0.3
operation: {passes: [0.3]}
