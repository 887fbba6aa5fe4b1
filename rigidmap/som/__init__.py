"""The maps of the method: node weights on S³ trained to learn the region of valid rotations.

Modules: :mod:`~rigidmap.som.base` (:class:`QuaternionMap`, the usage side every map shares),
:mod:`~rigidmap.som.rigid` (:class:`RigidMap`, the paper's map, and :func:`default_estimator`),
:mod:`~rigidmap.som.grid` (:class:`QuaternionSOM`, the grid SOM baseline),
:mod:`~rigidmap.som.kernels` (the numba epoch kernels); the exact nearest-weight searches are
:mod:`rigidmap.neighbours.kernels`. Names load on first use, so importing one module does not import
the others.
"""

from __future__ import annotations

import importlib
from typing import Any

_NAMES = {
    "QuaternionMap": "base",
    "RigidMap": "rigid",
    "default_estimator": "rigid",
    "QuaternionSOM": "grid",
}

__all__ = sorted(_NAMES)


def __getattr__(name: str) -> Any:
    if name in _NAMES:
        return getattr(importlib.import_module(f"{__name__}.{_NAMES[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(__all__) | {"base", "rigid", "grid", "kernels"})
