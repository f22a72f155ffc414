# expect: pipeline_name_number.yaml:2, key 'name': expected a string, got int 12
name: 12
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation: {passes: [0.3]}
