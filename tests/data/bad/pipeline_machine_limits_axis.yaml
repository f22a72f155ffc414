# expect: pipeline_machine_limits_axis.yaml:8, key 'machine.limits.b': unknown key; allowed: x, y, z, a, c
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
machine:
  kinematics: xyzac-trt
  limits: {b: [-5, 95]}
output: {gcode: linuxcnc}
