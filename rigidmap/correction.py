"""Validity threshold and dichotomic correction, shared by every map type.

The paper's method tests an input by one global threshold on its distance to the map's response
and corrects an invalid input by bisection on the slerp arc from the input toward its response.
Both steps are plain functions over two callables, ``test`` and ``respond``, so that
:class:`rigidmap.RigidMap` and :class:`rigidmap.QuaternionSOM` share one implementation.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rigidmap import quaternion as quat

__all__ = ["CorrectionResult", "dichotomic", "global_threshold"]

Array = NDArray[np.float64]
Test = Callable[[Array], NDArray[np.bool_]]
Respond = Callable[[Array], Array]

#: Bisection stops for a row once its arc interval is shorter than this (radians of rotation).
ARC_TOLERANCE = 1e-7


@dataclass(frozen=True)
class CorrectionResult:
    """Per-row outcome of a correction (:func:`dichotomic`, ``RigidMap.correct``, ...).

    Every angle is in radians.

    Attributes
    ----------
    quaternions : ndarray, shape (n, 4)
        Output rotations. Rows whose input was valid are the input, bitwise; corrected rows keep the
        sign (hemisphere) of their input.
    valid : ndarray of bool, shape (n,)
        The input passed the test.
    distance : ndarray, shape (n,)
        Distance of the input to the map's response, radians (rotation angle).
    halvings : ndarray of int, shape (n,)
        Bisection steps actually used (0 for valid inputs).
    correction : ndarray, shape (n,)
        Rotation angle between input and output, radians (0 for valid inputs).
    resolved : ndarray of bool, shape (n,)
        The output passes the test.
    node : ndarray of int, shape (n,), optional
        Index of each input's usage winner (the node whose weight is nearest the input), when the
        map found it while computing ``distance`` (``RigidMap.correct``); ``None`` otherwise. Lets a
        caller count node coverage without a second nearest-weight search.
    """

    quaternions: Array
    valid: NDArray[np.bool_]
    distance: Array
    halvings: NDArray[np.int64]
    correction: Array
    resolved: NDArray[np.bool_]
    node: NDArray[np.int64] | None = None

    def __len__(self) -> int:
        return int(self.valid.shape[0])


def global_threshold(distances: ArrayLike, quantile: float = 1.0) -> float:
    """The paper's threshold: the largest training distance, or an order-statistic quantile of them.

    Parameters
    ----------
    distances : array_like, shape (n,)
        Distances of the training patterns to the map's response (any monotone unit).
    quantile : float
        In ``(0, 1]``. ``1`` gives the maximum; below 1 the smallest training distance with at least
        that fraction of distances at or below it (``numpy.quantile(..., method="inverted_cdf")``), so the
        threshold is always one of the training distances.

    Returns
    -------
    float
    """
    d = np.asarray(distances, dtype=np.float64).reshape(-1)
    if d.size == 0:
        raise ValueError("Cannot compute a threshold from an empty set of training distances.")
    if not 0.0 < quantile <= 1.0:
        raise ValueError(f"Expected `threshold_quantile` in (0, 1], got {quantile!r}.")
    if quantile == 1.0:
        return float(d.max())
    return float(np.quantile(d, quantile, method="inverted_cdf"))


def dichotomic(
    x: Array,
    *,
    test: Test,
    respond: Respond,
    distance: Array,
    halvings: int = 20,
    valid: NDArray[np.bool_] | None = None,
) -> CorrectionResult:
    """Correct invalid rows by bisection on the slerp arc from the input (t=0) to its response (t=1).

    Each invalid row keeps ``lo`` (last parameter that failed, starting at 0) and ``hi`` (last that
    passed, starting at 1 — the response itself) and tests the midpoint; after the halvings the
    output is ``slerp(x, r, hi)``: the point nearest the input found to pass, on the boundary of the
    learned region. All rows still bisecting are tested in one call per halving. A row stops early
    when its interval, ``(hi − lo)·angle(x, r)``, is below :data:`ARC_TOLERANCE`.

    Parameters
    ----------
    x : ndarray, shape (n, 4)
        Unit quaternions (already validated by the caller).
    test : callable
        ``test(q) -> (m,) bool``, True where ``q (m, 4)`` is valid.
    respond : callable
        ``respond(q) -> (m, 4)``, the map's response, any sign.
    distance : ndarray, shape (n,)
        Distance of each input to its response (radians), reported back unchanged.
    halvings : int
        Maximum number of bisection steps per row (≥ 0).
    valid : ndarray of bool, shape (n,), optional
        ``test(x)`` if the caller already has it.

    Returns
    -------
    CorrectionResult
    """
    if int(halvings) != halvings or halvings < 0:
        raise ValueError(f"Expected `halvings` to be a non-negative integer, got {halvings!r}.")
    halvings = int(halvings)
    n = x.shape[0]
    valid = np.asarray(test(x) if valid is None else valid, dtype=bool)
    out = x.copy()
    used = np.zeros(n, dtype=np.int64)
    corr = np.zeros(n)
    resolved = valid.copy()
    bad = np.flatnonzero(~valid)
    if bad.size:
        xb = x[bad]
        rb = quat.align_hemisphere(respond(xb), xb)
        arc = quat.angle(xb, rb)
        lo = np.zeros(bad.size)
        hi = np.ones(bad.size)
        steps = np.zeros(bad.size, dtype=np.int64)
        for _ in range(halvings):
            active = np.flatnonzero((hi - lo) * arc > ARC_TOLERANCE)
            if active.size == 0:
                break
            mid = 0.5 * (lo[active] + hi[active])
            ok = np.asarray(test(quat.slerp(xb[active], rb[active], mid)), dtype=bool)
            hi[active[ok]] = mid[ok]
            lo[active[~ok]] = mid[~ok]
            steps[active] += 1
        corrected = quat.slerp(xb, rb, hi)
        out[bad] = corrected
        used[bad] = steps
        corr[bad] = quat.angle(xb, corrected)
        resolved[bad] = np.asarray(test(corrected), dtype=bool)
    return CorrectionResult(
        quaternions=out,
        valid=valid,
        distance=np.asarray(distance, dtype=np.float64),
        halvings=used,
        correction=corr,
        resolved=resolved,
    )
