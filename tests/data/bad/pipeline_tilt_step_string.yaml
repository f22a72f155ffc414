# expect: pipeline_tilt_step_string.yaml:6, key 'operation.tilt_step': expected a number, got string 'five'
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
  tilt_step: five
