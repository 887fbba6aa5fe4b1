"""Compiled (numba) kernels for training Rigid Maps and quaternion SOMs.

Private module: the public classes in :mod:`rigidmap.maps` and :mod:`rigidmap.som` are the interface.
Kernels compile on first call (``cache=True`` keeps the machine code between processes).

Why the kernels look the way they do
------------------------------------
*Every node is independent during one Rigid Map epoch.* The winner of each pattern is chosen by the
node **positions**, which never move, and the neighbourhood ``h`` depends on positions only, so the
trajectory of ``w_i`` through an epoch depends on ``w_i``, the pattern sequence and the fixed winners —
on no other weight. :func:`rigid_epoch` therefore splits the nodes into spatially compact blocks and
runs the whole pattern sequence on each block in parallel (one thread launch per epoch, no
synchronisation per pattern). The result is the same as the sequential order of the method.

*Blocks are culled exactly.* For each possible winner ``c`` and block ``b`` a lower bound of the
squared chord from ``p_c`` to any node of ``b`` is precomputed (triangle inequality on the
antipodal-aware chord, a metric on rotations). When it exceeds the radius at which ``λ·h < eps``, the
block is skipped for that pattern: the truncation is the same as testing every node.

*The update is a branch-free slerp without square roots or library calls,* so that LLVM vectorises
the inner loop (numba has no SVML here, so ``sin``/``atan2`` would be scalar calls). With ``x``
sign-aligned to ``w`` (``c = w·x ≥ 0``, θ ≤ π/2 the angle between the 4-vectors):

* ``dd = |w − x|²`` and ``T = dd / (4 − dd) = tan²(θ/2) ∈ [0, 1]`` (exact identities, no cancellation
  for small θ);
* ``A(T) = atan(√T)/√T`` by a degree-18 polynomial in ``T`` (Chebyshev interpolant on [0, 1],
  converted to monomials; max error 2.3e-15, measured in ``tests/test_maps.py``), so ``θ = 2√T·A``
  and ``θ/sin θ = A·(1 + T)``;
* with ``φ = αθ ≤ π/2``: ``sin(φ/2)/(φ/2)`` and ``cos(φ/2)`` by their Taylor polynomials in
  ``(φ/2)²`` through ``(φ/2)¹⁴/15!`` and ``(φ/2)¹⁶/16!`` (remainders < 1e-16 at φ/2 = π/4), then
  ``sin φ = 2 sin(φ/2) cos(φ/2)`` and ``cos φ = 1 − 2 sin²(φ/2)``;
* ``w' = cos φ·w + (sin φ / sin θ)·(x − c·w)``, the exact slerp formula written with
  ``sin φ / sin θ = α·(sin φ/φ)·A·(1 + T)``.

Measured against the exact slerp the result differs by less than 1e-13 rad for every angle
(``tests/test_maps.py::test_kernel_slerp_matches_exact``). Weights are not renormalised after each step
(the formula preserves unit norm up to rounding); the callers renormalise once per epoch.

The neighbourhood ``exp(y)``, ``y ∈ [−60, 0]`` (clamped), is ``(e^{y/64})^{64}``: a degree-12 Taylor
polynomial at ``|y/64| ≤ 0.94`` and 6 squarings; relative error < 5e-14 for ``y ≥ −20`` (all updates
kept at the default truncation; mostly the rounding of the squarings), < 2e-8 at −60, absolute
error < 3e-14 everywhere — so ``α`` is off by less than 3e-14·λ and the step by less than 5e-14 rad.

The polynomials are evaluated by Estrin's scheme rather than Horner's: the loop is bound by the
latency of long dependency chains more than by the number of operations.
"""

from __future__ import annotations

import numba as nb
import numpy as np

# FMA contraction, reciprocal and signed-zero freedom; no reassociation, no NaN/Inf assumptions.
_FASTMATH = {"contract", "arcp", "nsz"}
# error_model="numpy": float division by zero gives inf instead of raising, which keeps the branch out
# of the inner loops (the Python model's check stops LLVM from vectorising them).
_JIT = {"fastmath": _FASTMATH, "error_model": "numpy", "cache": True}


@nb.njit(inline="always", **_JIT)
def _exp_neg(y: float) -> float:
    """``exp(y)`` for ``y ≤ 0`` (clamped at −60): ``(e^{y/64})^{64}``, degree-12 Taylor, Estrin.

    Relative error < 5e-14 for ``y ≥ −20``, < 2e-8 at −60; absolute error < 3e-14.
    """
    y = (y if y > -60.0 else -60.0) * (1.0 / 64.0)
    yp = y if y < -1e-30 else -1e-30  # no subnormal powers (see _atan_ratio); change < 1e-60
    y2 = yp * yp
    y4 = y2 * y2
    y8 = y4 * y4
    p = (
        ((1.0 + y) + y2 * (0.5 + y / 6.0))
        + y4 * ((1.0 / 24.0 + y / 120.0) + y2 * (1.0 / 720.0 + y / 5040.0))
        + y8 * ((1.0 / 40320.0 + y / 362880.0) + y2 * (1.0 / 3628800.0 + y / 39916800.0)
                + y4 * (1.0 / 479001600.0))
    )  # fmt: skip
    # Six squarings written out: a loop here stops LLVM from vectorising the caller.
    p = p * p
    p = p * p
    p = p * p
    p = p * p
    p = p * p
    p = p * p
    return p


@nb.njit(inline="always", **_JIT)
def _atan_ratio(t: float) -> float:
    """``atan(√t)/√t`` for ``t ∈ [0, 1]``, absolute error < 3e-15 (Chebyshev interpolant, degree 18).

    Evaluated by Estrin's scheme (depth 5 instead of Horner's 18): the loop is latency-bound.
    """
    # Powers from t ≥ 1e-19 only: t¹⁶ of a smaller t is subnormal, and subnormal arithmetic is
    # ~100× slower on x86 (weights that sit on their pattern give tiny t). The change is < 1e-38.
    tp = t if t > 1e-19 else 1e-19
    t2 = tp * tp
    t4 = t2 * t2
    t8 = t4 * t4
    t16 = t8 * t8
    q0 = 1.000000000000002 - 0.33333333333421156 * t
    q1 = 0.20000000006434923 - 0.14285714479457495 * t
    q2 = 0.11111114175207791 - 0.09090936926888635 * t
    q3 = 0.0769244729865118 - 0.06666856734869055 * t
    q4 = 0.05879811319113958 - 0.05240823065737221 * t
    q5 = 0.04659406894107204 - 0.04024075890437848 * t
    q6 = 0.032354315889901245 - 0.022943023053046907 * t
    q7 = 0.013521291315555576 - 0.006207996293118128 * t
    q8 = 0.0020490696555689764 - 0.0004281495746813321 * t
    q9 = 4.226283023231908e-05
    r0 = q0 + q1 * t2
    r1 = q2 + q3 * t2
    r2 = q4 + q5 * t2
    r3 = q6 + q7 * t2
    r4 = q8 + q9 * t2
    s0 = r0 + r1 * t4
    s1 = r2 + r3 * t4
    return (s0 + s1 * t8) + r4 * t16


@nb.njit(inline="always", **_JIT)
def _sinc_cos(u: float) -> tuple[float, float]:
    """``(sin φ / φ, cos φ)`` for ``u = φ² ∈ [0, (π/2)²]``, via the half angle ``φ/2 ≤ π/4``.

    Taylor polynomials in ``v = (φ/2)²`` (through v⁷/15! and v⁸/16!), Estrin's scheme.
    """
    v = 0.25 * u
    vp = v if v > 1e-30 else 1e-30  # no subnormal powers (see _atan_ratio); change < 1e-60
    v2 = vp * vp
    v4 = v2 * v2
    # sin(φ/2)/(φ/2) = 1 − v/3! + v²/5! − … − v⁷/15!
    s = (
        (1.0 - v / 6.0) + v2 * (1.0 / 120.0 - v / 5040.0)
        + v4 * ((1.0 / 362880.0 - v / 39916800.0) + v2 * (1.0 / 6227020800.0 - v / 1307674368000.0))
    )  # fmt: skip
    # cos(φ/2) = 1 − v/2! + v²/4! − … + v⁸/16!
    c = (
        (1.0 - 0.5 * v) + v2 * (1.0 / 24.0 - v / 720.0)
        + v4 * ((1.0 / 40320.0 - v / 3628800.0) + v2 * (1.0 / 479001600.0 - v / 87178291200.0))
        + (v4 * v4) * (1.0 / 20922789888000.0)
    )  # fmt: skip
    # sin φ / φ = sinc(φ/2)·cos(φ/2);  cos φ = 1 − 2 sin²(φ/2) = 1 − 2 v sinc²(φ/2)
    return s * c, 1.0 - 2.0 * v * s * s


@nb.njit(inline="always", **_JIT)
def _slerp_step(
    w0: float,
    w1: float,
    w2: float,
    w3: float,
    x0: float,
    x1: float,
    x2: float,
    x3: float,
    a: float,
) -> tuple[float, float, float, float]:
    """``slerp(w, x, a)`` along the shortest arc (``x`` sign-aligned to ``w``), ``0 ≤ a ≤ 1``."""
    c = w0 * x0 + w1 * x1 + w2 * x2 + w3 * x3
    sg = 1.0 if c >= 0.0 else -1.0
    c = c * sg  # cos θ with x sign-aligned to w (x' = sg·x)
    e0 = w0 - sg * x0
    e1 = w1 - sg * x1
    e2 = w2 - sg * x2
    e3 = w3 - sg * x3
    dd = e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3
    t = dd / (4.0 - dd)  # tan²(θ/2) ∈ [0, 1]
    r = _atan_ratio(t)  # θ = 2√t·r
    s, cs = _sinc_cos(a * a * 4.0 * t * r * r)  # of φ² = (aθ)²
    k = a * s * r * (1.0 + t)  # sin φ / sin θ
    # cos φ·w + k·(x' − c·w) = (cos φ − k·c)·w + k·x'
    cw = cs - k * c
    kx = k * sg
    return cw * w0 + kx * x0, cw * w1 + kx * x1, cw * w2 + kx * x2, cw * w3 + kx * x3


@nb.njit(**_JIT)
def slerp_rows(w: np.ndarray, x: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Row-wise kernel slerp ``(n, 4), (n, 4), (n,) -> (n, 4)`` (exposed to test the kernel maths)."""
    out = np.empty_like(w)
    for i in range(w.shape[0]):
        r = _slerp_step(
            w[i, 0], w[i, 1], w[i, 2], w[i, 3], x[i, 0], x[i, 1], x[i, 2], x[i, 3], a[i]
        )
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = r
    return out


@nb.njit(**_JIT)
def exp_rows(y: np.ndarray) -> np.ndarray:
    """Element-wise kernel ``exp`` of ``y ∈ [−60, 0]`` (exposed to test the kernel maths)."""
    out = np.empty_like(y)
    for i in range(y.shape[0]):
        out[i] = _exp_neg(y[i])
    return out


@nb.njit(**_JIT)
def atan_ratio_rows(t: np.ndarray) -> np.ndarray:
    """Element-wise ``atan(√t)/√t`` of ``t ∈ [0, 1]`` (exposed to test the kernel maths)."""
    out = np.empty_like(t)
    for i in range(t.shape[0]):
        out[i] = _atan_ratio(t[i])
    return out


@nb.njit(inline="always", **_JIT)
def _cutoff2(lam: float, inv_den: float, eps: float) -> float:
    """Squared distance beyond which ``lam·exp(−d²·inv_den) < eps`` (−1: nothing is updated)."""
    if eps <= 0.0:
        return np.inf
    if lam <= eps:
        return -1.0
    return np.log(lam / eps) / inv_den


@nb.njit(**_JIT)
def _update_run(
    w0a: np.ndarray,
    w1a: np.ndarray,
    w2a: np.ndarray,
    w3a: np.ndarray,
    p0a: np.ndarray,
    p1a: np.ndarray,
    p2a: np.ndarray,
    p3a: np.ndarray,
    x0: float,
    x1: float,
    x2: float,
    x3: float,
    p0: float,
    p1: float,
    p2: float,
    p3: float,
    lam: float,
    inv_den: float,
    d2max: float,
) -> int:
    """Move a contiguous run of nodes toward ``x`` (winner position ``p``); returns updates applied.

    The run is passed as 1-D slices indexed from 0: LLVM vectorises that loop, but not one over
    ``range(i0, i1)`` or over 2-D indexing (numba's negative-index wraparound gets in the way).
    """
    cnt = 0
    for i in range(w0a.shape[0]):
        pd = abs(p0 * p0a[i] + p1 * p1a[i] + p2 * p2a[i] + p3 * p3a[i])
        d2 = 2.0 - 2.0 * pd
        d2 = d2 if d2 > 0.0 else 0.0
        keep = d2 <= d2max
        a = lam * _exp_neg(-d2 * inv_den)
        w0 = w0a[i]
        w1 = w1a[i]
        w2 = w2a[i]
        w3 = w3a[i]
        n0, n1, n2, n3 = _slerp_step(w0, w1, w2, w3, x0, x1, x2, x3, a)
        w0a[i] = n0 if keep else w0
        w1a[i] = n1 if keep else w1
        w2a[i] = n2 if keep else w2
        w3a[i] = n3 if keep else w3
        cnt += 1 if keep else 0
    return cnt


@nb.njit(parallel=True, **_JIT)
def rigid_epoch(
    weights: np.ndarray,
    positions: np.ndarray,
    bounds: np.ndarray,
    cull2: np.ndarray,
    patterns: np.ndarray,
    winners: np.ndarray,
    lam: float,
    inv_den: float,
    eps: float,
) -> int:
    """One Rigid Map epoch, in place.

    Parameters
    ----------
    weights : ndarray, shape (4, N)
        Node weights, component-major, updated in place (not renormalised).
    positions : ndarray, shape (4, N)
        Node positions, component-major, nodes ordered by block.
    bounds : ndarray of int64, shape (B + 1,)
        Block ``b`` holds nodes ``bounds[b]:bounds[b + 1]``.
    cull2 : ndarray, shape (B, N)
        Lower bound of the squared chord from position ``c`` to any node of block ``b``, stored
        ``[b, c]`` so that one block's row stays in cache while the patterns stream past it.
    patterns : ndarray, shape (n, 4)
        Patterns in presentation order.
    winners : ndarray of int64, shape (n,)
        Winner (by position) of each pattern.
    lam : float
        Learning rate ``λ(t)`` of the epoch.
    inv_den : float
        ``1 / (φ·σ(t)²)``.
    eps : float
        Updates with ``λ·h < eps`` are skipped (0: none is).

    Returns
    -------
    int
        Number of node updates applied.
    """
    n_blocks = bounds.shape[0] - 1
    n = patterns.shape[0]
    d2max = _cutoff2(lam, inv_den, eps)
    counts = np.zeros(n_blocks, dtype=np.int64)
    for b in nb.prange(n_blocks):
        i0 = bounds[b]
        i1 = bounds[b + 1]
        w0a = weights[0, i0:i1]
        w1a = weights[1, i0:i1]
        w2a = weights[2, i0:i1]
        w3a = weights[3, i0:i1]
        p0a = positions[0, i0:i1]
        p1a = positions[1, i0:i1]
        p2a = positions[2, i0:i1]
        p3a = positions[3, i0:i1]
        cnt = 0
        for j in range(n):
            cw = winners[j]
            if cull2[b, cw] > d2max:
                continue
            cnt += _update_run(
                w0a, w1a, w2a, w3a, p0a, p1a, p2a, p3a,
                patterns[j, 0], patterns[j, 1], patterns[j, 2], patterns[j, 3],
                positions[0, cw], positions[1, cw], positions[2, cw], positions[3, cw],
                lam, inv_den, d2max,
            )  # fmt: skip
        counts[b] = cnt
    return counts.sum()


@nb.njit(**_JIT)
def som_epoch(
    weights: np.ndarray,
    grid: np.ndarray,
    patterns: np.ndarray,
    lam: float,
    inv_den: float,
    eps: float,
) -> np.ndarray:
    """One quaternion-SOM epoch, in place; the winner is chosen by WEIGHT before every update.

    Parameters
    ----------
    weights : ndarray, shape (4, N)
        Node weights, component-major, updated in place (not renormalised).
    grid : ndarray, shape (2, N)
        Grid coordinates (row, column) of the nodes.
    patterns : ndarray, shape (n, 4)
        Patterns in presentation order.
    lam, inv_den, eps : float
        ``λ(t)``, ``1/(φ·σ(t)²)`` with σ in grid units, and the truncation of ``λ·h``.

    Returns
    -------
    ndarray of int64, shape (n,)
        The winner of each pattern at the moment it was presented.
    """
    n_nodes = weights.shape[1]
    n = patterns.shape[0]
    out = np.empty(n, dtype=np.int64)
    d2max = _cutoff2(lam, inv_den, eps)
    w0a, w1a, w2a, w3a = weights[0], weights[1], weights[2], weights[3]
    gra, gca = grid[0], grid[1]
    for j in range(n):
        x0 = patterns[j, 0]
        x1 = patterns[j, 1]
        x2 = patterns[j, 2]
        x3 = patterns[j, 3]
        best = -1.0
        cw = 0
        for i in range(n_nodes):
            d = abs(w0a[i] * x0 + w1a[i] * x1 + w2a[i] * x2 + w3a[i] * x3)
            d = d / np.sqrt(w0a[i] * w0a[i] + w1a[i] * w1a[i] + w2a[i] * w2a[i] + w3a[i] * w3a[i])
            if d > best:
                best = d
                cw = i
        out[j] = cw
        g0 = gra[cw]
        g1 = gca[cw]
        for i in range(n_nodes):
            e0 = gra[i] - g0
            e1 = gca[i] - g1
            d2 = e0 * e0 + e1 * e1
            keep = d2 <= d2max
            a = lam * _exp_neg(-d2 * inv_den)
            # The masked update of _update_run, written out again on purpose: an inline helper
            # shared by both gave the same bits but a 2-3 % slower loop here (measured).
            w0 = w0a[i]
            w1 = w1a[i]
            w2 = w2a[i]
            w3 = w3a[i]
            n0, n1, n2, n3 = _slerp_step(w0, w1, w2, w3, x0, x1, x2, x3, a)
            w0a[i] = n0 if keep else w0
            w1a[i] = n1 if keep else w1
            w2a[i] = n2 if keep else w2
            w3a[i] = n3 if keep else w3
    return out


# ------------------------------------------------------------------ fixed-radius search grid

# No fast-math here: the distance of a query must be computed with the same rounding by every
# function (nearest, any-within), so that the test and the reported distance always agree.
_EXACT = {"error_model": "numpy", "cache": True}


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
            e0 = x0 - points[p, 0]
            e1 = x1 - points[p, 1]
            e2 = x2 - points[p, 2]
            e3 = x3 - points[p, 3]
            d2 = e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3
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
            e0 = x0 - points[p, 0]
            e1 = x1 - points[p, 1]
            e2 = x2 - points[p, 2]
            e3 = x3 - points[p, 3]
            d2 = e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3
            if d2 <= t2 and np.sqrt(d2) <= threshold:
                out[j] = True
                break
    return out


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
def tree_build(points_rot: np.ndarray, leaf: int) -> tuple:
    """k-d tree over ``points_rot`` (M, 4): median splits on the widest axis of each node's box.

    Parameters
    ----------
    points_rot : ndarray, shape (M, 4)
        Points in the frame used for the bounds (any rotation of the search frame), M ≥ 1.
    leaf : int
        Largest number of points in a leaf.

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
                e0 = q0 - points[p, 0]
                e1 = q1 - points[p, 1]
                e2 = q2 - points[p, 2]
                e3 = q3 - points[p, 3]
                d2 = e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3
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
                        e0 = q0 - tree_points[t, 0]
                        e1 = q1 - tree_points[t, 1]
                        e2 = q2 - tree_points[t, 2]
                        e3 = q3 - tree_points[t, 3]
                        d2 = e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3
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
        idx[j] = arg
        dist[j] = np.sqrt(best)
        prev = arg
    return idx, dist
