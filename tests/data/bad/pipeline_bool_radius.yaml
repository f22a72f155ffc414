# expect: pipeline_bool_radius.yaml:3, key 'cutter.radius': expected a number, got boolean True
surface: ../pipeline_surface.json
cutter: {radius: yes, length: 3.0}
operation: {passes: [0.3]}
