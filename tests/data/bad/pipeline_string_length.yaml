# expect: pipeline_string_length.yaml:5, key 'cutter.length': expected a number, got string '3 mm'
surface: ../pipeline_surface.json
cutter:
  radius: 0.3
  length: 3 mm
operation: {passes: [0.3]}
