"""Compiled leave-out neighbours: the ``k`` nearest points outside each query's leave-out block.

The calibration needs, for each held-out pattern, its nearest exemplars *outside its block* (the
frames of the same take within ``±half`` seconds). Asking a k-d tree for ``k + block`` neighbours
and dropping the block (a block of ±0.5 s at 120 Hz is ~120 frames, so ~150 neighbours a query)
spends most of its time on the block itself, the pattern's nearest neighbours. Here every point is
scanned once per query, its squared chord computed as scipy's cKDTree computes it
(``Σ (x − p)²`` over the four components in order, for ``+p`` and ``−p``), and only a point
closer than the current ``k``-th is tested for membership of the block and inserted; so the
neighbours and their order are those of the tree (nearest first; exactly equal distances, which
only duplicated points have, in index order).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["leave_out_neighbours"]

_JIT = {"cache": True, "error_model": "numpy", "nogil": True}


@nb.njit(**_JIT)
def _chords2(p0a, p1a, p2a, p3a, x0, x1, x2, x3, out):  # pragma: no cover - compiled
    """``out[i]`` = the smaller of ``Σ (x − p_i)²`` and ``Σ (x + p_i)²`` (cKDTree's sums)."""
    for i in range(p0a.shape[0]):
        e0 = x0 - p0a[i]
        e1 = x1 - p1a[i]
        e2 = x2 - p2a[i]
        e3 = x3 - p3a[i]
        a = e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3
        f0 = x0 + p0a[i]
        f1 = x1 + p1a[i]
        f2 = x2 + p2a[i]
        f3 = x3 + p3a[i]
        b = f0 * f0 + f1 * f1 + f2 * f2 + f3 * f3
        out[i] = a if a <= b else b


@nb.njit(**_JIT)
def leave_out_neighbours(
    points, queries, ids, rows, codes, times, half, timed, k
):  # pragma: no cover - compiled
    """The ``k`` nearest ``points`` (by antipodal-aware chord) of each query outside its block.

    Parameters
    ----------
    points : ndarray, shape (M, 4)
        Unit quaternions searched.
    queries : ndarray, shape (m, 4)
        Unit quaternions.
    ids : ndarray of int, shape (M,)
        Pattern of each point (its block membership is that pattern's).
    rows : ndarray of int, shape (m,)
        Pattern of each query.
    codes, times, half : ndarray, shape (n,)
        The patterns' groups, times and block half-widths (:class:`calibration.Blocks`).
    timed : bool
        Blocks are time windows within a group (else whole groups).
    k : int

    Returns
    -------
    (kept, count, near) : ndarray of int64, shapes (m, k), (m,) and (m,)
        Indices into ``points``, nearest first (a row with fewer than ``k`` points outside its
        block repeats its last one), how many it found (``k`` unless fewer lie outside), and the
        number of points (block or not) at a chord below ``√2 − 1e-12`` (the tree query's limit
        for a row whose neighbours are all of one sign, see :class:`NearestIndex`).
    """
    m = queries.shape[0]
    n_points = points.shape[0]
    kept = np.empty((m, k), dtype=np.int64)
    count = np.zeros(m, dtype=np.int64)
    near = np.zeros(m, dtype=np.int64)
    limit = math.sqrt(2.0) - 1e-12
    lo2 = limit * limit * (1.0 - 1e-9)
    hi2 = limit * limit * (1.0 + 1e-9)
    best = np.empty(k)
    arg = np.empty(k, dtype=np.int64)
    d2 = np.empty(n_points)
    # Component-major 1-D arrays: LLVM vectorises the distance loop over them, not over 2-D rows.
    p0a = np.ascontiguousarray(points[:, 0])
    p1a = np.ascontiguousarray(points[:, 1])
    p2a = np.ascontiguousarray(points[:, 2])
    p3a = np.ascontiguousarray(points[:, 3])
    for j in range(m):
        _chords2(p0a, p1a, p2a, p3a, queries[j, 0], queries[j, 1], queries[j, 2], queries[j, 3], d2)
        n_near = 0
        for i in range(n_points):
            # sqrt(d²) < limit as the tree tests it; the root only near the limit.
            di = d2[i]
            n_near += 1 if di < lo2 or (di < hi2 and math.sqrt(di) < limit) else 0
        near[j] = n_near
        r = rows[j]
        cr = codes[r]
        tr = times[r]
        hr = half[r]
        filled = 0
        worst = np.inf
        for i in range(n_points):
            di = d2[i]
            if not di < worst:
                continue  # not among the k nearest so far
            p = ids[i]
            if codes[p] == cr and (not timed or abs(times[p] - tr) <= hr):
                continue  # in the block
            # Insert after every entry at a distance ≤ di (ties keep index order).
            pos = filled if filled < k else k - 1
            while pos > 0 and best[pos - 1] > di:
                best[pos] = best[pos - 1]
                arg[pos] = arg[pos - 1]
                pos -= 1
            best[pos] = di
            arg[pos] = i
            if filled < k:
                filled += 1
            if filled == k:
                worst = best[k - 1]
        count[j] = filled
        for c in range(filled):
            kept[j, c] = arg[c]
        for c in range(filled, k):
            kept[j, c] = arg[filled - 1] if filled > 0 else -1
    return kept, count, near
