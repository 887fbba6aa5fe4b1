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

_JIT = {"cache": True, "error_model": "numpy"}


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
        block repeats its last one), the number of points outside each query's block, and the
        number of points (block or not) at a chord below ``√2 − 1e-12`` (the tree query's limit
        for a row whose neighbours are all of one sign, see :class:`NearestIndex`).
    """
    m = queries.shape[0]
    n_points = points.shape[0]
    kept = np.empty((m, k), dtype=np.int64)
    count = np.zeros(m, dtype=np.int64)
    near = np.zeros(m, dtype=np.int64)
    limit = math.sqrt(2.0) - 1e-12
    best = np.empty(k)
    arg = np.empty(k, dtype=np.int64)
    d2 = np.empty(n_points)
    for j in range(m):
        x0 = queries[j, 0]
        x1 = queries[j, 1]
        x2 = queries[j, 2]
        x3 = queries[j, 3]
        for i in range(n_points):
            e0 = x0 - points[i, 0]
            e1 = x1 - points[i, 1]
            e2 = x2 - points[i, 2]
            e3 = x3 - points[i, 3]
            a = e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3
            f0 = x0 + points[i, 0]
            f1 = x1 + points[i, 1]
            f2 = x2 + points[i, 2]
            f3 = x3 + points[i, 3]
            b = f0 * f0 + f1 * f1 + f2 * f2 + f3 * f3
            d2[i] = a if a <= b else b
        n_near = 0
        for i in range(n_points):
            n_near += 1 if math.sqrt(d2[i]) < limit else 0
        near[j] = n_near
        r = rows[j]
        cr = codes[r]
        tr = times[r]
        hr = half[r]
        filled = 0
        outside = 0
        worst = np.inf
        for i in range(n_points):
            di = d2[i]
            if filled == k and not di < worst:
                # Not among the k nearest: only its block membership is counted.
                p = ids[i]
                if codes[p] != cr or (timed and not abs(times[p] - tr) <= hr):
                    outside += 1
                continue
            p = ids[i]
            if codes[p] == cr and (not timed or abs(times[p] - tr) <= hr):
                continue  # in the block
            outside += 1
            # Insert after every entry at a distance ≤ di (ties keep index order).
            pos = filled if filled < k else k - 1
            while pos > 0 and best[pos - 1] > di:
                if pos < k:
                    best[pos] = best[pos - 1]
                    arg[pos] = arg[pos - 1]
                pos -= 1
            best[pos] = di
            arg[pos] = i
            if filled < k:
                filled += 1
            if filled == k:
                worst = best[k - 1]
        count[j] = outside
        for c in range(filled):
            kept[j, c] = arg[c]
        for c in range(filled, k):
            kept[j, c] = arg[filled - 1] if filled > 0 else -1
    return kept, count, near
