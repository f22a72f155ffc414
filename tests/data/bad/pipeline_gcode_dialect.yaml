# expect: pipeline_gcode_dialect.yaml:8, key 'output.gcode': 'linuxcnc-tpc' is not allowed (did you mean 'linuxcnc-tcp'?); allowed: 'linuxcnc', 'linuxcnc-tcp', 'fanuc-tcp'
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
machine:
  kinematics: xyzac-trt
output: {gcode: linuxcnc-tpc}
