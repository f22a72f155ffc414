# expect: pipeline_tilt_range.yaml:6, key 'operation.tilt': -90 is out of range; allowed: (-90, 90)
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
  tilt: -90
