# expect: pipeline_fixture_open.yaml:4, key 'fixtures[0]': fixture mesh
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
fixtures: [open_fixture.stl]
operation:
  passes: [0.3]
