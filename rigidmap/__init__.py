"""rigidmap: Rigid Maps on the unit-quaternion hypersphere S³ — train, test, correct.

Modules are loaded on first use so that ``import rigidmap`` stays cheap (numba kernels compile
lazily). Public names::

    from rigidmap import RigidMap, LocalBoundary, default_estimator
    from rigidmap import layouts, limits, quaternion, metrics

``RigidMap()`` is the paper's method; ``default_estimator()`` is the Rigid Map composed with a
local boundary (``RigidMap(boundary=LocalBoundary())``), the tool's default.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_MODULES = {
    "baseline",
    "boundary",
    "correction",
    "exceptions",
    "layouts",
    "limits",
    "metrics",
    "neighbours",
    "quaternion",
    "som",
    "temporal",
}
_NAMES = {
    "RigidMap": "som.rigid",
    "QuaternionSOM": "som.grid",
    "default_estimator": "som.rigid",
    "LocalBoundary": "boundary",
    "CorrectionResult": "correction",
    "NotFittedError": "exceptions",
}

__all__ = sorted(_MODULES | set(_NAMES))


def __getattr__(name: str) -> Any:
    if name in _MODULES:
        return importlib.import_module(f"{__name__}.{name}")
    if name in _NAMES:
        return getattr(importlib.import_module(f"{__name__}.{_NAMES[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
