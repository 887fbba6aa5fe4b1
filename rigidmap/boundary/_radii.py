"""Compiled interior radii: the largest ball about the origin inside the hull of a few 3-D points.

An exemplar's interior radius is the distance from the origin (the exemplar, in its own tangent
space) to the nearest facet plane of the convex hull of its neighbours' tangent vectors, 0 when
the origin is not inside. :func:`interior_radius` builds that hull by beneath-beyond insertion
(a face is seen from a point when the point lies more than a rounding tolerance above its plane),
which for the ≈ 32 points of a local hull is a few microseconds against tens for a Qhull call
through scipy. A neighbourhood that is flat (no four points span a volume above the tolerance:
a 1-DOF joint) has no interior, as Qhull's refusal to build it meant before.

The result agrees with ``max(0, min(−ConvexHull(P).equations[:, 3]))`` to rounding (the facet
planes are computed from the same vertices; tests compare both on random, thin, flat and
limb-sampled neighbourhoods, and on every joint of cmu_01_01 they agree to 2e-16 rad). A hull
the insertion cannot close consistently is reported as NaN so that the caller can fall back to
Qhull for that exemplar: that is the case when a point of the finished hull lies above one of
its faces by more than a rounding tolerance (a point inserted just past a face, near its edge,
makes a sliver face whose normal is unreliable).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from rigidmap.boundary.hull import tangent_rows

__all__ = ["interior_radii_rows", "interior_radius"]

_JIT = {"cache": True, "error_model": "numpy", "nogil": True}

#: Relative tolerance (of the neighbourhood's size) of a point above a face plane to see it.
_SEE = 1e-12
#: Relative thickness below which a neighbourhood is flat.
_FLAT = 1e-10
#: Relative height above a face of the finished hull at which a point shows the hull is wrong.
_CHECK = 1e-11


@nb.njit(**_JIT)
def _plane(P, a, b, c, out):  # pragma: no cover - compiled
    """Unit normal of the face ``(a, b, c)`` (counter-clockwise seen from outside) in ``out[:3]``,
    its offset ``n·P[a]`` in ``out[3]``; False for a degenerate face."""
    u0 = P[b, 0] - P[a, 0]
    u1 = P[b, 1] - P[a, 1]
    u2 = P[b, 2] - P[a, 2]
    v0 = P[c, 0] - P[a, 0]
    v1 = P[c, 1] - P[a, 1]
    v2 = P[c, 2] - P[a, 2]
    n0 = u1 * v2 - u2 * v1
    n1 = u2 * v0 - u0 * v2
    n2 = u0 * v1 - u1 * v0
    norm = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    if not norm > 0.0:
        return False
    n0 /= norm
    n1 /= norm
    n2 /= norm
    out[0] = n0
    out[1] = n1
    out[2] = n2
    out[3] = n0 * P[a, 0] + n1 * P[a, 1] + n2 * P[a, 2]
    return True


@nb.njit(**_JIT)
def _height(P, i, f, planes):  # pragma: no cover - compiled
    return planes[f, 0] * P[i, 0] + planes[f, 1] * P[i, 1] + planes[f, 2] * P[i, 2] - planes[f, 3]


@nb.njit(**_JIT)
def _add_face(P, a, b, c, faces, planes, alive, edge, nf):  # pragma: no cover - compiled
    """Append face ``(a, b, c)``; returns the new face count, or −1 (degenerate or no room)."""
    if nf >= faces.shape[0] or not _plane(P, a, b, c, planes[nf]):
        return -1
    faces[nf, 0] = a
    faces[nf, 1] = b
    faces[nf, 2] = c
    alive[nf] = True
    edge[a, b] = nf
    edge[b, c] = nf
    edge[c, a] = nf
    return nf + 1


@nb.njit(**_JIT)
def _farthest_from_line(P, i0, i1):  # pragma: no cover - compiled
    d0 = P[i1, 0] - P[i0, 0]
    d1 = P[i1, 1] - P[i0, 1]
    d2 = P[i1, 2] - P[i0, 2]
    dn = d0 * d0 + d1 * d1 + d2 * d2
    best = -1.0
    arg = -1
    for j in range(P.shape[0]):
        w0 = P[j, 0] - P[i0, 0]
        w1 = P[j, 1] - P[i0, 1]
        w2 = P[j, 2] - P[i0, 2]
        c0 = w1 * d2 - w2 * d1
        c1 = w2 * d0 - w0 * d2
        c2 = w0 * d1 - w1 * d0
        s = (c0 * c0 + c1 * c1 + c2 * c2) / dn
        if s > best:
            best = s
            arg = j
    return arg, math.sqrt(best)


@nb.njit(**_JIT)
def interior_radius(P, faces, planes, alive, edge, seen):  # pragma: no cover - compiled
    """Distance from the origin to the boundary of the convex hull of the rows of ``P`` (k, 3),
    0 when the origin is outside or the points are flat, NaN when the hull could not be closed.

    ``faces`` (F, 3) int, ``planes`` (F, 4), ``alive`` (F,) bool, ``edge`` (k, k) int and
    ``seen`` (F,) bool are scratch arrays (F = 4 + k·k is always enough: each insertion
    adds one face per horizon edge, at most k).
    """
    k = P.shape[0]
    if k < 4:
        return 0.0
    scale = 0.0
    for j in range(k):
        s = abs(P[j, 0]) + abs(P[j, 1]) + abs(P[j, 2])
        scale = s if s > scale else scale
    if not scale > 0.0:
        return 0.0
    see = _SEE * scale
    # Initial tetrahedron from extreme points: the farthest pair, then line, then plane.
    i0 = 0
    for j in range(k):
        if P[j, 0] < P[i0, 0]:
            i0 = j
    i1 = i0
    best = -1.0
    for j in range(k):
        d = (P[j, 0] - P[i0, 0]) ** 2 + (P[j, 1] - P[i0, 1]) ** 2 + (P[j, 2] - P[i0, 2]) ** 2
        if d > best:
            best = d
            i1 = j
    if math.sqrt(best) <= _FLAT * scale:
        return 0.0
    i2, dl = _farthest_from_line(P, i0, i1)
    if dl <= _FLAT * scale:
        return 0.0
    tmp = np.empty(4)
    _plane(P, i0, i1, i2, tmp)
    i3 = -1
    best = -1.0
    for j in range(k):
        h = abs(tmp[0] * P[j, 0] + tmp[1] * P[j, 1] + tmp[2] * P[j, 2] - tmp[3])
        if h > best:
            best = h
            i3 = j
    if best <= _FLAT * scale:
        return 0.0  # flat neighbourhood: no interior
    if tmp[0] * P[i3, 0] + tmp[1] * P[i3, 1] + tmp[2] * P[i3, 2] - tmp[3] > 0.0:
        i1, i2 = i2, i1  # orient (i0, i1, i2) so that i3 lies below it
    nf = 0
    nf = _add_face(P, i0, i1, i2, faces, planes, alive, edge, nf)
    if nf < 0:
        return np.nan
    nf = _add_face(P, i0, i3, i1, faces, planes, alive, edge, nf)
    if nf < 0:
        return np.nan
    nf = _add_face(P, i1, i3, i2, faces, planes, alive, edge, nf)
    if nf < 0:
        return np.nan
    nf = _add_face(P, i2, i3, i0, faces, planes, alive, edge, nf)
    if nf < 0:
        return np.nan
    for j in range(k):
        if j == i0 or j == i1 or j == i2 or j == i3:
            continue
        any_seen = False
        for f in range(nf):
            seen[f] = alive[f] and _height(P, j, f, planes) > see
            any_seen = any_seen or seen[f]
        if not any_seen:
            continue  # inside (or within rounding of) the hull so far
        # Horizon: edges of seen faces whose twin face is not seen; cone them to point j.
        n_old = nf
        for f in range(n_old):
            if not seen[f]:
                continue
            for e in range(3):
                a = faces[f, e]
                b = faces[f, (e + 1) % 3]
                g = edge[b, a]
                if g < 0 or not alive[g]:
                    return np.nan  # not a closed surface: give up on this hull
                if not seen[g]:
                    nf = _add_face(P, a, b, j, faces, planes, alive, edge, nf)
                    if nf < 0:
                        return np.nan
                    seen[nf - 1] = False
        for f in range(n_old):
            if seen[f]:
                alive[f] = False
    # A point just past a face near an edge makes a sliver face whose normal is unreliable:
    # every point must lie below every face, else the hull is left to Qhull.
    check = _CHECK * scale
    r = np.inf
    for f in range(nf):
        if not alive[f]:
            continue
        for j in range(k):
            if _height(P, j, f, planes) > check:
                return np.nan
        # The origin's signed height above the face plane is −offset.
        if planes[f, 3] < r:
            r = planes[f, 3]
    return r if r > 0.0 else 0.0


@nb.njit(**_JIT)
def interior_radii_rows(points, others):  # pragma: no cover - compiled
    """Interior radius of each exemplar ``points[i]`` in the tangent hull of ``points[others[i]]``
    (radians; 0: extreme or flat; NaN: a hull to compute another way), shape (N,)."""
    n, k = others.shape
    rad = np.zeros(n)
    if k < 4:
        return rad
    n_faces = 4 + k * k
    faces = np.empty((n_faces, 3), dtype=np.int64)
    planes = np.empty((n_faces, 4))
    alive = np.zeros(n_faces, dtype=np.bool_)
    seen = np.zeros(n_faces, dtype=np.bool_)
    edge = np.full((k, k), -1, dtype=np.int64)
    P = np.empty((k, 3))
    for i in range(n):
        tangent_rows(points[i], points, others[i], P)
        alive[:] = False
        edge[:, :] = -1
        rad[i] = interior_radius(P, faces, planes, alive, edge, seen)
    return rad
