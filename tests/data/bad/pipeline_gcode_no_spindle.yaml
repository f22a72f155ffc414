# expect: pipeline_gcode_no_spindle.yaml:8, key 'output.spindle_speed': required with output.gcode: the spindle speed (rev/min) the program starts with M3
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
machine:
  kinematics: xyzac-trt
output: {gcode: linuxcnc}
