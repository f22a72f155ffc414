# expect: pipeline_max_lead_below_lead.yaml:7, key 'operation.max_lead': 10 is out of range; allowed: [20, 90)
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
  lead: 20
  max_lead: 10
