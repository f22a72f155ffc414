# expect: pipeline_machine_offset_length.yaml:8, key 'machine.offset': expected a list of 3 numbers [x, y, z], got 2 numbers
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
machine:
  kinematics: xyzac-trt
  offset: [0, 20]
output: {gcode: linuxcnc}
