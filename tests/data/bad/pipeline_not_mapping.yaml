# expect: pipeline_not_mapping.yaml:2: the file must be a mapping
- surface
- cutter
