"""Material-removal simulation with manifold3d (stock, swept cutter, comparison).

manifold3d and trimesh load only when a stock is built or cut (the planner imports this
package through the report without them); import the submodules directly::

    from camkit.removal.stock import box_stock, offset_stock, stl_stock
    from camkit.removal.simulate import machine
    from camkit.removal.compare import deviation_map
"""
