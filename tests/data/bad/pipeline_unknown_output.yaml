# expect: pipeline_unknown_output.yaml:6, key 'output.directory': unknown key
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation: {passes: [0.3]}
output:
  directory: out
