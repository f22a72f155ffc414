# expect: pipeline_max_tilt_below_tilt.yaml:7, key 'operation.max_tilt': 10 is out of range; allowed: [15, 90)
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
  tilt: -15
  max_tilt: 10
