"""Map-quality metrics: pure functions on arrays of unit quaternions.

Quaternions are ``(n, 4)`` arrays, scalar first; every distance is antipodal-aware (``q`` and ``−q``
are the same rotation). Angles are radians, except in names ending ``_deg``. Inputs are normalised
first, so NaN or zero-norm rows raise ``ValueError``.

Nearest weights are found by :func:`rigidmap.neighbours.nearest`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rigidmap import quaternion
from rigidmap.neighbours import nearest

__all__ = [
    "angular_errors",
    "classification_accuracy",
    "confusion",
    "error_summary",
    "fraction_changed",
    "mse_against_ideal",
    "node_coverage",
    "quantization_error",
    "topographic_error",
]

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


# --------------------------------------------------------------------------- errors against the ideal


def mse_against_ideal(output: ArrayLike, ideal: ArrayLike) -> float:
    """Mean squared 4-D chord between outputs and ideal corrections, after sign alignment.

    ``mean_i min(|o_i − g_i|², |o_i + g_i|²)``: each row contributes the squared Euclidean distance
    of the two unit quaternions in R⁴ with ``g_i`` flipped to ``o_i``'s side (as the paper reports;
    ``chord² = 2 − 2|o·g|``, in ``[0, 2]``).

    Parameters
    ----------
    output, ideal : array_like, shape (n, 4)

    Returns
    -------
    float
        NaN for ``n = 0``.
    """
    out, ideal_q = _pair(output, ideal)
    return _mean(quaternion.chord(out, ideal_q) ** 2)


def angular_errors(output: ArrayLike, ideal: ArrayLike) -> Array:
    """Rotation angle between each output and its ideal, ``2·acos|o·g|``.

    Parameters
    ----------
    output, ideal : array_like, shape (n, 4)

    Returns
    -------
    ndarray, shape (n,)
        Radians, in ``[0, π]``.
    """
    out, ideal_q = _pair(output, ideal)
    return quaternion.angle(out, ideal_q)


def error_summary(output: ArrayLike, ideal: ArrayLike, valid_truth: ArrayLike) -> dict[str, float]:
    """MSE and angular-error statistics, for all inputs and split by the true validity of the input.

    Parameters
    ----------
    output, ideal : array_like, shape (n, 4)
        What a map returned and the exact correction (e.g. ``SwingCone.project``).
    valid_truth : array_like of bool, shape (n,)
        Whether each *input* was truly valid.

    Returns
    -------
    dict
        ``n``, ``mse``, ``mean_deg``, ``p95_deg``, ``max_deg`` over all rows, and the same with the
        prefixes ``valid_`` and ``invalid_`` (e.g. ``invalid_mean_deg``) over the truly valid and
        truly invalid rows. ``p95_deg`` is the 95th percentile (linear interpolation). Empty groups
        give ``n = 0`` and NaN statistics.
    """
    out, ideal_q = _pair(output, ideal)
    valid = _as_mask(valid_truth, "valid_truth", out.shape[0])
    chord2 = quaternion.chord(out, ideal_q) ** 2
    err_deg = np.degrees(quaternion.angle(out, ideal_q))
    summary: dict[str, float] = {}
    for prefix, rows in (("", slice(None)), ("valid_", valid), ("invalid_", ~valid)):
        c2, e = chord2[rows], err_deg[rows]
        summary[f"{prefix}n"] = int(e.size)
        summary[f"{prefix}mse"] = _mean(c2)
        summary[f"{prefix}mean_deg"] = _mean(e)
        summary[f"{prefix}p95_deg"] = float(np.percentile(e, 95)) if e.size else math.nan
        summary[f"{prefix}max_deg"] = float(e.max()) if e.size else math.nan
    return summary


# --------------------------------------------------------------------------- validity classification


def classification_accuracy(predicted_valid: ArrayLike, true_valid: ArrayLike) -> float:
    """Fraction of inputs whose predicted validity equals the truth (NaN for no inputs).

    Parameters
    ----------
    predicted_valid, true_valid : array_like of bool, shape (n,)
    """
    pred = _as_mask(predicted_valid, "predicted_valid")
    truth = _as_mask(true_valid, "true_valid", pred.shape[0])
    return _mean(pred == truth)


def confusion(predicted: ArrayLike, truth: ArrayLike) -> dict[str, float]:
    """Confusion counts and scores of a boolean prediction; ``True`` is the positive class.

    To score the detection of invalid frames, pass ``~predicted_valid, ~true_valid``.

    Parameters
    ----------
    predicted, truth : array_like of bool, shape (n,)

    Returns
    -------
    dict
        ``tp``, ``fp``, ``fn``, ``tn`` (ints), ``accuracy``, ``precision`` (tp/(tp+fp)), ``recall``
        (tp/(tp+fn)), ``f1`` (their harmonic mean); a score whose denominator is 0 is NaN.
    """
    pred = _as_mask(predicted, "predicted")
    true = _as_mask(truth, "truth", pred.shape[0])
    tp = int(np.count_nonzero(pred & true))
    fp = int(np.count_nonzero(pred & ~true))
    fn = int(np.count_nonzero(~pred & true))
    tn = int(np.count_nonzero(~pred & ~true))
    precision = _ratio(tp, tp + fp)
    recall = _ratio(tp, tp + fn)
    f1 = _ratio(2 * tp, 2 * tp + fp + fn)
    return {
        "tp": tp,
        "fp": fp,
        "fn": fn,
        "tn": tn,
        "accuracy": _ratio(tp + tn, pred.size),
        "precision": precision,
        "recall": recall,
        "f1": f1,
    }


def fraction_changed(
    inputs: ArrayLike, outputs: ArrayLike, mask: ArrayLike, tol_rad: float = 1e-9
) -> float:
    """Fraction of the masked inputs whose output is a different rotation.

    An output counts as changed when its rotation angle from the input exceeds ``tol_rad``; a sign
    flip alone is not a change.

    Parameters
    ----------
    inputs, outputs : array_like, shape (n, 4)
    mask : array_like of bool, shape (n,)
        Rows to consider (e.g. the truly valid inputs).
    tol_rad : float
        Radians.

    Returns
    -------
    float
        In ``[0, 1]``; NaN when the mask selects nothing.
    """
    x, y = _pair(inputs, outputs, names=("inputs", "outputs"))
    sel = _as_mask(mask, "mask", x.shape[0])
    return _mean(quaternion.angle(x[sel], y[sel]) > tol_rad)


# --------------------------------------------------------------------------- map quality


def quantization_error(patterns: ArrayLike, weights: ArrayLike) -> float:
    """Mean rotation angle from each pattern to its nearest weight, in radians (NaN for no patterns).

    Parameters
    ----------
    patterns : array_like, shape (n, 4)
    weights : array_like, shape (N, 4)
    """
    _, angles = nearest(patterns, weights)
    return _mean(angles)


def topographic_error(
    patterns: ArrayLike, weights: ArrayLike, positions: ArrayLike, neighbour_angle: float
) -> float:
    """Fraction of patterns whose two nearest weights belong to nodes that are not neighbours.

    The two best-matching nodes of a pattern (by weight) are neighbours when the rotation angle
    between their fixed positions is at most ``neighbour_angle``.

    Parameters
    ----------
    patterns : array_like, shape (n, 4)
    weights : array_like, shape (N, 4)
        N ≥ 2.
    positions : array_like, shape (N, 4)
        Node positions, row for row with ``weights``.
    neighbour_angle : float
        Radians; e.g. a little over the layout's nearest-neighbour rotation angle
        (:func:`rigidmap.layouts.nearest_neighbour_angles`).

    Returns
    -------
    float
        In ``[0, 1]``; NaN for no patterns.
    """
    w = quaternion.as_unit_rows(weights, "weights")
    pos = quaternion.as_unit_rows(positions, "positions")
    if pos.shape != w.shape:
        raise ValueError(
            f"Expected `positions` to have the shape of `weights` {w.shape}, got {pos.shape}."
        )
    if w.shape[0] < 2:
        raise ValueError(f"Expected at least 2 nodes for the topographic error, got {w.shape[0]}.")
    if not np.isfinite(neighbour_angle) or neighbour_angle < 0:
        raise ValueError(f"Expected `neighbour_angle` ≥ 0 radians, got {neighbour_angle!r}.")
    idx, _ = nearest(patterns, w, k=2)
    if idx.shape[0] == 0:
        return math.nan
    gap = quaternion.angle(pos[idx[:, 0]], pos[idx[:, 1]])
    return _mean(gap > neighbour_angle)


def node_coverage(patterns: ArrayLike, weights: ArrayLike) -> float:
    """Fraction of nodes whose weight is the nearest weight of at least one pattern.

    Parameters
    ----------
    patterns : array_like, shape (n, 4)
    weights : array_like, shape (N, 4)

    Returns
    -------
    float
        In ``[0, 1]`` (0 for no patterns).
    """
    idx, _ = nearest(patterns, weights)
    return np.unique(idx).size / quaternion.as_unit_rows(weights, "weights").shape[0]


# --------------------------------------------------------------------------- validation helpers


def _pair(
    a: ArrayLike, b: ArrayLike, names: tuple[str, str] = ("output", "ideal")
) -> tuple[Array, Array]:
    x = quaternion.as_unit_rows(a, names[0])
    y = quaternion.as_unit_rows(b, names[1])
    if x.shape != y.shape:
        raise ValueError(
            f"Expected `{names[1]}` to have the shape of `{names[0]}` {x.shape}, got {y.shape}."
        )
    return x, y


def _as_mask(mask: ArrayLike, name: str, n: int | None = None) -> BoolArray:
    arr = np.asarray(mask)
    if arr.ndim != 1 or (n is not None and arr.shape[0] != n):
        want = "(n,)" if n is None else f"({n},)"
        raise ValueError(f"Expected `{name}` to have shape {want}, got {arr.shape}.")
    if arr.dtype == np.bool_:
        return arr
    if arr.size and (not np.issubdtype(arr.dtype, np.number) or not np.isin(arr, (0, 1)).all()):
        raise ValueError(f"Expected `{name}` to be boolean (or 0/1), got dtype {arr.dtype}.")
    return arr.astype(bool)


def _mean(values: NDArray) -> float:
    return float(np.mean(values)) if values.size else math.nan


def _ratio(num: int, den: int) -> float:
    return num / den if den else math.nan
