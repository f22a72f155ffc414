# expect: pipeline_gouge_above_half_scallop.yaml:6, key 'operation.gouge_tolerance': 0.001 is above 0.0005, half the scallop 0.001
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  stepover: {scallop: 0.001}
  gouge_tolerance: 0.001
