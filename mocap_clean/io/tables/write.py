"""Tables out: :func:`write_table`, in place (changed rotation cells replaced in the grid as read)
or fresh from the Motion."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from rigidmap import quaternion as Q

from ...errors import ConfigError
from ...motion import Motion
from ..atomic import atomic_path, check_not_input
from .grids import _FrameGrid, _TextGrid
from .opensim import _coordinates_of
from .read import EULER_COLUMNS, QUAT_COLUMNS


def _apply_changes(grid: _TextGrid | _FrameGrid, motion: Motion, precision: int | None) -> None:
    """Replace, in ``grid``, the rotation cells of every changed (frame, joint) of ``motion``."""
    raw = motion.raw
    f_idx, j_idx = np.nonzero(motion.changed & motion.valid)
    for j in np.unique(j_idx).tolist():
        fr = f_idx[j_idx == j]
        rows = raw["rows"][fr, j].copy()
        ccols = raw["cell_columns"][j]
        if (rows < 0).any():
            rows[rows < 0] = [_append_long_row(grid, motion, int(f), j) for f in fr[rows < 0]]
        q = motion.quaternions[fr, j]
        kind = raw["kind"] if raw["layout"] != "wide" else raw["joint_kinds"][j]
        if kind == "coordinates":
            ref = np.stack([_column_at(grid, c, rows) for c in ccols], axis=1)
            scale = 1.0 if raw["in_degrees"] else 180.0 / np.pi
            new = (
                _coordinates_of(
                    q, raw["axes"][j], ref * scale, motion.joint_names[j], motion.path or Path("?")
                )
                / scale
            )
        elif kind == "quaternion":
            ref = raw["file_quaternions"][fr, j]
            s = np.where(np.nansum(q * ref, axis=1) < 0.0, -1.0, 1.0)
            new = q * s[:, None]
        else:
            if motion.values is not None and (motion.rotation_columns[j] >= 0).all():
                new = motion.values[fr][:, motion.rotation_columns[j]]
            else:
                ref = np.stack([_column_at(grid, c, rows) for c in ccols], axis=1)
                new = Q.euler_nearest(
                    q, motion.rotation_orders[j], np.nan_to_num(ref), degrees=True
                )
        for k, c in enumerate(ccols.tolist()):
            grid.set_numbers(rows, c, new[:, k], precision)


def _column_at(
    grid: _TextGrid | _FrameGrid, col: int, rows: NDArray[np.int64]
) -> NDArray[np.float64]:
    """Values of ``col`` at ``rows`` as read; NaN for rows appended since."""
    vals = grid.numeric(col)
    return np.where(rows < vals.shape[0], vals[np.minimum(rows, max(vals.shape[0] - 1, 0))], np.nan)


def _append_long_row(grid, motion: Motion, f: int, j: int) -> int:
    """A long table had no row for a changed (frame, joint): add one (frame, joint, order, time)."""
    cols = {c: i for i, c in enumerate(grid.columns)}
    fnum = int(motion.raw["frame_numbers"][f])
    cells = {cols["frame"]: str(fnum), cols["joint"]: motion.joint_names[j]}
    if "order" in cols and motion.rotation_orders[j]:
        cells[cols["order"]] = motion.rotation_orders[j]
    if "parent" in cols and motion.parents[j] >= 0:
        cells[cols["parent"]] = motion.joint_names[int(motion.parents[j])]
    if "time" in cols and np.isfinite(motion.frame_time):
        cells[cols["time"]] = repr(float(fnum * motion.frame_time))
    return grid.append_row(cells)


def write_table(
    motion: Motion,
    path: str | os.PathLike[str],
    *,
    form: str | None = None,
    overwrite: bool = False,
    precision: int | None = None,
    rotations: str | None = None,
) -> Path:
    """Write a motion as a long or wide table (CSV or parquet, by the suffix of ``path``).

    A motion read from a table and written to the same suffix in the same form (``form=None``)
    keeps every cell as read and replaces only the rotation cells of changed (frame, joint)
    cells; an Xsens export is written back in its own layout. Anything else is written fresh:
    long form ``frame, [time], joint, [parent], w, x, y, z`` (or ``rx, ry, rz, order``), wide
    form ``frame, [time], <joint>_w ...``; gaps are written as NaN.

    Parameters
    ----------
    motion : Motion
    path : path-like
        ``.csv`` or ``.parquet``.
    form : {"long", "wide"} or None
        None: the form the motion was read in (long for motions from other formats).
    overwrite : bool
        Replace an existing file.
    precision : int, optional
        Decimals for written values (default: shortest float64 round trip).
    rotations : {"quaternion", "euler"} or None
        Fresh writes: quaternions, or Euler angles in each joint's ``rotation_orders`` (degrees).
        None: Euler for motions read from Euler tables, else quaternions.

    Never writes over the motion's own input file.
    """
    target = Path(path)
    check_not_input(target, [motion.path])
    suffix = target.suffix.lower()
    if suffix not in (".csv", ".parquet"):
        raise ConfigError(
            f"table output must end in .csv or .parquet, got {target.suffix!r}", file=target
        )
    if form not in (None, "long", "wide"):
        raise ConfigError(f"unknown table form {form!r}; expected 'long' or 'wide'", file=target)
    if rotations not in (None, "quaternion", "euler"):
        raise ConfigError(
            f"unknown rotations {rotations!r}; expected 'quaternion' or 'euler'", file=target
        )
    raw = motion.raw
    layout = raw.get("layout")
    in_place = (
        motion.format == "table"
        and "grid" in raw
        and "frame_index" not in raw
        and raw.get("suffix") == suffix
        and (form is None or form == layout)
        and (rotations is None or rotations == raw.get("kind"))
        and raw["grid"] is not None
    )
    if in_place:
        grid = raw["grid"].copy()
        _apply_changes(grid, motion, precision)
        with atomic_path(target, overwrite=overwrite) as tmp:
            if isinstance(grid, _TextGrid):
                tmp.write_text(grid.dump(), encoding="utf-8", newline="")
            else:
                grid.df.to_parquet(tmp, engine="pyarrow", index=False)
        return target
    if form is None:
        form = layout if layout in ("long", "wide") else ("wide" if layout == "xsens" else "long")
    if rotations is None:
        rotations = "euler" if raw.get("kind") == "euler" else "quaternion"
    df = _fresh_frame(motion, form, rotations, target)
    with atomic_path(target, overwrite=overwrite) as tmp:
        if suffix == ".csv":
            fmt = None if precision is None else f"%.{precision}f"
            df.to_csv(tmp, index=False, float_format=fmt, na_rep="NaN", lineterminator="\n")
        else:
            if precision is not None:
                df = df.round(precision)
            df.to_parquet(tmp, engine="pyarrow", index=False)
    return target


def _frame_numbers(motion: Motion) -> NDArray[np.int64]:
    raw = motion.raw
    base = raw.get("frame_numbers")
    idx = raw.get("frame_index")
    if idx is not None:
        idx = np.asarray(idx, dtype=np.int64)
        if base is not None and len(idx) and idx.max() < len(base):
            return np.asarray(base, dtype=np.int64)[idx]
        return idx
    if base is not None and len(base) == motion.n_frames:
        return np.asarray(base, dtype=np.int64)
    return np.arange(motion.n_frames, dtype=np.int64)


def _euler_angles(motion: Motion, j: int, target: Path) -> NDArray[np.float64]:
    """Angles of joint ``j`` about X, Y, Z (degrees), ``(F, 3)``; NaN where not valid."""
    order = motion.rotation_orders[j]
    if order is None:
        raise ConfigError(
            f"joint {motion.joint_names[j]!r} has no Euler order; write rotations='quaternion'",
            file=target,
            joint=motion.joint_names[j],
        )
    if len(set(order)) != 3:
        raise ConfigError(
            f"joint {motion.joint_names[j]!r}: order {order!r} repeats an axis; rx/ry/rz "
            f"columns need three distinct axes (write rotations='quaternion')",
            file=target,
        )
    cols = motion.rotation_columns[j]
    if motion.values is not None and (cols >= 0).all():
        seq = motion.values[:, cols].astype(np.float64)
    else:
        seq = np.full((motion.n_frames, 3), np.nan)
        ok = motion.valid[:, j]
        seq[ok] = Q.as_euler(motion.quaternions[ok, j], order, degrees=True)
    seq = np.where(motion.valid[:, j, None], seq, np.nan)
    out = np.empty_like(seq)
    for k, a in enumerate(order):
        out[:, "XYZ".index(a)] = seq[:, k]
    return out


def _fresh_frame(motion: Motion, form: str, rotations: str, target: Path) -> pd.DataFrame:
    names = motion.joint_names
    bad = [n for n in names if any(ch in n for ch in ',"\n\r\t')]
    if bad and target.suffix.lower() == ".csv":
        raise ConfigError(
            f"joint name {bad[0]!r} contains a delimiter or quote; write parquet",
            file=target,
            joint=bad[0],
        )
    n_f, n_j = motion.n_frames, motion.n_joints
    fnum = _frame_numbers(motion)
    q = np.where(motion.valid[..., None], motion.quaternions, np.nan)
    has_time = np.isfinite(motion.frame_time) and motion.frame_time > 0
    if rotations == "euler":
        rot = np.stack([_euler_angles(motion, j, target) for j in range(n_j)], axis=1)  # (F,J,3)
        rcols = EULER_COLUMNS
    else:
        rot = q
        rcols = QUAT_COLUMNS
    if form == "long":
        data: dict[str, Any] = {"frame": np.repeat(fnum, n_j)}
        if has_time:
            data["time"] = np.repeat(fnum * motion.frame_time, n_j)
        data["joint"] = np.tile(np.asarray(names, dtype=object), n_f)
        if (motion.parents >= 0).any():
            pn = np.asarray([names[p] if p >= 0 else "" for p in motion.parents], dtype=object)
            data["parent"] = np.tile(pn, n_f)
        flat = rot.reshape(n_f * n_j, -1)
        for k, c in enumerate(rcols):
            data[c] = flat[:, k]
        if rotations == "euler":
            data["order"] = np.tile(np.asarray(motion.rotation_orders, dtype=object), n_f)
        return pd.DataFrame(data)
    data = {"frame": fnum}
    if has_time:
        data["time"] = fnum * motion.frame_time
    for j, n in enumerate(names):
        for k, c in enumerate(rcols):
            data[f"{n}_{c}"] = rot[:, j, k]
    return pd.DataFrame(data)
