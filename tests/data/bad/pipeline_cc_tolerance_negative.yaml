# expect: pipeline_cc_tolerance_negative.yaml:6, key 'operation.cc_tolerance': -0.05 is out of range; allowed: > 0
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
  cc_tolerance: -0.05
