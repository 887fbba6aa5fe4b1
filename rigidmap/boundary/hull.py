"""Wolfe's minimum-norm point of a convex hull, and the tangent hulls of the local boundary.

A query's hull distance is the norm of the minimum-norm point of the convex hull of its nearest
exemplars mapped to the tangent space at the query (``log(x⁻¹·e)``, rotation vectors in
radians): a small quadratic programme (``min ‖Σλ_j v_j‖``, ``λ ≥ 0``, ``Σλ = 1``) solved exactly by
Wolfe's algorithm in compiled kernels.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["hull_distances", "min_norm_point", "tangent_rows", "wolfe", "wolfe_into"]

Array = NDArray[np.float64]

_JIT = {"cache": True, "error_model": "numpy", "nogil": True}


@nb.njit(**_JIT)
def _affine_minimiser(P, S, m, mu, G):  # pragma: no cover - compiled
    """Weights ``mu[:m]`` (sum 1) of the minimum-norm point of the affine hull of ``P[S[:m]]``;
    ``G`` (4, 5) is work space.

    Returns False when the points are (numerically) affinely dependent.
    """
    if m == 1:
        mu[0] = 1.0
        return True
    d = m - 1
    s0 = S[0]
    p00, p01, p02 = P[s0, 0], P[s0, 1], P[s0, 2]
    for a in range(d):
        sa = S[a + 1]
        qa0, qa1, qa2 = P[sa, 0] - p00, P[sa, 1] - p01, P[sa, 2] - p02
        for b in range(d):
            sb = S[b + 1]
            qb0, qb1, qb2 = P[sb, 0] - p00, P[sb, 1] - p01, P[sb, 2] - p02
            G[a, b] = qa0 * qb0 + qa1 * qb1 + qa2 * qb2
        G[a, d] = -(qa0 * p00 + qa1 * p01 + qa2 * p02)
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
def _minor_cycles(P, S, lam, mu, m, G):  # pragma: no cover - compiled
    """Wolfe's minor cycles on the corral ``S[:m]`` with weights ``lam[:m]``: while the affine
    minimiser leaves the simplex, step to its boundary and drop the points whose weight vanished.
    Returns the new corral size and whether the corral became affinely dependent (the optimum is
    reached up to rounding; the newest point was dropped)."""
    for _minor in range(8):
        if not _affine_minimiser(P, S, m, mu, G):
            # The new point is affinely dependent on the corral: the optimum is reached up to
            # rounding. Drop it and stop.
            return m - 1, True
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
    return m, False


@nb.njit(**_JIT)
def wolfe_into(P, K, out, S, lam, mu, G):  # pragma: no cover - compiled
    """:func:`wolfe` on the first ``K`` rows of ``P`` with work space ``S`` (5,) int64, ``lam``,
    ``mu`` (5,) and ``G`` (4, 5): the same arithmetic, nothing allocated (for the hot loops)."""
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
    for i in range(5):
        lam[i] = 0.0
        mu[i] = 0.0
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
        m, stalled = _minor_cycles(P, S, lam, mu, m, G)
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
def wolfe(P, out):  # pragma: no cover - compiled
    """Minimum-norm point of the convex hull of the rows of ``P`` (K, 3), written to ``out`` (3,).

    Wolfe (1976): keep a corral ``S`` (affinely independent, at most 4 points in 3-D) whose affine
    minimiser lies in its relative interior; add the point most violating the optimality condition
    ``x·p ≥ x·x``; when the affine minimiser leaves the simplex, step to its boundary and drop the
    points whose weight vanished. Finite and exact up to rounding; iteration caps guard against
    cycling on degenerate input (then the current point, already within rounding of the optimum
    in practice, is returned). Returns the squared norm.
    """
    return wolfe_into(
        P, P.shape[0], out, np.empty(5, np.int64), np.zeros(5), np.zeros(5), np.empty((4, 5))
    )


@nb.njit(**_JIT)
def tangent_rows(x, E, idx, P):  # pragma: no cover - compiled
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
def hull_distances(X, E, idx, vec):  # pragma: no cover - compiled
    """Norm of the minimum-norm point of the tangent hull of ``E[idx[r]]`` at ``X[r]``, per row."""
    n, k = idx.shape
    P = np.empty((k, 3))
    out3 = np.empty(3)
    dist = np.empty(n)
    S, lam, mu, G = np.empty(5, np.int64), np.zeros(5), np.zeros(5), np.empty((4, 5))
    for r in range(n):
        tangent_rows(X[r], E, idx[r], P)
        dist[r] = math.sqrt(wolfe_into(P, k, out3, S, lam, mu, G))
        vec[r, 0] = out3[0]
        vec[r, 1] = out3[1]
        vec[r, 2] = out3[2]
    return dist


@nb.njit(**_JIT)
def _wolfe_rows(P, vec):  # pragma: no cover - compiled
    n, k = P.shape[0], P.shape[1]
    out3 = np.empty(3)
    dist = np.empty(n)
    S, lam, mu, G = np.empty(5, np.int64), np.zeros(5), np.zeros(5), np.empty((4, 5))
    for r in range(n):
        dist[r] = math.sqrt(wolfe_into(P[r], k, out3, S, lam, mu, G))
        vec[r, 0] = out3[0]
        vec[r, 1] = out3[1]
        vec[r, 2] = out3[2]
    return dist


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
