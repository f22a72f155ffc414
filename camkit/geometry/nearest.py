"""Nearest-neighbour queries: one way to build the k-d trees camkit searches.

scipy's ``cKDTree`` is the tool; its defaults are not the fast choice for camkit's point
sets (samples of a surface, a 2-D sheet in 3-D, queried with points near that sheet):
``compact_nodes=True`` shrinks every node's box to its points, which here makes exact
queries about 3x slower (measured: 221k cutter points against a 96 x 96 seed grid, 0.82 s
with the defaults, 0.25-0.28 s without compacting). The answers are the same (exact
nearest neighbours); only the tree's layout differs.
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["point_tree", "LEAF_SIZE"]

#: Points per leaf (32: the fastest of 8-64 in the measurement above).
LEAF_SIZE = 32


def point_tree(points) -> cKDTree:
    """A k-d tree over ``points (n, 3)`` (or ``(n, d)``), laid out for fast exact queries."""
    pts = np.asarray(points, dtype=float)
    return cKDTree(pts.reshape(len(pts), -1), leafsize=LEAF_SIZE, compact_nodes=False,
                   balanced_tree=False)
