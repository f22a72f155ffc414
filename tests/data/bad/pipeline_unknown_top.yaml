# expect: pipeline_unknown_top.yaml:3, key 'cuter': unknown key; did you mean 'cutter'?
surface: ../pipeline_surface.json
cuter: {radius: 0.3, length: 3.0}
operation: {passes: [0.3]}
