# expect: pipeline_units.yaml:2, key 'units': 'cm' is not allowed; allowed: 'mm', 'inch'
units: cm
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation: {passes: [0.3]}
