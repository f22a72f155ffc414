# expect: pipeline_machine_speed_zero.yaml:8, key 'machine.max_rotary_speed': 0 is out of range; allowed: > 0
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
machine:
  kinematics: xyzac-trt
  max_rotary_speed: 0
output: {gcode: linuxcnc}
