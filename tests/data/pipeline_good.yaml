name: paper_example
units: mm
surface: pipeline_surface.json     # relative to this file
cutter: {type: flat_end, radius: 0.3, length: 3.0}
operation:
  strategy: isoparametric
  direction: v
  passes: [0.3, 0.5, 7]
  cc_tolerance: 0.05
  tolerance: 0.01
  gouge_tolerance: 0.001
  lead: 5
  tilt: 0
  max_lead: 60
  tool_side: auto
output:
  dir: ../out/paper_example
