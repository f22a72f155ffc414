# expect: pipeline_verification.yaml:6, key 'operation.verification': 'proven' is not allowed
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
  verification: proven
