"""The local boundary's tuning: the knobs beyond the estimator's parameters, as one value.

The figures behind each value are in ``docs/tuning.md`` (section "Local boundary").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["BoundaryTuning"]


@dataclass(frozen=True)
class BoundaryTuning:
    """Tuning of :class:`rigidmap.boundary.LocalBoundary`, recorded in its calibration.

    Angles are radians. The defaults are the measured ones; a fitted boundary keeps the tuning it
    was fitted with (``calibration_["tuning"]``).
    """

    # Boundary shell: exemplars with interior radius ≤ this share of the median interior radius.
    shell_fraction: float = 0.3
    # Shell exemplars per fitted boundary patch: this share of the shell, ...
    shell_share: float = 0.2
    # ... at least this many ...
    shell_min: int = 20
    # ... and at most this many (a patch stays small against the boundary's curvature).
    shell_neighbours: int = 48
    # A patch direction with variance below this share of the largest is a normal (thin).
    flat_ratio: float = 0.2
    # A hull distance at most this lies inside its local hull (Wolfe's rounding).
    inside_tol: float = 1e-7
    # The surface test applies where the interior's mean is this many patch thicknesses away.
    side_factor: float = 2.0
    # Fewest calibration patterns on the surface path for the surface test to be calibrated ...
    surface_min: int = 20
    # ... and the least share of the patterns outside their leave-out hull that must take it.
    surface_min_share: float = 0.15
    # Lower clip of the surface test's calibration quantile.
    surface_min_quantile: float = 0.5
    # Stage 3 of the correction aims this many ε inside the surface test's boundary.
    surface_margin: float = 0.25
    # Cover radius = this × the largest leave-out nearest-exemplar distance (+ ε).
    cover_factor: float = 1.5
    # The pooled arc search starts this many ε before its target.
    preposition: float = 4.0
    # Below this median interior radius the nearest exemplar comes from the KD-tree alone.
    grid_min_radius: float = math.radians(0.5)
    # A leave-out block spans at most this share of its take.
    leave_out_max_share: float = 0.2
    # Shell exemplars kept per exemplar beyond one patch (the surface test's pools).
    shell_pool_extra: int = 32
    # Neighbours kept per exemplar for the hull path of the test (at least k are kept).
    neighbour_pool: int = 192
    # Shell exemplars kept per landing beyond one patch (the refinement's pools).
    shell_patch_pool: int = 48
    # Exemplars in the candidate pool of one arc search.
    pool: int = 128
    # The regula falsi searches stop once their bracket is shorter than this.
    search_tolerance: float = 1e-6
    # A row leaves the refinement once a round moves its landing by less than this.
    refine_stop: float = 1e-3
    # A refined correction is kept when at most this much (relative) farther from the input.
    refine_slack: float = 0.1
    # Far inputs: boundary-shell exemplars nearer than the nearest + this many ε are averaged
    # (1: distances that differ by less than the test's own tolerance are not told apart).
    far_temperature: float = 1.0
