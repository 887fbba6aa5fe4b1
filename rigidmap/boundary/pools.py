"""The exemplars of a local boundary and the pooled k-nearest search over them.

A **pool** is a set of candidate neighbours around a centre: every point nearer the centre than
the pool's reach. The ``k`` nearest points of a query ``y`` are certain to be in the pool when the
k-th of them within the pool is within ``reach − angle(y, centre)`` of ``y`` (triangle
inequality); the pool then answers exactly what the KD-tree would, in a few microseconds. Rows a
pool cannot certify go to the tree.

Quaternions are ``(n, 4)``, scalar first, any sign; angles are radians.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

from rigidmap.boundary.tuning import BoundaryTuning
from rigidmap.neighbours import NearestIndex, TreeIndex
from rigidmap.neighbours import kernels as nearest

__all__ = [
    "Exemplars",
    "LazyPools",
    "Pool",
    "Shell",
    "angle_of_chord2",
    "build_pool",
    "chord2",
    "k_nearest_in_pool",
    "pooled_knn",
]

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]

_JIT = {"cache": True, "error_model": "numpy", "nogil": True}


class Pool(NamedTuple):
    """Candidate neighbours around ``m`` centres."""

    #: shape (m, 4): the centres.
    centres: Array
    #: shape (m, P): indices of the searched points nearest each centre, nearest first.
    members: NDArray[np.int32]
    #: shape (m,): angle of each centre's farthest member (inf: the pool holds every point).
    reach: Array
    #: shape (m, P): a lower bound of the chord from each member to its centre and to every later
    #: member's (so a search stops once the rest are provably too far; see :func:`_k_smallest`).
    lower: NDArray[np.float32]

    def take(self, rows: ArrayLike) -> Pool:
        """The pools of ``rows`` only."""
        return Pool(self.centres[rows], self.members[rows], self.reach[rows], self.lower[rows])


class Shell(NamedTuple):
    """The boundary shell: the exemplars of small interior radius (about the outer layer)."""

    #: The search over ``points``: compiled, with cKDTree's answers indices included (no two
    #: points are interchangeable, so equal distances go to the cKDTree), or the cKDTree.
    index: TreeIndex | NearestIndex
    points: Array
    #: Positions of the shell exemplars among all exemplars.
    ids: IntArray
    #: The same search (the name the test and the correction use).
    search: TreeIndex | NearestIndex


def build_pool(index: NearestIndex | TreeIndex, centres: Array, size: int) -> Pool:
    """The ``size`` points of ``index`` nearest each centre (all of them when fewer)."""
    pools = LazyPools(index, centres, size)
    return pools.get()


class LazyPools:
    """The pools of :func:`build_pool` around fixed centres, each built on first use.

    A take reaches the pools of a tenth of the exemplars or fewer (the rest pass on the fast
    path), so building each pool when a query first needs it costs a tenth of building them all.
    A pool is the same whenever it is built: each centre's query is independent of the others.
    """

    def __init__(self, index: NearestIndex | TreeIndex, centres: Array, size: int) -> None:
        self.index = index
        self.centres = np.array(centres, dtype=np.float64, order="C")
        n = self.centres.shape[0]
        self.size = min(size, len(index))
        # Rows not built yet are never read: every lookup goes through :meth:`get` first.
        self.members = np.empty((n, self.size), dtype=np.int32)
        self.reach = np.empty(n)
        self.lower = np.empty((n, self.size), dtype=np.float32)
        self.built = np.zeros(n, dtype=bool)

    def get(self, rows: ArrayLike | None = None) -> Pool:
        """The pools, with those of ``rows`` (all when None) built."""
        if rows is None:
            need = np.flatnonzero(~self.built)
        else:
            r = np.unique(np.asarray(rows, dtype=np.intp))
            need = r[~self.built[r]]
        if need.size:
            p = self.size
            idx, ang = self.index.query(self.centres[need], k=p)
            self.members[need] = idx.reshape(need.size, p)
            # A pool of every point is always exact.
            self.reach[need] = np.inf if p == len(self.index) else ang.reshape(need.size, p)[:, -1]
            _member_bounds(self.centres, need, self.index.points, self.members, self.lower)
            self.built[need] = True
        return Pool(self.centres, self.members, self.reach, self.lower)


@nb.njit(**_JIT)
def chord2(a, b):  # pragma: no cover - compiled
    """Squared antipodal-aware chord between unit quaternions (monotone in the rotation angle)."""
    dm = 0.0
    dp = 0.0
    for c in range(4):
        dm += (a[c] - b[c]) * (a[c] - b[c])
        dp += (a[c] + b[c]) * (a[c] + b[c])
    return min(dm, dp)


@nb.njit(**_JIT)
def angle_of_chord2(c2):  # pragma: no cover - compiled
    return 4.0 * math.asin(min(math.sqrt(c2) * 0.5, 1.0))


#: Chord (absolute) by which the early stop of :func:`_k_smallest` over-covers the rounding of
#: the chords (about 1e-16 each) and of the float32 bounds (rounded down).
_STOP_MARGIN = 1e-9


@nb.njit(**_JIT)
def _member_bounds(C, rows, E, members, lower):  # pragma: no cover - compiled
    """``lower[r, j]``: the chord from ``C[r]`` to ``E[members[r, j]]``, rounded down to float32,
    and no more than that of any later member of the row, for each ``r`` in ``rows``."""
    for t in range(rows.shape[0]):
        r = rows[t]
        run = np.inf
        for j in range(members.shape[1] - 1, -1, -1):
            c = math.sqrt(chord2(C[r], E[members[r, j]]))
            f = np.float32(c)
            if f > c:
                f = np.nextafter(f, np.float32(-np.inf))
            run = min(run, f)
            lower[r, j] = run


@nb.njit(**_JIT)
def _k_smallest(y, E, members, lower, kk, best, idx, gap):  # pragma: no cover - compiled
    """The ``kk`` points ``E[members]`` nearest ``y``: squared chords into ``best[:kk]``
    (ascending) and their indices into ``idx[:kk]``, by insertion into a sorted buffer (members
    are sorted by distance to their centre, so late candidates rarely enter).

    ``gap``: the chord from ``y`` to the pool's centre. Once the buffer is full, the scan stops
    at the first member whose ``lower`` bound exceeds ``gap`` plus the ``kk``-th chord: by the
    triangle inequality (the antipodal-aware chord is a metric) it and every later member lie
    farther than the ``kk``-th, so none of them would enter; the result is the full scan's.
    """
    m = 0
    stop = np.inf
    for j in range(members.shape[0]):
        if lower[j] > stop:
            break
        c2 = chord2(y, E[members[j]])
        if m == kk and c2 >= best[kk - 1]:
            continue
        pos = m if m < kk else kk - 1
        while pos > 0 and best[pos - 1] > c2:
            if pos < kk:
                best[pos] = best[pos - 1]
                idx[pos] = idx[pos - 1]
            pos -= 1
        best[pos] = c2
        idx[pos] = members[j]
        if m < kk:
            m += 1
        if m == kk:
            stop = gap + math.sqrt(best[kk - 1]) + _STOP_MARGIN


@nb.njit(**_JIT)
def k_nearest_in_pool(y, centre, members, reach, lower, E, kk, best, idx):  # pragma: no cover
    """The ``kk`` nearest of ``y`` among ``E[members]`` into ``best``/``idx`` (see
    :func:`_k_smallest`); True when the triangle inequality proves them the true ``kk`` nearest
    of ``E``."""
    g2 = chord2(y, centre)
    _k_smallest(y, E, members, lower, kk, best, idx, math.sqrt(g2))
    return angle_of_chord2(best[kk - 1]) <= reach - angle_of_chord2(g2)


@nb.njit(**_JIT)
def _pool_knn(X, rows, C, members, R, L, E, k, out, certified):  # pragma: no cover - compiled
    best = np.empty(k)
    idx = np.empty(k, np.int64)
    for r in range(X.shape[0]):
        i = rows[r]
        certified[r] = k_nearest_in_pool(X[r], C[i], members[i], R[i], L[i], E, k, best, idx)
        out[r, :] = idx


def pooled_knn(
    x: Array, rows: ArrayLike, pool: Pool, points: Array, k: int
) -> tuple[NDArray[np.int64], BoolArray]:
    """The ``k`` of ``points`` nearest each ``x[j]``, drawn from the pool ``rows[j]``.

    Returns
    -------
    knn : ndarray of int64, shape (n, k)
        Nearest first, as the KD-tree orders them.
    certified : ndarray of bool, shape (n,)
        The row's set is provably the true k nearest (else it is left for the tree).
    """
    n = x.shape[0]
    out = np.empty((n, k), dtype=np.int64)
    ok = np.empty(n, dtype=bool)
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    _pool_knn(x, rows, pool.centres, pool.members, pool.reach, pool.lower, points, k, out, ok)
    return out, ok


class Exemplars:
    """The exemplars of a fitted boundary, their interior radii and the indexes over them.

    The indexes (k-d trees, bucket grid, pools, boundary shell) are built on first use and not
    saved: they follow from ``points``, ``radius`` and ``tuning``. The test and the correction
    search with :attr:`search` (compiled, :class:`~rigidmap.neighbours.TreeIndex`); :attr:`index`
    (scipy's cKDTree, the same answers) is the fit's. Each exemplar's pools are built when a
    query first reaches that exemplar (:class:`LazyPools`): saving them all (272 indices per
    exemplar) would grow a 9 MB model of 26 local maps on 5,550 frames by 80–160 MB to spare
    work a take mostly does not need.

    Parameters
    ----------
    points : ndarray, shape (N, 4)
        Exemplars, hemisphere-aligned.
    radius : ndarray, shape (N,)
        Interior radius of each exemplar (radians).
    tuning : BoundaryTuning
    index : NearestIndex, optional
        An index over ``points`` already built.
    reference : bool
        Search with scipy's cKDTree throughout (the reference the compiled search is checked and
        timed against; the answers are the same).
    """

    def __init__(
        self,
        points: Array,
        radius: Array,
        tuning: BoundaryTuning,
        index: NearestIndex | None = None,
        reference: bool = False,
    ) -> None:
        self.points = points
        self.radius = radius
        self.tuning = tuning
        self.reference = reference
        self._tree = TreeIndex(points, radius, index)
        #: The search of the test and the correction: compiled (exemplars identical in
        #: coordinates and interior radius are interchangeable to them), or the cKDTree.
        self.search: TreeIndex | NearestIndex = self.index if reference else self._tree
        self._shell: Shell | None = None
        self._neighbour_pools: dict[int, LazyPools] = {}
        self._shell_pools: LazyPools | None = None
        self._grid: tuple[Any, ...] | None = None
        self._median_radius: float | None = None

    def __len__(self) -> int:
        return self.points.shape[0]

    @property
    def index(self) -> NearestIndex:
        """cKDTree over ``points`` (built on first use)."""
        return self._tree.reference

    # ------------------------------------------------------------------------------- all exemplars

    def nearest1(self, x: Array) -> tuple[IntArray, Array]:
        """Nearest exemplar of each row and its rotation angle, shapes (n,).

        A bucket grid over ``±points`` (:func:`rigidmap.neighbours.kernels.grid_nearest`, the one the
        paper's method uses) answers exactly whenever the nearest is within the median interior
        radius, i.e. for most queries inside the region; the rest go to the KD-tree.
        """
        if self._median_radius is None:
            self._median_radius = float(np.median(self.radius))
        rho = self._median_radius
        if rho < self.tuning.grid_min_radius:
            # Sparse trajectories (real takes): the grid would miss for most queries; the tree
            # alone is faster (see docs/tuning.md, section "Local boundary").
            i, ang = self.search.query(x, k=1)
            return np.asarray(i, dtype=np.intp).reshape(-1), np.asarray(ang).reshape(-1)
        if self._grid is None:
            pts = np.ascontiguousarray(np.concatenate([self.points, -self.points]))
            chord = 2.0 * math.sin(min(max(rho, 1e-3), math.pi) / 4.0)
            g = int(min(32, max(1, math.ceil(4.0 / chord))))
            offsets, items = nearest.grid_build(pts, g, 2.0 / g, chord)
            self._grid = (pts, offsets, items, g, 2.0 / g, chord)
        pts, offsets, items, g, cell, chord = self._grid
        idx, ch = nearest.grid_nearest(np.ascontiguousarray(x), pts, offsets, items, g, cell, chord)
        miss = np.flatnonzero(idx < 0)
        ang = 4.0 * np.arcsin(np.clip(ch / 2.0, 0.0, 1.0))
        i = (idx % len(self)).astype(np.intp)
        if miss.size:
            i[miss], ang[miss] = self.search.query(x[miss], k=1)
        return i, ang

    def knn(self, x: Array, k: int) -> IntArray:
        """The ``k`` exemplars nearest each row from the k-d tree, shape (n, k), nearest first."""
        return np.ascontiguousarray(self.search.query(x, k=k)[0].reshape(x.shape[0], k))

    def neighbour_pools(self, k: int, rows: ArrayLike | None = None) -> Pool:
        """Each exemplar's :attr:`BoundaryTuning.neighbour_pool` nearest exemplars (at least
        ``k``): the hull path draws a query's neighbours from its nearest exemplar's pool.
        Only the pools of exemplars ``rows`` are certain to be built (all when None)."""
        size = max(self.tuning.neighbour_pool, k)
        if size not in self._neighbour_pools:
            self._neighbour_pools[size] = LazyPools(self.search, self.points, size)
        return self._neighbour_pools[size].get(rows)

    def pool(self, centres: Array) -> Pool:
        """Candidate neighbours for arc searches near ``centres`` (n, 4)."""
        return build_pool(self.search, centres, self.tuning.pool)

    # ------------------------------------------------------------------------------- the shell

    def shell(self) -> Shell:
        """The boundary-shell exemplars (never empty: a region without extreme exemplars, a
        closed loop, keeps its least interior ones)."""
        if self._shell is None:
            r = self.radius
            cut = max(self.tuning.shell_fraction * float(np.median(r)), float(r.min()))
            ids = np.flatnonzero(r <= cut)
            pts = self.points[ids]
            index = TreeIndex(pts, key=np.arange(len(ids)))
            if self.reference:
                index = index.reference
            self._shell = Shell(index, pts, ids, index)
        return self._shell

    def patch_size(self) -> int:
        """Shell exemplars per fitted boundary patch."""
        t = self.tuning
        n = len(self.shell().index)
        return min(t.shell_neighbours, max(t.shell_min, round(t.shell_share * n)), n)

    def shell_pools(self, rows: ArrayLike | None = None) -> Pool:
        """Each exemplar's nearest shell exemplars (a patch plus
        :attr:`BoundaryTuning.shell_pool_extra`), for the surface test. Only the pools of
        exemplars ``rows`` are certain to be built (all when None)."""
        if self._shell_pools is None:
            size = self.patch_size() + self.tuning.shell_pool_extra
            self._shell_pools = LazyPools(self.shell().search, self.points, size)
        return self._shell_pools.get(rows)

    def shell_pool(self, centres: Array) -> Pool:
        """Shell exemplars around each of ``centres`` (n, 4) (a patch plus
        :attr:`BoundaryTuning.shell_patch_pool`), for the refinement's patches."""
        size = self.patch_size() + self.tuning.shell_patch_pool
        return build_pool(self.shell().search, centres, size)

    def shell_patches(
        self, b: Array, pool: Pool | None = None, rows: ArrayLike | None = None
    ) -> NDArray[np.int64]:
        """The :meth:`patch_size` shell exemplars nearest each ``b`` (n, m), nearest first: from
        ``pool`` rows ``rows`` where certified, else from the tree."""
        shell = self.shell()
        m = self.patch_size()
        n = b.shape[0]
        if pool is None:
            return np.ascontiguousarray(shell.search.query(b, k=m)[0].reshape(n, m), dtype=np.int64)
        r = np.arange(n, dtype=np.int64) if rows is None else rows
        patch, ok = pooled_knn(b, r, pool, shell.points, m)
        miss = np.flatnonzero(~ok)
        if miss.size:
            # Not re-centred: on sparse real data most misses miss again next round, and a
            # patch-sized query is half the cost of a pool-sized one.
            patch[miss] = shell.search.query(b[miss], k=m)[0].reshape(miss.size, m)
        return patch
