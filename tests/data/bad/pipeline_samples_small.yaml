# expect: pipeline_samples_small.yaml:6, key 'operation.samples_per_segment': 3 is out of range; allowed: integers 4 to
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation:
  passes: [0.3]
  samples_per_segment: 3
