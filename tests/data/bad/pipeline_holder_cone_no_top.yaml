# expect: pipeline_holder_cone_no_top.yaml:4, key 'holder.top_radius': required key is missing
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
holder: {type: cone, radius: 0.6, length: 4.0}
operation:
  passes: [0.3]
