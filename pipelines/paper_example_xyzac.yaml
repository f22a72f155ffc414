# The paper's example (pipelines/paper_example.yaml) written for a table-table machine
# with LinuxCNC's xyzac-trt kinematics: A tilts the table about X, C turns it; the part's
# origin sits 1 mm off the C-axis centre and the A axis 20 mm behind and 10 mm above it.
# Writes toolpath.ngc (joint coordinates, G93 inverse-time feeds) beside toolpath.apt.
name: paper_example_xyzac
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
  smooth_postures: false
machine:
  kinematics: xyzac-trt
  rot_point: [1, -2, 0.5]
  offset: [0, 20, 10]
  limits: {a: [-5, 95]}
  max_rotary_speed: 3600
output:
  dir: ../out/paper_example_xyzac
  gcode: linuxcnc
  spindle_speed: 12000     # rev/min, started with M3
