# expect: pipeline_machine_pivot_missing.yaml:6, key 'machine.pivot_length': required for 5axiskins: the distance from the pivot to the tool tip
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
machine:
  kinematics: 5axiskins
output: {gcode: linuxcnc}
