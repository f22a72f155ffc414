# expect: pipeline_empty.yaml: empty pipeline file
