"""rigidmap: Rigid Maps on the unit-quaternion hypersphere S³ — train, test, correct.

Modules are loaded on first use so that ``import rigidmap`` stays cheap (numba kernels compile
lazily). Public names::

    from rigidmap import RigidMap, QuaternionSOM, layouts, limits, quaternion, metrics
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_MODULES = {"quaternion", "layouts", "limits", "metrics", "correction", "maps", "som"}
_NAMES = {
    "RigidMap": "maps",
    "QuaternionSOM": "som",
    "CorrectionResult": "correction",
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
