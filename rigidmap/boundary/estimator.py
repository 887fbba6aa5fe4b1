"""The local-boundary estimator: validity test and correction against the valid exemplars."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rigidmap import quaternion as quat
from rigidmap.boundary.calibration import calibrate, interior_radii, leave_out_blocks
from rigidmap.boundary.landing import land
from rigidmap.boundary.pools import Exemplars
from rigidmap.boundary.region import Region
from rigidmap.boundary.saving import FORMAT_VERSION, read_arrays, write_arrays
from rigidmap.boundary.tuning import BoundaryTuning
from rigidmap.correction import CorrectionResult
from rigidmap.exceptions import NotFittedError
from rigidmap.neighbours import NearestIndex

__all__ = ["LocalBoundary"]

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

_DEFAULT_TUNING = BoundaryTuning()
#: The fitted attributes (set by :meth:`LocalBoundary.fit` and :meth:`LocalBoundary.from_arrays`).
_FITTED = (
    "exemplars_",
    "radius_",
    "pole_",
    "epsilon_",
    "cover_",
    "surface_epsilon_",
    "gate_",
    "calibration_",
)


class LocalBoundary:
    """Validity test and correction against the local convex hull of valid exemplars.

    See :mod:`rigidmap.boundary` for the method; the figures behind the defaults are in
    ``docs/tuning.md`` (section "Local boundary").

    Parameters
    ----------
    k : int
        Exemplars per local hull (default 32). Fewer makes the hull follow the sampling noise;
        more smooths over concave parts of the region.
    quantile : float
        Quantile of the leave-out hull distances taken as ``ε`` (default 0.998): the share of
        fresh valid inputs that should pass untouched.
    leave_out_s : float
        Half-width of the leave-out block in seconds when frame ``times`` are given (default 0.5:
        at 120 Hz neighbouring frames are near-duplicates, so leaving out one frame would calibrate
        ``ε`` to the spacing of frames, not of poses). Short takes get shorter blocks (recorded as
        ``leave_out_s_min``).
    n_calibration : int
        Number of training patterns held out (one at a time) to calibrate ``ε`` (default 20,000).
    land : float
        The correction lands where the test's distance is ``land·ε`` (default 1: on the test's
        own boundary). The output always passes the test.
    min_epsilon_deg : float
        Floor of ``ε`` in degrees (default 0.25, about the orientation noise of optical capture):
        a joint that barely moves in training calibrates ``ε`` to almost 0, which would flag every
        frame that is merely noisy.
    refine : int
        Maximum boundary-refinement rounds of the correction (default 8; 0 keeps stage 1 only).
    surface : bool
        Decide queries just outside their local hull by the surface test (default True). False
        keeps the hull test alone (``d ≤ ε``) everywhere.
    seed : int
        Chooses the calibration patterns; the fit is deterministic for a given seed.
    tuning : BoundaryTuning
        The knobs beyond these parameters (default: the measured ones).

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
        extreme exemplars, the ``tuning``).
    """

    def __init__(
        self,
        *,
        k: int = 32,
        quantile: float = 0.998,
        leave_out_s: float = 0.5,
        n_calibration: int = 20000,
        land: float = 1.0,
        min_epsilon_deg: float = 0.25,
        refine: int = 8,
        surface: bool = True,
        seed: int = 0,
        tuning: BoundaryTuning = _DEFAULT_TUNING,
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
        if not min_epsilon_deg >= 0.0:
            raise ValueError(f"Expected `min_epsilon_deg` ≥ 0, got {min_epsilon_deg!r}.")
        if int(refine) != refine or refine < 0:
            raise ValueError(f"Expected `refine` to be a non-negative integer, got {refine!r}.")
        if not isinstance(tuning, BoundaryTuning):
            raise ValueError(
                f"Expected `tuning` to be a BoundaryTuning, got {type(tuning).__name__}."
            )
        self.k = int(k)
        self.quantile = float(quantile)
        self.leave_out_s = float(leave_out_s)
        self.n_calibration = int(n_calibration)
        self.land = float(land)
        self.min_epsilon_deg = float(min_epsilon_deg)
        self.refine = int(refine)
        self.surface = bool(surface)
        self.seed = int(seed)
        self.tuning = tuning

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """Constructor keyword arguments of this estimator (``deep`` is accepted and ignored)."""
        return {
            "k": self.k,
            "quantile": self.quantile,
            "leave_out_s": self.leave_out_s,
            "n_calibration": self.n_calibration,
            "land": self.land,
            "min_epsilon_deg": self.min_epsilon_deg,
            "refine": self.refine,
            "surface": self.surface,
            "seed": self.seed,
            "tuning": self.tuning,
        }

    def set_params(self, **params: Any) -> LocalBoundary:
        """Set constructor parameters (validated as the constructor does); returns ``self``.

        A fitted boundary keeps its fit: parameters used by the test and the correction (``k``,
        ``land``, ``refine``, the test-time fields of ``tuning``) apply from the next call, the
        others from the next :meth:`fit`.
        """
        unknown = sorted(set(params) - set(self.get_params()))
        if unknown:
            raise ValueError(
                f"Invalid parameters {unknown} for LocalBoundary; "
                f"valid ones are {sorted(self.get_params())}."
            )
        checked = type(self)(**{**self.get_params(), **params})
        for name in params:
            setattr(self, name, getattr(checked, name))
        if "tuning" in params:
            self.__dict__.pop("_exemplars", None)  # the indexes follow the tuning
        return self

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
        blocks = leave_out_blocks(
            n, groups, times, self.leave_out_s, self.tuning.leave_out_max_share
        )
        pole = quat.mean(p)
        exemplars = quat.align_hemisphere(p, pole)
        index = NearestIndex(exemplars)
        k = min(self.k, n - 1)
        radius = interior_radii(exemplars, index, k)
        ex = Exemplars(exemplars, radius, self.tuning, index)
        cal = calibrate(ex, blocks, k, self.get_params())
        self.pole_, self.exemplars_, self.radius_ = pole, exemplars, radius
        self.epsilon_, self.gate_, self.cover_ = cal.epsilon, cal.gate, cal.cover
        self.surface_epsilon_ = cal.surface_epsilon
        self.calibration_: dict[str, Any] = {"format_version": FORMAT_VERSION, **cal.record}
        self._exemplars = ex
        return self

    def _check_fitted(self) -> None:
        if "exemplars_" not in self.__dict__:
            raise NotFittedError("This LocalBoundary is not fitted yet; call fit(patterns) first.")

    def _region(self) -> Region:
        """The fitted exemplars with the current tolerances."""
        self._check_fitted()
        ex = self.__dict__.get("_exemplars")
        if ex is None:
            ex = self._exemplars = Exemplars(self.exemplars_, self.radius_, self.tuning)
        k = min(self.k, len(ex))
        eps_s = self.surface_epsilon_
        return Region(ex, k, self.epsilon_, self.cover_, self.gate_, eps_s, self.land)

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
        self._check_fitted()
        return self.epsilon_

    def test(self, x: ArrayLike) -> tuple[BoolArray, Array]:
        """Validity and distance of each rotation.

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
        xq = quat.as_unit_rows(x, "x")
        return self._region().test(xq)

    def is_valid(self, x: ArrayLike) -> BoolArray:
        """``test(x)[0]``: whether each rotation lies in the learned region, shape (n,)."""
        return self.test(x)[0]

    def distance(self, x: ArrayLike) -> Array:
        """``test(x)[1]``: distance of each rotation (radians), shape (n,)."""
        return self.test(x)[1]

    # ---------------------------------------------------------------------------------- correcting

    def correct(
        self, x: ArrayLike, *, halvings: int = 20, refine: int | None = None
    ) -> CorrectionResult:
        """Leave valid rows untouched; move invalid rows onto the learned boundary.

        Stage 1 lands on the arc from the input toward the nearest point of its local hull (or the
        nearest exemplar where that fails); stage 2 moves the landing to the input's foot on the
        boundary surface fitted around it, ``refine`` rounds; stage 3 (with the surface test)
        lands on the surface test's boundary. Each landing is a bracketed search on an arc toward
        a target that passes the test (:mod:`rigidmap.boundary.search`).

        Parameters
        ----------
        x : array_like, shape (n, 4)
            Rotations, any sign.
        halvings : int
            Search steps per stage (default 20; 0 returns the stage-1 target).
        refine : int, optional
            Refinement rounds (default: the instance's ``refine``).

        Returns
        -------
        CorrectionResult
            Valid rows bitwise unchanged; corrected rows keep the input's sign. ``distance`` is the
            test's distance of the input (see :meth:`test`); ``halvings`` counts every stage's
            steps; ``correction`` is the rotation angle moved (radians). ``resolved`` is True for
            every row (each stage's target passes the test).
        """
        xq = quat.as_unit_rows(x, "x")
        if int(halvings) != halvings or halvings < 0:
            raise ValueError(f"Expected `halvings` to be a non-negative integer, got {halvings!r}.")
        halvings = int(halvings)
        rounds = self.refine if refine is None else int(refine)
        region = self._region()
        valid, dist = region.test(xq)
        out = xq.copy()
        used = np.zeros(xq.shape[0], dtype=np.int64)
        bad = np.flatnonzero(~valid)
        if bad.size:
            out[bad], used[bad] = land(region, xq[bad], dist[bad], halvings, rounds)
        # Valid rows are the input as given, bitwise (normalising a unit quaternion can move its
        # last bit).
        out[valid] = np.asarray(x, dtype=np.float64)[valid]
        corr = np.zeros(xq.shape[0])
        corr[bad] = quat.angle(xq[bad], out[bad])
        resolved = valid.copy()
        resolved[bad] = region.test(out[bad])[0]
        return CorrectionResult(
            quaternions=out,
            valid=valid,
            distance=dist,
            halvings=used,
            correction=corr,
            resolved=resolved,
        )

    # ---------------------------------------------------------------------------------- saving

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Everything :meth:`from_arrays` needs, as plain numpy arrays (no objects, no pickle;
        the layout is described in :mod:`rigidmap.boundary.saving`)."""
        self._check_fitted()
        fitted = {name: getattr(self, name) for name in _FITTED}
        return write_arrays(self.get_params(), fitted)

    @classmethod
    def from_arrays(cls, arrays: dict[str, Any] | Any) -> LocalBoundary:
        """Rebuild a fitted boundary from :meth:`to_arrays` output (or an ``NpzFile`` with its keys).

        Raises
        ------
        ValueError
            A key is missing, the arrays were written by another format version, or their shapes
            disagree.
        """
        params, fitted = read_arrays(arrays)
        out = cls(**params)
        for name, value in fitted.items():
            setattr(out, name, value)
        out._exemplars = Exemplars(out.exemplars_, out.radius_, out.tuning)
        return out

    def __repr__(self) -> str:
        fitted = (
            f", fitted on {self.exemplars_.shape[0]} exemplars, ε={math.degrees(self.epsilon_):.3g}°"
            if "exemplars_" in self.__dict__
            else ""
        )
        return f"LocalBoundary(k={self.k}, quantile={self.quantile:g}{fitted})"
