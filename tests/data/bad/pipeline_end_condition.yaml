# expect: pipeline_end_condition.yaml:6, key 'operation.end_condition': 'clamped' is not allowed
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
  end_condition: clamped
