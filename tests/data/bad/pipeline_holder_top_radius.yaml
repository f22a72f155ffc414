# expect: pipeline_holder_top_radius.yaml:4, key 'holder.top_radius': is for type: cone
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
holder: {type: cylinder, radius: 0.6, top_radius: 0.8, length: 4.0}
operation:
  passes: [0.3]
