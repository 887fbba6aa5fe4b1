"""Euler joint angles stored as POINT data (Plug-in-Gait) → Motion, with each joint's sequence and
stored axes.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from rigidmap import quaternion as Q

from ...errors import ConfigError, ParseError
from ...motion import Motion
from .source import _labels, _param, _rate

_ORDER_RE = re.compile(r"^[XYZ]{3}$")


def angle_convention(label: str) -> tuple[str, str]:
    """Plug-in-Gait convention of an angle point: (intrinsic sequence, axes of the stored components).

    ``*AnkleAngles`` → ``("YZX", "YXZ")``; ``*WristAngles`` → ``("XYZ", "XYZ")``; every other
    joint (hip, knee, pelvis, foot progression, spine, neck, head, thorax, shoulder, elbow,
    ``AbsAnkleAngle``) → ``("YXZ", "YXZ")``. A trailing ``V`` (``LHipAnglesV``) is ignored.
    """
    low = label.lower()
    if "ankleangles" in low and "abs" not in low:
        return "YZX", "YXZ"
    if "wristangles" in low:
        return "XYZ", "XYZ"
    return "YXZ", "YXZ"


def _check_order(value: str, what: str, label: str, p: Path) -> str:
    if not isinstance(value, str) or not _ORDER_RE.match(value) or len(set(value)) != 3:
        raise ConfigError(
            f"{what} of {label!r} must be three distinct upper-case axes such as 'YXZ', got {value!r}",
            file=p,
            joint=label,
        )
    return value


def _read_angles(
    p: Path, c: Any, sha: str, idx: list[int], orders: Mapping[str, Any] | None
) -> Motion:
    labels = _labels(c, "POINT")
    names = [labels[i] for i in idx]
    orders = dict(orders or {})
    unknown = [k for k in orders if k not in names]
    if unknown:
        raise ConfigError(
            f"orders names {unknown[0]!r}, which is not an angle point of this file "
            f"({', '.join(names)})",
            file=p,
            joint=unknown[0],
        )
    seqs, axes = [], []
    for name in names:
        seq, ax = angle_convention(name)
        if name in orders:
            o = orders[name]
            if isinstance(o, str):
                seq = _check_order(o, "the Euler sequence", name, p)
            else:
                try:
                    seq, ax = o
                except (TypeError, ValueError):
                    raise ConfigError(
                        f"orders[{name!r}] must be a sequence such as 'YZX' or a pair "
                        f"(sequence, stored axes), got {o!r}",
                        file=p,
                        joint=name,
                    ) from None
                seq = _check_order(seq, "the Euler sequence", name, p)
                ax = _check_order(ax, "the stored axes", name, p)
        seqs.append(seq)
        axes.append(ax)
    pts = np.asarray(c["data"]["points"], dtype=np.float64)  # (4, P, F)
    res = np.asarray(c["data"]["meta_points"]["residuals"], dtype=np.float64)
    sel = pts[:3, idx, :]  # (3, J, F)
    n_frames = sel.shape[2]
    j = len(idx)
    values = np.ascontiguousarray(np.transpose(sel, (2, 1, 0)).reshape(n_frames, 3 * j))
    r = res[0][idx].T if res.size else np.zeros((n_frames, j))  # (F, J)
    angles = values.reshape(n_frames, j, 3)
    valid = np.isfinite(angles).all(axis=-1) & ~(r < 0)
    cols = np.array(
        [
            [3 * k + ax.index(a) for a in seq]
            for k, (seq, ax) in enumerate(zip(seqs, axes, strict=True))
        ],
        dtype=np.int64,
    )
    quats = np.full((n_frames, j, 4), np.nan)
    for seq in sorted(set(seqs)):
        js = np.array([k for k in range(j) if seqs[k] == seq])
        e = values[:, cols[js]]  # (F, len(js), 3) in sequence order
        ok = valid[:, js]
        qs = np.full((*e.shape[:2], 4), np.nan)
        qs[ok] = Q.from_euler(seq, e[ok], degrees=True)
        quats[:, js] = qs
    quats = Q.make_continuous(quats, axis=0)
    rate = _rate(_param(c, "POINT", "RATE", [np.nan]))
    if not np.isfinite(rate) or rate <= 0:
        raise ParseError("C3D has no usable POINT:RATE", file=p)
    units = _param(c, "POINT", "ANGLE_UNITS")
    if units and str(units[0]).strip().lower() not in ("deg", "degree", "degrees", ""):
        raise ParseError(f"angle points are in {units[0]!r}; only degrees are supported", file=p)
    raw = {
        "kind": "angles",
        "sha256": sha,
        "point_labels": names,
        "point_index": np.asarray(idx, dtype=np.int64),
        "stored_axes": axes,
    }
    return Motion(
        joint_names=names,
        parents=np.full(j, -1),
        quaternions=quats,
        frame_time=1.0 / rate,
        rotation_orders=list(seqs),
        valid=valid,
        values=values,
        rotation_columns=cols,
        path=p,
        format="c3d",
        raw=raw,
    )
