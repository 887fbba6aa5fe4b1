"""Local boundary of the valid training data: the ``"local"`` method's validity test and correction.

The paper's method tests an input against one global threshold on its distance to the map's
response; the threshold is as wide as the worst-covered training pattern and the map's weights sit
inside the data's boundary, so the test is blunt. :class:`LocalBoundary` tests against the local
shape of the valid data itself:

* **Exemplars** (:mod:`~rigidmap.boundary.pools`). The valid training rotations, kept as they are
  (hemisphere-aligned to their pole). Each exemplar ``e_i`` also stores an **interior radius**
  ``ρ_i``: the radius of the largest ball about ``e_i`` (in the tangent space at ``e_i``, i.e.
  rotation angle) that lies inside the convex hull of its ``k`` nearest other exemplars (0 when
  ``e_i`` is extreme).
* **Test** (:mod:`~rigidmap.boundary.region`, :mod:`~rigidmap.boundary.hull`). A query ``x`` is
  valid when (fast path) its nearest exemplar ``e_i`` is within ``ρ_i`` of it, or else, unless that
  nearest exemplar is farther than the cover radius (fast reject), when (hull path) the
  **minimum-norm point of the convex hull** of its ``k`` nearest exemplars, mapped to the tangent
  space at ``x`` (``log_map(e, base=x)``, rotation vectors in radians), has norm ≤ ``ε``. That norm
  is the ``distance`` the test reports (0 on the fast path, the nearest-exemplar angle on the fast
  reject): the rotation angle from ``x`` to the sampled local region, to first order. The hull is
  solved exactly by Wolfe's minimum-norm-point algorithm. Queries inside the region mostly end on
  the fast path; only those near the boundary pay for the hull.
* **Surface test** (:mod:`~rigidmap.boundary.surface`). A convex hull cannot follow a boundary
  that curves both ways, so a query just outside its local hull (hull distance in ``(0, gate]``) is
  decided by its signed distance past the boundary surface fitted to the nearest boundary-shell
  exemplars, valid when it is at most ``ε_s``. The reported distance is put on the hull distance's
  scale (``ε + s − ε_s``), so ``valid ⇔ distance ≤ ε`` on both paths.
* **Calibration** (:mod:`~rigidmap.boundary.calibration`). ``ε``, ``ε_s``, the gate and the cover
  radius by block leave-out on the training data; everything is recorded in
  :attr:`LocalBoundary.calibration_`.
* **Correction** (:mod:`~rigidmap.boundary.search`, :mod:`~rigidmap.boundary.surface`). Three
  stages, each landing on the test's boundary by a bracketed search on the arc from the input
  toward a target that passes the test (the output is the point of the arc nearest the input that
  still passes). Stage 1 targets the nearest point of the local hull (or the nearest exemplar
  where that fails: an exemplar always passes). Stage 2 refines where on the boundary the output
  lands: the input's foot on a quadric fitted to the boundary-shell exemplars around the landing
  becomes the next landing, until the fitted normal points at the input (the first-order
  condition of the nearest boundary point). An input farther from that landing than the
  landing's boundary patch is wide is landed instead toward the mean of its nearest
  boundary-shell exemplars, weighted by how little farther than the nearest they are (a normal
  carried past its patch moves the landing by the distance times its tilt; a minimum over
  positions does not). Stage 3 (with the surface test, the other rows) lands on the surface
  test's boundary; the stage-2 landing is kept where it passes and is nearer.

The knobs beyond the estimator's parameters are one value, :class:`BoundaryTuning`; the figures
behind the defaults are in ``docs/tuning.md`` (section "Local boundary").

Quaternions are ``(n, 4)``, scalar first, any sign (inputs are compared antipodal-aware); angles are
radians unless a name ends in ``_deg``.
"""

from __future__ import annotations

from rigidmap.boundary.estimator import LocalBoundary
from rigidmap.boundary.hull import min_norm_point
from rigidmap.boundary.saving import FORMAT_VERSION, READ_VERSIONS
from rigidmap.boundary.tuning import BoundaryTuning

__all__ = ["FORMAT_VERSION", "READ_VERSIONS", "BoundaryTuning", "LocalBoundary", "min_norm_point"]
