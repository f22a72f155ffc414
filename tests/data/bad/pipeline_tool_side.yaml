# expect: pipeline_tool_side.yaml:6, key 'operation.tool_side': 'normal' is not allowed (did you mean '-normal'?); allowed: 'auto', '+normal', '-normal'
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
  tool_side: normal
