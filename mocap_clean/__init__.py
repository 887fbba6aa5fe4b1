"""mocap-clean: find and correct implausible joint orientations in motion-capture takes.

Public names::

    from mocap_clean import read_motion, write_motion, Motion, ModelSet, clean, CleanResult, MocapError
    from mocap_clean import FrameRange  # clean(motion, models, frames=FrameRange.parse("100:900"))
"""

from __future__ import annotations

import importlib
from typing import Any

from .errors import (
    ConfigError,
    MocapError,
    MocapWarning,
    ModelError,
    ParseError,
    SkeletonMismatchError,
)
from .motion import FrameRange, Motion

__version__ = "0.1.0"

_LAZY = {
    "read_motion": "mocap_clean.io",
    "write_motion": "mocap_clean.io",
    "ModelSet": "mocap_clean.models",
    "clean": "mocap_clean.cleanup",
    "CleanResult": "mocap_clean.cleanup",
}

__all__ = [
    "CleanResult",
    "ConfigError",
    "FrameRange",
    "MocapError",
    "MocapWarning",
    "ModelError",
    "ModelSet",
    "Motion",
    "ParseError",
    "SkeletonMismatchError",
    "__version__",
    "clean",
    "read_motion",
    "write_motion",
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
