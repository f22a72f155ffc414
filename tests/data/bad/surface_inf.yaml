type: bspline
degree: [1, 1]
control_points: [[[0,0,0],[0,1,0]],[[1,0,0],[1,1,.inf]]]
knots_u: [0,0,1,1]
knots_v: [0,0,1,1]
