# expect: pipeline_order.yaml:6, key 'operation.order': 'spiral' is not allowed
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
  order: spiral
