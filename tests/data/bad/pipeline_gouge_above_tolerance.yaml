# expect: pipeline_gouge_above_tolerance.yaml:7, key 'operation.gouge_tolerance': 0.02 is out of range; allowed: (0, 0.01]
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
  tolerance: 0.01
  gouge_tolerance: 0.02
