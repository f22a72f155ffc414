# expect: pipeline_gcode_no_machine.yaml:6, key 'output.gcode': gcode: linuxcnc needs a machine section (machine.kinematics: one of xyzac-trt, xyzbc-trt, 5axiskins)
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
output: {gcode: linuxcnc}
