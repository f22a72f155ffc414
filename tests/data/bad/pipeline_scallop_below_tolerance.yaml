# expect: pipeline_scallop_below_tolerance.yaml:5, key 'operation.stepover.scallop': 0.002 is below operation.tolerance 0.01
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  stepover: {scallop: 0.002}
  tolerance: 0.01
