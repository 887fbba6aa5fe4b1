"""The reference nearest-neighbour index: scipy's cKDTree on ``±points``.

For unit vectors ``min(|x − p|, |x + p|)`` is the antipodal-aware chord, and the rotation angle is
``4·asin(chord/2)``. :class:`~rigidmap.neighbours.knn.TreeIndex` gives the same answers compiled.

Quaternions are ``(n, 4)`` arrays, scalar first, any sign; angles are radians.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rigidmap import quaternion

__all__ = ["NearestIndex", "brute_force", "nearest"]

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]

_SQRT2 = math.sqrt(2.0)


class NearestIndex:
    """Antipodal-aware nearest-point search over a fixed set of unit quaternions.

    Builds one cKDTree on ``±points`` so that repeated queries (a map's weights against many
    inputs) do not rebuild it.

    Parameters
    ----------
    points : array_like, shape (N, 4)
        Unit quaternions (normalised here), N ≥ 1.
    """

    def __init__(self, points: ArrayLike) -> None:
        pts = quaternion.as_unit_rows(points, "points")
        if pts.shape[0] == 0:
            raise ValueError("Expected at least one point to search, got 0.")
        self.points: Array = pts
        from scipy.spatial import cKDTree  # here: scipy.spatial costs ~0.4 s to import

        self._tree = cKDTree(np.vstack([pts, -pts]))

    def __len__(self) -> int:
        return self.points.shape[0]

    def query(self, queries: ArrayLike, k: int = 1, *, workers: int = 1) -> tuple[IntArray, Array]:
        """The ``k`` nearest points of every query, by rotation angle.

        Parameters
        ----------
        queries : array_like, shape (n, 4)
            Unit quaternions of any sign (normalised here).
        k : int
            Number of neighbours, ``1 ≤ k ≤ N``.
        workers : int
            Threads for the tree query (``-1``: all cores).

        Returns
        -------
        indices : ndarray of int, shape (n,) if k == 1 else (n, k)
            Row indices into ``points``, nearest first, distinct within a row.
        angles : ndarray, shape like ``indices``
            Rotation angles ``2·acos|q·p|`` in radians, in ``[0, π]``, ascending within a row.
        """
        q = quaternion.as_unit_rows(queries, "queries")
        n_points = self.points.shape[0]
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 1 <= k <= n_points:
            raise ValueError(
                f"Expected `k` between 1 and {n_points} (the number of points), got {k!r}."
            )
        k = int(k)
        if q.shape[0] == 0:
            shape = (0,) if k == 1 else (0, k)
            return np.zeros(shape, dtype=np.intp), np.zeros(shape)
        dist, idx = self._tree.query(q, k=k, workers=workers)
        dist = dist.reshape(len(q), k)
        idx = (idx.reshape(len(q), k) % n_points).astype(np.intp)
        if k > 1:
            # p and −p can both be among the k nearest only when the k-th chord reaches √2
            # (|x−p|² + |x+p|² = 4); redo those rare rows by brute force.
            risky = dist[:, -1] >= _SQRT2 - 1e-12
            if risky.any():
                bi, bd = brute_force(q[risky], self.points, k)
                idx[risky], dist[risky] = bi, bd
        angles = 4.0 * np.arcsin(np.clip(dist / 2.0, 0.0, 1.0))
        if k == 1:
            return idx[:, 0], angles[:, 0]
        return idx, angles


def brute_force(q: Array, points: Array, k: int) -> tuple[IntArray, Array]:
    """The ``k`` nearest of ``points`` by ``|q·p|`` (stable order), and their chords."""
    absdot = np.abs(q @ points.T)
    order = np.argsort(-absdot, axis=1, kind="stable")[:, :k]
    best = np.take_along_axis(absdot, order, axis=1)
    chord = np.sqrt(np.clip(2.0 - 2.0 * best, 0.0, None))
    return order.astype(np.intp), chord


def nearest(
    queries: ArrayLike, points: ArrayLike, k: int = 1, *, workers: int = 1
) -> tuple[IntArray, Array]:
    """The ``k`` nearest ``points`` of every query, antipodal-aware.

    Parameters
    ----------
    queries : array_like, shape (n, 4)
        Unit quaternions of any sign.
    points : array_like, shape (N, 4)
        Unit quaternions to search (e.g. a map's weights).
    k : int
        Number of neighbours, ``1 ≤ k ≤ N``.
    workers : int
        Threads for the tree query.

    Returns
    -------
    indices : ndarray of int, shape (n,) if k == 1 else (n, k)
        Indices into ``points``, nearest first.
    angles : ndarray, shape like ``indices``
        Rotation angles in radians.

    Notes
    -----
    Builds a cKDTree on ``±points`` for each call; use :class:`NearestIndex` to reuse it.
    """
    return NearestIndex(points).query(queries, k, workers=workers)
