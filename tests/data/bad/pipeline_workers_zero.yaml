# expect: pipeline_workers_zero.yaml:6, key 'operation.workers': 0 is out of range; allowed: integers 1 to 1024
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
  workers: 0
