"""The baseline any user could write: distance to the nearest training frame.

A rotation is flagged when it is more than ``threshold_deg`` from every training frame of its joint,
and a flagged rotation is replaced by that nearest training frame. It needs no map and no
calibration, so every evaluation reports it beside the paper's method and the local method:
a method that cannot beat it is not worth its parameters.

Quaternions are ``(n, 4)``, scalar first, any sign (distances are antipodal-aware).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rigidmap import quaternion as quat
from rigidmap.correction import CorrectionResult
from rigidmap.neighbours import NearestIndex

__all__ = ["NearestFrameBaseline"]

Array = NDArray[np.float64]


class NearestFrameBaseline:
    """Flag rotations far from every training frame; replace them by the nearest training frame.

    Parameters
    ----------
    threshold_deg : float
        A rotation more than this (rotation angle, degrees) from every training frame is invalid
        (default 25).

    Attributes
    ----------
    frames_ : ndarray, shape (N, 4)
        Training frames as given (normalised).
    threshold_ : float
        ``threshold_deg`` in radians.
    """

    def __init__(self, threshold_deg: float = 25.0) -> None:
        threshold_deg = float(threshold_deg)
        if not 0.0 <= threshold_deg <= 180.0:
            raise ValueError(f"Expected `threshold_deg` in [0, 180], got {threshold_deg}.")
        self.threshold_deg = threshold_deg
        self.threshold_ = math.radians(threshold_deg)
        self._index: NearestIndex | None = None

    def fit(self, patterns: ArrayLike) -> NearestFrameBaseline:
        """Store the training frames, ``(n, 4)`` with ``n ≥ 1``; returns ``self``."""
        p = quat.as_unit_rows(patterns, "patterns")
        if p.shape[0] == 0:
            raise ValueError("Expected at least 1 training frame, got 0.")
        self.frames_ = p
        self._index = NearestIndex(p)
        return self

    def _nearest(self, x: Array) -> tuple[NDArray[np.intp], Array]:
        if self._index is None:
            raise ValueError(
                "This NearestFrameBaseline is not fitted yet; call fit(patterns) first."
            )
        return self._index.query(x, k=1)

    def test(self, x: ArrayLike) -> tuple[NDArray[np.bool_], Array]:
        """``(valid (n,), distance (n,))``: angle to the nearest training frame (radians) and
        whether it is within the threshold."""
        _, d = self._nearest(quat.as_unit_rows(x, "x"))
        return d <= self.threshold_, d

    def is_valid(self, x: ArrayLike) -> NDArray[np.bool_]:
        """Whether each rotation is within the threshold of some training frame, shape (n,)."""
        return self.test(x)[0]

    def distance(self, x: ArrayLike) -> Array:
        """Angle to the nearest training frame, radians, shape (n,)."""
        return self.test(x)[1]

    def correct(self, x: ArrayLike, *, halvings: int = 0) -> CorrectionResult:
        """Replace invalid rows by their nearest training frame (sign-aligned to the input).

        Parameters
        ----------
        x : array_like, shape (n, 4)
            Rotations, any sign.
        halvings : int
            Ignored (no search); accepted so the call matches the maps' ``correct``.

        Returns
        -------
        CorrectionResult
            Valid rows bitwise unchanged; ``halvings`` 0; every row resolved.
        """
        x_in = np.asarray(x, dtype=np.float64)
        xq = quat.as_unit_rows(x_in, "x")
        i, d = self._nearest(xq)
        valid = d <= self.threshold_
        out = x_in.copy()
        bad = np.flatnonzero(~valid)
        corr = np.zeros(xq.shape[0])
        if bad.size:
            out[bad] = quat.align_hemisphere(self.frames_[i[bad]], xq[bad])
            corr[bad] = d[bad]
        return CorrectionResult(
            quaternions=out,
            valid=valid,
            distance=d,
            halvings=np.zeros(xq.shape[0], dtype=np.int64),
            correction=corr,
            resolved=np.ones(xq.shape[0], dtype=bool),
        )

    def __repr__(self) -> str:
        return f"NearestFrameBaseline(threshold_deg={self.threshold_deg:g})"
