# expect: pipeline_passes_string.yaml:7, key 'operation.passes[1]': expected a number, got string 'half'
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes:
    - 0.3
    - half
