"""Xsens DOT quaternion exports: the column row found under the ``key:,value`` header, one joint
read from ``Quat_*``, the frame time from ``SampleTimeFine`` or ``OutputRate``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ...errors import ParseError
from ...motion import Motion
from .assemble import _finish, _quaternion_cells
from .grids import _TextGrid

XSENS_QUAT_COLUMNS: tuple[str, ...] = ("Quat_W", "Quat_X", "Quat_Y", "Quat_Z")
_XSENS_FIRST = ("PacketCounter", "SampleTimeFine")
_NAME_NOISE = frozenset({"xsens", "dot", "quat", "quaternion", "quaternions", "export"})


def _find_xsens_columns(lines: list[str]) -> int | None:
    for i, ln in enumerate(lines[:64]):
        head = ln.lstrip("\ufeff").split(",")[0].strip()
        if head in _XSENS_FIRST and "Quat_W" in ln:
            return i
    return None


def _sep_hint(lines: list[str]) -> str | None:
    for ln in lines[:3]:
        s = ln.lstrip("\ufeff").strip()
        if s.startswith("sep=") and len(s) > 4:
            return s[4:]
    return None


def _xsens_joint_name(path: Path) -> str:
    parts = [s for s in path.stem.replace("-", "_").split("_") if s]
    keep = [s for s in parts if s.lower() not in _NAME_NOISE]
    return "_".join(keep) if keep else path.stem


def _xsens_motion(grid: _TextGrid, header: list[str], *, joint, frame_rate) -> Motion:
    path = grid.path
    cols = {c: i for i, c in enumerate(grid.columns)}
    missing = [c for c in XSENS_QUAT_COLUMNS if c not in cols]
    if missing:
        raise ParseError(
            f"Xsens export without {', '.join(missing)} columns",
            file=path,
            line=grid.column_line + 1,
        )
    n = grid.n_rows
    if n == 0:
        raise ParseError("Xsens export has no data rows", file=path)
    name = joint or _xsens_joint_name(path)
    qc = [cols[c] for c in XSENS_QUAT_COLUMNS]
    comps = np.stack([grid.numeric(c) for c in qc], axis=1)
    rows = np.arange(n)
    frame_numbers = rows.copy()
    if "PacketCounter" in cols:
        pc = grid.numeric(cols["PacketCounter"])
        if np.isfinite(pc).all() and (pc == np.round(pc)).all():
            frame_numbers = pc.astype(np.int64)
    quats = _quaternion_cells(
        grid, comps, rows, frame_numbers, rows, np.zeros(n, np.int64), [name]
    )[:, None, :]
    default = 1.0 / 60.0
    for ln in header:
        key, _, val = ln.partition(",")
        if key.strip().rstrip(":").strip().lower() == "outputrate":
            digits = "".join(ch for ch in val if ch.isdigit() or ch == ".")
            if digits:
                default = 1.0 / float(digits)
    if frame_rate is not None:
        default = 1.0 / float(frame_rate)
    ft = default
    if "SampleTimeFine" in cols:
        st = grid.numeric(cols["SampleTimeFine"])
        d = np.mod(np.diff(st), 2.0**32)  # a 32-bit µs counter wraps every ~71.6 min
        d = d[np.isfinite(d) & (d > 0)]
        if d.size:
            ft = float(np.median(d)) * 1e-6
    raw = {
        "layout": "xsens",
        "kind": "quaternion",
        "grid": grid,
        "rows": rows[:, None].copy(),
        "cell_columns": [np.asarray(qc)],
        "file_quaternions": comps[:, None, :].copy(),
        "frame_numbers": frame_numbers,
        "suffix": ".csv",
        "header": list(header),
    }
    return _finish([name], np.array([-1]), quats, ft, [None], None, None, path, raw)
