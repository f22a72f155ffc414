# expect: pipeline_machine_kinematics.yaml:7, key 'machine.kinematics': 'xyzac-trtt' is not allowed (did you mean 'xyzac-trt'?); allowed: 'xyzac-trt', 'xyzbc-trt', '5axiskins'
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
machine:
  kinematics: xyzac-trtt
output: {gcode: linuxcnc}
