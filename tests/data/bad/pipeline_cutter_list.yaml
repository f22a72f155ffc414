# expect: pipeline_cutter_list.yaml:3, key 'cutter': section must be a mapping
surface: ../pipeline_surface.json
cutter: [0.3, 3.0]
operation: {passes: [0.3]}
