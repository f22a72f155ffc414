"""Vectorised helpers for arrays of 3-D vectors (any leading shape, components last)."""
from __future__ import annotations

import numpy as np

__all__ = ["unit", "dot"]


def unit(v: np.ndarray) -> np.ndarray:
    """Vectors normalised along the last axis, ``v / |v|``; zero vectors stay zero.

    Parameters
    ----------
    v : ndarray (..., k)
        Any length units.

    Returns
    -------
    ndarray (..., k)
        Unit vectors (dimensionless), or exact zeros where ``|v| = 0`` (never NaN).
    """
    v = np.asarray(v)
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.where(n > 0, n, 1.0)


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product ``sum_i a[..., i] b[..., i]``.

    Parameters
    ----------
    a, b : ndarray (..., k)
        Broadcast against each other.

    Returns
    -------
    ndarray (...)
    """
    return np.einsum("...i,...i->...", a, b)
