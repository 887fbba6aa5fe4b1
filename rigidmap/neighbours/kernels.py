"""Exact nearest-weight searches over ``±points`` (numba), shared by the maps and the boundary.

Three searches, each for a different arrangement of the points: a fixed-radius bucket grid
(:func:`grid_build`, :func:`grid_nearest`, :func:`grid_any_within`: the threshold test, one cell
lookup per query), a k-d tree in the principal frame of the points (:func:`tree_build`,
:func:`tree_nearest`, built by :func:`exact_tree`: the nearest weight, also when the weights are
bunched), and a brute-force scan (:func:`nearest_by_dot`: the usage winners during training, when
the weights move every epoch). All compute a query's distance with the same rounding, so the test
and the reported distance agree on every query. Kernels compile on first call (``cache=True``
keeps the machine code between processes).
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = [
    "exact_tree",
    "grid_any_within",
    "grid_build",
    "grid_nearest",
    "nearest_by_dot",
    "tree_build",
    "tree_nearest",
]

# No fast-math here: the distance of a query must be computed with the same rounding by every
# function (nearest, any-within), so that the test and the reported distance always agree.
_EXACT = {"error_model": "numpy", "cache": True, "nogil": True}


# ------------------------------------------------------------------ fixed-radius search grid


@nb.njit(inline="always", **_EXACT)
def _cell_coord(v: float, cell: float, g: int) -> int:
    c = int(np.floor((v + 1.0) / cell))
    return 0 if c < 0 else (g - 1 if c >= g else c)


@nb.njit(inline="always", **_EXACT)
def _box_gap2(v: float, c: int, cell: float) -> float:
    """Squared distance along one axis from ``v`` to the slab of cell index ``c``."""
    b0 = -1.0 + c * cell
    e = b0 - v if v < b0 else (v - b0 - cell if v > b0 + cell else 0.0)
    return e * e


@nb.njit(**_EXACT)
def _grid_pass(
    points: np.ndarray,
    g: int,
    cell: float,
    radius: float,
    counts: np.ndarray,
    items: np.ndarray,
    fill: np.ndarray,
    count_only: bool,
) -> None:
    r2 = radius * radius
    for p in range(points.shape[0]):
        v0, v1, v2, v3 = points[p, 0], points[p, 1], points[p, 2], points[p, 3]
        # Squared distance from the point to each cell's box, accumulated axis by axis so that
        # rows of cells already beyond the radius are skipped early.
        for c0 in range(_cell_coord(v0 - radius, cell, g), _cell_coord(v0 + radius, cell, g) + 1):
            s0 = _box_gap2(v0, c0, cell)
            if s0 > r2:
                continue
            for c1 in range(
                _cell_coord(v1 - radius, cell, g), _cell_coord(v1 + radius, cell, g) + 1
            ):
                s1 = s0 + _box_gap2(v1, c1, cell)
                if s1 > r2:
                    continue
                for c2 in range(
                    _cell_coord(v2 - radius, cell, g), _cell_coord(v2 + radius, cell, g) + 1
                ):
                    s2 = s1 + _box_gap2(v2, c2, cell)
                    if s2 > r2:
                        continue
                    for c3 in range(
                        _cell_coord(v3 - radius, cell, g), _cell_coord(v3 + radius, cell, g) + 1
                    ):
                        if s2 + _box_gap2(v3, c3, cell) <= r2:
                            kk = ((c0 * g + c1) * g + c2) * g + c3
                            if count_only:
                                counts[kk + 1] += 1
                            else:
                                items[fill[kk]] = p
                                fill[kk] += 1


@nb.njit(**_EXACT)
def grid_build(points: np.ndarray, g: int, cell: float, radius: float) -> tuple:
    """Bucket grid over ``[−1, 1]⁴`` listing, per cell, every point within ``radius`` of the cell.

    A point is listed in cell ``C`` when its distance to the box of ``C`` is ≤ ``radius``; so for
    any query in ``C`` every point within ``radius`` of it is in ``C``'s list, and the nearest of the
    list is the true nearest whenever that is within ``radius``.

    Parameters
    ----------
    points : ndarray, shape (M, 4)
    g : int
        Cells per axis (``g⁴`` cells of side ``cell = 2/g``).
    cell : float
    radius : float

    Returns
    -------
    (offsets, items) : ndarray of int64 and int32, shapes (g⁴ + 1,) and (K,)
        CSR lists: cell ``k`` holds ``items[offsets[k]:offsets[k + 1]]`` (indices into ``points``).
    """
    n_cells = g * g * g * g
    counts = np.zeros(n_cells + 1, dtype=np.int64)
    _grid_pass(points, g, cell, radius, counts, np.empty(0, np.int32), counts, True)
    for k in range(n_cells):
        counts[k + 1] += counts[k]
    items = np.empty(counts[n_cells], dtype=np.int32)
    fill = counts[:n_cells].copy()
    _grid_pass(points, g, cell, radius, counts, items, fill, False)
    return counts, items


@nb.njit(inline="always", **_EXACT)
def _cell_of(x0: float, x1: float, x2: float, x3: float, cell: float, g: int) -> int:
    return (
        (_cell_coord(x0, cell, g) * g + _cell_coord(x1, cell, g)) * g + _cell_coord(x2, cell, g)
    ) * g + _cell_coord(x3, cell, g)


@nb.njit(**_EXACT)
def grid_nearest(
    x: np.ndarray,
    points: np.ndarray,
    offsets: np.ndarray,
    items: np.ndarray,
    g: int,
    cell: float,
    radius: float,
) -> tuple:
    """Nearest point (Euclidean) of each query, if it is within the grid's ``radius``.

    Returns
    -------
    (index, chord) : ndarray of int64 and float64, shape (n,)
        ``index = −1`` (and ``chord = inf``) where no point lies within ``radius``.
    """
    n = x.shape[0]
    idx = np.full(n, -1, dtype=np.int64)
    dist = np.full(n, np.inf)
    r2 = radius * radius
    for j in range(n):
        x0, x1, x2, x3 = x[j, 0], x[j, 1], x[j, 2], x[j, 3]
        k = _cell_of(x0, x1, x2, x3, cell, g)
        best = np.inf
        arg = -1
        for t in range(offsets[k], offsets[k + 1]):
            p = items[t]
            d2 = _chord2(points, p, x0, x1, x2, x3)
            if d2 < best:
                best = d2
                arg = p
        if arg >= 0 and best <= r2:
            idx[j] = arg
            dist[j] = np.sqrt(best)
    return idx, dist


@nb.njit(**_EXACT)
def grid_any_within(
    x: np.ndarray,
    points: np.ndarray,
    offsets: np.ndarray,
    items: np.ndarray,
    g: int,
    cell: float,
    threshold: float,
) -> np.ndarray:
    """Whether some point lies at Euclidean distance ≤ ``threshold`` (≤ the grid radius) of each query.

    Stops at the first such point. The comparison is ``sqrt(d²) ≤ threshold`` with ``d²`` computed
    exactly as in :func:`grid_nearest`, so both agree on every query.
    """
    n = x.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    t2 = threshold * threshold * (1.0 + 1e-12)
    for j in range(n):
        x0, x1, x2, x3 = x[j, 0], x[j, 1], x[j, 2], x[j, 3]
        k = _cell_of(x0, x1, x2, x3, cell, g)
        for t in range(offsets[k], offsets[k + 1]):
            p = items[t]
            d2 = _chord2(points, p, x0, x1, x2, x3)
            if d2 <= t2 and np.sqrt(d2) <= threshold:
                out[j] = True
                break
    return out


# ------------------------------------------------------------------ brute force


@nb.njit(parallel=True, **_EXACT)
def nearest_by_dot(weights_t: np.ndarray, patterns: np.ndarray) -> tuple:
    """Brute-force usage winners: for each pattern the node maximising ``|w·x|`` (unit weights).

    Used during training, where the weights of the early epochs are bunched together and a
    KD-tree query degrades (many nearly equidistant candidates); the cost here does not depend on
    the arrangement of the weights.

    Parameters
    ----------
    weights_t : ndarray, shape (4, N)
        Unit weights, component-major.
    patterns : ndarray, shape (n, 4)

    Returns
    -------
    (index, chord) : ndarray of int64 and float64, shape (n,)
        Winner and the antipodal-aware chord ``√(2 − 2|w·x|)`` to it.
    """
    n = patterns.shape[0]
    idx = np.empty(n, dtype=np.int64)
    chord = np.empty(n)
    w0a, w1a, w2a, w3a = weights_t[0], weights_t[1], weights_t[2], weights_t[3]
    for j in nb.prange(n):
        x0, x1, x2, x3 = patterns[j, 0], patterns[j, 1], patterns[j, 2], patterns[j, 3]
        dots = np.abs(w0a * x0 + w1a * x1 + w2a * x2 + w3a * x3)
        k = np.argmax(dots)
        idx[j] = k
        w0, w1, w2, w3 = w0a[k], w1a[k], w2a[k], w3a[k]
        sg = 1.0 if w0 * x0 + w1 * x1 + w2 * x2 + w3 * x3 >= 0.0 else -1.0
        e0, e1, e2, e3 = x0 - sg * w0, x1 - sg * w1, x2 - sg * w2, x3 - sg * w3
        chord[j] = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3)
    return idx, chord


# ------------------------------------------------------------------ exact nearest: k-d tree
#
# The fixed-radius grid above lists, per cell, every point within the radius; on maps whose weights
# are bunched far tighter than the threshold (nearly constant joints, End-Site parents: thousands of
# weights inside one cell) every query scans the whole map. The tree below adapts to the weights
# instead: it lives in the principal frame of the weights, every node keeps the tight box of its own
# points, and a query descends the near side first and prunes a subtree once its box is farther than
# the best point so far. Only the bounds use the rotated frame (plus a margin covering its rounding);
# every distance is computed from the original coordinates exactly as :func:`grid_nearest` and
# :func:`grid_any_within` compute it, so the three agree bit for bit.

#: Absolute slack (chord units) on the pruning bound: covers the rounding of the rotated coordinates
#: (|error| ≤ ~1e-15 per distance), so a pruned subtree never holds the true nearest.
_PRUNE_SLACK = 1e-13


@nb.njit(**_EXACT)
def tree_build(points_rot: np.ndarray, leaf: int, truncate: bool = True) -> tuple:
    """k-d tree over ``points_rot`` (M, 4): median splits on the widest axis of each node's box.

    Parameters
    ----------
    points_rot : ndarray, shape (M, 4)
        Points in the frame used for the bounds (any rotation of the search frame), M ≥ 1.
    leaf : int
        Largest number of points in a leaf.
    truncate : bool
        A node of identical points keeps only its smallest index (enough for the nearest point;
        False keeps them all, for k-nearest searches).

    Returns
    -------
    (order, lo, hi, child, start, stop) : tuple of ndarray
        ``order`` (M,) int64: point indices in tree order; per node ``k``: ``lo[k]``, ``hi[k]``
        (4,) the tight box of its points (rotated frame), ``child[k]`` the first of its two
        children (−1 for a leaf; the second is ``child[k] + 1``), ``start[k]:stop[k]`` its points in
        ``order``. Node 0 is the root.
    """
    m = points_rot.shape[0]
    order = np.arange(m)
    cap = 2 * (m // max(leaf, 1) + 1) + 1
    cap = max(cap, 4 * m // max(leaf, 1) + 3)
    lo = np.empty((cap, 4))
    hi = np.empty((cap, 4))
    child = np.full(cap, -1, dtype=np.int64)
    start = np.zeros(cap, dtype=np.int64)
    stop = np.zeros(cap, dtype=np.int64)
    start[0] = 0
    stop[0] = m
    n_nodes = 1
    stack = np.empty(cap, dtype=np.int64)
    stack[0] = 0
    top = 1
    while top > 0:
        top -= 1
        k = stack[top]
        s, e = start[k], stop[k]
        for a in range(4):
            mn = np.inf
            mx = -np.inf
            for t in range(s, e):
                v = points_rot[order[t], a]
                mn = min(mn, v)
                mx = max(mx, v)
            lo[k, a] = mn
            hi[k, a] = mx
        if e - s <= leaf:
            continue
        axis = 0
        width = hi[k, 0] - lo[k, 0]
        for a in range(1, 4):
            if hi[k, a] - lo[k, a] > width:
                width = hi[k, a] - lo[k, a]
                axis = a
        if width <= 0.0:
            # Identical points (a constant joint's map): one leaf, and only the smallest index
            # can win (equal distances go to the smallest index), so the leaf keeps just that one.
            order[s:e] = np.sort(order[s:e])
            if truncate:
                stop[k] = s + 1
            continue
        seg = order[s:e]
        keys = np.empty(e - s)
        for t in range(e - s):
            keys[t] = points_rot[seg[t], axis]
        srt = np.argsort(keys, kind="mergesort")
        order[s:e] = seg[srt]
        mid = s + (e - s) // 2
        c = n_nodes
        n_nodes += 2
        child[k] = c
        start[c], stop[c] = s, mid
        start[c + 1], stop[c + 1] = mid, e
        stack[top] = c + 1
        stack[top + 1] = c
        top += 2
    return order, lo[:n_nodes].copy(), hi[:n_nodes].copy(), child[:n_nodes].copy(), \
        start[:n_nodes].copy(), stop[:n_nodes].copy()  # fmt: skip


@nb.njit(inline="always", **_EXACT)
def _box_lb2(lo: np.ndarray, hi: np.ndarray, k: int, y0: float, y1: float, y2: float, y3: float):
    g0 = max(lo[k, 0] - y0, y0 - hi[k, 0], 0.0)
    g1 = max(lo[k, 1] - y1, y1 - hi[k, 1], 0.0)
    g2 = max(lo[k, 2] - y2, y2 - hi[k, 2], 0.0)
    g3 = max(lo[k, 3] - y3, y3 - hi[k, 3], 0.0)
    return g0 * g0 + g1 * g1 + g2 * g2 + g3 * g3


@nb.njit(inline="always", **_EXACT)
def _chord2(points: np.ndarray, p: int, x0: float, x1: float, x2: float, x3: float):
    """Squared chord from ``(x0, x1, x2, x3)`` to ``points[p]``, summed in component order (the
    order every search's distances are pinned to)."""
    e0 = x0 - points[p, 0]
    e1 = x1 - points[p, 1]
    e2 = x2 - points[p, 2]
    e3 = x3 - points[p, 3]
    return e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3


@nb.njit(inline="always", **_EXACT)
def _push_children(stack, lbs, top, c, la, lb, bound):
    """Push the children ``c`` and ``c + 1`` whose box lower bounds are within ``bound``, the
    nearer one last (visited first); returns the new stack top."""
    if la <= lb:
        if lb <= bound:
            stack[top] = c + 1
            lbs[top] = lb
            top += 1
        if la <= bound:
            stack[top] = c
            lbs[top] = la
            top += 1
    else:
        if la <= bound:
            stack[top] = c
            lbs[top] = la
            top += 1
        if lb <= bound:
            stack[top] = c + 1
            lbs[top] = lb
            top += 1
    return top


@nb.njit(**_EXACT)
def tree_nearest(
    x: np.ndarray,
    rot: np.ndarray,
    points: np.ndarray,
    tree_points: np.ndarray,
    order: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    child: np.ndarray,
    start: np.ndarray,
    stop: np.ndarray,
) -> tuple:
    """Exact nearest of ``±points`` (Euclidean) for each query, by the tree of :func:`tree_build`.

    Parameters
    ----------
    x : ndarray, shape (n, 4)
        Queries.
    rot : ndarray, shape (4, 4)
        Rotation of the tree's frame: ``points_rot = points @ rot.T``.
    points : ndarray, shape (M, 4)
        The points in the search frame (the distances are computed from these).
    tree_points : ndarray, shape (M, 4)
        ``points[order]``: each leaf's points contiguous (no gather in the inner loop).
    order, lo, hi, child, start, stop
        The tree (see :func:`tree_build`).

    Returns
    -------
    (index, chord) : ndarray of int64 and float64, shape (n,)
        ``index`` in ``[0, 2M)``: ``i`` for ``+points[i]``, ``M + i`` for ``−points[i]``; ``chord``
        the distance ``√d²`` with ``d² = Σ (x − p)²``, the formula of :func:`grid_nearest`.
        Among exactly equal distances, ``+`` before ``−`` and otherwise the first found.

    Notes
    -----
    Consecutive queries of a take are close, so the winner of the previous query seeds the bound
    (any seed gives the same exact result; a good one prunes more).
    """
    n = x.shape[0]
    m = points.shape[0]
    idx = np.empty(n, dtype=np.int64)
    dist = np.empty(n)
    stack = np.empty(256, dtype=np.int64)
    lbs = np.empty(256)  # each stacked node's box bound, computed when it was pushed
    prev = -1
    for j in range(n):
        best = np.inf
        arg = -1
        x0, x1, x2, x3 = x[j, 0], x[j, 1], x[j, 2], x[j, 3]
        r0 = rot[0, 0] * x0 + rot[0, 1] * x1 + rot[0, 2] * x2 + rot[0, 3] * x3
        r1 = rot[1, 0] * x0 + rot[1, 1] * x1 + rot[1, 2] * x2 + rot[1, 3] * x3
        r2 = rot[2, 0] * x0 + rot[2, 1] * x1 + rot[2, 2] * x2 + rot[2, 3] * x3
        r3 = rot[3, 0] * x0 + rot[3, 1] * x1 + rot[3, 2] * x2 + rot[3, 3] * x3
        for sgn in (1.0, -1.0):
            # −x: negated exactly, in both frames (the rotation is linear)
            q0, q1, q2, q3 = sgn * x0, sgn * x1, sgn * x2, sgn * x3
            y0, y1, y2, y3 = sgn * r0, sgn * r1, sgn * r2, sgn * r3
            off = 0 if sgn > 0.0 else m
            if prev >= 0 and (prev >= m) == (sgn < 0.0):
                p = prev - off
                d2 = _chord2(points, p, q0, q1, q2, q3)
                if d2 < best:
                    best = d2
                    arg = prev
            bound = (np.sqrt(best) + _PRUNE_SLACK) ** 2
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
                        d2 = _chord2(tree_points, t, q0, q1, q2, q3)
                        if d2 <= best:
                            p = order[t] + off
                            if d2 < best or p < arg:
                                best = d2
                                arg = p
                    bound = (np.sqrt(best) + _PRUNE_SLACK) ** 2
                    continue
                # Near child last on the stack (visited first): the one whose box is closer.
                la = _box_lb2(lo, hi, c, y0, y1, y2, y3)
                lb = _box_lb2(lo, hi, c + 1, y0, y1, y2, y3)
                top = _push_children(stack, lbs, top, c, la, lb, bound)
        idx[j] = arg
        dist[j] = np.sqrt(best)
        prev = arg
    return idx, dist


def exact_tree(weights: np.ndarray, leaf: int = 16, truncate: bool = True) -> tuple:
    """The arguments of :func:`tree_nearest` after the queries, for ``±weights`` (M, 4)
    (``truncate``: see :func:`tree_build`).

    The tree's bounds live in the principal frame of the weights (axes along their spread, so the
    boxes of a thin or bunched map stay tight); its distances come from ``weights`` as they are.
    The leaf size is the fastest measured (see docs/tuning.md, section "Nearest-weight search").
    """
    w = np.ascontiguousarray(weights, dtype=np.float64)
    _, _, vt = np.linalg.svd(w - w.mean(axis=0), full_matrices=False)
    rot = np.ascontiguousarray(vt) if vt.shape == (4, 4) else np.eye(4)
    order, *tree = tree_build(np.ascontiguousarray(w @ rot.T), leaf, truncate)
    return (rot, w, np.ascontiguousarray(w[order]), order, *tree)
