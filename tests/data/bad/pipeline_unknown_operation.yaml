# expect: pipeline_unknown_operation.yaml:6, key 'operation.laed': unknown key; did you mean 'lead'?
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
  laed: 5
