"""Compiled (numba) epoch kernels for training Rigid Maps and quaternion SOMs.

Internal module: :class:`rigidmap.som.RigidMap` and :class:`rigidmap.som.QuaternionSOM` are the
interface. Kernels compile on first call (``cache=True`` keeps the machine code between processes).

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
  converted to monomials; max error 2.3e-15, checked by ``test_kernel_exp_and_atan_bounds``), so
  ``θ = 2√T·A`` and ``θ/sin θ = A·(1 + T)``;
* with ``φ = αθ ≤ π/2``: ``sin(φ/2)/(φ/2)`` and ``cos(φ/2)`` by their Taylor polynomials in
  ``(φ/2)²`` through ``(φ/2)¹⁴/15!`` and ``(φ/2)¹⁶/16!`` (remainders < 1e-16 at φ/2 = π/4), then
  ``sin φ = 2 sin(φ/2) cos(φ/2)`` and ``cos φ = 1 − 2 sin²(φ/2)``;
* ``w' = cos φ·w + (sin φ / sin θ)·(x − c·w)``, the exact slerp formula written with
  ``sin φ / sin θ = α·(sin φ/φ)·A·(1 + T)``.

Against the exact slerp the result differs by less than 1e-13 rad for every angle
(``test_kernel_slerp_matches_exact``). Weights are not renormalised after each step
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
_JIT = {"fastmath": _FASTMATH, "error_model": "numpy", "cache": True, "nogil": True}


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


@nb.njit(**_JIT)
def cutoff2(lam: float, inv_den: float, eps: float) -> float:
    """:func:`_cutoff2` callable from Python (the same bits)."""
    return _cutoff2(lam, inv_den, eps)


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
            # shared by both gave the same bits but a slower loop here (docs/tuning.md, "Epoch
            # kernels").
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


@nb.njit(**_JIT)
def _near_pass(positions, bounds, cull2, d2max, starts, out):  # pragma: no cover - compiled
    """Count (``out`` empty) or list (``out`` sized by the count) the nodes each position ``c``
    updates at cutoff ``d2max``, with :func:`_update_run`'s arithmetic for the chord."""
    n_blocks = bounds.shape[0] - 1
    n_nodes = positions.shape[1]
    fill = out.shape[0] > 0
    t = 0
    for c in range(n_nodes):
        starts[c] = t
        p0 = positions[0, c]
        p1 = positions[1, c]
        p2 = positions[2, c]
        p3 = positions[3, c]
        for b in range(n_blocks):
            if cull2[b, c] > d2max:
                continue
            for i in range(bounds[b], bounds[b + 1]):
                pd = abs(
                    p0 * positions[0, i] + p1 * positions[1, i]
                    + p2 * positions[2, i] + p3 * positions[3, i]
                )  # fmt: skip
                d2 = 2.0 - 2.0 * pd
                d2 = d2 if d2 > 0.0 else 0.0
                if d2 <= d2max:
                    if fill:
                        out[t] = i
                    t += 1
    starts[n_nodes] = t
    return t


@nb.njit(**_JIT)
def near_lists(positions, bounds, cull2, d2max):  # pragma: no cover - compiled
    """The nodes each position updates in a :func:`rigid_epoch` of cutoff ``d2max``
    (:func:`cutoff2`): ``nodes[starts[c]:starts[c + 1]]`` for winner ``c`` (block order)."""
    n_nodes = positions.shape[1]
    starts = np.empty(n_nodes + 1, dtype=np.int64)
    total = _near_pass(positions, bounds, cull2, d2max, starts, np.empty(0, dtype=np.int64))
    nodes = np.empty(total, dtype=np.int64)
    _near_pass(positions, bounds, cull2, d2max, starts, nodes)
    return starts, nodes


@nb.njit(**_JIT)
def rigid_epoch_lists(
    weights: np.ndarray,
    positions: np.ndarray,
    starts: np.ndarray,
    nodes: np.ndarray,
    patterns: np.ndarray,
    winners: np.ndarray,
    lam: float,
    inv_den: float,
) -> int:
    """:func:`rigid_epoch` when each winner updates few nodes (a narrow neighbourhood, late
    epochs): only the nodes of :func:`near_lists` are visited, with the same arithmetic, so the
    weights are the same bits; the block kernel would run its whole block for each pattern.

    Returns the number of node updates applied.
    """
    cnt = 0
    for j in range(patterns.shape[0]):
        cw = winners[j]
        x0 = patterns[j, 0]
        x1 = patterns[j, 1]
        x2 = patterns[j, 2]
        x3 = patterns[j, 3]
        p0 = positions[0, cw]
        p1 = positions[1, cw]
        p2 = positions[2, cw]
        p3 = positions[3, cw]
        for t in range(starts[cw], starts[cw + 1]):
            i = nodes[t]
            pd = abs(
                p0 * positions[0, i] + p1 * positions[1, i]
                + p2 * positions[2, i] + p3 * positions[3, i]
            )  # fmt: skip
            d2 = 2.0 - 2.0 * pd
            d2 = d2 if d2 > 0.0 else 0.0
            a = lam * _exp_neg(-d2 * inv_den)
            n0, n1, n2, n3 = _slerp_step(
                weights[0, i], weights[1, i], weights[2, i], weights[3, i], x0, x1, x2, x3, a
            )
            weights[0, i] = n0
            weights[1, i] = n1
            weights[2, i] = n2
            weights[3, i] = n3
        cnt += starts[cw + 1] - starts[cw]
    return cnt


@nb.njit(error_model="numpy", cache=True, nogil=True)
def usage_by_blocks(
    weights_t: np.ndarray,
    bounds: np.ndarray,
    centres: np.ndarray,
    radii: np.ndarray,
    patterns: np.ndarray,
    start: np.ndarray,
) -> tuple:  # pragma: no cover - compiled
    """The usage winners of :func:`rigidmap.neighbours.kernels.nearest_by_dot`, the same bits,
    without scanning every node: blocks of nodes whose weights all lie too far are skipped.

    The dot ``|w·x|`` and the chord are computed with that function's arithmetic (no fast-math)
    and among equal dots the lowest node wins, as its ``argmax``. A block ``b`` (nodes
    ``bounds[b]:bounds[b + 1]``, any grouping) is skipped when the chord lower bound
    ``d(x, centres[b]) − radii[b]`` (``radii[b]`` ≥ the largest chord of a member to the
    centre, antipodal-aware: a metric) proves every member's dot below the best so far, with a
    margin far above the bound's rounding. ``start[j]`` seeds pattern ``j``'s best (e.g. its
    winner of the previous epoch); any seed gives the same result.
    """
    n = patterns.shape[0]
    n_blocks = bounds.shape[0] - 1
    idx = np.empty(n, dtype=np.int64)
    chord = np.empty(n)
    w0a, w1a, w2a, w3a = weights_t[0], weights_t[1], weights_t[2], weights_t[3]
    for j in range(n):
        x0, x1, x2, x3 = patterns[j, 0], patterns[j, 1], patterns[j, 2], patterns[j, 3]
        arg = start[j]
        best = abs(w0a[arg] * x0 + w1a[arg] * x1 + w2a[arg] * x2 + w3a[arg] * x3)
        for b in range(n_blocks):
            c = abs(
                centres[b, 0] * x0 + centres[b, 1] * x1 + centres[b, 2] * x2 + centres[b, 3] * x3
            )
            dc = 2.0 - 2.0 * c
            dc = np.sqrt(dc) if dc > 0.0 else 0.0
            gap = dc - radii[b]
            if gap > 0.0 and 1.0 - 0.5 * gap * gap + 1e-9 < best:
                continue  # every member's dot is below the best
            for i in range(bounds[b], bounds[b + 1]):
                d = abs(w0a[i] * x0 + w1a[i] * x1 + w2a[i] * x2 + w3a[i] * x3)
                if d > best or (d == best and i < arg):
                    best = d
                    arg = i
        idx[j] = arg
        w0, w1, w2, w3 = w0a[arg], w1a[arg], w2a[arg], w3a[arg]
        sg = 1.0 if w0 * x0 + w1 * x1 + w2 * x2 + w3 * x3 >= 0.0 else -1.0
        e0, e1, e2, e3 = x0 - sg * w0, x1 - sg * w1, x2 - sg * w2, x3 - sg * w3
        chord[j] = np.sqrt(e0 * e0 + e1 * e1 + e2 * e2 + e3 * e3)
    return idx, chord
