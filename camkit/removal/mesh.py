"""Conversions between manifold3d, trimesh and plain arrays, with status checks.

manifold3d and trimesh are imported inside the functions (see :mod:`camkit.removal`).
"""
from __future__ import annotations

import numpy as np

__all__ = ["to_manifold", "manifold_arrays", "to_trimesh", "check_manifold"]


def check_manifold(man, what: str):
    """Raise ``ValueError`` if ``man`` carries an error status (manifold3d reports
    errors through ``status()``, never as exceptions)."""
    import manifold3d as m3d

    status = man.status()
    if status != m3d.Error.NoError:
        raise ValueError(f"{what}: manifold3d status {status.name}")
    return man


def to_manifold(vertices, faces, what: str = "mesh", merge: bool = True):
    """A checked ``Manifold`` from vertex/face arrays (float64 via ``Mesh64``)."""
    import manifold3d as m3d

    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.uint32)
    mesh = m3d.Mesh64(vert_properties=v, tri_verts=f)
    if merge:
        mesh.merge()
    man = m3d.Manifold(mesh)
    check_manifold(man, what)
    return man


def manifold_arrays(man):
    """``(vertices (n, 3) float64, faces (m, 3) int64)`` of a Manifold."""
    mesh = man.to_mesh64()
    v = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3].copy()
    f = np.asarray(mesh.tri_verts, dtype=np.int64).copy()
    return v, f


def to_trimesh(man):
    """The Manifold as a ``trimesh.Trimesh`` (no processing)."""
    import trimesh

    v, f = manifold_arrays(man)
    return trimesh.Trimesh(vertices=v, faces=f, process=False)
