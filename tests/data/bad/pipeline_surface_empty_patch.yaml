# expect: pipeline_surface_empty_patch.yaml:2, key 'surface': empty patch name
surface: '../pipeline_surface.json#'
cutter: {radius: 0.3, length: 3.0}
operation: {passes: [0.3]}
