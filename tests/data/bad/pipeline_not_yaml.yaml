# expect: pipeline_not_yaml.yaml:4: not valid YAML
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0
operation: {passes: [0.3]}
