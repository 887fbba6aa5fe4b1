"""The correction's three stages: each lands on the test's boundary by a bracketed search on the
arc from the input toward a target that passes the test (:mod:`rigidmap.boundary.search`).

1. :func:`hull_target`: the nearest point of the input's local hull (or the nearest exemplar where
   that fails: an exemplar always passes).
2. :func:`refine_landing`: the hull's facets are tilted by sampling noise, and the error of a
   landing grows with the input's distance times that tilt; the input's foot on the quadric fitted
   to the boundary-shell exemplars around the landing becomes the next landing, until the fitted
   normal points at the input (the first-order condition of the nearest boundary point).
3. :func:`land_on_surface` (with the surface test): the same feet on the fitted surface shifted
   inside the surface test's boundary, landed on the full test; the stage-2 landing is kept where
   it passes and is nearer.

Inputs farther from their landing than the landing's boundary patch is wide are landed by
distances instead (:func:`far_landing`): a normal fitted on a patch of radius ``w`` and carried to
an input at distance ``D > w`` moves the foot by ``D/w`` times the patch's own error, while the
nearest boundary exemplars to the input are found by a minimum over positions.

Quaternions are ``(n, 4)``, scalar first; angles are radians.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from rigidmap import quaternion as quat
from rigidmap.boundary.pools import Pool
from rigidmap.boundary.region import Region
from rigidmap.boundary.search import arc_search, margin_search
from rigidmap.boundary.surface import plane_target

__all__ = [
    "far_landing",
    "far_rows",
    "hull_target",
    "iterate_feet",
    "land",
    "land_on_surface",
    "refine_landing",
    "soft_nearest_shell",
]

Array = NDArray[np.float64]


def land(
    region: Region, x: Array, d_x: Array, halvings: int, rounds: int
) -> tuple[Array, NDArray[np.int64]]:
    """Corrections of the invalid rows ``x`` (n, 4) with test distances ``d_x`` (n,).

    ``halvings`` search steps per stage (0: the stage-1 target), ``rounds`` refinement rounds.
    Returns the corrections (n, 4), in ``x``'s hemisphere, and the steps spent per row (n,).
    """
    b = hull_target(region, x)
    steps = np.zeros(x.shape[0], dtype=np.int64)
    if halvings == 0:
        return b, steps
    pool = region.exemplars.pool(b)
    b, steps, _ = arc_search(region, x, b, halvings, pool)
    if rounds > 0:
        b, steps = refine_landing(region, x, b, quat.angle(x, b), steps, rounds, halvings, pool)
    far = far_rows(region, x, b)
    if far.size:
        b, steps, far = far_landing(region, x, b, steps, halvings, far)
    if region.surface_epsilon is not None:
        # Stage 3 refines by fitted normals, which the far rows' landing replaces. The inputs'
        # distances are known (with the surface test on they do not depend on the tolerance).
        near = np.setdiff1d(np.arange(x.shape[0]), far, assume_unique=True)
        if near.size:
            b, steps = b.copy(), steps.copy()
            b[near], steps[near] = land_on_surface(
                region, x[near], b[near], steps[near], max(rounds, 1), halvings, d_x[near]
            )
    return b, steps


def far_rows(region: Region, x: Array, b: Array) -> NDArray[np.intp]:
    """Rows whose input ``x`` is farther from its landing ``b`` than the radius of the boundary
    patch around ``b`` (the angle to its :meth:`Exemplars.patch_size`-th nearest shell exemplar):
    beyond it a fitted normal is extrapolated past the data it was fitted to."""
    shell = region.exemplars.shell()
    m = region.exemplars.patch_size()
    if b.shape[0] == 0 or m < 1:
        return np.zeros(0, dtype=np.intp)
    _, ang = shell.index.query(b, k=m)
    width = np.asarray(ang).reshape(b.shape[0], m)[:, -1]
    return np.flatnonzero(quat.angle(x, b) > width)


def soft_nearest_shell(region: Region, x: Array) -> Array:
    """For each input (n, 4) the mean of its :meth:`Exemplars.patch_size` nearest boundary-shell
    exemplars weighted by ``exp(−(d − d_min)/(T·ε))``, ``d`` their angles to the input, ``T``
    :attr:`BoundaryTuning.far_temperature`.

    From a far input many boundary points lie at almost the same distance, so the single nearest
    exemplar is decided by the shell's depth noise; exemplars nearer than the nearest one plus
    about ``ε`` (the test's own resolution) are averaged, farther ones fade out. Shape (n, 4).
    """
    shell = region.exemplars.shell()
    m = region.exemplars.patch_size()
    n = x.shape[0]
    idx, ang = shell.index.query(x, k=m)
    idx = np.asarray(idx).reshape(n, m)
    ang = np.asarray(ang).reshape(n, m)
    scale = max(region.tuning.far_temperature * region.epsilon, 1e-12)
    w = np.exp(-(ang - ang[:, :1]) / scale)
    pts = shell.points[idx]
    sign = np.where(np.einsum("nki,ni->nk", pts, pts[:, 0]) < 0.0, -1.0, 1.0)
    mean = np.einsum("nk,nki->ni", w * sign, pts)
    return mean / np.linalg.norm(mean, axis=1, keepdims=True)


def far_landing(
    region: Region,
    x: Array,
    b: Array,
    steps: NDArray[np.int64],
    halvings: int,
    rows: NDArray[np.intp],
) -> tuple[Array, NDArray[np.int64], NDArray[np.intp]]:
    """Land the far rows ``rows`` of ``x`` on the test's boundary on the arc toward
    :func:`soft_nearest_shell` (where that passes the landing test; the other rows keep ``b``):
    the pooled search of the hull test, or with the surface test on the full test's.
    Returns the landings (n, 4), the steps spent (n,) and the rows landed so."""
    tgt = soft_nearest_shell(region, x[rows])
    ok = region.passes_landing(tgt)
    rows, tgt = rows[ok], tgt[ok]
    if rows.size == 0:
        return b, steps, rows
    if region.surface_epsilon is None:
        new, n_steps, _ = arc_search(region, x[rows], tgt, halvings)
    else:  # the pooled search knows the hull test only
        new, n_steps = margin_search(region, x[rows], tgt, halvings + 2)
    b, steps = b.copy(), steps.copy()
    b[rows] = new
    steps[rows] += n_steps
    return b, steps, rows


def hull_target(region: Region, x: Array) -> Array:
    """Stage 1: for each row a rotation that passes the landing test, the nearest point of the
    local hull, or the nearest exemplar where that point does not pass. Shape (n, 4)."""
    _, vec, _ = region.hull(x)
    h = quat.exp_map(vec, base=x)
    ok = region.passes_landing(h)
    if not ok.all():
        bad = np.flatnonzero(~ok)
        i, _ = region.exemplars.search.query(x[bad], k=1)
        h[bad] = region.exemplars.points[i]
    return h


def iterate_feet(
    region: Region, x: Array, b: Array, rounds: int, offset: float | None = None
) -> Array:
    """Fixed-point iteration ``b ← foot of x on the surface fitted around b``
    (:func:`plane_target`) for at most ``rounds`` rounds, a row stopping once a round moves it
    less than :attr:`BoundaryTuning.refine_stop`. Returns the last feet, shape (n, 4)."""
    tgt = b.copy()
    active = np.arange(x.shape[0])
    pool = region.exemplars.shell_pool(b) if rounds > 0 else None
    for _ in range(rounds):
        foot = plane_target(region, x[active], tgt[active], offset, pool=pool, rows=active)
        moved = quat.angle(tgt[active], foot)
        tgt[active] = foot
        active = active[moved > region.tuning.refine_stop]
        if active.size == 0:
            break
    return tgt


def refine_landing(
    region: Region,
    x: Array,
    b: Array,
    ang: Array,
    steps: NDArray[np.int64],
    rounds: int,
    halvings: int,
    pool: Pool,
) -> tuple[Array, NDArray[np.int64]]:
    """Stage 2: move each landing ``b`` of ``x`` to where the fitted boundary's normal points at
    ``x`` (the first-order condition of the nearest boundary point).

    The feet of :func:`iterate_feet` need no search (each lies ``ε`` inside the fitted surface,
    close enough to fit the next patch); the last one is landed on the test's boundary by one arc
    search from ``x`` and kept when it passes and is not much farther from ``x`` than the first
    landing ``ang`` (:attr:`BoundaryTuning.refine_slack`). ``pool``: the arc searches' candidate
    neighbours, one row per input. Returns the landings (n, 4) and the steps spent (n,).
    """
    tgt = iterate_feet(region, x, b, rounds)
    rows = np.flatnonzero(region.passes_landing(tgt))
    if rows.size == 0:
        return b, steps
    new, n_steps, found = arc_search(
        region, x[rows], tgt[rows], halvings, pool.take(rows), fallback=False
    )
    miss = np.flatnonzero(~found)
    if miss.size:  # a pool around their own targets, then the exact search
        again, more, _ = arc_search(region, x[rows[miss]], tgt[rows[miss]], halvings)
        new[miss] = again
        n_steps[miss] += more
    new_ang = quat.angle(x[rows], new)
    take = new_ang <= ang[rows] * (1.0 + region.tuning.refine_slack) + 2.0 * region.epsilon
    b = b.copy()
    steps = steps.copy()
    b[rows[take]] = new[take]
    steps[rows] += n_steps
    return b, steps


def land_on_surface(
    region: Region,
    x: Array,
    b: Array,
    steps: NDArray[np.int64],
    rounds: int,
    halvings: int,
    d_x: Array | None = None,
) -> tuple[Array, NDArray[np.int64]]:
    """Stage 3: land each correction on the boundary of the surface test.

    Stages 1–2 land on the hull test's boundary, which the surface test may still reject (or pass
    deeper inside than needed). From ``b`` the foot of ``x`` on the fitted surface shifted
    :attr:`BoundaryTuning.surface_margin` ``·ε`` inside the surface test's boundary is iterated
    as in :func:`refine_landing`; the first of (that target, ``b``, the nearest exemplar) that
    passes the landing test is the end of a search from ``x`` (:func:`margin_search`). ``b`` is
    kept where it passes and is nearer ``x`` than that landing. ``d_x``: the test's distances of
    ``x`` when known. Returns the landings (n, 4) and the steps spent (n,).
    """
    offset = region.surface_epsilon - region.tuning.surface_margin * region.epsilon
    tgt = iterate_feet(region, x, b, rounds, offset)
    tol = region.landing_tolerance
    ok_t, d_t = region.test(tgt, tol)
    ok_b, d_b = region.test(b, tol)
    cand = np.where(ok_t[:, None], tgt, b)
    d_cand = np.where(ok_t, d_t, d_b)
    lost = np.flatnonzero(~ok_t & ~ok_b)
    if lost.size:
        i, _ = region.exemplars.search.query(x[lost], k=1)
        cand[lost] = region.exemplars.points[i]
        d_cand[lost] = region.test(cand[lost], tol)[1]
    landed, n_steps = margin_search(region, x, cand, halvings + 2, d_x, d_cand)
    keep_b = ok_b & (quat.angle(x, b) <= quat.angle(x, landed))
    out = np.where(keep_b[:, None], b, landed)
    return out, steps + np.where(keep_b, 0, n_steps)
