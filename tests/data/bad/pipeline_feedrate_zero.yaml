# expect: pipeline_feedrate_zero.yaml:6, key 'output.feedrate': 0 is out of range; allowed: > 0
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation: {passes: [0.3]}
output:
  feedrate: 0
