# expect: pipeline_passes_inf.yaml:5, key 'operation.passes[1]': must be a finite number, got inf
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3, .inf]
