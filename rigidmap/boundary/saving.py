"""The array layout of a saved local boundary: plain numpy arrays, no objects, no pickle.

``exemplars (N, 4)``, ``radius (N,)``, ``pole (4,)``, ``epsilon ()``, ``cover ()``, ``surface
(3,)`` (surface tolerance or NaN, gate, the ``surface`` switch), ``params (8,)`` (k, quantile,
leave_out_s, n_calibration, land, min_epsilon_deg, refine, seed), ``format_version ()``, and
``calibration``, the JSON text of the calibration record (a 0-d unicode array; it holds the
``tuning``). Version 1 was written before the surface test and has no ``surface``.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from rigidmap.boundary.tuning import BoundaryTuning

__all__ = ["FORMAT_VERSION", "READ_VERSIONS", "read_arrays", "write_arrays"]

#: Version of the layout written.
FORMAT_VERSION = 2
#: Versions read (version 1: no surface test).
READ_VERSIONS = (1, 2)

#: The parameters saved in the ``params`` array, in order.
_PARAMS = (
    "k",
    "quantile",
    "leave_out_s",
    "n_calibration",
    "land",
    "min_epsilon_deg",
    "refine",
    "seed",
)
_INTEGER = ("k", "n_calibration", "refine", "seed")
_KEYS = ("format_version", "exemplars", "radius", "pole", "epsilon", "cover", "params")


def write_arrays(params: dict[str, Any], fitted: dict[str, Any]) -> dict[str, np.ndarray]:
    """The arrays of a fitted boundary from its ``params`` (``get_params()``) and ``fitted``
    attributes (by name, with their trailing underscore)."""
    eps_s = fitted["surface_epsilon_"]
    return {
        "format_version": np.array(FORMAT_VERSION, dtype=np.int64),
        "exemplars": fitted["exemplars_"],
        "radius": fitted["radius_"],
        "pole": fitted["pole_"],
        "epsilon": np.array(fitted["epsilon_"]),
        "cover": np.array(fitted["cover_"]),
        "surface": np.array(
            [np.nan if eps_s is None else eps_s, fitted["gate_"], float(params["surface"])]
        ),
        "params": np.array([params[name] for name in _PARAMS], dtype=np.float64),
        "calibration": np.array(json.dumps(fitted["calibration_"])),
    }


def read_arrays(arrays: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(params, fitted)`` of :func:`write_arrays` from its arrays (or an ``NpzFile``).

    Raises
    ------
    ValueError
        A key is missing, the arrays were written by another format version, or their shapes
        disagree.
    """
    missing = [key for key in (*_KEYS, "calibration") if key not in arrays]
    if missing:
        raise ValueError(f"LocalBoundary arrays lack {missing}.")
    version = int(np.asarray(arrays["format_version"]))
    if version not in READ_VERSIONS:
        raise ValueError(
            f"LocalBoundary arrays have format version {version}; this version reads "
            f"{', '.join(map(str, READ_VERSIONS))}."
        )
    if version >= 2 and "surface" not in arrays:
        raise ValueError("LocalBoundary arrays lack ['surface'].")
    eps_s, gate, switch = (
        (float(v) for v in np.asarray(arrays["surface"], dtype=float))
        if version >= 2
        else (math.nan, math.inf, 0.0)  # the hull test alone
    )
    calibration = json.loads(str(np.asarray(arrays["calibration"])))
    params: dict[str, Any] = {
        name: float(v) for name, v in zip(_PARAMS, np.asarray(arrays["params"]), strict=True)
    }
    for name in _INTEGER:
        params[name] = int(params[name])
    params["surface"] = bool(switch)
    if "tuning" in calibration:  # else written before the tuning was recorded: the defaults
        params["tuning"] = BoundaryTuning(**calibration["tuning"])
    fitted = {
        "exemplars_": np.ascontiguousarray(arrays["exemplars"], dtype=np.float64),
        "radius_": np.asarray(arrays["radius"], dtype=np.float64),
        "pole_": np.asarray(arrays["pole"], dtype=np.float64),
        "epsilon_": float(np.asarray(arrays["epsilon"])),
        "cover_": float(np.asarray(arrays["cover"])),
        "surface_epsilon_": None if math.isnan(eps_s) else eps_s,
        "gate_": gate,
        "calibration_": calibration,
    }
    e, r = fitted["exemplars_"], fitted["radius_"]
    if e.ndim != 2 or r.shape != e.shape[:1]:
        raise ValueError(
            f"LocalBoundary arrays are inconsistent: exemplars {e.shape}, radius {r.shape}."
        )
    return params, fitted
