"""Geometry: surfaces (Bezier, B-spline, NURBS) and dual quaternions (Eqs. 1-5).

Modules
-------
surface       the :class:`~camkit.geometry.surface.Surface` type and its evaluation
evaluation    evaluation kernels (Bezier fast path, B-spline gather, product grid)
basis         B-spline (A2.1, A2.3) and Bernstein basis functions with derivatives
differential  normals (limit normals at poles), fundamental forms, curvatures
tessellate    triangle mesh with a chordal error bound
project       closest-point projection (kd-tree seed, then Newton)
vectors       ``unit`` and ``dot`` on arrays of vectors
dualquat      quaternions and dual quaternions
"""
