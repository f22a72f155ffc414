# expect: pipeline_machine_limits_inverted.yaml:8, key 'machine.limits.a': inverted or empty limits [95, -5]: low must be below high
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
machine:
  kinematics: xyzac-trt
  limits: {a: [95, -5]}
output: {gcode: linuxcnc}
