# expect: pipeline_machine_no_gcode.yaml:6, key 'machine': a machine section without output.gcode: nothing uses it (add output.gcode: one of linuxcnc, linuxcnc-tcp, fanuc-tcp)
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
machine:
  kinematics: xyzac-trt
