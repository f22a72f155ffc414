# expect: pipeline_fixture_missing.yaml:4, key 'fixtures[0]': fixture mesh not found
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
fixtures: [no_such_clamp.stl]
operation:
  passes: [0.3]
