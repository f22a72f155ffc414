# expect: pipeline_lead_step_zero.yaml:6, key 'operation.lead_step': 0 is out of range; allowed: > 0
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
  lead_step: 0
