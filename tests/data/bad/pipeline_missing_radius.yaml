# expect: pipeline_missing_radius.yaml:3, key 'cutter.radius': required key is missing
surface: ../pipeline_surface.json
cutter: {length: 3.0}
operation: {passes: [0.3]}
