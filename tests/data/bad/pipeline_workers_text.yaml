# expect: pipeline_workers_text.yaml:6, key 'operation.workers': expected an integer, got string 'all'
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
  workers: all
