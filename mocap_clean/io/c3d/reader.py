""":func:`read_c3d`: which kind of joint rotations a C3D holds, and the reader for it."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ...errors import ConfigError, ParseError
from ...motion import Motion
from ..trees import SegmentTree
from .angles import _read_angles
from .rotations import _read_rotations
from .source import _angle_labels, _describe, _has_rotations, _open, _rotation_residuals

_KINDS = ("auto", "rotations", "angles")


def read_c3d(
    path: str | os.PathLike[str],
    *,
    kind: str = "auto",
    tree: str | os.PathLike[str] | Mapping[str, Any] | SegmentTree | None = None,
    orders: Mapping[str, str | tuple[str, str]] | None = None,
    bad_poses: str = "error",
) -> Motion:
    """Read the joint rotations of a C3D file.

    Parameters
    ----------
    path : path-like
    kind : {"auto", "rotations", "angles"}
        ``"rotations"``: segment poses of the ROTATION group; ``"angles"``: Euler joint angles stored
        as POINT data (Plug-in-Gait); ``"auto"``: rotations when the file has a ROTATION group with
        data, else angle points.
    tree : TOML path, dict or SegmentTree, optional
        Segment tree for rotation files (schema in :mod:`mocap_clean.io.trees`); default the
        shipped Theia3D tree. ``{}`` is not a tree; give every segment ``""`` to read global
        orientations.
    orders : dict, optional
        Per-joint Euler convention overrides for angle files: ``{"LAnkleAngles": "YZX"}`` (sequence)
        or ``{"LAnkleAngles": ("YZX", "YXZ")}`` (sequence, axes of the stored components).
    bad_poses : {"error", "gap"}
        What to do with a ROTATION pose that is not a rotation matrix (a damaged file: a flipped
        or shifted word; the exporters mark the poses they could not solve with NaN and residual
        −1, which are gaps either way): ``"error"`` refuses the file naming the segment and
        frame; ``"gap"`` reads such poses as gaps, with a :class:`~mocap_clean.MocapWarning`.
        Gaps are never changed or written over.

    Returns
    -------
    Motion
        ``format="c3d"``; ``quaternions`` (F, J, 4) joint rotations, ``valid`` (F, J).

    Raises
    ------
    ParseError
        For a file that is not a whole C3D, or one with no rotations or angles (the message says
        what the file contains), or damaged ROTATION poses (``bad_poses="error"``).
    ConfigError
        For a bad ``kind``, a tree that does not fit the file, or an ``orders`` key that is not a
        joint of the file.
    """
    p = Path(path)
    if kind not in _KINDS:
        raise ConfigError(f"unknown C3D kind {kind!r}; expected one of {', '.join(_KINDS)}", file=p)
    c, info, sha, data = _open(p)
    has_rot = _has_rotations(c)
    angle_idx = _angle_labels(c)
    if kind == "auto":
        if has_rot:
            kind = "rotations"
        elif angle_idx:
            kind = "angles"
        else:
            raise ParseError(f"no joint rotations in this C3D: it has {_describe(c)}", file=p)
    if kind == "rotations":
        if not has_rot:
            raise ParseError(
                f"no ROTATION data (kind='rotations'): the file has {_describe(c)}", file=p
            )
        residuals = _rotation_residuals(data, info)
        return _read_rotations(p, c, info, sha, tree, residuals, bad_poses)
    if not angle_idx:
        raise ParseError(
            f"no joint angle points (kind='angles'): the file has {_describe(c)}", file=p
        )
    return _read_angles(p, c, sha, angle_idx, orders)
