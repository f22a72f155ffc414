# expect: pipeline_lead_90.yaml:6, key 'operation.lead': 90 is out of range; allowed: [0, 90)
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
  lead: 90
