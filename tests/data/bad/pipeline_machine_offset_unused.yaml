# expect: pipeline_machine_offset_unused.yaml:8, key 'machine.offset[0]': xyzac-trt has no x-offset (it uses y and z): must be 0
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
machine:
  kinematics: xyzac-trt
  offset: [5, 20, 10]
output: {gcode: linuxcnc}
