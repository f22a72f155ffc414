# expect: pipeline_cutter_type.yaml:3, key 'cutter.type': 'ball_end' is not allowed (did you mean 'flat_end'?); allowed: 'flat_end'
surface: ../pipeline_surface.json
cutter: {type: ball_end, radius: 0.3, length: 3.0}
operation: {passes: [0.3]}
