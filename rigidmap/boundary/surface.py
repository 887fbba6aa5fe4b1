"""The boundary surface: quadric patches fitted to the boundary shell, the surface test, and the
correction's landing targets on the fitted surface.

A convex hull cannot follow a boundary that curves both ways (the 90° cone's boundary is a
saddle, and the hull of a query's neighbours bulges out of the region along one direction). So a
query just outside its local hull is decided by its **signed distance past the boundary surface**
fitted to the nearest boundary-shell exemplars: in the tangent space at the query, a quadratic
height field over the patch's two wide principal directions, least squares; positive on the side
away from the interior (the mean of the query's ``k`` nearest exemplars). Where the patch is no
one-sided surface (a thin slab such as a 1-DOF joint's noisy curve, or a sparse trajectory) the
distance is NaN and the hull test decides.

The same fit gives the correction its landing targets (:func:`plane_target`): the input's foot
on the surface fitted around the current landing.

The quadric is fitted twice, compiled in the surface test (:func:`_surface_kernel`) and in numpy
for the landing targets (:func:`fit_quadric`): the compiled fit rounds differently, and the
searches amplify rounding up to their tolerance, so each keeps the form it was calibrated with
(see docs/tuning.md, section "Local boundary").
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

from rigidmap import quaternion as quat
from rigidmap.boundary.hull import tangent_rows
from rigidmap.boundary.pools import Exemplars, Pool, pooled_knn

if TYPE_CHECKING:
    from rigidmap.boundary.region import Region

__all__ = ["fit_quadric", "plane_target", "quadric_at", "signed_distances", "surface_rows"]

Array = NDArray[np.float64]

_JIT = {"cache": True, "error_model": "numpy", "nogil": True}


@nb.njit(**_JIT)
def _surface_kernel(X, S, patch, E, near, flat_ratio, side_factor, out):  # pragma: no cover
    """Signed distance of ``X[r]`` past the quadric fitted to ``S[patch[r]]`` (see
    :func:`surface_rows`), NaN where the patch is no one-sided surface."""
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
        tangent_rows(X[r], S, patch[r], P)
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
        tangent_rows(X[r], E, near[r], Q)
        inward = 0.0
        for i in range(3):
            mean = 0.0
            for j in range(k):
                mean += Q[j, i]
            inward += (mean / k - c[i]) * vecs[i, 0]
        if abs(inward) < side_factor * thickness:
            continue
        out[r] = -height if inward > 0.0 else height


def surface_rows(ex: Exemplars, x: Array, patch: ArrayLike, near: ArrayLike) -> Array:
    """Signed distance of each ``x`` (n, 4) past the boundary surface fitted to its patch.

    ``patch`` (n, m) indexes shell exemplars, ``near`` (n, k) the query's nearest exemplars. In
    the tangent space at ``x`` the patch's thin principal direction is the normal, a quadratic
    height field over the two wide directions is fitted by least squares, and the distance is the
    height of ``x`` above it over the gradient norm (first-order distance to the surface, radians),
    positive on the side away from the interior (the mean of ``near``). NaN where the patch is not
    a surface with the interior on one side (:attr:`BoundaryTuning.flat_ratio`,
    :attr:`BoundaryTuning.side_factor`).
    """
    patch = np.ascontiguousarray(patch, dtype=np.int64)
    n, m = patch.shape
    out = np.full(n, np.nan)
    if n == 0 or m < 6:
        return out
    _surface_kernel(
        np.ascontiguousarray(x),
        ex.shell().points,
        patch,
        ex.points,
        np.ascontiguousarray(near, dtype=np.int64),
        ex.tuning.flat_ratio,
        ex.tuning.side_factor,
        out,
    )
    return out


def signed_distances(
    ex: Exemplars,
    x: Array,
    k: int,
    nearest: ArrayLike | None = None,
    knn: ArrayLike | None = None,
) -> Array:
    """:func:`surface_rows` with each query's nearest patch and ``k`` nearest exemplars.

    With ``nearest`` (each row's nearest exemplar, (n,)) both neighbour sets are drawn from that
    exemplar's pools where the triangle inequality certifies them, the rest from the KD-trees: the
    same sets, fewer tree queries. ``knn`` (n, k): the rows' k nearest exemplars when already known
    (nearest first).
    """
    shell = ex.shell()
    m = ex.patch_size()
    n = x.shape[0]
    xc = np.ascontiguousarray(x)
    patch = np.empty((n, m), dtype=np.int64)
    near = np.empty((n, k), dtype=np.int64)
    if nearest is None:
        todo_p = todo_k = np.arange(n)
    else:
        patch, ok = pooled_knn(xc, nearest, ex.shell_pools(nearest), shell.points, m)
        todo_p = np.flatnonzero(~ok)
        if knn is None:
            near, ok = pooled_knn(xc, nearest, ex.neighbour_pools(k, nearest), ex.points, k)
            todo_k = np.flatnonzero(~ok)
        else:
            near = np.ascontiguousarray(knn, dtype=np.int64)
            todo_k = np.zeros(0, dtype=np.intp)
    if todo_p.size:
        patch[todo_p] = shell.index.query(xc[todo_p], k=m)[0].reshape(todo_p.size, m)
    if todo_k.size:
        near[todo_k] = ex.knn(xc[todo_k], k)
    return surface_rows(ex, xc, patch, near)


# ------------------------------------------------------------------------------ landing targets


def fit_quadric(du: Array, vecs: Array) -> Array:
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


def quadric_at(beta: Array, a: Array, b: Array) -> tuple[Array, Array, Array]:
    """Height and its two partial derivatives of the quadratic ``beta`` (n, 6) at ``(a, b)``."""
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


def _quadric_foot(du: Array, c: Array, vecs: Array, vx: Array, offset: float) -> Array:
    """Foot of ``vx`` (tangent vectors at b, origin = b) on the tangent plane of the quadratic
    height field fitted to the patch ``c + du`` (see :func:`plane_target`), moved ``offset``
    toward ``vx``."""
    n0, t2, t1 = vecs[:, :, 0], vecs[:, :, 1], vecs[:, :, 2]
    beta = fit_quadric(du, vecs)
    a0 = -np.einsum("ni,ni->n", c, t1)  # b (the origin) in the patch's coordinates
    b0 = -np.einsum("ni,ni->n", c, t2)
    h0, ga, gb = quadric_at(beta, a0, b0)
    p0 = c + a0[:, None] * t1 + b0[:, None] * t2 + h0[:, None] * n0
    normal = n0 - ga[:, None] * t1 - gb[:, None] * t2
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    side = np.einsum("ni,ni->n", normal, vx - p0)
    normal *= np.where(side < 0.0, -1.0, 1.0)[:, None]
    return vx - (np.abs(side) - offset)[:, None] * normal


def plane_target(
    region: Region,
    x: Array,
    b: Array,
    offset: float | None = None,
    pool: Pool | None = None,
    rows: ArrayLike | None = None,
) -> Array:
    """Foot of each input ``x`` (n, 4) on the boundary surface fitted around its landing ``b``.

    The boundary near ``b`` is estimated from the nearest boundary-shell exemplars mapped to the
    tangent space at ``b``: their centroid and principal directions. The directions with a small
    spread (below :attr:`BoundaryTuning.flat_ratio` of the largest) are the normal(s). With one
    normal (the boundary of a 3-D region is a surface) a quadratic height over the two tangent
    directions is fitted by least squares and its normal taken at ``b``'s own foot (a plane
    through a curved patch tilts, and the foot's error grows with the input's distance times that
    tilt). The target is the input's foot on the tangent plane there, pushed ``ε`` inward, or
    ``offset`` above the fitted surface toward the input when given. With two or three thin
    directions (a 1-DOF or 2-DOF region) the target is the input's projection onto the span of the
    wide directions.

    With ``pool`` (see :meth:`Exemplars.shell_pool`) the patch of row ``j`` is drawn from the
    pool's row ``rows[j]`` where the triangle inequality certifies it (the same patch as the
    tree's); the other rows' patches come from the tree.

    Returns
    -------
    ndarray, shape (n, 4)
    """
    n = b.shape[0]
    if n == 0:
        return np.empty((0, 4))
    ex = region.exemplars
    b = np.ascontiguousarray(b)
    pts = ex.shell().points
    m = ex.patch_size()
    idx = ex.shell_patches(b, pool, rows)
    u = quat.log_map(pts[idx.reshape(n, m)], base=b[:, None, :])
    c = u.mean(axis=1)
    du = u - c[:, None, :]
    lam, vecs = np.linalg.eigh(np.einsum("nmi,nmj->nij", du, du))
    vx = quat.log_map(x, base=b) - c
    coords = np.einsum("nij,ni->nj", vecs, vx)  # components along the principal directions
    thin = lam < ex.tuning.flat_ratio * lam[:, -1:]
    foot = c + np.einsum("nij,nj->ni", vecs, np.where(thin, 0.0, coords))
    # Push the foot inward (toward the shell's centroid side, away from the input) by ε.
    out = np.einsum("nij,nj->ni", vecs, np.where(thin, coords, 0.0))
    norm = np.linalg.norm(out, axis=1, keepdims=True)
    foot -= region.epsilon * out / np.where(norm > 0.0, norm, 1.0)

    surf = np.flatnonzero(thin[:, 0] & ~thin[:, 1]) if m >= 6 else np.zeros(0, np.intp)
    if surf.size:
        off = -region.epsilon if offset is None else float(offset)
        foot[surf] = _quadric_foot(du[surf], c[surf], vecs[surf], vx[surf] + c[surf], off)
    return quat.exp_map(foot, base=b)
