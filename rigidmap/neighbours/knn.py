"""Compiled k-nearest search on unit quaternions: :class:`TreeIndex`, the drop-in of
:class:`~rigidmap.neighbours.NearestIndex` for the local boundary's test and correction.

:class:`~rigidmap.neighbours.NearestIndex` answers through scipy's cKDTree, some microseconds per
query and per call; the local boundary asks for one neighbour of every query and for ``k`` of a
few, in many small batches. :class:`TreeIndex` answers the same questions from the k-d tree of
:func:`rigidmap.neighbours.kernels.tree_build` (principal frame, tight boxes) in compiled code.

**The same answers, bit for bit.** The points and the queries are normalised by the same
:func:`rigidmap.quaternion.as_unit_rows`; the chord is ``√Σ(p − x)²`` summed left to right as
cKDTree sums it; the angle is ``4·asin(chord/2)`` by the same numpy expression. Where the answer
is not unique (two different points at exactly the same distance, where cKDTree's order follows
its own tree) and where the ``k``-th chord reaches ``√2`` (``p`` and ``−p`` could both be among the
``k``), the row is answered by the :class:`~rigidmap.neighbours.NearestIndex` itself. Points
identical in coordinates and in ``key`` (e.g. held frames of a joint, with their interior radius)
are **interchangeable**: they are searched once, and which of them is returned can differ from
cKDTree's choice (nothing computed from a point's coordinates, as given, and key can tell them
apart).

Quaternions are ``(n, 4)`` arrays, scalar first, any sign; angles are radians.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

from rigidmap import quaternion
from rigidmap.neighbours.kernels import _box_lb2, _chord2, _push_children, exact_tree
from rigidmap.neighbours.reference import NearestIndex

__all__ = [
    "KnnWork",
    "TreeIndex",
    "knn_one",
    "nearest_one",
    "tree_knn",
    "tree_nearest_rows",
]

Array = NDArray[np.float64]
IntArray = NDArray[np.intp]

_EXACT = {"error_model": "numpy", "cache": True, "nogil": True}

_SQRT2 = math.sqrt(2.0)

#: Absolute slack (chord units) on the pruning bound, as in :func:`kernels.tree_nearest`: covers
#: the rounding of the rotated coordinates, so a pruned subtree never holds one of the k nearest.
_PRUNE_SLACK = 1e-13


#: Relative gap of squared chords within which two different points count as equally near: the
#: order of cKDTree's sum can round them the other way (a few units in the last place).
_NEAR = 1e-14


@nb.njit(inline="always", **_EXACT)
def _near(a, b):  # pragma: no cover - compiled
    """Whether squared chords ``a ≤ b`` are equal up to the rounding of the sum."""
    return b - a <= _NEAR * b


@nb.njit(inline="always", **_EXACT)
def _offer(bd, bi, bu, m, kk, d2, p, u):  # pragma: no cover - compiled
    """Offer point ``p`` (of group ``u``) at ``d2`` to the ascending buffers ``bd``/``bi``/``bu``
    holding ``m`` entries (at most ``kk``), ordered by ``(d2, index)``.

    Returns ``(m, taken, out_d2, out_u)``: the new count, whether ``p`` entered, and the entry
    that left the buffer (``p`` itself when not taken, the evicted one, or ``(inf, −1)``).
    """
    if m == kk and (d2 > bd[kk - 1] or (d2 == bd[kk - 1] and p > bi[kk - 1])):
        return m, False, d2, u
    out_d2, out_u = np.inf, -1
    if m == kk:
        out_d2, out_u = bd[kk - 1], bu[kk - 1]
    pos = m if m < kk else kk - 1
    while pos > 0 and (bd[pos - 1] > d2 or (bd[pos - 1] == d2 and bi[pos - 1] > p)):
        if pos < kk:
            bd[pos] = bd[pos - 1]
            bi[pos] = bi[pos - 1]
            bu[pos] = bu[pos - 1]
        pos -= 1
    bd[pos] = d2
    bi[pos] = p
    bu[pos] = u
    return (m + 1 if m < kk else m), True, out_d2, out_u


@nb.njit(inline="always", **_EXACT)
def _note_out(r, d2, u):  # pragma: no cover - compiled
    """Keep in ``r`` (4,) the two smallest ``d2`` of points left out, of two different groups:
    ``(d1, g1, d2, g2)``."""
    if u < 0:
        return
    if d2 < r[0]:
        if u != r[1]:
            r[2], r[3] = r[0], r[1]
        r[0], r[1] = d2, u
    elif u != r[1] and d2 < r[2]:
        r[2], r[3] = d2, u


@nb.njit(**_EXACT)
def knn_one(q, kk, bound2, tree, work):  # pragma: no cover - compiled
    """The ``kk`` nearest of ``±points`` to the unit query ``q`` (4,), by ``tree`` (the tuple
    :attr:`TreeIndex.kernel_args`), into ``work`` (a :class:`KnnWork`'s arrays): squared chords
    ``bd[:kk]`` ascending, indices ``bi[:kk]`` (``i`` for ``+points[i]``, ``M + i`` for
    ``−points[i]``), ordered by ``(d², index)``.

    ``bound2``: a squared chord known to hold ``kk`` points (e.g. the farthest of the previous
    query's answer, measured from ``q``), or inf. Returns True when the answer may not be unique:
    two points of different groups equally near (up to the rounding of the sum) both in it, or
    one in it and one left out at the ``kk``-th one's distance. Every point up to a little beyond
    the ``kk``-th is visited (the pruning bound is larger), so none of those goes unseen.
    """
    rot, upts, order, lo, hi, child, start, stop, gptr, gmem, m_pts = tree
    bd, bi, bu, stack, lbs, out = work
    x0, x1, x2, x3 = q[0], q[1], q[2], q[3]
    r0 = rot[0, 0] * x0 + rot[0, 1] * x1 + rot[0, 2] * x2 + rot[0, 3] * x3
    r1 = rot[1, 0] * x0 + rot[1, 1] * x1 + rot[1, 2] * x2 + rot[1, 3] * x3
    r2 = rot[2, 0] * x0 + rot[2, 1] * x1 + rot[2, 2] * x2 + rot[2, 3] * x3
    r3 = rot[3, 0] * x0 + rot[3, 1] * x1 + rot[3, 2] * x2 + rot[3, 3] * x3
    n_groups = gptr.shape[0] - 1
    m = 0
    bound = (math.sqrt(bound2) + _PRUNE_SLACK) ** 2
    out[0], out[1], out[2], out[3] = np.inf, -1.0, np.inf, -1.0
    for sgn in (1.0, -1.0):
        # −x: negated exactly, in both frames (the rotation is linear)
        q0, q1, q2, q3 = sgn * x0, sgn * x1, sgn * x2, sgn * x3
        y0, y1, y2, y3 = sgn * r0, sgn * r1, sgn * r2, sgn * r3
        off = 0 if sgn > 0.0 else m_pts
        goff = 0 if sgn > 0.0 else n_groups
        stack[0] = 0
        lbs[0] = _box_lb2(lo, hi, 0, y0, y1, y2, y3)
        top = 1
        while top > 0:
            top -= 1
            k = stack[top]
            if lbs[top] > bound:
                continue
            c = child[k]
            if c < 0:
                for t in range(start[k], stop[k]):
                    d2 = _chord2(upts, t, q0, q1, q2, q3)
                    g = order[t]
                    if m == kk and d2 > bd[kk - 1]:
                        _note_out(out, d2, g + goff)
                        continue
                    for s in range(gptr[g], gptr[g + 1]):
                        m, taken, od, ou = _offer(bd, bi, bu, m, kk, d2, gmem[s] + off, g + goff)
                        _note_out(out, od, ou)
                        if not taken:
                            break  # the group's later members have larger indices
                if m == kk:
                    bound = min(bound, (math.sqrt(bd[kk - 1]) + _PRUNE_SLACK) ** 2)
                continue
            # Near child last on the stack (visited first): the one whose box is closer.
            la = _box_lb2(lo, hi, c, y0, y1, y2, y3)
            lb = _box_lb2(lo, hi, c + 1, y0, y1, y2, y3)
            top = _push_children(stack, lbs, top, c, la, lb, bound)
    for t in range(1, kk):
        if bu[t] != bu[t - 1] and _near(bd[t - 1], bd[t]):
            return True
    last, gl = bd[kk - 1], bu[kk - 1]
    if out[1] >= 0 and out[1] != gl and _near(last, out[0]):
        return True
    return out[3] >= 0 and out[3] != gl and _near(last, out[2])


@nb.njit(inline="always", **_EXACT)
def _chord2_to(q, pts, p, m_pts):  # pragma: no cover - compiled
    """Squared chord from ``q`` to ``±pts`` row ``p`` (``p ≥ M``: ``−pts[p − M]``), summed as
    :func:`knn_one` sums it."""
    if p < m_pts:
        e0, e1, e2, e3 = pts[p, 0] - q[0], pts[p, 1] - q[1], pts[p, 2] - q[2], pts[p, 3] - q[3]
    else:
        r = p - m_pts
        e0, e1 = -pts[r, 0] - q[0], -pts[r, 1] - q[1]
        e2, e3 = -pts[r, 2] - q[2], -pts[r, 3] - q[3]
    return e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3


@nb.njit(**_EXACT)
def previous_bound(q, pts, bi, kk, m_pts):  # pragma: no cover - compiled
    """The largest squared chord from ``q`` to the ``kk`` points ``bi[:kk]`` (an answer of
    :func:`knn_one`): ``kk`` distinct points lie within it."""
    b = 0.0
    for t in range(kk):
        b = max(b, _chord2_to(q, pts, bi[t], m_pts))
    return b


@nb.njit(**_EXACT)
def tree_knn(x, kk, pts, tree, work, idx, chord, ties):  # pragma: no cover - compiled
    """:func:`knn_one` for every row of ``x`` (n, 4) into ``idx`` (n, kk) int64, ``chord``
    (n, kk) (``√d²``) and ``ties`` (n,) bool. ``pts``: the points (the tree's frame); each query
    is bounded by the previous one's answer (consecutive rows of a take are close)."""
    n = x.shape[0]
    bi = work[1]
    for j in range(n):
        bound2 = np.inf if j == 0 else previous_bound(x[j], pts, bi, kk, pts.shape[0])
        ties[j] = knn_one(x[j], kk, bound2, tree, work)
        bd = work[0]
        for t in range(kk):
            idx[j, t] = bi[t]
            chord[j, t] = math.sqrt(bd[t])


@nb.njit(**_EXACT)
def nearest_one(q, bound2, tree, stack, lbs):  # pragma: no cover - compiled
    """:func:`knn_one` for one neighbour, leaner: returns ``(d², index, tie)`` (index in
    ``[0, 2M)``, the smallest of its group; ``tie``: another group lies as near, up to the
    rounding of the sum)."""
    rot, upts, order, lo, hi, child, start, stop, gptr, gmem, m_pts = tree
    x0, x1, x2, x3 = q[0], q[1], q[2], q[3]
    r0 = rot[0, 0] * x0 + rot[0, 1] * x1 + rot[0, 2] * x2 + rot[0, 3] * x3
    r1 = rot[1, 0] * x0 + rot[1, 1] * x1 + rot[1, 2] * x2 + rot[1, 3] * x3
    r2 = rot[2, 0] * x0 + rot[2, 1] * x1 + rot[2, 2] * x2 + rot[2, 3] * x3
    r3 = rot[3, 0] * x0 + rot[3, 1] * x1 + rot[3, 2] * x2 + rot[3, 3] * x3
    n_groups = gptr.shape[0] - 1
    best = np.inf
    arg = -1  # group, in [0, 2G)
    second = np.inf  # the nearest of the other groups
    bound = (math.sqrt(bound2) + _PRUNE_SLACK) ** 2
    for sgn in (1.0, -1.0):
        q0, q1, q2, q3 = sgn * x0, sgn * x1, sgn * x2, sgn * x3
        y0, y1, y2, y3 = sgn * r0, sgn * r1, sgn * r2, sgn * r3
        goff = 0 if sgn > 0.0 else n_groups
        stack[0] = 0
        lbs[0] = _box_lb2(lo, hi, 0, y0, y1, y2, y3)
        top = 1
        while top > 0:
            top -= 1
            k = stack[top]
            if lbs[top] > bound:
                continue
            c = child[k]
            if c < 0:
                for t in range(start[k], stop[k]):
                    d2 = _chord2(upts, t, q0, q1, q2, q3)
                    if d2 <= second:
                        g = order[t] + goff
                        if d2 < best or (d2 == best and g < arg):
                            second = best
                            best = d2
                            arg = g
                        else:
                            second = d2
                bound = min(bound, (math.sqrt(best) + _PRUNE_SLACK) ** 2)
                continue
            la = _box_lb2(lo, hi, c, y0, y1, y2, y3)
            lb = _box_lb2(lo, hi, c + 1, y0, y1, y2, y3)
            top = _push_children(stack, lbs, top, c, la, lb, bound)
    g = arg if arg < n_groups else arg - n_groups
    p = gmem[gptr[g]] + (0 if arg < n_groups else m_pts)
    return best, p, _near(best, second)


@nb.njit(**_EXACT)
def tree_nearest_rows(x, pts, tree, idx, chord, ties):  # pragma: no cover - compiled
    """:func:`nearest_one` for every row of ``x`` (n, 4) into ``idx`` (n,) int64 (in ``[0, 2M)``),
    ``chord`` (n,) and ``ties`` (n,) bool, each query bounded by the previous one's answer."""
    stack = np.empty(256, dtype=np.int64)
    lbs = np.empty(256)
    m_pts = pts.shape[0]
    prev = -1
    for j in range(x.shape[0]):
        bound2 = np.inf if prev < 0 else _chord2_to(x[j], pts, prev, m_pts)
        d2, prev, ties[j] = nearest_one(x[j], bound2, tree, stack, lbs)
        idx[j] = prev
        chord[j] = math.sqrt(d2)


class KnnWork:
    """Work buffers of :func:`knn_one` for up to ``kk`` neighbours: ``arrays`` is the tuple
    ``(bd, bi, bu, stack, lbs, out)`` it takes."""

    def __init__(self, kk: int) -> None:
        self.kk = kk
        self.arrays = (
            np.empty(kk),
            np.zeros(kk, dtype=np.int64),
            np.zeros(kk, dtype=np.int64),
            np.empty(256, dtype=np.int64),
            np.empty(256),
            np.empty(4),
        )


def _groups(pts: Array, given: Array, key: Array | None) -> tuple[Array, IntArray, IntArray]:
    """Rows identical in coordinates as ``given`` (before normalising: two points one rounding
    apart can normalise alike, and their users read them as given) and in key: one
    representative of ``pts`` each, and the members of each (CSR, ascending indices)."""
    table = given if key is None else np.column_stack([given, key])
    _, first, inverse = np.unique(table, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    # Groups in order of their first member, so that a set without duplicates keeps its order.
    rank = np.empty(first.size, dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(first.size)
    gid = rank[inverse]
    members = np.argsort(gid, kind="stable").astype(np.int64)
    ptr = np.zeros(first.size + 1, dtype=np.int64)
    np.cumsum(np.bincount(gid, minlength=first.size), out=ptr[1:])
    return np.ascontiguousarray(pts[np.sort(first)]), ptr, members


class TreeIndex:
    """Antipodal-aware nearest-point search over a fixed set of unit quaternions, compiled.

    The answers of :class:`~rigidmap.neighbours.NearestIndex` on the same points, bit for bit
    (see the module docstring): rows whose answer is not unique are answered by that index
    itself, built on first need.

    Parameters
    ----------
    points : array_like, shape (N, 4)
        Unit quaternions (normalised here, as :class:`~rigidmap.neighbours.NearestIndex` does),
        N ≥ 1.
    key : array_like, shape (N,), optional
        Points identical in coordinates and key are interchangeable (default: coordinates alone).
    reference : NearestIndex, optional
        The cKDTree index over the same ``points``, when already built.
    """

    def __init__(
        self,
        points: ArrayLike,
        key: ArrayLike | None = None,
        reference: NearestIndex | None = None,
    ) -> None:
        pts = quaternion.as_unit_rows(points, "points")
        if pts.shape[0] == 0:
            raise ValueError("Expected at least one point to search, got 0.")
        self.points: Array = pts
        self._key = None if key is None else np.asarray(key, dtype=np.float64).reshape(-1)
        self._given = points
        self._reference = reference
        self._args: tuple[np.ndarray | int, ...] | None = None
        self._work: dict[int, KnnWork] = {}

    def __len__(self) -> int:
        return self.points.shape[0]

    @property
    def kernel_args(self) -> tuple[np.ndarray | int, ...]:
        """The ``tree`` argument of :func:`knn_one` (built on first use): the k-d tree of the
        groups' representatives, their members, and the number of points."""
        if self._args is None:
            given = np.asarray(self._given, dtype=np.float64).reshape(self.points.shape)
            reps, ptr, members = _groups(self.points, given, self._key)
            rot, _, upts, order, lo, hi, child, start, stop = exact_tree(reps, truncate=False)
            self._args = (rot, upts, order, lo, hi, child, start, stop, ptr, members, len(self))
        return self._args

    def work(self, kk: int) -> KnnWork:
        """Work buffers for ``kk`` neighbours (kept, so that repeated calls allocate nothing)."""
        if kk not in self._work:
            self._work[kk] = KnnWork(kk)
        return self._work[kk]

    @property
    def reference(self) -> NearestIndex:
        """The :class:`~rigidmap.neighbours.NearestIndex` over the same points (built on first
        use): it answers the rows whose answer is not unique."""
        if self._reference is None:
            self._reference = NearestIndex(self._given)
        return self._reference

    def query(self, queries: ArrayLike, k: int = 1) -> tuple[IntArray, Array]:
        """The ``k`` nearest points of every query, by rotation angle.

        Parameters
        ----------
        queries : array_like, shape (n, 4)
            Unit quaternions of any sign (normalised here).
        k : int
            Number of neighbours, ``1 ≤ k ≤ N``.

        Returns
        -------
        indices : ndarray of int, shape (n,) if k == 1 else (n, k)
            Row indices into ``points``, nearest first, distinct within a row.
        angles : ndarray, shape like ``indices``
            Rotation angles ``4·asin(chord/2)`` in radians, ascending within a row.
        """
        q = quaternion.as_unit_rows(queries, "queries")
        n_points = self.points.shape[0]
        if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 1 <= k <= n_points:
            raise ValueError(
                f"Expected `k` between 1 and {n_points} (the number of points), got {k!r}."
            )
        k = int(k)
        n = q.shape[0]
        idx = np.empty((n, k), dtype=np.int64)
        dist = np.empty((n, k))
        tie = np.zeros(n, dtype=bool)
        if n and k == 1:
            tree_nearest_rows(q, self.points, self.kernel_args, idx[:, 0], dist[:, 0], tie)
        elif n:
            tree_knn(q, k, self.points, self.kernel_args, self.work(k).arrays, idx, dist, tie)
        idx = (idx % n_points).astype(np.intp)
        angles = 4.0 * np.arcsin(np.clip(dist / 2.0, 0.0, 1.0))
        if k > 1 and n:
            # As NearestIndex: p and −p can both be among the k nearest only when the k-th chord
            # reaches √2; the reference answers those rare rows (by brute force).
            tie |= dist[:, -1] >= _SQRT2 - 1e-12
        rows = np.flatnonzero(tie)
        if rows.size:
            # The queries as given: the reference normalises them itself.
            ri, ra = self.reference.query(np.asarray(queries, dtype=np.float64)[rows], k)
            idx[rows], angles[rows] = ri.reshape(rows.size, k), ra.reshape(rows.size, k)
        if k == 1:
            return idx[:, 0], angles[:, 0]
        return idx, angles
