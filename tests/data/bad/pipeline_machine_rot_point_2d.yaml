# expect: pipeline_machine_rot_point_2d.yaml:9, key 'machine.rot_point': rot_point is for the table machines (xyzac-trt, xyzbc-trt); 5axiskins uses pivot_length
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
machine:
  kinematics: 5axiskins
  pivot_length: 100
  rot_point: [0, 0, 0]
output: {gcode: linuxcnc}
