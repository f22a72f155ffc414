# expect: pipeline_radius_zero.yaml:4, key 'cutter.radius': 0 is out of range; allowed: > 0
surface: ../pipeline_surface.json
cutter:
  radius: 0
  length: 3
operation: {passes: [0.3]}
