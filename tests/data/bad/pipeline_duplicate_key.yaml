# expect: pipeline_duplicate_key.yaml:5, key 'cutter': duplicate key
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation: {passes: [0.3]}
cutter: {radius: 0.5, length: 3.0}
