"""The correction's arc search: where on the arc from an input to a passing target the test's
margin changes sign.

One bracketed root finder, :func:`illinois` (regula falsi with the Illinois modification: a
bisection that uses the margin's values, not only their sign, so it needs far fewer evaluations
for the same interval; see docs/tuning.md, section "Local boundary"), serves both searches:

* :func:`arc_search` evaluates the landing test from one pool of candidate neighbours per arc
  (compiled, a few microseconds per evaluation), falling back to the bisection of
  :func:`rigidmap.correction.dichotomic` on the full test where a pool cannot certify;
* :func:`margin_search` evaluates the full test (the surface test included).

Quaternions are ``(n, 4)``, scalar first; angles are radians.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numba as nb
import numpy as np
from numpy.typing import NDArray

from rigidmap import quaternion as quat
from rigidmap.boundary.hull import tangent_rows, wolfe_into
from rigidmap.boundary.pools import Pool, angle_of_chord2, k_nearest_in_pool
from rigidmap.correction import dichotomic

if TYPE_CHECKING:
    from rigidmap.boundary.region import Region

__all__ = ["arc_search", "bisect", "illinois", "margin_search"]

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
Margins = Callable[[NDArray[np.intp], Array], tuple[Array, BoolArray | None]]

_JIT = {"cache": True, "error_model": "numpy", "nogil": True}


def illinois(
    margins: Margins,
    f_lo: Array,
    f_hi: Array,
    arc: Array,
    *,
    max_steps: int,
    tolerance: float,
    clamp: float,
    floor: float,
) -> tuple[Array, NDArray[np.int64], BoolArray]:
    """Bracketed root search of a margin on the parameter interval ``[0, 1]`` of each row.

    Each row keeps ``lo`` (failing, margin > 0, starting at 0) and ``hi`` (passing, margin ≤ 0,
    starting at 1) and evaluates the regula falsi point, clamped to ``clamp`` of the bracket from
    either end; the end kept twice in a row has its margin halved (Illinois). A row stops once
    ``(hi − lo)·arc ≤ tolerance`` or after ``max_steps`` evaluations.

    Parameters
    ----------
    margins : callable
        ``margins(rows, t) -> (f, ok)``: the margins (m,) at parameters ``t`` (m,) of rows
        ``rows`` (m,); ``ok`` (m,) False where a margin could not be evaluated (the row stops and is
        flagged), or None when every margin was.
    f_lo, f_hi : ndarray, shape (n,)
        Margins at 0 (kept ≥ ``floor``) and at 1 (kept ≤ 0).
    arc : ndarray, shape (n,)
        Length of each arc (radians of rotation).
    max_steps : int
    tolerance : float
        Bracket length (radians) at which a row stops.
    clamp : float
        Least share of the bracket each step moves an end by.
    floor : float
        Least margin kept for a failing end.

    Returns
    -------
    hi : ndarray, shape (n,)
        The passing end of each final bracket.
    steps : ndarray of int64, shape (n,)
        Evaluations per row.
    failed : ndarray of bool, shape (n,)
        Rows stopped by a margin that could not be evaluated.
    """
    n = f_lo.shape[0]
    lo, hi = np.zeros(n), np.ones(n)
    f_lo = np.maximum(f_lo, floor)  # the start fails: a positive margin
    f_hi = np.minimum(f_hi, 0.0)
    side = np.zeros(n, dtype=np.int64)  # which end moved last: −1 lo, +1 hi
    steps = np.zeros(n, dtype=np.int64)
    failed = np.zeros(n, dtype=bool)
    active = np.flatnonzero((hi - lo) * arc > tolerance)
    for _ in range(max_steps):
        if active.size == 0:
            break
        a, b = lo[active], hi[active]
        fa, fb = f_lo[active], f_hi[active]
        span = b - a
        t = np.clip(b - fb * (b - a) / (fb - fa), a + clamp * span, b - clamp * span)
        f, ok = margins(active, t)
        steps[active] += 1
        if ok is not None and not ok.all():
            failed[active[~ok]] = True
            active, t, f = active[ok], t[ok], f[ok]
        passed = f <= 0.0
        s = side[active]
        f_lo[active[passed & (s == 1)]] *= 0.5
        f_hi[active[~passed & (s == -1)]] *= 0.5
        hi[active[passed]] = t[passed]
        f_hi[active[passed]] = np.minimum(f[passed], 0.0)
        lo[active[~passed]] = t[~passed]
        f_lo[active[~passed]] = np.maximum(f[~passed], floor)
        side[active] = np.where(passed, 1, -1)
        active = active[(hi[active] - lo[active]) * arc[active] > tolerance]
    return hi, steps, failed


def bisect(
    region: Region, x: Array, target: Array, halvings: int
) -> tuple[Array, NDArray[np.int64]]:
    """Dichotomic search on the arcs ``x → target`` with the full landing test (the fallback of
    :func:`arc_search`): :func:`rigidmap.correction.dichotomic` with every row invalid and the
    target as the response. Returns the landings (n, 4), in ``x``'s hemisphere, and the steps."""
    n = x.shape[0]
    res = dichotomic(
        x,
        test=region.passes_landing,
        respond=lambda _: target,
        distance=np.zeros(n),
        halvings=halvings,
        valid=np.zeros(n, dtype=bool),
    )
    return quat.align_hemisphere(res.quaternions, x), res.halvings


def margin_search(
    region: Region,
    x: Array,
    target: Array,
    max_steps: int,
    d_x: Array | None = None,
    d_target: Array | None = None,
) -> tuple[Array, NDArray[np.int64]]:
    """The point nearest ``x`` on each arc ``x → target`` where the landing test's margin
    (reported distance − ``land·ε``) changes sign, by :func:`illinois` on the full test (``x``
    fails, ``target`` passes).

    ``d_x``, ``d_target``: the test's reported distances of ``x`` and ``target`` when already known
    (they do not depend on the tolerance with the surface test on), else computed. Returns the
    passing end of each final bracket (n, 4), in ``x``'s hemisphere, and the evaluations per row.
    """
    tol = region.landing_tolerance
    f_lo = (region.test(x, tol)[1] if d_x is None else d_x) - tol
    f_hi = (region.test(target, tol)[1] if d_target is None else d_target) - tol

    def margins(rows: NDArray[np.intp], t: Array) -> tuple[Array, None]:
        return region.test(quat.slerp(x[rows], target[rows], t), tol)[1] - tol, None

    hi, steps, _ = illinois(
        margins,
        f_lo,
        f_hi,
        quat.angle(x, target),
        max_steps=max_steps,
        tolerance=region.tuning.search_tolerance,
        clamp=0.02,
        floor=1e-15,
    )
    out = quat.slerp(x, target, hi)
    # hi is a passing point (or the target); re-check rows whose slerp rounding failed.
    bad = np.flatnonzero(~region.test(out, tol)[0])
    out[bad] = target[bad]
    return quat.align_hemisphere(out, x), steps


def arc_search(
    region: Region,
    x: Array,
    target: Array,
    halvings: int,
    pool: Pool | None = None,
    *,
    fallback: bool = True,
) -> tuple[Array, NDArray[np.int64], BoolArray]:
    """The point nearest ``x`` on each arc ``x → target`` that passes the landing test.

    ``target`` rows pass the landing test. The search starts :attr:`BoundaryTuning.preposition`
    ``·ε`` before the target (the boundary is expected about ``ε`` before it) and draws every
    neighbour set from one pool of exemplars per row (``pool``, default around the target; see
    :meth:`Exemplars.pool`), certified exact by the triangle inequality. Rows the pool cannot
    certify, or whose start already passes, fall back to :func:`bisect` from ``x`` (rare), or
    with ``fallback=False`` are returned as their target and flagged.

    Returns
    -------
    quaternions (n, 4), steps (n,), found (n,) bool
    """
    n = x.shape[0]
    if n == 0:
        return x.copy(), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=bool)
    arc = quat.angle(x, target)
    t0 = np.clip(
        1.0 - region.tuning.preposition * region.epsilon / np.maximum(arc, 1e-300), 0.0, 1.0
    )
    start = quat.slerp(x, target, t0)
    pool = region.exemplars.pool(target) if pool is None else pool
    out, steps, found = _pooled_search(region, start, target, pool, halvings)
    redo = np.flatnonzero(~found)
    if redo.size and fallback:
        out[redo], steps[redo] = bisect(region, x[redo], target[redo], halvings)
        found[redo] = True
    elif redo.size:
        out[redo] = target[redo]
    return quat.align_hemisphere(out, x), steps, found


def _pooled_search(
    region: Region, start: Array, target: Array, pool: Pool, halvings: int
) -> tuple[Array, NDArray[np.int64], BoolArray]:
    """:func:`illinois` on the arcs ``start → target`` with the landing margin from ``pool``.

    Rows whose start already passes are returned as their start (2 steps), rows a pool cannot
    certify unresolved (0 steps); both are not ``found``.
    """
    ex = region.exemplars
    X = np.ascontiguousarray(start)
    T = np.empty_like(X)
    theta = np.empty(X.shape[0])  # 4-D angle of each arc; its rotation angle is 2·theta
    _hemisphere_arcs(X, np.ascontiguousarray(target), T, theta)
    args = (pool, ex.points, ex.radius, region.cover, region.k, region.landing_tolerance)
    every = np.arange(X.shape[0])
    fa, ok_a = _pool_margins(X, every, *args)
    fb, ok_b = _pool_margins(T, every, *args)
    unresolved = ~(ok_a & ok_b) | (fb > 0.0)
    passes = ~unresolved & (fa <= 0.0)
    go = np.flatnonzero(~unresolved & ~passes)

    def margins(rows: NDArray[np.intp], t: Array) -> tuple[Array, BoolArray]:
        r = go[rows]
        return _pool_margins(_arc_points(X, T, theta, r, t), r, *args)

    hi, evaluations, failed = illinois(
        margins,
        fa[go],
        fb[go],
        2.0 * theta[go],
        max_steps=halvings,
        tolerance=region.tuning.search_tolerance,
        clamp=0.05,
        floor=0.0,  # a failing margin is kept as evaluated
    )
    out = np.empty_like(X)
    out[passes] = X[passes]
    out[go] = _arc_points(X, T, theta, go, hi)
    steps = np.zeros(X.shape[0], dtype=np.int64)
    steps[passes] = 2
    steps[go] = 2 + evaluations  # the two ends count
    steps[go[failed]] = 0
    found = np.zeros(X.shape[0], dtype=bool)
    found[go[~failed]] = True
    return out, steps, found


def _pool_margins(
    Y: Array,
    rows: NDArray[np.intp],
    pool: Pool,
    points: Array,
    radius: Array,
    cover: float,
    k: int,
    eps: float,
) -> tuple[Array, BoolArray]:
    """Landing margins of ``Y`` (m, 4) from the pools ``rows`` (m,) and whether each is certified."""
    f = np.empty(Y.shape[0])
    ok = np.empty(Y.shape[0], dtype=bool)
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    _pool_eval_rows(Y, rows, *pool, points, radius, cover, k, eps, f, ok)
    return f, ok


def _arc_points(X: Array, T: Array, theta: Array, rows: NDArray[np.intp], u: Array) -> Array:
    """``slerp(X[rows], T[rows], u)`` (m, 4) by the compiled formula of the pooled search."""
    out = np.empty((rows.shape[0], 4))
    _slerp_rows(X, T, theta, np.ascontiguousarray(rows, dtype=np.int64), u, out)
    return out


@nb.njit(**_JIT)
def _hemisphere_arcs(X, T, out, theta):  # pragma: no cover - compiled
    """``out[r] = ±T[r]`` in ``X[r]``'s hemisphere and ``theta[r]`` their 4-D angle."""
    for r in range(X.shape[0]):
        d = 0.0
        for c in range(4):
            d += X[r, c] * T[r, c]
        for c in range(4):
            out[r, c] = -T[r, c] if d < 0.0 else T[r, c]
        theta[r] = math.acos(min(-d if d < 0.0 else d, 1.0))


@nb.njit(**_JIT)
def _slerp_into(x, t, theta, u, out):  # pragma: no cover - compiled
    """``out = slerp(x, t, u)`` for unit ``x``, ``t`` with ``x·t ≥ 0``; ``theta`` is their 4-D angle."""
    if theta < 1e-9:
        for c in range(4):
            out[c] = (1.0 - u) * x[c] + u * t[c]
    else:
        s = math.sin(theta)
        a = math.sin((1.0 - u) * theta) / s
        b = math.sin(u * theta) / s
        for c in range(4):
            out[c] = a * x[c] + b * t[c]
    nrm = math.sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2] + out[3] * out[3])
    for c in range(4):
        out[c] /= nrm


@nb.njit(**_JIT)
def _slerp_rows(X, T, theta, rows, u, out):  # pragma: no cover - compiled
    for j in range(rows.shape[0]):
        r = rows[j]
        _slerp_into(X[r], T[r], theta[r], u[j], out[j])


@nb.njit(**_JIT)
def _pool_eval(
    y, centre, members, R, lower, E, radius, cover, k, eps, best, idx, P3, out3, work
):  # pragma: no cover
    """Landing-test margin ``f = distance − eps`` of ``y`` from a pool of candidate neighbours.

    Returns ``(f, certified)``; ``f`` follows the test exactly: ``−eps`` inside an interior
    radius, the nearest-exemplar angle − eps beyond the cover radius, else the hull distance − eps.
    """
    kk = min(k, members.shape[0])
    if not k_nearest_in_pool(y, centre, members, R, lower, E, kk, best, idx):
        return 0.0, False
    a1 = angle_of_chord2(best[0])
    if a1 <= radius[idx[0]] + 1e-12:
        return -eps, True
    if a1 > cover:
        return a1 - eps, True
    tangent_rows(y, E, idx[:kk], P3)
    S, lam, mu, G = work
    return math.sqrt(wolfe_into(P3, kk, out3, S, lam, mu, G)) - eps, True


@nb.njit(**_JIT)
def _pool_eval_rows(Y, rows, C, members, R, L, E, radius, cover, k, eps, f, ok):  # pragma: no cover
    best = np.empty(k)
    idx = np.empty(k, np.int64)
    P3 = np.empty((k, 3))
    out3 = np.empty(3)
    work = (np.empty(5, np.int64), np.zeros(5), np.zeros(5), np.empty((4, 5)))
    for j in range(Y.shape[0]):
        r = rows[j]
        f[j], ok[j] = _pool_eval(
            Y[j], C[r], members[r], R[r], L[r], E, radius, cover, k, eps, best, idx, P3, out3, work
        )
