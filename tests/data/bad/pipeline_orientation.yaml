# expect: pipeline_orientation.yaml:6, key 'operation.orientation': 'curvatur' is not allowed (did you mean 'curvature'?)
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
  orientation: curvatur
