# expect: pipeline_holder_narrow.yaml:4, key 'holder.radius': 0.2 is narrower than the cutter radius 0.3
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
holder: {type: cylinder, radius: 0.2, length: 4.0}
operation:
  passes: [0.3]
