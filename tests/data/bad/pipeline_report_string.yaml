# expect: pipeline_report_string.yaml:6, key 'output.report': expected true or false, got string 'maybe'
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation: {passes: [0.3]}
output:
  report: maybe
