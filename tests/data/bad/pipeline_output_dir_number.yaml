# expect: pipeline_output_dir_number.yaml:5, key 'output.dir': expected a string, got int 5
surface: ../pipeline_surface.json
cutter: {radius: 0.3, length: 3.0}
operation: {passes: [0.3]}
output: {dir: 5}
