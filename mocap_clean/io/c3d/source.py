"""A C3D as ezc3d parses it: opening a checked file, and reading its parameters and labels."""

from __future__ import annotations

import hashlib
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...errors import ParseError
from .structure import check_c3d_structure


def _open(path: Path) -> tuple[Any, dict[str, Any], str, bytes]:
    """Check and parse a C3D with ezc3d; return (c3d, structure, sha256 of the bytes, the bytes)."""
    import ezc3d

    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ParseError(f"cannot read: {exc}", file=path) from None
    info = check_c3d_structure(path, data)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            c = ezc3d.c3d(str(path))
    except Exception as exc:  # ezc3d raises assorted types (RuntimeError, OSError, ValueError...)
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ParseError(f"not a readable C3D ({msg})", file=path) from None
    n_labels = len(_labels(c, "POINT"))
    if n_labels > c["data"]["points"].shape[1]:
        raise ParseError(
            f"corrupt C3D: POINT:LABELS names {n_labels} points, the data has "
            f"{c['data']['points'].shape[1]} (POINT:USED)",
            file=path,
        )
    n_pts = c["data"]["points"].shape[2]
    if info["frames"] and (info["points"] or c["data"]["analogs"].size) and n_pts < info["frames"]:
        raise ParseError(
            f"truncated C3D: {n_pts} frames read, the header declares {info['frames']}", file=path
        )
    rot = c["data"].get("rotations")
    want = info["frames"] * info["rotation_ratio"]
    if info["rotation_segments"] and rot is not None and rot.ndim == 4 and rot.shape[3] < want:
        raise ParseError(
            f"truncated C3D: {rot.shape[3]} rotation frames read, the file declares {want}",
            file=path,
        )
    return c, info, hashlib.sha256(data).hexdigest(), data


def _rotation_residuals(data: bytes, info: dict[str, Any]) -> NDArray[np.float64] | None:
    """The residual word of every ROTATION pose, (F, S) (−1 marks a pose the exporter could not
    solve); None without a ROTATION block. ezc3d does not return it.
    """
    n_seg = int(info["rotation_segments"])
    n_frames = int(info["frames"]) * int(info["rotation_ratio"])
    count = n_frames * n_seg * 17
    start = int(info["rotation_offset"])
    if not n_seg or start < 0 or start + 4 * count > len(data):
        return None
    proc = info["processor"]
    if proc == 85:  # DEC F-float: 16-bit words swapped, exponent bias 2 higher than IEEE
        u = np.frombuffer(data, dtype="<u4", count=count, offset=start).reshape(n_frames, n_seg, 17)
        u = u[..., 16]
        words = (((u & 0xFFFF) << 16) | (u >> 16)).astype("<u4").view("<f4")
    else:
        raw = np.frombuffer(data, dtype=">f4" if proc == 86 else "<f4", count=count, offset=start)
        words = raw.reshape(n_frames, n_seg, 17)[..., 16]
    with np.errstate(invalid="ignore"):  # a signalling NaN word is a NaN residual
        return words.astype(np.float64) / (4.0 if proc == 85 else 1.0)


def _param(c: Any, group: str, name: str, default: Any = None) -> Any:
    g = c["parameters"].get(group)
    if g is None or name not in g or not isinstance(g[name], dict):
        return default
    return g[name]["value"]


def _labels(c: Any, group: str, name: str = "LABELS") -> list[str]:
    """A string list parameter with its continuations (LABELS, LABELS2, ...), stripped."""
    out: list[str] = []
    first = _param(c, group, name)
    if first is None:
        return out
    out.extend(str(s).strip() for s in first)
    k = 2
    while (more := _param(c, group, f"{name}{k}")) is not None:
        out.extend(str(s).strip() for s in more)
        k += 1
    return out


def _rate(value: Any) -> float:
    try:
        return float(np.asarray(value, dtype=np.float64).reshape(-1)[0])
    except (TypeError, ValueError, IndexError):
        return float("nan")


def _has_rotations(c: Any) -> bool:
    rot = c["data"].get("rotations")
    return rot is not None and rot.ndim == 4 and rot.shape[2] > 0 and rot.shape[3] > 0


def _angle_labels(c: Any) -> list[int]:
    """Indices of the angle points: those POINT:ANGLES lists, else labels ending in 'Angles'."""
    labels = _labels(c, "POINT")
    listed = _labels(c, "POINT", "ANGLES")
    if listed:
        index = {lab: i for i, lab in enumerate(labels)}
        idx = [index[a] for a in listed if a in index]
        if idx:
            return idx
    return [i for i, lab in enumerate(labels) if lab.endswith("Angles")]


def _describe(c: Any) -> str:
    labels = _labels(c, "POINT")
    n_analog = c["data"]["analogs"].shape[1]
    typed = set()
    for grp in ("FORCES", "MOMENTS", "POWERS", "SCALARS"):
        typed.update(_labels(c, "POINT", grp))
    markers = [lab for lab in labels if lab not in typed]
    parts = [f"{len(markers)} marker points"]
    if typed & set(labels):
        parts.append(f"{len(typed & set(labels))} force/moment/power points")
    parts.append(f"{n_analog} analog channels")
    rot = "a ROTATION group with no data" if "ROTATION" in c["parameters"] else "no ROTATION group"
    return f"{', '.join(parts)}, {rot} and no POINT:ANGLES or *Angles points"
