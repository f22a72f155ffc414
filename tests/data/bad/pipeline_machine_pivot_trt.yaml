# expect: pipeline_machine_pivot_trt.yaml:8, key 'machine.pivot_length': pivot_length is for 5axiskins (a spindle head); xyzbc-trt tilts the table: remove it
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
machine:
  kinematics: xyzbc-trt
  pivot_length: 100
output: {gcode: linuxcnc}
