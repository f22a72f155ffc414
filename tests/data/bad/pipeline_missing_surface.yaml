# expect: pipeline_missing_surface.yaml:2, key 'surface': required key is missing
cutter: {radius: 0.3, length: 3.0}
operation: {passes: [0.3]}
