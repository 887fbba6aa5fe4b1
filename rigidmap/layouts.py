"""Node layouts: fixed positions of map nodes on the unit-quaternion hypersphere S³.

Every layout is an array of shape ``(N, 4)`` of unit quaternions, scalar first ``(w, x, y, z)``,
float64. Use :func:`get` to build one by name::

    positions = layouts.get("superfib", 2000, hemisphere=True)

Layouts
-------
``600cell``
    The 120 vertices of the 600-cell, i.e. the binary icosahedral group: the 8 permutations of
    ``(±1, 0, 0, 0)``, the 16 points ``(±½, ±½, ±½, ±½)`` and the 96 even permutations of
    ``½(±φ, ±1, ±1/φ, 0)``. Nearest neighbours are 36° apart on S³ (a 72° rotation).
``120cell``
    The 600 vertices of the 120-cell, built as the dual of the 600-cell above: the normalised centres of
    its 600 tetrahedral cells. Each vertex has 4 nearest neighbours at ``acos((1 + 3√5)/8) ≈ 15.52°``
    on S³.
``union720``
    Both of the above together (120 + 600 = 720 points), as the paper combines them. Because the
    120-cell is built as the 600-cell's dual, every 600-cell vertex sits at the centre of a dodecahedral
    cell of the 120-cell, so the union fills the holes of either alone. It is not uniform.
``rectified600``
    The 720 normalised edge midpoints of the 600-cell (the rectified 600-cell): uniform, 10 nearest
    neighbours each, ``acos((2 + 3φ)/(4 + 2φ)) ≈ 18.70°`` apart on S³.
``osphere``
    ``n`` normalised 4-D Gaussian samples (uniform on S³), seeded — the paper's choice for arbitrary N.
``superfib``
    Alexa's super-Fibonacci spiral (CVPR 2022), deterministic, any ``n``: sample ``i`` has
    ``s = i + ½``, ``r = √(s/n)``, ``R = √(1 − s/n)``, ``α = 2πs/√2``, ``β = 2πs/ψ`` with ψ the real root
    of ``ψ⁴ = ψ + 4`` (1.533751168755204288118041…), and is ``(r sin α, r cos α, R sin β, R cos β)``.
``hopf``
    Yershova et al.'s Hopf-fibration grid (IJRR 2010) at resolution ``r``: HEALPix pixel centres on S²
    (``12·4^r``, computed here from Górski et al.'s closed form, no healpy needed) times a regular
    grid on the S¹ fibre (``6·2^r`` angles ψ = (k + ½)·2π/(6·2^r)), mapped by the Hopf coordinates
    ``(cos(θ/2)cos(ψ/2), cos(θ/2)sin(ψ/2), sin(θ/2)cos(φ+ψ/2), sin(θ/2)sin(φ+ψ/2))``. That grid is
    ``72·8^r`` points, one per rotation; only the grid at a single resolution is built, not the
    paper's incremental ordering of points across resolutions.

Whole sphere and hemisphere
---------------------------
On the whole sphere the polytopes and ``hopf`` are antipodally closed (``p`` and ``−p`` both appear;
``hopf`` is then the grid and its antipodes, ``144·8^r`` points, i.e. ψ over [0, 4π)). With
``hemisphere=True`` only points with ``dot(p, pole) ≥ 0`` are kept: an antipodally closed layout keeps
exactly one point of every pair, so half of it (60, 300, 360, 360, ``72·8^r``); on the equator
``dot = 0`` (within 1e-9) the tie is broken by keeping the point whose first non-zero component among
``x, y, z`` (in the identity-pole frame) is positive. ``osphere`` and ``superfib`` are generated with
``2n`` points on the whole sphere and the ones in the hemisphere kept, about ``n`` (``superfib``:
within a few of ``n``; ``osphere``: Binomial(2n, ½), mean ``n``, standard deviation ``√(n/2)``), at the
density of a ``2n``-point layout. The cut leaves a seam on the equator (points either side were not
placed with regard to each other's antipodes), so rotations near 180° from the pole are covered less
evenly than by the whole-sphere layout; the hemisphere's interior, where aligned data falls, is covered
as densely as by ``2n`` points.

A ``pole`` other than the identity is applied by left-multiplying the identity-pole layout by the pole
quaternion, ``p ↦ pole·p``, an isometry of S³ that maps the identity onto the pole and keeps every
distance, so every layout can be centred anywhere.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rigidmap import quaternion

__all__ = [
    "NAMES",
    "cell120",
    "cell600",
    "count",
    "covering_radius",
    "get",
    "healpix_centres",
    "hemisphere_mask",
    "hopf",
    "hopf_resolution",
    "nearest_neighbour_angles",
    "osphere",
    "rectified600",
    "superfib",
    "union720",
]

Array = NDArray[np.float64]

#: Names accepted by :func:`get`.
NAMES: tuple[str, ...] = (
    "600cell",
    "120cell",
    "union720",
    "rectified600",
    "osphere",
    "superfib",
    "hopf",
)

PHI = (1.0 + math.sqrt(5.0)) / 2.0
#: Alexa's second super-Fibonacci constant: the real root of ψ⁴ = ψ + 4 (CVPR 2022, Algorithm 1).
SUPERFIB_PSI = 1.533751168755204288118041
#: First super-Fibonacci constant, √2.
SUPERFIB_PHI = math.sqrt(2.0)

#: |dot| below this counts as "on the equator" when splitting a layout into hemispheres.
EQUATOR_TOL = 1e-9

_FIXED_SIZE = {"600cell": 120, "120cell": 600, "union720": 720, "rectified600": 720}


# --------------------------------------------------------------------------- polytopes


def _even_permutations(n: int) -> list[tuple[int, ...]]:
    out = []
    for perm in itertools.permutations(range(n)):
        inversions = sum(perm[i] > perm[j] for i in range(n) for j in range(i + 1, n))
        if inversions % 2 == 0:
            out.append(perm)
    return out


@functools.lru_cache(maxsize=1)
def _cell600() -> Array:
    axes = np.vstack([np.eye(4), -np.eye(4)])
    halves = 0.5 * np.array(list(itertools.product((1.0, -1.0), repeat=4)))
    base = 0.5 * np.array([PHI, 1.0, 1.0 / PHI, 0.0])
    signs = np.array(list(itertools.product((1.0, -1.0), repeat=3)))
    signed = np.hstack([base[:3] * signs, np.zeros((8, 1))])  # (8, 4), the 0 carries no sign
    snub = []
    for perm in _even_permutations(4):
        v = np.empty_like(signed)
        v[:, list(perm)] = signed  # component k of the base goes to position perm[k]
        snub.append(v)
    pts = np.vstack([axes, halves, *snub])
    pts.setflags(write=False)
    return pts


def _adjacency(points: Array, cos_edge: float) -> NDArray[np.bool_]:
    gram = points @ points.T
    return np.abs(gram - cos_edge) < 1e-9


@functools.lru_cache(maxsize=1)
def _cell120() -> Array:
    v = _cell600()
    adj = _adjacency(v, PHI / 2.0)  # 600-cell edges: cos 36° = φ/2
    i, j, k = np.nonzero(
        adj[:, :, None] & adj[:, None, :] & adj[None, :, :]  # i~j, i~k, j~k
    )
    keep = (i < j) & (j < k)
    tri = np.stack([i[keep], j[keep], k[keep]], axis=1)  # the 1200 triangular faces
    common = adj[tri[:, 0]] & adj[tri[:, 1]] & adj[tri[:, 2]]  # (1200, 120)
    t_idx, l_idx = np.nonzero(common)
    keep = l_idx > tri[t_idx, 2]
    cells = np.hstack([tri[t_idx[keep]], l_idx[keep, None]])  # the 600 tetrahedral cells
    centres = v[cells].sum(axis=1)
    pts = centres / np.linalg.norm(centres, axis=1, keepdims=True)
    pts.setflags(write=False)
    return pts


@functools.lru_cache(maxsize=1)
def _rectified600() -> Array:
    v = _cell600()
    adj = _adjacency(v, PHI / 2.0)
    i, j = np.nonzero(np.triu(adj, k=1))
    mid = v[i] + v[j]
    pts = mid / np.linalg.norm(mid, axis=1, keepdims=True)
    pts.setflags(write=False)
    return pts


def cell600() -> Array:
    """The 120 vertices of the 600-cell (the binary icosahedral group).

    Returns
    -------
    ndarray, shape (120, 4)
        Unit quaternions, scalar first. The set is closed under the Hamilton product and under
        negation; nearest neighbours are 36° apart on S³ (rotation angle 72°), 12 per vertex.
    """
    return np.array(_cell600())


def cell120() -> Array:
    """The 600 vertices of the 120-cell, as the dual of :func:`cell600`.

    Each vertex is the normalised centre of one of the 600-cell's 600 tetrahedral cells (four
    mutually adjacent vertices). Each has exactly 4 nearest neighbours (the cells sharing a face),
    at ``acos((1 + 3√5)/8) ≈ 15.522°`` on S³.

    Returns
    -------
    ndarray, shape (600, 4)
    """
    return np.array(_cell120())


def union720() -> Array:
    """The 600-cell and its dual 120-cell together: rows 0–119 from :func:`cell600`, then :func:`cell120`.

    Returns
    -------
    ndarray, shape (720, 4)
    """
    return np.vstack([_cell600(), _cell120()])


def rectified600() -> Array:
    """The 720 normalised edge midpoints of the 600-cell (vertices of the rectified 600-cell).

    Vertex-transitive, so uniform: every point has 10 nearest neighbours at
    ``acos((2 + 3φ)/(4 + 2φ)) ≈ 18.70°`` on S³.

    Returns
    -------
    ndarray, shape (720, 4)
    """
    return np.array(_rectified600())


# --------------------------------------------------------------------------- point sets of any size


def osphere(n: int, *, seed: int | np.random.Generator | None = 0) -> Array:
    """``n`` normalised 4-D Gaussian samples: independent uniform points on S³ (the paper's method).

    Parameters
    ----------
    n : int
        Number of points, ≥ 1.
    seed : int or numpy.random.Generator, optional
        The same seed gives the same points.

    Returns
    -------
    ndarray, shape (n, 4)
    """
    return quaternion.random(_check_n(n, "osphere"), seed=seed)


def superfib(n: int) -> Array:
    """Alexa's super-Fibonacci spiral: ``n`` deterministic, low-discrepancy points on S³.

    Sample ``i`` (``s = i + ½``) is ``(r sin α, r cos α, R sin β, R cos β)`` with ``r = √(s/n)``,
    ``R = √(1 − s/n)``, ``α = 2πs/√2``, ``β = 2πs/ψ`` and ψ = 1.533751168755204288118041 (the real root
    of ψ⁴ = ψ + 4), as in Algorithm 1 of Alexa, *Super-Fibonacci Spirals*, CVPR 2022.

    Parameters
    ----------
    n : int
        Number of points, ≥ 1.

    Returns
    -------
    ndarray, shape (n, 4)
    """
    n = _check_n(n, "superfib")
    s = np.arange(n, dtype=np.float64) + 0.5
    t = s / n
    r = np.sqrt(t)
    big_r = np.sqrt(1.0 - t)
    # Reduce the angles modulo one turn before scaling by 2π so large n keeps full precision.
    alpha = 2.0 * np.pi * np.mod(s / SUPERFIB_PHI, 1.0)
    beta = 2.0 * np.pi * np.mod(s / SUPERFIB_PSI, 1.0)
    return np.stack(
        [r * np.sin(alpha), r * np.cos(alpha), big_r * np.sin(beta), big_r * np.cos(beta)], axis=1
    )


def healpix_centres(nside: int) -> tuple[Array, Array]:
    """Centres of the ``12·nside²`` HEALPix pixels on S², in ring order.

    Implements the closed form of Górski et al. (ApJ 622, 2005, eqs. 4–9): ring ``i = 1 … 4·nside−1``;
    the polar caps (``i < nside``) have ``4i`` pixels at ``z = 1 − i²/(3·nside²)`` and
    ``φ = (π/2i)(j − ½)``; the equatorial belt has ``4·nside`` pixels at ``z = 4/3 − 2i/(3·nside)`` and
    ``φ = (π/2·nside)(j − s/2)`` with ``s = (i − nside + 1) mod 2``; the south cap mirrors the north.

    Parameters
    ----------
    nside : int
        HEALPix resolution parameter, ≥ 1 (a power of two for the Hopf grid).

    Returns
    -------
    theta : ndarray, shape (12·nside²,)
        Colatitude in radians, ``[0, π]``.
    phi : ndarray, shape (12·nside²,)
        Longitude in radians, ``[0, 2π)``.
    """
    if isinstance(nside, bool) or not isinstance(nside, int | np.integer) or nside < 1:
        raise ValueError(f"Expected `nside` to be a positive integer, got {nside!r}.")
    nside = int(nside)
    # North cap rings.
    ring = np.repeat(np.arange(1, nside), 4 * np.arange(1, nside))
    start = 2 * ring * (ring - 1)  # pixels before ring i in the cap
    j = np.arange(ring.size) - start + 1
    z_cap = 1.0 - ring**2 / (3.0 * nside**2)
    phi_cap = np.pi / (2.0 * ring) * (j - 0.5)
    # Equatorial belt rings i = nside … 3·nside.
    belt_ring = np.repeat(np.arange(nside, 3 * nside + 1), 4 * nside)
    jb = np.tile(np.arange(1, 4 * nside + 1), 2 * nside + 1)
    shift = (belt_ring - nside + 1) % 2
    z_belt = 4.0 / 3.0 - 2.0 * belt_ring / (3.0 * nside)
    phi_belt = np.pi / (2.0 * nside) * (jb - shift / 2.0)
    z = np.concatenate([z_cap, z_belt, -z_cap[::-1]])
    phi = np.concatenate([phi_cap, phi_belt, phi_cap[::-1]])
    theta = np.arccos(np.clip(z, -1.0, 1.0))
    return theta, np.mod(phi, 2.0 * np.pi)


def hopf(resolution: int = 0) -> Array:
    """Yershova et al.'s Hopf-fibration grid on SO(3): ``72·8^resolution`` points, one per rotation.

    HEALPix centres ``(θ, φ)`` on S² (:func:`healpix_centres` with ``nside = 2^resolution``) times
    ``6·2^resolution`` fibre angles ``ψ_k = (k + ½)·2π/(6·2^resolution)``, mapped to
    ``(cos(θ/2)cos(ψ/2), cos(θ/2)sin(ψ/2), sin(θ/2)cos(φ+ψ/2), sin(θ/2)sin(φ+ψ/2))`` (Yershova, Jain,
    LaValle, Mitchell, IJRR 29(7), 2010). All points have ``x ≥ 0`` (ψ/2 ∈ (0, π)); none is on the
    identity's equator.

    Parameters
    ----------
    resolution : int
        ``r ≥ 0``.

    Returns
    -------
    ndarray, shape (72·8^r, 4)
    """
    r = _check_resolution(resolution)
    return _hopf_grid(r, turns=1)


def _hopf_grid(r: int, *, turns: int) -> Array:
    theta, phi = healpix_centres(2**r)
    m = 6 * 2**r * turns
    psi = (np.arange(m) + 0.5) * (2.0 * np.pi / (6 * 2**r))
    th = np.repeat(theta, m)
    ph = np.repeat(phi, m)
    ps = np.tile(psi, theta.size)
    c = np.cos(th / 2.0)
    s = np.sin(th / 2.0)
    return np.stack(
        [
            c * np.cos(ps / 2.0),
            c * np.sin(ps / 2.0),
            s * np.cos(ph + ps / 2.0),
            s * np.sin(ph + ps / 2.0),
        ],
        axis=1,
    )


def hopf_resolution(n: int, *, hemisphere: bool = False) -> int:
    """The Hopf grid resolution ``r`` whose point count is nearest ``n`` (on a log scale).

    The count is ``72·8^r`` on a hemisphere and ``144·8^r`` on the whole sphere.
    """
    n = _check_n(n, "hopf")
    base = 72 if hemisphere else 144
    r = max(0.0, math.log(n / base, 8))
    return math.floor(r + 0.5)


def count(name: str, n: int | None = None, *, hemisphere: bool = False) -> int:
    """Number of points :func:`get` returns for a fixed-size layout or ``hopf``.

    For ``osphere`` and ``superfib`` on a hemisphere the count depends on the points drawn; this
    returns ``n`` for them.
    """
    _check_name(name)
    if name in _FIXED_SIZE:
        return _FIXED_SIZE[name] // (2 if hemisphere else 1)
    if name == "hopf":
        r = 0 if n is None else hopf_resolution(n, hemisphere=hemisphere)
        return (72 if hemisphere else 144) * 8**r
    return _check_n(n, name)


# --------------------------------------------------------------------------- hemispheres and poles


def hemisphere_mask(points: ArrayLike, pole: ArrayLike | None = None) -> NDArray[np.bool_]:
    """Which points lie in the closed hemisphere ``dot(p, pole) ≥ 0``, with equator ties broken.

    Points with ``|dot(p, pole)| ≤ 1e-9`` are kept only if, in the pole's frame
    (``conj(pole)·p``), their first component among ``x, y, z`` larger than 1e-9 in magnitude is
    positive. So of an antipodal pair exactly one point is kept, wherever it lies.

    Parameters
    ----------
    points : array_like, shape (N, 4)
        Unit quaternions.
    pole : array_like, shape (4,), optional
        Centre of the hemisphere; identity ``(1, 0, 0, 0)`` by default. Normalised here.

    Returns
    -------
    ndarray of bool, shape (N,)
    """
    pts = _as_points(points, "points")
    local = pts if pole is None else quaternion.multiply(quaternion.conjugate(_as_pole(pole)), pts)
    w = local[:, 0]
    vec = local[:, 1:]
    nonzero = np.abs(vec) > EQUATOR_TOL
    first = np.argmax(nonzero, axis=1)
    tie_positive = np.take_along_axis(vec, first[:, None], axis=1)[:, 0] > 0.0
    on_equator = np.abs(w) <= EQUATOR_TOL
    return np.where(on_equator, tie_positive, w > 0.0)


def get(
    name: str,
    n: int | None = None,
    *,
    hemisphere: bool = False,
    pole: ArrayLike | None = None,
    seed: int | np.random.Generator | None = 0,
) -> Array:
    """Node positions of a named layout.

    Parameters
    ----------
    name : str
        One of :data:`NAMES`.
    n : int, optional
        Number of points. Required for ``osphere`` and ``superfib``; for ``hopf`` it picks the grid
        resolution whose count is nearest (``72·8^r`` on a hemisphere, ``144·8^r`` on the whole sphere;
        default ``r = 0``); for the fixed polytopes it must be omitted or equal their size.
    hemisphere : bool
        Keep only the points with ``dot(p, pole) ≥ 0`` (see the module notes for equator ties and for
        how ``osphere``/``superfib`` generate ``2n`` points so that about ``n`` remain).
    pole : array_like, shape (4,), optional
        Where the layout is centred: the identity-pole layout left-multiplied by ``pole``
        (normalised). Default identity.
    seed : int or numpy.random.Generator, optional
        Seed for ``osphere``; ignored by the deterministic layouts.

    Returns
    -------
    ndarray, shape (N, 4)
        Unit quaternions, scalar first, float64, C-contiguous and writeable (a fresh copy).

    Raises
    ------
    ValueError
        Unknown name (the message lists the valid ones), a bad ``n``, or a bad ``pole``.
    """
    _check_name(name)
    pole_q = None if pole is None else _as_pole(pole)
    if name in _FIXED_SIZE:
        size = _FIXED_SIZE[name] // (2 if hemisphere else 1)
        if n is not None and (_check_n(n, name) != size):
            raise ValueError(
                f"Layout {name!r} has a fixed size of {size} points"
                f"{' on a hemisphere' if hemisphere else ''}; got n={n}. Omit n or use one of "
                f"'osphere', 'superfib', 'hopf' for another size."
            )
        pts = _BUILDERS[name]()
    elif name == "hopf":
        r = 0 if n is None else hopf_resolution(n, hemisphere=hemisphere)
        pts = _hopf_grid(r, turns=2)  # ψ over [0, 4π): the grid and its antipodes
    else:
        size = _check_n(n, name)
        total = 2 * size if hemisphere else size
        pts = osphere(total, seed=seed) if name == "osphere" else superfib(total)
    if hemisphere:
        pts = pts[hemisphere_mask(pts)]
    if pole_q is not None:
        pts = quaternion.multiply(pole_q, pts)
    return np.ascontiguousarray(pts, dtype=np.float64)


_BUILDERS: dict[str, Callable[[], Array]] = {
    "600cell": cell600,
    "120cell": cell120,
    "union720": union720,
    "rectified600": rectified600,
}


# --------------------------------------------------------------------------- geometry of a layout


def nearest_neighbour_angles(
    points: ArrayLike, *, metric: Literal["rotation", "s3"] = "rotation"
) -> Array:
    """Angle from every point to its nearest other point, in radians.

    Parameters
    ----------
    points : array_like, shape (N, 4)
        Unit quaternions, N ≥ 2.
    metric : {"rotation", "s3"}
        ``"rotation"``: the rotation angle ``2·acos|p·q|`` (antipodal-aware; ``−p`` is the same
        rotation, so on an antipodally closed layout every point's nearest is its antipode at 0 — use
        ``hemisphere=True`` layouts or ``"s3"`` there). ``"s3"``: the 4-D great-circle angle
        ``acos(p·q)`` on S³, not antipodal-aware; half the rotation angle for nearby points.

    Returns
    -------
    ndarray, shape (N,)
        Radians; for the 600-cell every entry is 36° with ``"s3"``, 72° with ``"rotation"`` on a
        hemisphere.
    """
    from scipy.spatial import cKDTree  # here: off the import path of a clean

    pts = _as_points(points, "points")
    if pts.shape[0] < 2:
        raise ValueError(f"Expected at least 2 points, got {pts.shape[0]}.")
    if metric == "rotation":
        tree = cKDTree(np.vstack([pts, -pts]))
        factor = 4.0
    elif metric == "s3":
        tree = cKDTree(pts)
        factor = 2.0
    else:
        raise ValueError(f"Unknown metric {metric!r}; expected 'rotation' or 's3'.")
    dist, _ = tree.query(pts, k=2)
    # Column 0 is the point itself (or an exact duplicate: both give the same second distance).
    return factor * np.arcsin(np.clip(dist[:, 1] / 2.0, 0.0, 1.0))


def covering_radius(
    points: ArrayLike,
    *,
    n_probe: int = 200_000,
    seed: int | np.random.Generator | None = 0,
    probes: ArrayLike | None = None,
    metric: Literal["rotation", "s3"] = "rotation",
) -> float:
    """Estimated covering radius: the largest distance from a probe to its nearest point.

    Probes are ``n_probe`` uniform random unit quaternions (seeded), or the given ``probes``. With
    ``metric="rotation"`` the distance is the antipodal-aware rotation angle (a cKDTree on
    ``±points``): the coverage of SO(3), where a whole-sphere layout of N points and a hemisphere
    layout of N points both offer N rotations. With ``metric="s3"`` it is the 4-D angle on S³ (a
    cKDTree on ``points``), the distance a map sees when its data is hemisphere-aligned and its
    positions are compared without sign flips; there a hemisphere layout offers twice the density.
    Being a maximum over samples, it is a lower bound of the true covering radius that tightens as
    the number of probes grows.

    Parameters
    ----------
    points : array_like, shape (N, 4)
    n_probe : int
        Number of random probes.
    seed : int or numpy.random.Generator, optional
    probes : array_like, shape (M, 4), optional
        Use these as probes instead of random ones (e.g. a region where data falls);
        ``n_probe`` and ``seed`` are then ignored.
    metric : {"rotation", "s3"}
        See above.

    Returns
    -------
    float
        Radians, in ``[0, π]``.
    """
    from scipy.spatial import cKDTree  # here: off the import path of a clean

    pts = _as_points(points, "points")
    if probes is None:
        probe_q = quaternion.random(_check_n(n_probe, "covering_radius (n_probe)"), seed=seed)
    else:
        probe_q = _as_points(probes, "probes")
        if probe_q.shape[0] == 0:
            raise ValueError("Expected at least one probe, got 0.")
    if metric == "rotation":
        tree, factor = cKDTree(np.vstack([pts, -pts])), 4.0
    elif metric == "s3":
        tree, factor = cKDTree(pts), 2.0
    else:
        raise ValueError(f"Unknown metric {metric!r}; expected 'rotation' or 's3'.")
    dist, _ = tree.query(probe_q, k=1)
    return float(factor * np.arcsin(min(float(dist.max()) / 2.0, 1.0)))


# --------------------------------------------------------------------------- validation


def _check_name(name: str) -> None:
    if name not in NAMES:
        raise ValueError(f"Unknown layout {name!r}; valid names: {', '.join(NAMES)}.")


def _check_n(n: object, name: str) -> int:
    if n is None:
        raise ValueError(f"Layout {name!r} needs a number of points `n` (a positive integer).")
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ValueError(f"Expected `n` for {name!r} to be a positive integer, got {n!r}.")
    return int(n)


def _check_resolution(r: object) -> int:
    if isinstance(r, bool) or not isinstance(r, int | np.integer) or r < 0:
        raise ValueError(f"Expected `resolution` to be a non-negative integer, got {r!r}.")
    return int(r)


def _as_points(points: ArrayLike, name: str) -> Array:
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"Expected `{name}` to have shape (N, 4), got {arr.shape}.")
    return quaternion.normalize(arr, name)


def _as_pole(pole: ArrayLike) -> Array:
    arr = np.asarray(pole, dtype=np.float64)
    if arr.shape != (4,):
        raise ValueError(f"Expected `pole` to have shape (4,), got {arr.shape}.")
    return quaternion.normalize(arr, "pole")
