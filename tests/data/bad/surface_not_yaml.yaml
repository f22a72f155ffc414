type: bezier
degree: [1, 1
control_points: x
