# expect: pipeline_strategy.yaml:6, key 'operation.strategy': 'zigzag' is not allowed; allowed: 'isoparametric'
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
  strategy: zigzag
