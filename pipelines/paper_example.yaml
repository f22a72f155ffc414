# The application example of the paper (section 5): the rational Bezier surface of
# data/paper_example.json, a flat-end cutter of radius 0.3, one pass at u = 0.3 along v,
# CC-point search tolerance 0.05, default lead 5 deg and tilt 0 deg.
name: paper_example
surface: ../data/paper_example.json
cutter: {type: flat_end, radius: 0.3, length: 3.0}
operation:
  strategy: isoparametric
  direction: v
  passes: [0.3]
  cc_tolerance: 0.05
  tolerance: 0.01
  gouge_tolerance: 0.001
  lead: 5
  tilt: 0
  max_lead: 60
  tool_side: auto
  smooth_postures: false  # the paper's rule: each CL takes its own first feasible posture
output:
  dir: ../out/paper_example
