"""Local boundary of the valid training data: the default mode's validity test and correction.

The paper's mode tests an input against one global threshold on its distance to the map's
response; the threshold is as wide as the worst-covered training pattern and the map's weights sit
inside the data's boundary, so the test is blunt (issue 5). :class:`LocalBoundary` tests against the
local shape of the valid data itself:

* **Exemplars.** The valid training rotations, kept as they are (hemisphere-aligned to their
  pole). Each exemplar ``e_i`` also stores an **interior radius** ``ρ_i``: the radius of the largest
  ball about ``e_i`` (in the tangent space at ``e_i``, i.e. rotation angle) that lies inside the
  convex hull of its ``k`` nearest other exemplars (0 when ``e_i`` is extreme — outside that hull).
* **Test.** A query ``x`` is valid when (fast path) its nearest exemplar ``e_i`` is within
  ``ρ_i`` of it, or else, unless that nearest exemplar is farther than the cover radius (fast
  reject, below), when (hull path) the **minimum-norm point of the convex hull** of its ``k``
  nearest exemplars, mapped to the tangent space at ``x`` (``log_map(e, base=x)``, rotation
  vectors in radians), has norm ≤ ``ε``. That norm is the ``distance`` the test reports (0 on the
  fast path, the nearest-exemplar angle on the fast reject): the rotation angle from ``x`` to the
  sampled local region, to first order. The hull is a small quadratic programme
  (``min ‖Σλ_j v_j‖``, ``λ ≥ 0``, ``Σλ = 1``) solved exactly by Wolfe's minimum-norm-point
  algorithm in a numba kernel. Queries inside the region mostly end on the fast path (one
  nearest-neighbour query); only those near the boundary pay for the hull.
* **Surface test.** A convex hull cannot follow a boundary that curves both ways: the 90° cone's
  boundary (``w² + z² = ½``, a Clifford torus) is a saddle, and the hull of a query's neighbours
  bulges out of the region along one of its directions (the hull test accepted inputs up to 3.4°
  outside the cone at 6,000 patterns). So a query just outside its local hull (hull distance in
  ``(0, gate]``) is decided by its **signed distance past the boundary surface** fitted to the
  nearest boundary-shell exemplars: in the tangent space at the query, a quadratic height field
  over the patch's two wide principal directions, least squares (saddles included); positive on
  the side away from the interior (the mean of the query's ``k`` nearest exemplars). Valid when it
  is at most ``ε_s``. Where the patch is not a one-sided surface — a thin slab such as a 1-DOF
  joint's noisy curve, or a sparse trajectory — the hull test decides. The reported distance is
  put on the hull distance's scale (``ε + s − ε_s``), so ``valid ⇔ distance ≤ ε`` on both paths.
* **Calibration.** By leave-out on the training data: for up to ``n_calibration`` patterns
  (seeded), the hull distance to the ``k`` nearest exemplars *outside its leave-out block*, and ``ε``
  is the ``quantile`` of these distances. A block is the pattern itself for unordered data; for
  captures, where neighbouring frames are near-duplicates, it is every frame of the same take
  within ``±leave_out_s`` seconds (``groups`` = take ids, ``times`` = frame times). A fresh valid
  rotation lies outside the hull of the training data by about as much as a held-out training
  pattern lies outside the hull of the rest, so ``ε`` is the tolerance that keeps ``quantile`` of
  valid inputs untouched. The surface test is calibrated on the same held-out patterns (their
  blocks also left out of the fitted patch): ``ε_s`` is the quantile of their signed distances
  that passes as many of them as the hull test does, so it moves the boundary, not the share of
  valid inputs untouched; it is used when at least :data:`SURFACE_MIN` of them take the surface
  path. The gate is the largest leave-out hull distance. The cover radius is
  :data:`COVER_FACTOR` × the largest leave-out
  distance to the nearest exemplar. Everything is recorded in :attr:`LocalBoundary.calibration_`.
* **Correction.** Two stages, each landing on the test's boundary by a bracketed search on the arc
  from the input toward a target that passes the test (regula falsi on the hull distance, the
  dichotomic search of the paper made to use the distance values; the output is the point of
  the arc nearest the input that still passes). Stage 1 targets the nearest point of the local
  hull, ``exp_map(v*, base=x)`` (or the nearest exemplar where that fails: an exemplar always
  passes). Stage 2 refines where on the boundary the output lands: the hull's facets are tilted
  by sampling noise, and the error of a landing grows with the input's distance times that tilt.
  A quadratic surface is fitted to the boundary-shell exemplars around the landing, the input's
  foot on it becomes the next landing, until the fitted normal points at the input (the
  first-order condition of the nearest boundary point); the last foot is landed like stage 1.
  Stage 3 (with the surface test) iterates the same feet on the fitted surface shifted to
  :data:`SURFACE_MARGIN` ``·ε`` inside the surface test's boundary and lands on the full test by
  regula falsi from the input; the stage-2 landing is kept where it passes and is nearer.

Measured on the 90° free-twist cone (10,000 mixed inputs, median of 3 seeds,
``benchmarks/eval_accuracy.py --synthetic``), with 6,000 training patterns: 99.37 % classification,
99.66 % of valid inputs untouched, 1.57° mean error on invalid inputs against the ideal projection;
the hull test alone (``--default '{"surface": false}'``): 98.75 %, 99.74 %, 2.28°; without the
stage-2 refinement (``--default '{"refine": 0}'``): 4.70°.

Quaternions are ``(n, 4)``, scalar first, any sign (inputs are compared antipodal-aware); angles are
radians unless a name ends in ``_deg``.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull, QhullError

from rigidmap import quaternion as quat
from rigidmap.correction import ARC_TOLERANCE, CorrectionResult
from rigidmap.metrics import NearestIndex

__all__ = ["LocalBoundary", "min_norm_point"]

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]

#: Version of the :meth:`LocalBoundary.to_arrays` layout.
FORMAT_VERSION = 2
#: Versions :meth:`LocalBoundary.from_arrays` reads (version 1: no surface test).
READ_VERSIONS = (1, 2)

#: Defaults, set by measurement (``benchmarks/eval_accuracy.py --sweep``; see the docstring of
#: :class:`LocalBoundary`).
DEFAULT_K = 32
DEFAULT_QUANTILE = 0.998
DEFAULT_LEAVE_OUT_S = 0.5
DEFAULT_N_CALIBRATION = 20000
DEFAULT_LAND = 1.0
DEFAULT_MIN_EPSILON_DEG = 0.25
DEFAULT_REFINE = 8

#: Boundary shell for the plane refinement: exemplars whose interior radius is at most this
#: fraction of the median interior radius (about the outer layer of exemplars).
SHELL_FRACTION = 0.3
#: Shell exemplars per fitted boundary patch: this share of the shell, within [SHELL_MIN,
#: SHELL_NEIGHBOURS]. A patch must stay small against the boundary's curvature. Measured (mean
#: error on invalid inputs, 6,000 / 20,000 patterns): 90° cone, cap 100: 1.8° / 0.95°, cap 48:
#: 2.1° / 1.25°, cap 40: 2.2° / 1.4°; union of two 50° cones at 6,000: cap 100: 7.6°, 48: 5.7°,
#: 40: 5.4° (no refinement: 6.3°). At 2,000 patterns on the cone, 100 of 235 shell exemplars
#: gave 9.9°, 47 gave 3.5°.
SHELL_SHARE = 0.2
SHELL_MIN = 20
SHELL_NEIGHBOURS = 48
#: A principal direction of a shell patch whose variance is below this fraction of the largest is
#: a normal of the boundary (thin direction). Measured on cone shells: 0.05-0.09.
FLAT_RATIO = 0.2
#: A hull distance at most this (radians) means the query lies inside its local hull (Wolfe's
#: minimum-norm point of a hull that holds the origin is 0 up to rounding).
INSIDE_TOL = 1e-7
#: The surface test applies where the interior lies clearly on one side of the fitted patch: the
#: mean of the query's ``k`` nearest exemplars sits at least this many patch thicknesses (rms
#: residual of the fitted surface) from the patch centroid, along the normal. A thin slab (a 1-DOF joint's noisy curve) has
#: shell exemplars on both sides of its mid-surface and keeps the hull test.
SIDE_FACTOR = 2.0
#: Fewest calibration patterns on the surface path for the surface test to be calibrated (else the
#: hull test alone is used).
SURFACE_MIN = 20
#: ... and the least share of the calibration patterns outside their leave-out hull that must take
#: the surface path: a boundary sampled densely enough to be a surface. Measured shares: 90° cone
#: 0.94–1.0 (2,000–20,000 patterns), union of two cones 0.31 / 0.71 (6,000 / 20,000), ellipse
#: 0.19 / 0.43; real takes (block leave-out on sparse trajectories) below it on most joints (each
#: model's calibration records ``surface_share`` and ``inside_share``), where a patch of a sparse
#: trajectory is no surface and the hull test decides.
SURFACE_MIN_SHARE = 0.15
#: The surface-test quantile is the share of the surface-path calibration patterns the hull test
#: passes (so the surface test moves the boundary, not the untouched share); clipped below at this.
SURFACE_MIN_QUANTILE = 0.5
#: Stage 3 of the correction aims this many ε inside the surface test's boundary before the final
#: landing search.
SURFACE_MARGIN = 0.25
#: Cover radius = this × the largest leave-out nearest-exemplar distance of the calibration: a
#: rotation farther than that from every exemplar is invalid without solving its hull (no held-out
#: valid pattern came close to it).
COVER_FACTOR = 1.5  # cover = COVER_FACTOR · (largest leave-out nearest distance) + ε
#: The arc search starts this many ε before its target (see LocalBoundary._search).
PREPOSITION = 4.0
#: Below this median interior radius (radians; 0.5°) the nearest exemplar is found by the KD-tree
#: alone, without the bucket grid (see LocalBoundary._nearest1).
GRID_MIN_RADIUS = math.radians(0.5)
#: A leave-out block spans at most this share of its take (``leave_out_s`` is shortened for short
#: takes): ±0.5 s of a 1.5-s Plug-in-Gait half left out two thirds of it and calibrated ε to
#: 34–60° (see ``benchmarks/eval_accuracy.py --real --pairs pig_sample09``).
LEAVE_OUT_MAX_SHARE = 0.2
#: Shell exemplars kept per exemplar beyond one patch, for the surface test's pools.
SHELL_POOL_EXTRA = 32
#: Neighbours kept per exemplar for the hull path of the test (see LocalBoundary._neighbour_pools).
#: Queries just outside the region (the correction's searches) need about twice a hull's worth of
#: pool to be certified: 96 left 28,000 of the 63,000 hull-path rows of correcting 5,000 invalid
#: cone inputs to the KD-tree, 192 none (same results; int32, 0.8 kB per exemplar).
NEIGHBOUR_POOL = 192
#: Shell exemplars kept per row beyond one patch in the refinement's pools (LocalBoundary._shell_pool).
SHELL_PATCH_POOL = 48
#: Exemplars in the candidate pool of one arc search.
POOL = 128
#: The arc search stops once its bracket is shorter than this (radians of rotation).
SEARCH_TOLERANCE = 1e-6
#: A row leaves the refinement once a round moves its landing by less than this (radians).
REFINE_STOP = 1e-3
#: A refined correction is kept when it is at most this much (relative) farther from the input.
REFINE_SLACK = 0.1

_JIT = {"cache": True, "error_model": "numpy"}


# --------------------------------------------------------------------------------------------
# Wolfe's minimum-norm point of a convex hull (numba)
# --------------------------------------------------------------------------------------------


@nb.njit(**_JIT)
def _affine_minimiser(P, S, m, mu):  # pragma: no cover - compiled
    """Weights ``mu[:m]`` (sum 1) of the minimum-norm point of the affine hull of ``P[S[:m]]``.

    Returns False when the points are (numerically) affinely dependent.
    """
    if m == 1:
        mu[0] = 1.0
        return True
    d = m - 1
    G = np.empty((4, 5))
    p0 = P[S[0]]
    for a in range(d):
        qa = P[S[a + 1]] - p0
        for b in range(d):
            qb = P[S[b + 1]] - p0
            G[a, b] = qa[0] * qb[0] + qa[1] * qb[1] + qa[2] * qb[2]
        G[a, d] = -(qa[0] * p0[0] + qa[1] * p0[1] + qa[2] * p0[2])
    scale = 0.0
    for a in range(d):
        scale += G[a, a]
    tiny = 1e-13 * scale / d
    # Gaussian elimination with partial pivoting on the augmented (d, d+1) system.
    for c in range(d):
        piv = c
        for r in range(c + 1, d):
            if abs(G[r, c]) > abs(G[piv, c]):
                piv = r
        if abs(G[piv, c]) <= tiny:
            return False
        if piv != c:
            for j in range(d + 1):
                tmp = G[c, j]
                G[c, j] = G[piv, j]
                G[piv, j] = tmp
        for r in range(c + 1, d):
            f = G[r, c] / G[c, c]
            for j in range(c, d + 1):
                G[r, j] -= f * G[c, j]
    total = 0.0
    for a in range(d - 1, -1, -1):
        s = G[a, d]
        for j in range(a + 1, d):
            s -= G[a, j] * mu[j + 1]
        mu[a + 1] = s / G[a, a]
        total += mu[a + 1]
    mu[0] = 1.0 - total
    return True


@nb.njit(**_JIT)
def _wolfe(P, out):  # pragma: no cover - compiled
    """Minimum-norm point of the convex hull of the rows of ``P`` (K, 3), written to ``out`` (3,).

    Wolfe (1976): keep a corral ``S`` (affinely independent, at most 4 points in 3-D) whose affine
    minimiser lies in its relative interior; add the point most violating the optimality condition
    ``x·p ≥ x·x``; when the affine minimiser leaves the simplex, step to its boundary and drop the
    points whose weight vanished. Finite and exact up to rounding; iteration caps guard against
    cycling on degenerate input (then the current point, already within rounding of the optimum
    in practice, is returned). Returns the squared norm.
    """
    K = P.shape[0]
    best = 0
    bn = np.inf
    maxn = 0.0
    for j in range(K):
        nj = P[j, 0] * P[j, 0] + P[j, 1] * P[j, 1] + P[j, 2] * P[j, 2]
        if nj < bn:
            bn = nj
            best = j
        if nj > maxn:
            maxn = nj
    S = np.empty(5, np.int64)
    lam = np.zeros(5)
    mu = np.zeros(5)
    S[0] = best
    lam[0] = 1.0
    m = 1
    x0 = P[best, 0]
    x1 = P[best, 1]
    x2 = P[best, 2]
    tol = 1e-12 * maxn
    for _major in range(64):
        xx = x0 * x0 + x1 * x1 + x2 * x2
        if xx <= 1e-30 * maxn:
            break
        jb = -1
        vb = np.inf
        for j in range(K):
            v = x0 * P[j, 0] + x1 * P[j, 1] + x2 * P[j, 2]
            if v < vb:
                vb = v
                jb = j
        if xx - vb <= tol:
            break
        seen = False
        for i in range(m):
            if S[i] == jb:
                seen = True
        if seen or m == 5:
            break
        S[m] = jb
        lam[m] = 0.0
        m += 1
        stalled = False
        for _minor in range(8):
            if not _affine_minimiser(P, S, m, mu):
                # The new point is affinely dependent on the corral: the optimum is reached up to
                # rounding. Drop it and stop.
                m -= 1
                stalled = True
                break
            inside = True
            for i in range(m):
                if mu[i] <= 0.0:
                    inside = False
            if inside:
                for i in range(m):
                    lam[i] = mu[i]
                break
            theta = 1.0
            arg = 0
            for i in range(m):
                if mu[i] <= 0.0:
                    t = lam[i] / (lam[i] - mu[i])
                    if t < theta:
                        theta = t
                        arg = i
            keep = 0
            total = 0.0
            for i in range(m):
                li = theta * mu[i] + (1.0 - theta) * lam[i]
                if i != arg and li > 1e-15:
                    S[keep] = S[i]
                    lam[keep] = li
                    total += li
                    keep += 1
            m = keep
            for i in range(m):
                lam[i] /= total
        x0 = 0.0
        x1 = 0.0
        x2 = 0.0
        for i in range(m):
            x0 += lam[i] * P[S[i], 0]
            x1 += lam[i] * P[S[i], 1]
            x2 += lam[i] * P[S[i], 2]
        if stalled:
            break
    out[0] = x0
    out[1] = x1
    out[2] = x2
    return x0 * x0 + x1 * x1 + x2 * x2


@nb.njit(**_JIT)
def _tangent_rows(x, E, idx, P):  # pragma: no cover - compiled
    """``P[j] = log(x⁻¹ · E[idx[j]])`` (shorter rotation), rotation vectors in radians."""
    w0 = x[0]
    a1 = -x[1]
    a2 = -x[2]
    a3 = -x[3]
    for j in range(idx.shape[0]):
        e = E[idx[j]]
        # conj(x) · e
        qw = w0 * e[0] - a1 * e[1] - a2 * e[2] - a3 * e[3]
        qx = w0 * e[1] + e[0] * a1 + (a2 * e[3] - a3 * e[2])
        qy = w0 * e[2] + e[0] * a2 + (a3 * e[1] - a1 * e[3])
        qz = w0 * e[3] + e[0] * a3 + (a1 * e[2] - a2 * e[1])
        if qw < 0.0:
            qw = -qw
            qx = -qx
            qy = -qy
            qz = -qz
        s = math.sqrt(qx * qx + qy * qy + qz * qz)
        f = 2.0 * math.atan2(s, qw) / s if s > 1e-12 else 2.0
        P[j, 0] = qx * f
        P[j, 1] = qy * f
        P[j, 2] = qz * f


@nb.njit(**_JIT)
def _hull_distances(X, E, idx, vec):  # pragma: no cover - compiled
    """Norm of the minimum-norm point of the tangent hull of ``E[idx[r]]`` at ``X[r]``, per row."""
    n, k = idx.shape
    P = np.empty((k, 3))
    out3 = np.empty(3)
    dist = np.empty(n)
    for r in range(n):
        _tangent_rows(X[r], E, idx[r], P)
        dist[r] = math.sqrt(_wolfe(P, out3))
        vec[r, 0] = out3[0]
        vec[r, 1] = out3[1]
        vec[r, 2] = out3[2]
    return dist


@nb.njit(**_JIT)
def _surface_kernel(X, S, patch, E, near, flat_ratio, side_factor, out):  # pragma: no cover
    """Signed distance of ``X[r]`` past the quadric fitted to ``S[patch[r]]`` (see
    :meth:`LocalBoundary._surface_rows`), NaN where the patch is no one-sided surface."""
    n, m = patch.shape
    k = near.shape[1]
    P = np.empty((m, 3))
    Q = np.empty((k, 3))
    A = np.empty(m)  # patch coordinates along the two wide directions and the normal
    Bc = np.empty(m)
    H = np.empty(m)
    G = np.empty((6, 6))
    rhs = np.empty(6)
    d = np.empty(6)
    for r in range(n):
        out[r] = np.nan
        _tangent_rows(X[r], S, patch[r], P)
        c = np.zeros(3)
        for j in range(m):
            for i in range(3):
                c[i] += P[j, i]
        for i in range(3):
            c[i] /= m
        C = np.zeros((3, 3))
        for j in range(m):
            for a in range(3):
                for b in range(3):
                    C[a, b] += (P[j, a] - c[a]) * (P[j, b] - c[b])
        lam, vecs = np.linalg.eigh(C)
        if not (lam[0] < flat_ratio * lam[2] and lam[1] >= flat_ratio * lam[2]):
            continue
        G[:, :] = 0.0
        rhs[:] = 0.0
        for j in range(m):
            a = b = h = 0.0
            for i in range(3):
                u = P[j, i] - c[i]
                a += u * vecs[i, 2]
                b += u * vecs[i, 1]
                h += u * vecs[i, 0]
            A[j], Bc[j], H[j] = a, b, h
            d[0] = 1.0
            d[1] = a
            d[2] = b
            d[3] = a * a
            d[4] = a * b
            d[5] = b * b
            for p in range(6):
                rhs[p] += d[p] * h
                for q in range(6):
                    G[p, q] += d[p] * d[q]
        tr = 0.0
        for p in range(6):
            tr += G[p, p]
        for p in range(6):
            G[p, p] += 1e-12 * tr
        beta = np.linalg.solve(G, rhs)
        ss = 0.0
        for j in range(m):
            a, b, h = A[j], Bc[j], H[j]
            f = beta[0] + beta[1] * a + beta[2] * b + beta[3] * a * a + beta[4] * a * b
            f += beta[5] * b * b
            ss += (h - f) * (h - f)
        thickness = math.sqrt(ss / m)
        a0 = b0 = h0 = 0.0
        for i in range(3):
            a0 -= c[i] * vecs[i, 2]
            b0 -= c[i] * vecs[i, 1]
            h0 -= c[i] * vecs[i, 0]
        hs = beta[0] + beta[1] * a0 + beta[2] * b0 + beta[3] * a0 * a0 + beta[4] * a0 * b0
        hs += beta[5] * b0 * b0
        ga = beta[1] + 2.0 * beta[3] * a0 + beta[4] * b0
        gb = beta[2] + beta[4] * a0 + 2.0 * beta[5] * b0
        height = (h0 - hs) / math.sqrt(1.0 + ga * ga + gb * gb)
        _tangent_rows(X[r], E, near[r], Q)
        inward = 0.0
        for i in range(3):
            mean = 0.0
            for j in range(k):
                mean += Q[j, i]
            inward += (mean / k - c[i]) * vecs[i, 0]
        if abs(inward) < side_factor * thickness:
            continue
        out[r] = -height if inward > 0.0 else height


@nb.njit(**_JIT)
def _wolfe_rows(P, vec):  # pragma: no cover - compiled
    n = P.shape[0]
    out3 = np.empty(3)
    dist = np.empty(n)
    for r in range(n):
        dist[r] = math.sqrt(_wolfe(P[r], out3))
        vec[r, 0] = out3[0]
        vec[r, 1] = out3[1]
        vec[r, 2] = out3[2]
    return dist


@nb.njit(**_JIT)
def _chord2(a, b):  # pragma: no cover - compiled
    """Squared antipodal-aware chord between unit quaternions (monotone in the rotation angle)."""
    dm = 0.0
    dp = 0.0
    for c in range(4):
        dm += (a[c] - b[c]) * (a[c] - b[c])
        dp += (a[c] + b[c]) * (a[c] + b[c])
    return min(dm, dp)


@nb.njit(**_JIT)
def _angle_of_chord2(c2):  # pragma: no cover - compiled
    return 4.0 * math.asin(min(math.sqrt(c2) * 0.5, 1.0))


@nb.njit(**_JIT)
def _k_smallest_in_pool(y, E, pool, kk, best, idx):  # pragma: no cover - compiled
    """The ``kk`` exemplars of ``pool`` nearest ``y``: squared chords into ``best[:kk]`` (ascending)
    and their indices into ``idx[:kk]``, by insertion into a sorted buffer (pools are sorted by
    distance to their centre, so late candidates rarely enter)."""
    m = 0
    for j in range(pool.shape[0]):
        c2 = _chord2(y, E[pool[j]])
        if m == kk and c2 >= best[kk - 1]:
            continue
        pos = m if m < kk else kk - 1
        while pos > 0 and best[pos - 1] > c2:
            if pos < kk:
                best[pos] = best[pos - 1]
                idx[pos] = idx[pos - 1]
            pos -= 1
        best[pos] = c2
        idx[pos] = pool[j]
        if m < kk:
            m += 1


@nb.njit(**_JIT)
def _pool_eval(
    y, centre, pool, R, E, radius, cover, k, eps, best, idx, P3, out3
):  # pragma: no cover
    """Landing-test margin ``f = distance − eps`` of ``y`` from a pool of candidate neighbours.

    ``pool`` holds every exemplar nearer ``centre`` than ``R``; the k nearest of ``y`` are certain
    to be in it when the k-th is within ``R − angle(y, centre)`` (triangle inequality). Returns
    ``(f, certified)``; ``f`` follows the test exactly: ``−eps`` inside an interior radius, the
    nearest-exemplar angle − eps beyond the cover radius, else the hull distance − eps.
    """
    P = pool.shape[0]
    kk = min(k, P)
    _k_smallest_in_pool(y, E, pool, kk, best, idx)
    slack = R - _angle_of_chord2(_chord2(y, centre))
    if _angle_of_chord2(best[kk - 1]) > slack:
        return 0.0, False
    a1 = _angle_of_chord2(best[0])
    if a1 <= radius[idx[0]] + 1e-12:
        return -eps, True
    if a1 > cover:
        return a1 - eps, True
    _tangent_rows(y, E, idx[:kk], P3)
    return math.sqrt(_wolfe(P3[:kk], out3)) - eps, True


@nb.njit(**_JIT)
def _pool_hull_rows(X, near, pools, R, E, k, dist, certified, knn):  # pragma: no cover
    """Hull distance of each ``X[r]`` from the neighbour pool of its nearest exemplar ``near[r]``.

    ``pools[i]`` holds every exemplar nearer ``E[i]`` than ``R[i]``; a row is ``certified`` when
    its k nearest provably lie in that pool (triangle inequality, as in :func:`_pool_eval`), and
    then its distance equals the KD-tree path's exactly and its k nearest are written to
    ``knn[r]`` (nearest first, as the tree orders them).
    """
    kk = min(k, pools.shape[1])
    best = np.empty(kk)
    idx = np.empty(kk, np.int64)
    P3 = np.empty((kk, 3))
    out3 = np.empty(3)
    for r in range(X.shape[0]):
        y = X[r]
        i = near[r]
        pool = pools[i]
        _k_smallest_in_pool(y, E, pool, kk, best, idx)
        slack = R[i] - _angle_of_chord2(_chord2(y, E[i]))
        if _angle_of_chord2(best[kk - 1]) > slack:
            certified[r] = False
            continue
        certified[r] = True
        knn[r, :] = idx
        _tangent_rows(y, E, idx, P3)
        dist[r] = math.sqrt(_wolfe(P3, out3))


@nb.njit(**_JIT)
def _pool_knn(X, near, C, pools, R, E, k, out, certified):  # pragma: no cover - compiled
    """The ``k`` points of ``E`` nearest each ``X[r]``, drawn from the pool ``pools[near[r]]``
    (every point of ``E`` nearer than ``R[near[r]]`` to the pool's centre, exemplar
    ``C[near[r]]``), into ``out[r]``; ``certified[r]`` when the triangle inequality proves them the
    true k nearest (else the row is left for the KD-tree)."""
    best = np.empty(k)
    idx = np.empty(k, np.int64)
    for r in range(X.shape[0]):
        i = near[r]
        _k_smallest_in_pool(X[r], E, pools[i], k, best, idx)
        slack = R[i] - _angle_of_chord2(_chord2(X[r], C[i]))
        certified[r] = _angle_of_chord2(best[k - 1]) <= slack
        out[r, :] = idx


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
def _arc_search(
    X, T, C, pools, R, E, radius, cover, k, eps, max_steps, tol, out, steps, status
):  # pragma: no cover
    """Bracketed root search (Illinois regula falsi) of the landing margin on each arc X → T.

    Row ``r`` draws neighbours from ``pools[r]``: every exemplar nearer ``C[r]`` than ``R[r]``.

    ``status``: 0 found (``out`` passes, interval ≤ tol or steps exhausted); 1 a pool could not
    certify a neighbour set (caller falls back to the exact search); 2 the start already passes.
    """
    m = X.shape[0]
    best = np.empty(k)
    idx = np.empty(k, np.int64)
    P3 = np.empty((k, 3))
    out3 = np.empty(3)
    y = np.empty(4)
    xr = np.empty(4)
    tr = np.empty(4)
    for r in range(m):
        d = 0.0
        for c in range(4):
            xr[c] = X[r, c]
            tr[c] = T[r, c]
            d += xr[c] * tr[c]
        if d < 0.0:
            for c in range(4):
                tr[c] = -tr[c]
            d = -d
        theta = math.acos(min(d, 1.0))  # 4-D angle; rotation angle is 2·theta
        cr = C[r]
        fa, ok_a = _pool_eval(xr, cr, pools[r], R[r], E, radius, cover, k, eps, best, idx, P3, out3)
        fb, ok_b = _pool_eval(tr, cr, pools[r], R[r], E, radius, cover, k, eps, best, idx, P3, out3)
        n = 2
        if not (ok_a and ok_b) or fb > 0.0:
            status[r] = 1
            continue
        if fa <= 0.0:
            status[r] = 2
            for c in range(4):
                out[r, c] = xr[c]
            steps[r] = n
            continue
        a = 0.0
        b = 1.0
        side = 0
        failed = False
        while n < max_steps and (b - a) * 2.0 * theta > tol:
            u = b - fb * (b - a) / (fb - fa)
            lo = a + 0.05 * (b - a)
            hi = b - 0.05 * (b - a)
            if not (u > lo):
                u = lo
            if not (u < hi):
                u = hi
            _slerp_into(xr, tr, theta, u, y)
            fy, ok = _pool_eval(
                y, cr, pools[r], R[r], E, radius, cover, k, eps, best, idx, P3, out3
            )
            n += 1
            if not ok:
                failed = True
                break
            if fy <= 0.0:
                b = u
                fb = fy
                if side == -1:
                    fa *= 0.5
                side = -1
            else:
                a = u
                fa = fy
                if side == 1:
                    fb *= 0.5
                side = 1
        if failed:
            status[r] = 1
            continue
        _slerp_into(xr, tr, theta, b, y)
        for c in range(4):
            out[r, c] = y[c]
        steps[r] = n
        status[r] = 0


def min_norm_point(points: ArrayLike) -> tuple[Array, Array]:
    """Minimum-norm points of convex hulls of 3-D point sets (Wolfe's algorithm).

    Parameters
    ----------
    points : array_like, shape (n, K, 3) or (K, 3)
        ``n`` sets of ``K ≥ 1`` points each.

    Returns
    -------
    point : ndarray, shape (n, 3) or (3,)
        The point of each hull nearest the origin (``Σλ_j p_j`` with ``λ ≥ 0``, ``Σλ = 1``).
    norm : ndarray, shape (n,) or ()
        Its Euclidean norm (0 when the origin is inside the hull).
    """
    p = np.asarray(points, dtype=np.float64)
    single = p.ndim == 2
    if single:
        p = p[None]
    if p.ndim != 3 or p.shape[2] != 3 or p.shape[1] == 0:
        raise ValueError(f"Expected `points` to have shape (n, K, 3) with K ≥ 1, got {p.shape}.")
    if not np.isfinite(p).all():
        raise ValueError("`points` contains NaN or infinite values.")
    vec = np.empty((p.shape[0], 3))
    norm = _wolfe_rows(np.ascontiguousarray(p), vec)
    if single:
        return vec[0], norm[0]
    return vec, norm


# --------------------------------------------------------------------------------------------
# LocalBoundary
# --------------------------------------------------------------------------------------------


def _leave_out_blocks(
    n: int, groups: ArrayLike | None, times: ArrayLike | None, half_width: float
) -> tuple[IntArray, Array]:
    """Per-pattern block keys: ``(group codes (n,), times (n,))`` (times 0 when not given)."""
    if groups is None:
        codes = np.arange(n, dtype=np.intp) if times is None else np.zeros(n, dtype=np.intp)
    else:
        g = np.asarray(groups)
        if g.shape != (n,):
            raise ValueError(f"Expected `groups` to have shape ({n},), got {g.shape}.")
        codes = np.unique(g, return_inverse=True)[1].astype(np.intp)
    if times is None:
        t = np.zeros(n)
    else:
        t = np.asarray(times, dtype=np.float64)
        if t.shape != (n,):
            raise ValueError(f"Expected `times` to have shape ({n},), got {t.shape}.")
        if not np.isfinite(t).all():
            raise ValueError("`times` contains NaN or infinite values.")
    return codes, t


class LocalBoundary:
    """Validity test and correction against the local convex hull of valid exemplars.

    Parameters
    ----------
    k : int
        Exemplars per local hull (default 32). Fewer makes the hull follow the sampling noise;
        more smooths over concave parts of the region. Measured on the 90° cone with 6,000
        patterns at quantile 0.998 (``benchmarks/eval_accuracy.py --sweep``, median of 3 seeds,
        classification / valid untouched / mean error on invalid inputs): k=24: 98.96 / 99.72 % /
        2.11°; k=32: 99.37 / 99.66 % / 1.57°; k=40: 99.31 / 99.72 % / 1.43°.
    quantile : float
        Quantile of the leave-out hull distances taken as ``ε`` (default 0.998): the share of
        fresh valid inputs that should pass untouched. Measured on the 90° cone at 6,000 patterns,
        k=32 (``--sweep`` as for ``k``, classification / valid untouched): 0.995: 99.37 / 99.38 %,
        0.997: 99.42 / 99.58 %, 0.998: 99.37 / 99.66 %, 0.999: 99.02 / 99.84 %; 0.998 keeps a
        margin on the 99.5 % goal.
    leave_out_s : float
        Half-width of the leave-out block in seconds when frame ``times`` are given (default 0.5:
        at 120 Hz neighbouring frames are near-duplicates, so leaving out one frame would calibrate
        ``ε`` to the spacing of frames, not of poses). A block never spans more than
        :data:`LEAVE_OUT_MAX_SHARE` of its take: short takes get shorter blocks (recorded as
        ``leave_out_s_min``).
    n_calibration : int
        Number of training patterns held out (one at a time) to calibrate ``ε`` (default 20,000;
        4,000 left the 0.995 quantile noisy enough to pass only 99.26 % of valid inputs).
    land : float
        The correction lands where the hull distance is ``land·ε`` (default 1: on the test's own
        boundary; smaller lands nearer the sampled hull — 0.5 or 0.3 measured no better). The
        output always passes the test.
    min_epsilon_deg : float
        Floor of ``ε`` in degrees (default 0.25, about the orientation noise of optical capture):
        a joint that barely moves in training (or a 1-DOF joint whose frames lie on a curve)
        calibrates ``ε`` to almost 0, which would flag every frame that is merely noisy. The
        synthetic figures never reach the floor (ε ≥ 0.7° at 60,000 patterns).
    refine : int
        Maximum boundary-refinement rounds of the correction (default 8; 0 keeps stage 1 only).
        Measured at 6,000 patterns, mean error on invalid inputs: 0 rounds 7.6°, 2: 2.7°, 4: 2.0°,
        8: 1.8°, 12: 1.8°.
    surface : bool
        Decide queries just outside their local hull by the **surface test** (default True; see
        the class notes). False keeps the hull test alone (``d ≤ ε``) everywhere.
    seed : int
        Chooses the calibration patterns; the fit is deterministic for a given seed.

    Attributes
    ----------
    exemplars_ : ndarray, shape (N, 4)
        Valid exemplars, aligned to ``pole_``.
    radius_ : ndarray, shape (N,)
        Interior radius of each exemplar (radians).
    epsilon_ : float
        Hull-distance tolerance of the test (radians).
    surface_epsilon_ : float or None
        Tolerance of the surface test (radians of signed distance past the fitted boundary
        surface; None: the surface test is off or could not be calibrated).
    gate_ : float
        Largest hull distance the surface test may accept (radians): the largest leave-out hull
        distance of the calibration (at least ``ε``).
    cover_ : float
        Cover radius (radians): farther than this from every exemplar is invalid.
    pole_ : ndarray, shape (4,)
        Hemisphere the exemplars were aligned to (sign-robust mean of the patterns).
    calibration_ : dict
        JSON-ready record of the calibration (``k``, ``epsilon``, ``quantile``, ``leave_out``,
        the number of calibration patterns, quantiles of the leave-out distances, the share of
        extreme exemplars).
    """

    def __init__(
        self,
        *,
        k: int = DEFAULT_K,
        quantile: float = DEFAULT_QUANTILE,
        leave_out_s: float = DEFAULT_LEAVE_OUT_S,
        n_calibration: int = DEFAULT_N_CALIBRATION,
        land: float = DEFAULT_LAND,
        min_epsilon_deg: float = DEFAULT_MIN_EPSILON_DEG,
        refine: int = DEFAULT_REFINE,
        surface: bool = True,
        seed: int = 0,
    ) -> None:
        if isinstance(k, bool) or int(k) != k or k < 1:
            raise ValueError(f"Expected `k` to be a positive integer, got {k!r}.")
        if not 0.0 < quantile <= 1.0:
            raise ValueError(f"Expected `quantile` in (0, 1], got {quantile!r}.")
        if not leave_out_s >= 0.0:
            raise ValueError(f"Expected `leave_out_s` ≥ 0, got {leave_out_s!r}.")
        if int(n_calibration) != n_calibration or n_calibration < 1:
            raise ValueError(f"Expected `n_calibration` ≥ 1, got {n_calibration!r}.")
        if not 0.0 <= land <= 1.0:
            raise ValueError(f"Expected `land` in [0, 1], got {land!r}.")
        if int(refine) != refine or refine < 0:
            raise ValueError(f"Expected `refine` to be a non-negative integer, got {refine!r}.")
        self.k = int(k)
        self.quantile = float(quantile)
        self.leave_out_s = float(leave_out_s)
        self.n_calibration = int(n_calibration)
        self.land = float(land)
        if not min_epsilon_deg >= 0.0:
            raise ValueError(f"Expected `min_epsilon_deg` ≥ 0, got {min_epsilon_deg!r}.")
        self.min_epsilon_deg = float(min_epsilon_deg)
        self.refine = int(refine)
        self.surface = bool(surface)
        self.seed = int(seed)
        self.surface_epsilon_: float | None = None
        self.gate_ = math.inf
        self._index: NearestIndex | None = None
        self._shell: tuple[NearestIndex, Array] | None = None
        self._pools: tuple[NDArray[np.int32], Array] | None = None
        self._spools: tuple[NDArray[np.int32], Array] | None = None
        self._grid: tuple[Any, ...] | None = None

    # ---------------------------------------------------------------------------------- fitting

    def fit(
        self,
        patterns: ArrayLike,
        *,
        groups: ArrayLike | None = None,
        times: ArrayLike | None = None,
    ) -> LocalBoundary:
        """Store the exemplars, their interior radii, and calibrate ``ε`` by block leave-out.

        Parameters
        ----------
        patterns : array_like, shape (n, 4)
            Valid training rotations (any sign), ``n ≥ 2``.
        groups : array_like, shape (n,), optional
            Leave-out ids (e.g. the take each frame comes from). Without ``times``, every pattern of
            the same id is left out together; with ``times``, those within ``±leave_out_s``.
            Default: each pattern is its own block (unordered data), or one take when only
            ``times`` are given.
        times : array_like, shape (n,), optional
            Frame times in seconds.

        Returns
        -------
        LocalBoundary
            ``self``.
        """
        p = quat.as_unit_rows(patterns, "patterns")
        n = p.shape[0]
        if n < 2:
            raise ValueError(f"Expected at least 2 training patterns, got {n}.")
        codes, t = _leave_out_blocks(n, groups, times, self.leave_out_s)
        # Half-width of each pattern's block: leave_out_s, but a block spans at most
        # LEAVE_OUT_MAX_SHARE of its take (a short take would otherwise be left out almost whole).
        span = np.zeros(codes.max() + 1)
        np.maximum.at(span, codes, t)
        low = np.full(codes.max() + 1, np.inf)
        np.minimum.at(low, codes, t)
        self._half = np.minimum(self.leave_out_s, 0.5 * LEAVE_OUT_MAX_SHARE * (span - low)[codes])
        self.pole_ = quat.mean(p)
        self.exemplars_ = quat.align_hemisphere(p, self.pole_)
        self._index = NearestIndex(self.exemplars_)
        self._shell = None
        self._pools = None
        self._spools = None
        self._grid = None
        k = min(self.k, n - 1)
        self.radius_ = self._interior_radii(k)
        timed = times is not None
        d_cal, d_near, n_cal, block_max, cal, kept = self._leave_out_distances(codes, t, timed, k)
        raw = float(np.quantile(d_cal, self.quantile, method="higher"))
        self.epsilon_ = max(raw, math.radians(self.min_epsilon_deg))
        self.gate_ = max(float(d_cal.max()), self.epsilon_)
        self.surface_epsilon_ = None
        s_cal = np.full(d_cal.size, np.nan)
        if self.surface:
            s_cal = self._surface_leave_out(cal, kept, d_cal, codes, t, timed, block_max)
        on = np.isfinite(s_cal)
        inside = d_cal <= INSIDE_TOL
        q_surface = None
        outside = int((~inside).sum())
        if on.sum() >= max(SURFACE_MIN, SURFACE_MIN_SHARE * outside):
            # The surface test rejects as many of the patterns it decides as the hull test did,
            # so the share of valid inputs left untouched stays the calibrated one.
            q_surface = max(SURFACE_MIN_QUANTILE, float(np.mean(d_cal[on] <= self.epsilon_)))
            self.surface_epsilon_ = float(np.quantile(s_cal[on], q_surface, method="higher"))
        # A valid rotation may lie ε outside the hull, so the cover reaches ε past the farthest
        # held-out nearest-exemplar distance (scaled).
        self.cover_ = COVER_FACTOR * float(d_near.max()) + self.epsilon_
        qs = (0.5, 0.9, 0.99, 0.995, 0.999, 1.0)
        self.calibration_: dict[str, Any] = {
            "format_version": FORMAT_VERSION,
            "k": k,
            "epsilon": self.epsilon_,
            "epsilon_quantile_deg": math.degrees(raw),
            "min_epsilon_deg": self.min_epsilon_deg,
            "epsilon_deg": math.degrees(self.epsilon_),
            "quantile": self.quantile,
            "leave_out": (
                "pattern"
                if groups is None and times is None
                else ("group" if times is None else f"±{self.leave_out_s:g} s within group")
            ),
            "leave_out_s": self.leave_out_s if times is not None else None,
            "leave_out_block_max": int(block_max),
            "leave_out_max_share": LEAVE_OUT_MAX_SHARE,
            "leave_out_s_min": float(self._half.min()) if times is not None else None,
            "n_exemplars": int(n),
            "n_calibration": int(n_cal),
            "seed": self.seed,
            "leave_out_distance_deg": {
                f"q{q:g}": math.degrees(float(np.quantile(d_cal, q))) for q in qs
            },
            "extreme_fraction": float(np.mean(self.radius_ == 0.0)),
            "cover_deg": math.degrees(self.cover_),
            "cover_factor": COVER_FACTOR,
            "surface": self.surface_epsilon_ is not None,
            "surface_epsilon_deg": (
                math.degrees(self.surface_epsilon_) if self.surface_epsilon_ is not None else None
            ),
            "surface_quantile": q_surface,
            "surface_share": float(on.mean()),
            "inside_share": float(inside.mean()),
            "gate_deg": math.degrees(self.gate_),
        }
        return self

    def _interior_radii(self, k: int) -> Array:
        """Radius of the largest ball about each exemplar inside the hull of its k nearest others."""
        e = self.exemplars_
        n = e.shape[0]
        idx, _ = self._index.query(e, k=k + 1)
        idx = idx.reshape(n, k + 1)
        others = _drop_self(idx, k)
        rad = np.zeros(n)
        if k < 4:
            return rad  # a hull with < 4 points has no interior in 3-D
        P = np.empty((k, 3))
        for i in range(n):
            _tangent_rows(e[i], e, others[i], P)
            try:
                eq = ConvexHull(P).equations
            except QhullError:
                continue  # flat neighbourhood (e.g. a 1-DOF joint): no interior
            # Inside: normal·v + offset ≤ 0; the origin's distance to each facet plane is −offset.
            rad[i] = max(0.0, float((-eq[:, 3]).min()))
        return rad

    def _leave_out_distances(
        self, codes: IntArray, t: Array, timed: bool, k: int
    ) -> tuple[Array, Array, int, int]:
        e = self.exemplars_
        n = e.shape[0]
        rng = np.random.default_rng(self.seed)
        n_cal = min(n, self.n_calibration)
        cal = np.sort(rng.choice(n, size=n_cal, replace=False)) if n_cal < n else np.arange(n)
        # Size of each calibration pattern's block, to know how many neighbours to fetch.
        if timed:
            order = np.lexsort((t, codes))
            key_c, key_t = codes[order], t[order]
            lo = _sorted_bound(key_c, key_t, codes[cal], t[cal] - self._half[cal], "left")
            hi = _sorted_bound(key_c, key_t, codes[cal], t[cal] + self._half[cal], "right")
            block = hi - lo
        else:
            block = np.bincount(codes, minlength=codes.max() + 1)[codes[cal]]
        block_max = int(block.max())
        if n - block_max < 1:
            raise ValueError(
                f"Cannot calibrate: a leave-out block holds {block_max} of the {n} patterns; "
                "pass smaller blocks (`groups`/`times`) or more training data."
            )
        fetch = min(n, k + block_max)
        idx, _ = self._index.query(e[cal], k=fetch)
        idx = idx.reshape(n_cal, fetch)
        out = codes[idx] == codes[cal][:, None]
        if timed:
            out &= np.abs(t[idx] - t[cal][:, None]) <= self._half[cal][:, None]
        kept = _first_kept(idx, ~out, k)
        vec = np.empty((n_cal, 3))
        d = _hull_distances(e[cal], e, kept, vec)
        nearest = quat.angle(e[cal], e[kept[:, 0]])
        return d, nearest, n_cal, block_max, cal, kept

    def _surface_leave_out(
        self,
        cal: IntArray,
        kept: IntArray,
        d_cal: Array,
        codes: IntArray,
        t: Array,
        timed: bool,
        block_max: int,
    ) -> Array:
        """Surface-test distance of each calibration pattern outside its leave-out hull, with its
        own block left out of the boundary patch too (NaN: inside its hull, or the hull rule)."""
        out = np.full(cal.size, np.nan)
        rows = np.flatnonzero(d_cal > INSIDE_TOL)
        index, _ = self._shell_index()
        m = self._patch_size()
        if rows.size == 0 or m < 6:
            return out
        ids = self._shell_ids
        ci = cal[rows]
        fetch = min(len(index), m + block_max)
        sidx, _ = index.query(self.exemplars_[ci], k=fetch)
        sidx = sidx.reshape(ci.size, fetch)
        sid = ids[sidx]
        own = codes[sid] == codes[ci][:, None]
        if timed:
            own &= np.abs(t[sid] - t[ci][:, None]) <= self._half[ci][:, None]
        enough = (~own).sum(axis=1) >= 6
        rows, ci, sidx, own = rows[enough], ci[enough], sidx[enough], own[enough]
        if rows.size == 0:
            return out
        patch = _first_kept(sidx, ~own, m)
        out[rows] = self._surface_rows(self.exemplars_[ci], patch, kept[rows])
        return out

    # ---------------------------------------------------------------------------------- testing

    def set_epsilon(self, angle: float) -> None:
        """Set the test's tolerance to ``angle`` (radians), e.g. a floor for capture noise.

        The surface tolerance, the gate and the cover radius move by the same amount, so the
        accepted region grows (or shrinks) by ``angle − ε`` on both paths of the test.
        """
        self._check_fitted()
        delta = float(angle) - self.epsilon_
        self.epsilon_ = float(angle)
        self.cover_ += delta
        self.gate_ = max(self.gate_ + delta, self.epsilon_)
        if self.surface_epsilon_ is not None:
            self.surface_epsilon_ += delta
        cal = self.calibration_
        cal["epsilon"] = self.epsilon_
        cal["epsilon_deg"] = math.degrees(self.epsilon_)
        cal["cover_deg"] = math.degrees(self.cover_)
        cal["gate_deg"] = math.degrees(self.gate_)
        if self.surface_epsilon_ is not None:
            cal["surface_epsilon_deg"] = math.degrees(self.surface_epsilon_)

    @property
    def threshold_(self) -> float:
        """Alias of ``epsilon_`` (the tolerance the reported distance is compared with)."""
        return self.epsilon_

    def _check_fitted(self) -> NearestIndex:
        if self._index is None:
            raise ValueError("This LocalBoundary is not fitted yet; call fit(patterns) first.")
        return self._index

    def _hull(self, x: Array, knn: NDArray[np.int64] | None = None) -> tuple[Array, Array]:
        """Hull distance and minimum-norm vector of each row from its tree neighbours (written
        to ``knn`` (n, k) when given)."""
        index = self._check_fitted()
        k = min(self.k, len(index))
        idx, _ = index.query(x, k=k)
        idx = np.ascontiguousarray(idx.reshape(x.shape[0], k))
        if knn is not None:
            knn[:] = idx
        vec = np.empty((x.shape[0], 3))
        d = _hull_distances(x, self.exemplars_, idx, vec)
        return d, vec

    def _neighbour_pools(self) -> tuple[NDArray[np.int32], Array]:
        """Each exemplar's :data:`NEIGHBOUR_POOL` nearest exemplars and the angle of the last
        (built on first use, not saved): the hull path draws a query's neighbours from the pool
        of its nearest exemplar instead of a second tree query."""
        if self._pools is None:
            index = self._check_fitted()
            n = len(index)
            p = min(NEIGHBOUR_POOL, n)
            idx, ang = index.query(self.exemplars_, k=p)
            reach = np.ascontiguousarray(ang.reshape(n, p)[:, -1])
            if p == n:
                reach[:] = np.inf
            self._pools = (np.ascontiguousarray(idx.reshape(n, p), dtype=np.int32), reach)
        return self._pools

    def _nearest1(self, x: Array) -> tuple[NDArray[np.intp], Array]:
        """Nearest exemplar of each row and its rotation angle.

        A bucket grid over ``±exemplars`` (:func:`rigidmap._kernels.grid_nearest`, the one the
        paper's mode uses) answers exactly whenever the nearest is within the median interior
        radius, i.e. for most queries inside the region; the rest go to the KD-tree.
        """
        index = self._check_fitted()
        rho = float(np.median(self.radius_))
        if rho < GRID_MIN_RADIUS:
            # Sparse trajectories (real takes): few queries fall within an interior radius, so the
            # grid would miss for most of them; the tree alone is faster (measured on CMU 12_01:
            # 0.26 s against 0.31 s for 157,200 cells).
            i, ang = index.query(x, k=1)
            return np.asarray(i, dtype=np.intp).reshape(-1), np.asarray(ang).reshape(-1)
        if self._grid is None:
            from rigidmap import _kernels

            pts = np.ascontiguousarray(np.concatenate([self.exemplars_, -self.exemplars_]))
            chord = 2.0 * math.sin(min(max(rho, 1e-3), math.pi) / 4.0)
            g = int(min(32, max(1, math.ceil(4.0 / chord))))
            offsets, items = _kernels.grid_build(pts, g, 2.0 / g, chord)
            self._grid = (pts, offsets, items, g, 2.0 / g, chord)
        from rigidmap import _kernels

        pts, offsets, items, g, cell, chord = self._grid
        idx, ch = _kernels.grid_nearest(
            np.ascontiguousarray(x), pts, offsets, items, g, cell, chord
        )
        miss = np.flatnonzero(idx < 0)
        n = self.exemplars_.shape[0]
        ang = 4.0 * np.arcsin(np.clip(ch / 2.0, 0.0, 1.0))
        i = (idx % n).astype(np.intp)
        if miss.size:
            i[miss], ang[miss] = index.query(x[miss], k=1)
        return i, ang

    def _test(self, x: Array, tolerance: float | None = None) -> tuple[BoolArray, Array]:
        index = self._check_fitted()
        eps = self.epsilon_ if tolerance is None else tolerance
        i, d1 = self._nearest1(x)
        fast = d1 <= self.radius_[i] + 1e-12
        far = d1 > self.cover_
        # Within ε of an exemplar passes the hull test without solving it (the exemplar is in the
        # hull, so the hull distance is at most that angle); the surface test may still reject.
        close = ~fast & ~far & (d1 <= eps) if self.surface_epsilon_ is None else np.zeros_like(far)
        dist = np.where(far | close, d1, 0.0)
        valid = fast | close
        rest = np.flatnonzero(~fast & ~far & ~close)
        if rest.size:
            pools, reach = self._neighbour_pools()
            d = np.empty(rest.size)
            ok = np.empty(rest.size, dtype=bool)
            k = min(self.k, len(index))
            # Each row's k nearest, kept for the surface test (the same set it would look up).
            knn = np.empty((rest.size, k), dtype=np.int64)
            _pool_hull_rows(
                np.ascontiguousarray(x[rest]),
                np.ascontiguousarray(i[rest], dtype=np.int64),
                pools,
                reach,
                self.exemplars_,
                k,
                d,
                ok,
                knn,
            )
            miss = np.flatnonzero(~ok)
            if miss.size:
                sub = np.empty((miss.size, k), dtype=np.int64)
                d[miss], _ = self._hull(x[rest[miss]], sub)
                knn[miss] = sub
            dist[rest] = d
            valid[rest] = d <= eps
            if self.surface_epsilon_ is not None:
                on_s = (d > INSIDE_TOL) & (d <= self.gate_)
                near = rest[on_s]
                if near.size:
                    s = self._surface(x[near], i[near], knn[on_s])
                    on = np.isfinite(s)
                    rows = near[on]
                    # Reported on the hull distance's scale: ≤ ε exactly when s ≤ ε_s.
                    dist[rows] = np.maximum(0.0, self.epsilon_ + (s[on] - self.surface_epsilon_))
                    valid[rows] = dist[rows] <= eps
        return valid, dist

    def test(self, x: ArrayLike) -> tuple[BoolArray, Array]:
        """Validity and hull distance of each rotation.

        Parameters
        ----------
        x : array_like, shape (n, 4)
            Rotations, any sign.

        Returns
        -------
        valid : ndarray of bool, shape (n,)
        distance : ndarray, shape (n,)
            Norm of the minimum-norm point of the local tangent hull (radians, ≈ the rotation angle
            to the sampled region); 0 for rows decided on the fast path (inside an interior radius);
            the angle to the nearest exemplar for rows within ``ε`` of it when the surface test is
            off (an upper bound of the hull distance: they pass without solving the hull);
            ``ε + s − ε_s`` (clipped at 0) for rows decided by the surface test, ``s`` their signed
            distance past the fitted boundary surface. ``valid`` is ``distance ≤ ε`` throughout.
        """
        return self._test(quat.as_unit_rows(x, "x"))

    def is_valid(self, x: ArrayLike) -> BoolArray:
        """``test(x)[0]``: whether each rotation lies in the learned region, shape (n,)."""
        return self._test(quat.as_unit_rows(x, "x"))[0]

    def distance(self, x: ArrayLike) -> Array:
        """``test(x)[1]``: hull distance of each rotation (radians), shape (n,)."""
        return self._test(quat.as_unit_rows(x, "x"))[1]

    # ---------------------------------------------------------------------------------- correcting

    def _land(self, q: Array) -> BoolArray:
        """The correction's landing test: the validity test with tolerance ``land·ε`` (stricter,
        so a corrected rotation also passes :meth:`test`)."""
        return self._test(q, self.land * self.epsilon_)[0]

    def _hull_target(self, x: Array) -> Array:
        """For each row a rotation that passes the landing test: the nearest point of the local
        hull, or the nearest exemplar where that point does not pass."""
        index = self._check_fitted()
        _, vec = self._hull(x)
        h = quat.exp_map(vec, base=x)
        ok = self._land(h)
        if not ok.all():
            bad = np.flatnonzero(~ok)
            i, _ = index.query(x[bad], k=1)
            h[bad] = self.exemplars_[i]
        return h

    def _shell_index(self) -> tuple[NearestIndex, Array]:
        """Index and rotations of the boundary-shell exemplars (built on first use, not saved;
        their exemplar positions in ``_shell_ids``)."""
        if self._shell is None:
            r = self.radius_
            # Never empty: a region without extreme exemplars (a closed loop) keeps its least
            # interior ones.
            cut = max(SHELL_FRACTION * float(np.median(r)), float(r.min()))
            self._shell_ids = np.flatnonzero(r <= cut)
            pts = self.exemplars_[self._shell_ids]
            self._shell = (NearestIndex(pts), pts)
        return self._shell

    def _patch_size(self) -> int:
        """Shell exemplars per fitted boundary patch (:data:`SHELL_SHARE` of the shell, within
        [:data:`SHELL_MIN`, :data:`SHELL_NEIGHBOURS`])."""
        index, _ = self._shell_index()
        return min(SHELL_NEIGHBOURS, max(SHELL_MIN, round(SHELL_SHARE * len(index))), len(index))

    def _surface_rows(self, x: Array, patch: IntArray, near: IntArray) -> Array:
        """Signed distance of each ``x`` past the boundary surface fitted to its patch (radians).

        ``patch`` (n, m) indexes shell exemplars, ``near`` (n, k) the query's nearest exemplars.
        In the tangent space at ``x`` the patch's thin principal direction is the normal, a
        quadratic height field over the two wide directions is fitted by least squares (the fit
        of :func:`_fit_quadric`, compiled in :func:`_surface_kernel`), and the distance is the height of ``x`` above it over the gradient
        norm (first-order distance to the surface), positive on the side away from the interior
        (the mean of ``near``). NaN where the patch is not a surface with the interior on one side
        (:data:`FLAT_RATIO`, :data:`SIDE_FACTOR`): those rows keep the hull test.
        """
        n, m = patch.shape
        out = np.full(n, np.nan)
        if n == 0 or m < 6:
            return out
        _, pts = self._shell_index()
        _surface_kernel(
            np.ascontiguousarray(x),
            pts,
            np.ascontiguousarray(patch, dtype=np.int64),
            self.exemplars_,
            np.ascontiguousarray(near, dtype=np.int64),
            FLAT_RATIO,
            SIDE_FACTOR,
            out,
        )
        return out

    def _surface(
        self,
        x: Array,
        nearest: NDArray[np.intp] | None = None,
        knn: NDArray[np.int64] | None = None,
    ) -> Array:
        """:meth:`_surface_rows` with each query's nearest patch and exemplars.

        With ``nearest`` (each row's nearest exemplar) both neighbour sets are drawn from that
        exemplar's pools (:meth:`_neighbour_pools`, :meth:`_shell_pools`) where the triangle
        inequality certifies them, the rest from the KD-trees: the same sets, fewer tree queries.
        ``knn`` (n, k): the rows' k nearest exemplars when already known (nearest first).
        """
        index, pts = self._shell_index()
        m = self._patch_size()
        n = x.shape[0]
        k = min(self.k, len(self._check_fitted()))
        xc = np.ascontiguousarray(x)
        patch = np.empty((n, m), dtype=np.int64)
        near = np.empty((n, k), dtype=np.int64)
        if nearest is None:
            todo_p = todo_k = np.arange(n)
        else:
            i = np.ascontiguousarray(nearest, dtype=np.int64)
            ok = np.empty(n, dtype=bool)
            pools, reach = self._shell_pools()
            _pool_knn(xc, i, self.exemplars_, pools, reach, pts, m, patch, ok)
            todo_p = np.flatnonzero(~ok)
            if knn is None:
                pools, reach = self._neighbour_pools()
                _pool_knn(xc, i, self.exemplars_, pools, reach, self.exemplars_, k, near, ok)
                todo_k = np.flatnonzero(~ok)
            else:
                near = np.ascontiguousarray(knn, dtype=np.int64)
                todo_k = np.zeros(0, dtype=np.intp)
        if todo_p.size:
            patch[todo_p] = index.query(xc[todo_p], k=m)[0].reshape(todo_p.size, m)
        if todo_k.size:
            near[todo_k] = self._index.query(xc[todo_k], k=k)[0].reshape(todo_k.size, k)
        return self._surface_rows(xc, patch, near)

    def _shell_pools(self) -> tuple[NDArray[np.int32], Array]:
        """Each exemplar's nearest shell exemplars (a patch plus :data:`SHELL_POOL_EXTRA`) and
        the angle of the last (built on first use, not saved), for :meth:`_surface`."""
        if self._spools is None:
            index, _ = self._shell_index()
            n = self.exemplars_.shape[0]
            p = min(self._patch_size() + SHELL_POOL_EXTRA, len(index))
            idx, ang = index.query(self.exemplars_, k=p)
            reach = np.ascontiguousarray(ang.reshape(n, p)[:, -1])
            if p == len(index):
                reach[:] = np.inf
            self._spools = (np.ascontiguousarray(idx.reshape(n, p), dtype=np.int32), reach)
        return self._spools

    def _plane_target(
        self,
        x: Array,
        b: Array,
        offset: float | None = None,
        pool: tuple[Array, NDArray[np.int64], Array] | None = None,
        rows: NDArray[np.int64] | None = None,
    ) -> Array:
        """Foot of each input on the boundary surface fitted around its current correction ``b``.

        The boundary near ``b`` is estimated from the nearest boundary-shell exemplars (about a
        fifth of the shell, see :data:`SHELL_SHARE`) (small interior radius), mapped to the tangent space at ``b``:
        their centroid and principal directions. The directions with a small spread (below
        :data:`FLAT_RATIO` of the largest) are the normal(s). With one normal (the boundary of a
        3-D region is a surface) a quadratic height ``h(a, b)`` over the two tangent directions is
        fitted by least squares and its normal taken at ``b``'s own foot: a plane through a curved
        patch tilts (measured on the 90° cone: 2.7° mean normal error for the plane, 0.7° for the
        quadratic). The target is the input's foot on the tangent plane there, pushed ``ε``
        inward. A tilt error matters because the error of the foot grows with the input's
        distance (about distance × tilt). With two or three thin directions (a 1-DOF or 2-DOF
        region) the target is the input's projection onto the span of the wide directions.
        ``offset`` (surface rows only) replaces the ``-ε`` push: the target's height above the
        fitted surface, toward the input.

        With ``pool`` (see :meth:`_shell_pool`) the patch of row ``j`` is drawn from the pool's
        row ``rows[j]`` where the triangle inequality certifies it (the same patch as the tree's);
        the other rows' patches come from the tree. (A compiled version of the fit and the foot
        was measured 15 % faster on the cone, but it is not bitwise equal, and the searches amplify
        rounding up to their tolerance: it changed the halvings of 12–72 rows per 10,000, so the
        numpy form stays.)
        """
        n = b.shape[0]
        if n == 0:
            return np.empty((0, 4))
        b = np.ascontiguousarray(b)
        _, pts = self._shell_index()
        m = self._patch_size()
        idx = self._shell_patches(b, pool, rows)
        u = quat.log_map(pts[idx.reshape(n, m)], base=b[:, None, :])
        c = u.mean(axis=1)
        du = u - c[:, None, :]
        lam, vecs = np.linalg.eigh(np.einsum("nmi,nmj->nij", du, du))
        vx = quat.log_map(x, base=b) - c
        coords = np.einsum("nij,ni->nj", vecs, vx)  # components along the principal directions
        thin = lam < FLAT_RATIO * lam[:, -1:]
        foot = c + np.einsum("nij,nj->ni", vecs, np.where(thin, 0.0, coords))
        # Push the foot inward (toward the shell's centroid side, away from the input) by ε.
        out = np.einsum("nij,nj->ni", vecs, np.where(thin, coords, 0.0))
        norm = np.linalg.norm(out, axis=1, keepdims=True)
        foot -= self.epsilon_ * out / np.where(norm > 0.0, norm, 1.0)

        surf = np.flatnonzero(thin[:, 0] & ~thin[:, 1]) if m >= 6 else np.zeros(0, np.intp)
        if surf.size:
            foot[surf] = self._quadric_foot(
                du[surf], c[surf], vecs[surf], vx[surf] + c[surf], offset
            )
        return quat.exp_map(foot, base=b)

    def _shell_pool(self, b: Array) -> tuple[Array, NDArray[np.int32], Array]:
        """Shell exemplars around each ``b`` (n, 4) for :meth:`_plane_target`: ``(centres (n, 4),
        indices (n, P), radius (n,))``, every shell exemplar nearer the centre than the radius is
        in the row's pool (:data:`SHELL_PATCH_POOL` beyond one patch)."""
        index, _ = self._shell_index()
        n = b.shape[0]
        p = min(self._patch_size() + SHELL_PATCH_POOL, len(index))
        idx, ang = index.query(b, k=p)
        reach = np.ascontiguousarray(ang.reshape(n, p)[:, -1])
        if p == len(index):
            reach[:] = np.inf
        members = np.ascontiguousarray(idx.reshape(n, p), dtype=np.int32)
        return np.array(b, dtype=np.float64, order="C"), members, reach

    def _shell_patches(
        self,
        b: Array,
        pool: tuple[Array, NDArray[np.int32], Array] | None,
        rows: NDArray[np.int64] | None,
    ) -> NDArray[np.int64]:
        """The :meth:`_patch_size` shell exemplars nearest each ``b`` (n, m), nearest first: from
        ``pool`` rows ``rows`` where certified, else from the tree."""
        index, pts = self._shell_index()
        m = self._patch_size()
        n = b.shape[0]
        if pool is None:
            return np.ascontiguousarray(index.query(b, k=m)[0].reshape(n, m), dtype=np.int64)
        centre, members, reach = pool
        r = np.arange(n, dtype=np.int64) if rows is None else np.asarray(rows, dtype=np.int64)
        patch = np.empty((n, m), dtype=np.int64)
        ok = np.empty(n, dtype=bool)
        _pool_knn(b, r, centre, members, reach, pts, m, patch, ok)
        miss = np.flatnonzero(~ok)
        if miss.size:
            # Not re-centred: on sparse real data most misses miss again next round, and a
            # patch-sized query is half the cost of a pool-sized one.
            patch[miss] = index.query(b[miss], k=m)[0].reshape(miss.size, m)
        return patch

    def _quadric_foot(
        self, du: Array, c: Array, vecs: Array, vx: Array, offset: float | None = None
    ) -> Array:
        """Foot of ``vx`` (tangent vectors at b, origin = b) on the tangent plane of the quadratic
        height field fitted to the patch ``c + du`` (see :meth:`_plane_target`), moved ``offset``
        toward ``vx`` (default ``-ε``: ε inward)."""
        off = -self.epsilon_ if offset is None else float(offset)
        n0, t2, t1 = vecs[:, :, 0], vecs[:, :, 1], vecs[:, :, 2]
        beta = _fit_quadric(du, vecs)
        a0 = -np.einsum("ni,ni->n", c, t1)  # b (the origin) in the patch's coordinates
        b0 = -np.einsum("ni,ni->n", c, t2)
        h0, ga, gb = _quadric_at(beta, a0, b0)
        p0 = c + a0[:, None] * t1 + b0[:, None] * t2 + h0[:, None] * n0
        normal = n0 - ga[:, None] * t1 - gb[:, None] * t2
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        side = np.einsum("ni,ni->n", normal, vx - p0)
        normal *= np.where(side < 0.0, -1.0, 1.0)[:, None]
        return vx - (np.abs(side) - off)[:, None] * normal

    def _bisect_exact(
        self, x: Array, target: Array, halvings: int
    ) -> tuple[Array, NDArray[np.int64]]:
        """Dichotomic search on the arcs ``x → target`` with the full test (the fallback of
        :meth:`_search`)."""
        # The loop of rigidmap.correction.dichotomic (every row invalid, the response = target),
        # step for step, without its closing test of the result (not used here).
        tol = self.land * self.epsilon_
        rb = quat.align_hemisphere(target, x)
        arc = quat.angle(x, rb)
        n = x.shape[0]
        lo = np.zeros(n)
        hi = np.ones(n)
        steps = np.zeros(n, dtype=np.int64)
        for _ in range(halvings):
            active = np.flatnonzero((hi - lo) * arc > ARC_TOLERANCE)
            if active.size == 0:
                break
            mid = 0.5 * (lo[active] + hi[active])
            ok = self._test(quat.slerp(x[active], rb[active], mid), tol)[0]
            hi[active[ok]] = mid[ok]
            lo[active[~ok]] = mid[~ok]
            steps[active] += 1
        return quat.align_hemisphere(quat.slerp(x, rb, hi), x), steps

    def _pool(self, centre: Array) -> tuple[Array, NDArray[np.int64], Array]:
        """Candidate neighbours for arc searches near ``centre`` (n, 4): ``(centre, indices (n, P),
        radius (n,))`` — every exemplar nearer the centre than the radius is in the pool."""
        index = self._check_fitted()
        n = centre.shape[0]
        p = min(POOL, len(index))
        pool, pool_ang = index.query(centre, k=p)
        pool = np.ascontiguousarray(pool.reshape(n, p), dtype=np.int64)
        r = np.ascontiguousarray(pool_ang.reshape(n, p)[:, -1])
        if p == len(index):
            r[:] = np.inf  # the pool is every exemplar: always exact
        return np.ascontiguousarray(centre), pool, r

    def _search(
        self,
        x: Array,
        target: Array,
        halvings: int,
        pool: tuple[Array, NDArray[np.int64], Array] | None = None,
        *,
        fallback: bool = True,
    ) -> tuple[Array, NDArray[np.int64], BoolArray]:
        """The point nearest ``x`` on each arc ``x → target`` that passes the landing test.

        ``target`` rows pass the landing test. The search is a bracketed root search of the test's
        margin (hull distance − ``land·ε``) by regula falsi with the Illinois modification, a
        bisection that uses the distance values, not only their sign: about 6 evaluations instead
        of 20 halvings for the same interval. It starts :data:`PREPOSITION` ``·ε`` before the
        target (the boundary is expected about ``ε`` before it) and draws every neighbour set from
        one pool of exemplars (``pool``, default around the target; see :meth:`_pool`), certified
        exact by the triangle inequality, so an evaluation costs a few microseconds. Rows the pool
        cannot certify, or whose start already passes, fall back to :meth:`_bisect_exact` from
        ``x`` (rare), or with ``fallback=False`` are returned as their target and flagged.

        Returns
        -------
        quaternions (n, 4), steps (n,), found (n,) bool
        """
        n = x.shape[0]
        if n == 0:
            return x.copy(), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=bool)
        index = self._check_fitted()
        arc = quat.angle(x, target)
        t0 = np.clip(1.0 - PREPOSITION * self.epsilon_ / np.maximum(arc, 1e-300), 0.0, 1.0)
        start = quat.slerp(x, target, t0)
        centre, members, radius = self._pool(target) if pool is None else pool
        out = np.empty((n, 4))
        steps = np.zeros(n, dtype=np.int64)
        status = np.zeros(n, dtype=np.int64)
        _arc_search(
            np.ascontiguousarray(start),
            np.ascontiguousarray(target),
            centre,
            members,
            radius,
            self.exemplars_,
            self.radius_,
            self.cover_,
            min(self.k, len(index)),
            self.land * self.epsilon_,
            halvings + 2,
            SEARCH_TOLERANCE,
            out,
            steps,
            status,
        )
        redo = np.flatnonzero(status != 0)
        found = status == 0
        if redo.size and fallback:
            out[redo], steps[redo] = self._bisect_exact(x[redo], target[redo], halvings)
            found[redo] = True
        elif redo.size:
            out[redo] = target[redo]
        return quat.align_hemisphere(out, x), steps, found

    def _refine(
        self,
        x: Array,
        b: Array,
        ang: Array,
        steps: NDArray[np.int64],
        rounds: int,
        halvings: int,
        pool: tuple[Array, NDArray[np.int64], Array],
    ) -> tuple[Array, NDArray[np.int64]]:
        """Move each landing ``b`` of ``x`` to where the fitted boundary's normal points at ``x``.

        Fixed-point iteration on the boundary: ``b ← foot of x on the surface fitted around b``
        (:meth:`_plane_target`), for at most ``rounds`` rounds, a row stopping once it moves less
        than :data:`REFINE_STOP`. The iterates need no search (each foot lies ``ε`` inside the
        fitted surface, close enough to fit the next patch); the last one is then landed on the
        test's boundary by one arc search from ``x`` and kept when it passes and is not much
        farther from ``x`` than the first landing (:data:`REFINE_SLACK`).
        """
        tgt = b.copy()
        active = np.arange(x.shape[0])
        spool = self._shell_pool(b) if rounds > 0 else None
        for _ in range(rounds):
            foot = self._plane_target(x[active], tgt[active], pool=spool, rows=active)
            moved = quat.angle(tgt[active], foot)
            tgt[active] = foot
            active = active[moved > REFINE_STOP]
            if active.size == 0:
                break
        rows = np.flatnonzero(self._land(tgt))
        if rows.size == 0:
            return b, steps
        sub = (pool[0][rows], pool[1][rows], pool[2][rows])
        new, n_steps, found = self._search(x[rows], tgt[rows], halvings, sub, fallback=False)
        miss = np.flatnonzero(~found)
        if miss.size:  # a pool around their own targets, then the exact search
            again, more, _ = self._search(x[rows[miss]], tgt[rows[miss]], halvings)
            new[miss] = again
            n_steps[miss] += more
        new_ang = quat.angle(x[rows], new)
        take = new_ang <= ang[rows] * (1.0 + REFINE_SLACK) + 2.0 * self.epsilon_
        b = b.copy()
        steps = steps.copy()
        b[rows[take]] = new[take]
        steps[rows] += n_steps
        return b, steps

    def _margin_search(
        self,
        x: Array,
        target: Array,
        max_steps: int,
        d_x: Array | None = None,
        d_target: Array | None = None,
    ) -> tuple[Array, NDArray[np.int64]]:
        """The point nearest ``x`` on each arc ``x → target`` where the landing test's margin
        (reported distance − ``land·ε``) changes sign, by regula falsi with the Illinois
        modification on the full test (``x`` fails, ``target`` passes). Returns the passing end of
        each final bracket (it passes the landing test) and the evaluations spent per row.

        ``d_x``, ``d_target``: the test's reported distances of ``x`` and ``target`` when already
        known (they do not depend on the tolerance with the surface test on), else computed."""
        n = x.shape[0]
        tol = self.land * self.epsilon_
        arc = quat.angle(x, target)
        lo, hi = np.zeros(n), np.ones(n)
        f_lo = (self._test(x, tol)[1] if d_x is None else d_x) - tol
        f_hi = (self._test(target, tol)[1] if d_target is None else d_target) - tol
        f_lo = np.maximum(f_lo, 1e-15)  # x fails: a positive margin
        f_hi = np.minimum(f_hi, 0.0)
        side = np.zeros(n, dtype=np.int64)  # which end moved last (Illinois): −1 lo, +1 hi
        steps = np.zeros(n, dtype=np.int64)
        active = np.flatnonzero((hi - lo) * arc > SEARCH_TOLERANCE)
        for _ in range(max_steps):
            if active.size == 0:
                break
            a, b_ = lo[active], hi[active]
            fa, fb = f_lo[active], f_hi[active]
            t = b_ - fb * (b_ - a) / (fb - fa)
            span = b_ - a
            t = np.clip(t, a + 0.02 * span, b_ - 0.02 * span)
            q = quat.slerp(x[active], target[active], t)
            ok, dist = self._test(q, tol)
            f = dist - tol
            steps[active] += 1
            passed = ok
            # Illinois: the end kept twice in a row has its margin halved.
            keep_lo = passed & (side[active] == 1)
            keep_hi = ~passed & (side[active] == -1)
            f_lo[active[keep_lo]] *= 0.5
            f_hi[active[keep_hi]] *= 0.5
            hi[active[passed]] = t[passed]
            f_hi[active[passed]] = np.minimum(f[passed], 0.0)
            lo[active[~passed]] = t[~passed]
            f_lo[active[~passed]] = np.maximum(f[~passed], 1e-15)
            side[active] = np.where(passed, 1, -1)
            active = active[(hi[active] - lo[active]) * arc[active] > SEARCH_TOLERANCE]
        out = quat.slerp(x, target, hi)
        # hi is a passing point (or the target); re-check rows whose slerp rounding failed.
        bad = np.flatnonzero(~self._test(out, tol)[0])
        out[bad] = target[bad]
        return quat.align_hemisphere(out, x), steps

    def _surface_landing(
        self,
        x: Array,
        b: Array,
        steps: NDArray[np.int64],
        rounds: int,
        halvings: int,
        d_x: Array | None = None,
    ) -> tuple[Array, NDArray[np.int64]]:
        """Stage 3: land each correction on the boundary of the surface test.

        Stages 1–2 land on the hull test's boundary, which the surface test may still reject (or
        pass deeper inside than needed). From ``b`` the foot of ``x`` on the fitted boundary
        surface shifted to :data:`SURFACE_MARGIN` ``·ε`` inside the surface test's boundary is
        iterated as in :meth:`_refine`; the first of (that target, ``b``, the nearest exemplar)
        that passes the landing test is the end of a dichotomic search from ``x``. ``b`` is kept
        where it passes and is nearer ``x`` than that landing. ``d_x``: the test's distances of
        ``x`` when known (see :meth:`_margin_search`).
        """
        offset = self.surface_epsilon_ - SURFACE_MARGIN * self.epsilon_
        tgt = b.copy()
        active = np.arange(x.shape[0])
        spool = self._shell_pool(b) if rounds > 0 else None
        for _ in range(rounds):
            foot = self._plane_target(x[active], tgt[active], offset, pool=spool, rows=active)
            moved = quat.angle(tgt[active], foot)
            tgt[active] = foot
            active = active[moved > REFINE_STOP]
            if active.size == 0:
                break
        tol = self.land * self.epsilon_
        ok_t, d_t = self._test(tgt, tol)
        ok_b, d_b = self._test(b, tol)
        cand = np.where(ok_t[:, None], tgt, b)
        d_cand = np.where(ok_t, d_t, d_b)
        lost = np.flatnonzero(~ok_t & ~ok_b)
        if lost.size:
            i, _ = self._check_fitted().query(x[lost], k=1)
            cand[lost] = self.exemplars_[i]
            d_cand[lost] = self._test(cand[lost], tol)[1]
        land, n_steps = self._margin_search(x, cand, halvings + 2, d_x, d_cand)
        keep_b = ok_b & (quat.angle(x, b) <= quat.angle(x, land))
        out = np.where(keep_b[:, None], b, land)
        return out, steps + np.where(keep_b, 0, n_steps)

    def correct(
        self, x: ArrayLike, *, halvings: int = 20, refine: int | None = None
    ) -> CorrectionResult:
        """Leave valid rows untouched; move invalid rows onto the learned boundary.

        Two stages, both dichotomic (:func:`rigidmap.correction.dichotomic`) on the arc from the
        input to a target that passes the test: first toward the nearest point of the input's
        local hull; then ``refine`` times toward the input's foot on the boundary plane fitted
        around the current correction (see :meth:`_plane_target`), keeping a refined point only
        when its target passes and it is not much farther from the input.

        Parameters
        ----------
        x : array_like, shape (n, 4)
            Rotations, any sign.
        halvings : int
            Bisection steps per stage (default 20; a row stops early once its interval is shorter
            than :data:`rigidmap.correction.ARC_TOLERANCE`).
        refine : int, optional
            Plane-refinement rounds (default: the instance's ``refine``).

        Returns
        -------
        CorrectionResult
            Valid rows bitwise unchanged; corrected rows keep the input's sign. ``distance`` is the
            hull distance of the input (see :meth:`test`); ``halvings`` counts every stage's steps.
            ``resolved`` is True for every row (each stage's target passes the test).
        """
        xq = quat.as_unit_rows(x, "x")
        if int(halvings) != halvings or halvings < 0:
            raise ValueError(f"Expected `halvings` to be a non-negative integer, got {halvings!r}.")
        halvings = int(halvings)
        rounds = self.refine if refine is None else int(refine)
        valid, dist = self._test(xq)
        out = xq.copy()
        used = np.zeros(xq.shape[0], dtype=np.int64)
        bad = np.flatnonzero(~valid)
        if bad.size:
            xb = xq[bad]
            b = self._hull_target(xb)
            steps = np.zeros(bad.size, dtype=np.int64)
            pool = self._pool(b)
            if halvings > 0:
                b, steps, _ = self._search(xb, b, halvings, pool)
            ang = quat.angle(xb, b)
            if halvings > 0 and rounds > 0:
                b, steps = self._refine(xb, b, ang, steps, rounds, halvings, pool)
            if halvings > 0 and self.surface_epsilon_ is not None:
                # The inputs' distances are known from the test above (with the surface test on
                # they do not depend on the tolerance).
                b, steps = self._surface_landing(
                    xb, b, steps, max(rounds, 1), halvings, d_x=dist[bad]
                )
            out[bad] = b
            used[bad] = steps
        # Valid rows are the input as given, bitwise (normalising a unit quaternion can move its
        # last bit).
        out[valid] = np.asarray(x, dtype=np.float64)[valid]
        corr = np.zeros(xq.shape[0])
        corr[bad] = np.degrees(quat.angle(xq[bad], out[bad]))
        resolved = valid.copy()
        resolved[bad] = self._test(out[bad])[0]
        return CorrectionResult(
            quaternions=out,
            valid=valid,
            distance=dist,
            halvings=used,
            correction_deg=corr,
            resolved=resolved,
        )

    # ---------------------------------------------------------------------------------- saving

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Everything :meth:`from_arrays` needs, as plain numpy arrays (no objects, no pickle).

        Returns
        -------
        dict of str to ndarray
            ``exemplars (N, 4)``, ``radius (N,)``, ``pole (4,)``, ``epsilon ()``, ``cover ()``,
            ``surface (3,)`` (surface tolerance or NaN, gate, the ``surface`` switch), ``params (8,)``
            (k, quantile, leave_out_s, n_calibration, land, min_epsilon_deg, refine, seed), ``format_version ()``, and
            ``calibration``, the JSON text of :attr:`calibration_` (a 0-d unicode array).
        """
        self._check_fitted()
        return {
            "format_version": np.array(FORMAT_VERSION, dtype=np.int64),
            "exemplars": self.exemplars_,
            "radius": self.radius_,
            "pole": self.pole_,
            "epsilon": np.array(self.epsilon_),
            "cover": np.array(self.cover_),
            "surface": np.array(
                [
                    np.nan if self.surface_epsilon_ is None else self.surface_epsilon_,
                    self.gate_,
                    float(self.surface),
                ]
            ),
            "params": np.array(
                [
                    self.k,
                    self.quantile,
                    self.leave_out_s,
                    self.n_calibration,
                    self.land,
                    self.min_epsilon_deg,
                    self.refine,
                    self.seed,
                ],
                dtype=np.float64,
            ),
            "calibration": np.array(json.dumps(self.calibration_)),
        }

    @classmethod
    def from_arrays(cls, arrays: dict[str, Any] | Any) -> LocalBoundary:
        """Rebuild a fitted boundary from :meth:`to_arrays` output (or an ``NpzFile`` with its keys).

        Raises
        ------
        ValueError
            A key is missing, or the arrays were written by another format version.
        """
        need = (
            "format_version",
            "exemplars",
            "radius",
            "pole",
            "epsilon",
            "cover",
            "params",
            "calibration",
        )
        missing = [key for key in need if key not in arrays]
        if missing:
            raise ValueError(f"LocalBoundary arrays lack {missing}.")
        version = int(np.asarray(arrays["format_version"]))
        if version not in READ_VERSIONS:
            raise ValueError(
                f"LocalBoundary arrays have format version {version}; this version reads "
                f"{', '.join(map(str, READ_VERSIONS))}."
            )
        if version >= 2 and "surface" not in arrays:
            raise ValueError("LocalBoundary arrays lack ['surface'].")
        k, q, lo, ncal, land, min_eps, refine, seed = (
            float(v) for v in np.asarray(arrays["params"])
        )
        out = cls(
            k=int(k),
            quantile=q,
            leave_out_s=lo,
            n_calibration=int(ncal),
            land=land,
            min_epsilon_deg=min_eps,
            refine=int(refine),
            seed=int(seed),
        )
        out.exemplars_ = np.ascontiguousarray(arrays["exemplars"], dtype=np.float64)
        out.radius_ = np.asarray(arrays["radius"], dtype=np.float64)
        out.pole_ = np.asarray(arrays["pole"], dtype=np.float64)
        out.epsilon_ = float(np.asarray(arrays["epsilon"]))
        out.cover_ = float(np.asarray(arrays["cover"]))
        if version >= 2:
            eps_s, gate, switch = (float(v) for v in np.asarray(arrays["surface"], dtype=float))
            out.surface = bool(switch)
            out.surface_epsilon_ = None if math.isnan(eps_s) else eps_s
            out.gate_ = gate
        else:  # written before the surface test: the hull test alone
            out.surface = False
        out.calibration_ = json.loads(str(np.asarray(arrays["calibration"])))
        if out.exemplars_.ndim != 2 or out.radius_.shape != out.exemplars_.shape[:1]:
            raise ValueError(
                f"LocalBoundary arrays are inconsistent: exemplars {out.exemplars_.shape}, "
                f"radius {out.radius_.shape}."
            )
        out._index = NearestIndex(out.exemplars_)
        return out

    def __repr__(self) -> str:
        fitted = (
            f", fitted on {self.exemplars_.shape[0]} exemplars, ε={math.degrees(self.epsilon_):.3g}°"
            if self._index is not None
            else ""
        )
        return f"LocalBoundary(k={self.k}, quantile={self.quantile:g}{fitted})"


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def _fit_quadric(du: Array, vecs: Array) -> Array:
    """Least-squares quadratic height ``h = β·(1, a, b, a², ab, b²)`` of the patch points ``du``
    (n, m, 3; centred) over their two wide principal directions ``vecs[:, :, 2]`` (a) and
    ``vecs[:, :, 1]`` (b), height along ``vecs[:, :, 0]``. Returns β, shape (n, 6)."""
    n0, t2, t1 = vecs[:, :, 0], vecs[:, :, 1], vecs[:, :, 2]
    a = np.einsum("nmi,ni->nm", du, t1)
    bb = np.einsum("nmi,ni->nm", du, t2)
    h = np.einsum("nmi,ni->nm", du, n0)
    design = np.stack([np.ones_like(a), a, bb, a * a, a * bb, bb * bb], axis=2)
    gram = np.einsum("nmi,nmj->nij", design, design)
    gram += 1e-12 * np.trace(gram, axis1=1, axis2=2)[:, None, None] * np.eye(6)
    return np.linalg.solve(gram, np.einsum("nmi,nm->ni", design, h)[..., None])[..., 0]


def _quadric_at(beta: Array, a: Array, b: Array) -> tuple[Array, Array, Array]:
    """Height and its two partial derivatives of the quadratic ``beta`` at ``(a, b)``."""
    h = (
        beta[:, 0]
        + beta[:, 1] * a
        + beta[:, 2] * b
        + beta[:, 3] * a * a
        + beta[:, 4] * a * b
        + beta[:, 5] * b * b
    )
    ga = beta[:, 1] + 2.0 * beta[:, 3] * a + beta[:, 4] * b
    gb = beta[:, 2] + beta[:, 4] * a + 2.0 * beta[:, 5] * b
    return h, ga, gb


def _drop_self(idx: IntArray, k: int) -> IntArray:
    """Rows of ``k + 1`` neighbour indices (self among them) → the ``k`` others, order kept."""
    n = idx.shape[0]
    keep = idx != np.arange(n)[:, None]
    return _first_kept(idx, keep, k)


def _first_kept(idx: IntArray, keep: BoolArray, k: int) -> IntArray:
    """First ``k`` kept entries of each row; short rows repeat their last kept entry (a repeated
    point leaves a hull unchanged). Every row must keep at least one entry."""
    rank = np.cumsum(keep, axis=1) - 1
    count = rank[:, -1] + 1
    if (count < 1).any():
        raise ValueError("A leave-out row kept no neighbour.")
    out = np.empty((idx.shape[0], k), dtype=np.intp)
    rows, cols = np.nonzero(keep & (rank < k))
    out[rows, rank[rows, cols]] = idx[rows, cols]
    short = np.flatnonzero(count < k)
    for r in short:  # rare: only when a block leaves fewer than k neighbours in the fetched rows
        out[r, count[r] :] = out[r, count[r] - 1]
    return np.ascontiguousarray(out)


def _sorted_bound(
    key_c: IntArray, key_t: Array, c: IntArray, t: Array, side: str
) -> NDArray[np.int64]:
    """Position of ``(c, t)`` in rows sorted by ``(key_c, key_t)`` (vectorised two-key search)."""
    # Map (code, time) to one sortable float: code · span + (time − min), span > the time range.
    t0 = float(min(key_t.min(), t.min()))
    span = float(max(key_t.max(), t.max()) - t0) + 1.0
    key = key_c * span + (key_t - t0)
    return np.searchsorted(key, c * span + (t - t0), side=side)
