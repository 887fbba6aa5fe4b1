"""The validity test of a fitted local boundary at its current tolerances.

A query ``x`` is valid when (fast path) its nearest exemplar is within that exemplar's interior
radius, or else, unless the nearest exemplar is beyond the cover radius (fast reject), when the
minimum-norm point of the tangent hull of its ``k`` nearest exemplars has norm ≤ ``ε`` (hull
path). With the surface test on, a query just outside its local hull (hull distance in
``(0, gate]``) is decided instead by its signed distance past the fitted boundary surface
(:mod:`rigidmap.boundary.surface`), reported on the hull distance's scale.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from rigidmap.boundary.hull import hull_distances
from rigidmap.boundary.pools import Exemplars, pooled_knn
from rigidmap.boundary.surface import signed_distances
from rigidmap.boundary.tuning import BoundaryTuning

__all__ = ["Region"]

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


@dataclass(frozen=True)
class Region:
    """A fitted boundary's exemplars with the tolerances of its test (radians)."""

    exemplars: Exemplars
    #: Exemplars per local hull (at most the number of exemplars).
    k: int
    #: Hull-distance tolerance of the test.
    epsilon: float
    #: Farther than this from every exemplar is invalid.
    cover: float
    #: Largest hull distance the surface test may decide.
    gate: float
    #: Tolerance of the surface test (None: the hull test alone).
    surface_epsilon: float | None
    #: The correction lands where the test's distance is ``land·ε``.
    land: float

    @property
    def tuning(self) -> BoundaryTuning:
        return self.exemplars.tuning

    @property
    def landing_tolerance(self) -> float:
        """Tolerance of the correction's landing test (stricter than the test's)."""
        return self.land * self.epsilon

    def test(self, x: Array, tolerance: float | None = None) -> tuple[BoolArray, Array]:
        """Validity and reported distance of each row of ``x`` (n, 4), unit rows.

        ``tolerance`` replaces ``ε`` in the comparisons (the landing test); the surface rows'
        distances do not depend on it. See :meth:`rigidmap.boundary.LocalBoundary.test`.
        """
        ex = self.exemplars
        eps = self.epsilon if tolerance is None else tolerance
        i, d1 = ex.nearest1(x)
        fast = d1 <= ex.radius[i] + 1e-12
        far = d1 > self.cover
        # Within ε of an exemplar passes the hull test without solving it (the exemplar is in the
        # hull, so the hull distance is at most that angle); the surface test may still reject.
        close = ~fast & ~far & (d1 <= eps) if self.surface_epsilon is None else np.zeros_like(far)
        dist = np.where(far | close, d1, 0.0)
        valid = fast | close
        rest = np.flatnonzero(~fast & ~far & ~close)
        if rest.size == 0:
            return valid, dist
        xr = np.ascontiguousarray(x[rest])
        # Each row's k nearest, kept for the surface test (the same set it would look up).
        knn, ok = pooled_knn(xr, i[rest], ex.neighbour_pools(self.k, i[rest]), ex.points, self.k)
        d = np.empty(rest.size)
        d[ok] = hull_distances(xr[ok], ex.points, knn[ok], np.empty((int(ok.sum()), 3)))
        miss = np.flatnonzero(~ok)
        if miss.size:
            d[miss], _, knn[miss] = self.hull(xr[miss])
        dist[rest] = d
        valid[rest] = d <= eps
        if self.surface_epsilon is not None:
            on_s = (d > self.tuning.inside_tol) & (d <= self.gate)
            near = rest[on_s]
            if near.size:
                s = signed_distances(ex, x[near], self.k, i[near], knn[on_s])
                on = np.isfinite(s)
                rows = near[on]
                # Reported on the hull distance's scale: ≤ ε exactly when s ≤ ε_s.
                dist[rows] = np.maximum(0.0, self.epsilon + (s[on] - self.surface_epsilon))
                valid[rows] = dist[rows] <= eps
        return valid, dist

    def passes_landing(self, q: Array) -> BoolArray:
        """The correction's landing test: the test with tolerance ``land·ε`` (so a corrected
        rotation also passes the test)."""
        return self.test(q, self.landing_tolerance)[0]

    def hull(self, x: Array) -> tuple[Array, Array, NDArray[np.intp]]:
        """Hull distance (n,), minimum-norm vector (n, 3) and k nearest exemplars (n, k) of each
        row, the neighbours from the KD-tree."""
        ex = self.exemplars
        knn = ex.knn(x, self.k)
        vec = np.empty((x.shape[0], 3))
        return hull_distances(x, ex.points, knn, vec), vec, knn
