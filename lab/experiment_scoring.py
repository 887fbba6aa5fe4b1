"""Scores of one task's output against the ideal correction, and the trained map's quality metrics."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from lab.experiment_plan import Task
from rigidmap import layouts, metrics, neighbours, quaternion

Array = NDArray[np.float64]


def _grid_neighbours(model: Any, a: NDArray[np.int64], b: NDArray[np.int64]) -> NDArray[np.bool_]:
    """Whether SOM nodes ``a`` and ``b`` are neighbours on the grid (8-neighbourhood)."""
    cols = int(model.cols)
    ra, ca = np.divmod(a, cols)
    rb, cb = np.divmod(b, cols)
    return (np.abs(ra - rb) <= 1) & (np.abs(ca - cb) <= 1)


def _map_quality(task: Task, model: Any, patterns: Array, x_valid: Array) -> dict[str, float]:
    w = model.weights_
    out = {
        "quantization_deg": math.degrees(metrics.quantization_error(patterns, w)),
        "node_coverage": metrics.node_coverage(x_valid, w),
    }
    if task.method == "som":
        idx, _ = neighbours.nearest(x_valid, w, k=2)
        out["topographic_error"] = float(np.mean(~_grid_neighbours(model, idx[:, 0], idx[:, 1])))
    else:
        pos = model.positions_
        # Neighbours: closer than 1.5× the median nearest-neighbour spacing of the layout.
        spacing = float(np.median(layouts.nearest_neighbour_angles(pos)))
        out["topographic_error"] = metrics.topographic_error(x_valid, w, pos, 1.5 * spacing)
    return out


def _score(
    x: Array,
    truth: NDArray[np.bool_],
    ideal: Array,
    output: Array,
    predicted: NDArray[np.bool_] | None,
    resolved: NDArray[np.bool_] | None,
    limit: Any,
) -> dict[str, float]:
    s = metrics.error_summary(output, ideal, truth)
    row = {
        k: s[k]
        for k in (
            "mse",
            "valid_mse",
            "invalid_mse",
            "mean_deg",
            "valid_mean_deg",
            "valid_p95_deg",
            "invalid_mean_deg",
            "invalid_p95_deg",
        )
    }
    row["valid_changed"] = metrics.fraction_changed(x, output, truth)
    bad = ~truth
    if bad.any():
        # How far the output still is from the valid region (0 when valid), and how far it moved
        # compared with the ideal (negative: less than the ideal moved).
        row["invalid_residual_deg"] = float(np.degrees(limit.distance(output[bad]).mean()))
        moved = quaternion.angle(x[bad], output[bad]) - quaternion.angle(x[bad], ideal[bad])
        row["invalid_excess_deg"] = float(np.degrees(moved.mean()))
    else:
        row["invalid_residual_deg"] = row["invalid_excess_deg"] = math.nan
    if predicted is None:
        row["accuracy"] = math.nan
        row["unresolved"] = math.nan
    else:
        row["accuracy"] = metrics.classification_accuracy(predicted, truth)
        flagged = ~predicted
        row["unresolved"] = (
            float(np.mean(~resolved[flagged])) if resolved is not None and flagged.any() else 0.0
        )
    return row
