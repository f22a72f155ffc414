"""Material-removal simulation with manifold3d (stock, swept cutter, comparison).

Modules load their heavy dependencies (numpy, manifold3d, trimesh) lazily; import the
submodules directly::

    from camkit.removal.stock import box_stock, offset_stock, stl_stock
    from camkit.removal.simulate import machine
    from camkit.removal.compare import deviation_map
"""
