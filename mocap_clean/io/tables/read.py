"""Long and wide tables (CSV or parquet) to a Motion: :func:`read_table`, which also hands Xsens
exports on, with form detection, Euler orders and parents."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from rigidmap import quaternion as Q

from ...errors import ConfigError, ParseError
from ...motion import Motion
from .assemble import _finish, _frame_time, _quaternion_cells
from .grids import _FrameGrid, _read_parquet, _read_text, _split_lines, _TextGrid
from .xsens import _find_xsens_columns, _sep_hint, _xsens_motion

#: Long-form quaternion columns (scalar first) and wide-form suffixes ``<joint>_w`` ...
QUAT_COLUMNS: tuple[str, ...] = ("w", "x", "y", "z")
#: Long-form Euler columns: angles in degrees about the X, Y and Z axes (not in order sequence).
EULER_COLUMNS: tuple[str, ...] = ("rx", "ry", "rz")
_FORMS = ("auto", "long", "wide", "xsens")


def read_table(
    path: str | os.PathLike[str],
    *,
    form: str = "auto",
    order: str | Mapping[str, str] | None = None,
    joint: str | None = None,
    frame_rate: float | None = None,
    parents: Mapping[str, str | None] | Sequence[int] | None = None,
) -> Motion:
    """Read a long or wide CSV/parquet table, or an Xsens DOT quaternion export.

    Parameters
    ----------
    path : path-like
        ``.csv`` or ``.parquet``.
    form : {"auto", "long", "wide", "xsens"}
        Table layout (see the package docstring); ``"auto"`` detects it.
    order : str or dict, optional
        Intrinsic Euler order (``"ZXY"``) for Euler tables without an ``order`` column; a dict
        gives one per joint.
    joint : str, optional
        Joint name of an Xsens export (default: from the file name).
    frame_rate : float, optional
        Frames per second when the table has no ``time`` column (Xsens: no ``SampleTimeFine``).
        Without either, ``frame_time`` is NaN (unknown), or 1/60 s for Xsens.
    parents : dict or sequence of int, optional
        Parent of each joint (name → parent name, ``None`` for a root; or indices). A long
        table's ``parent`` column is used when this is not given.

    Returns
    -------
    Motion
        ``format="table"``; quaternions ``(F, J, 4)``; for Euler tables ``values`` ``(F, 3J)``
        holds the angles in each joint's order sequence (degrees).

    Raises
    ------
    ParseError
        Malformed file; the message names the file, line (CSV) or row (parquet), frame, joint.
    ConfigError
        A bad option (unknown form, Euler order missing or invalid).
    """
    p = Path(path)
    if form not in _FORMS:
        raise ConfigError(
            f"unknown table form {form!r}; expected one of {', '.join(_FORMS)}", file=p
        )
    suffix = p.suffix.lower()
    if suffix == ".parquet":
        if form == "xsens":
            raise ConfigError("an Xsens export is a CSV file, not parquet", file=p)
        grid: _TextGrid | _FrameGrid = _read_parquet(p)
    else:
        lines, newline, trailing = _split_lines(_read_text(p))
        xs = _find_xsens_columns(lines)
        if form == "xsens" and xs is None:
            raise ParseError(
                "no Xsens column row (starting PacketCounter or SampleTimeFine) found", file=p
            )
        if xs is not None and form in ("auto", "xsens"):
            delim = _sep_hint(lines) or ","
            grid = _TextGrid(p, lines, newline, trailing, xs, delim)
            return _xsens_motion(grid, lines[:xs], joint=joint, frame_rate=frame_rate)
        first = next((i for i, ln in enumerate(lines) if ln.strip()), None)
        if first is None:
            raise ParseError("empty file", file=p)
        delim = ","
        if lines[first].lstrip("\ufeff").startswith("sep="):
            delim = lines[first].lstrip("\ufeff")[4:] or ","
            first = next((i for i in range(first + 1, len(lines)) if lines[i].strip()), None)
            if first is None:
                raise ParseError("no column row after the sep= line", file=p)
        grid = _TextGrid(p, lines, newline, trailing, first, delim)
    if form == "auto":
        form = _detect_form(grid)
    if form == "long":
        return _long_motion(grid, order=order, frame_rate=frame_rate, parents=parents)
    if form == "wide":
        return _wide_motion(grid, order=order, frame_rate=frame_rate, parents=parents)
    raise ConfigError("an Xsens export is read from CSV only", file=p)


def _detect_form(grid: _TextGrid | _FrameGrid) -> str:
    cols = set(grid.columns)
    if "joint" in cols:
        return "long"
    if any(_wide_split(c) is not None for c in grid.columns):
        return "wide"
    raise ParseError(
        "cannot tell the table form: expected a 'joint' column (long form) or "
        "'<joint>_w/_x/_y/_z' or '<joint>_rx/_ry/_rz' columns (wide form)",
        file=grid.path,
        line=getattr(grid, "column_line", -1) + 1 or None,
    )


_WIDE_SUFFIXES = ("_rx", "_ry", "_rz", "_w", "_x", "_y", "_z")


def _wide_split(col: str) -> tuple[str, str] | None:
    for s in _WIDE_SUFFIXES:
        if col.endswith(s) and len(col) > len(s):
            return col[: -len(s)], s[1:]
    return None


def _check_order(order: Any, joint: str, path: Path) -> str:
    try:
        o = Q.check_seq(str(order).strip())
    except ValueError as exc:
        raise ConfigError(f"joint {joint!r}: {exc}", file=path) from None
    if len(set(o)) != 3:
        # rx, ry, rz name one angle per axis, so the order must use each axis once.
        raise ConfigError(
            f"joint {joint!r}: Euler tables need an order with three distinct axes (Tait-Bryan, "
            f"e.g. 'ZXY'), got {o!r}",
            file=path,
        )
    return o


def _order_for(order: str | Mapping[str, str] | None, joint: str, path: Path) -> str:
    if order is None:
        raise ConfigError(
            f"joint {joint!r} has Euler angles but no order; add an 'order' column or pass "
            f"order='ZXY' (or a dict per joint)",
            file=path,
        )
    if isinstance(order, Mapping):
        if joint not in order:
            raise ConfigError(f"no Euler order given for joint {joint!r}", file=path)
        return _check_order(order[joint], joint, path)
    return _check_order(order, joint, path)


def _resolve_parents(
    names: list[str],
    parents: Mapping[str, str | None] | Sequence[int] | None,
    path: Path,
) -> NDArray[np.int64]:
    j = len(names)
    if parents is None:
        return np.full(j, -1, dtype=np.int64)
    if isinstance(parents, Mapping):
        out = np.full(j, -1, dtype=np.int64)
        for i, n in enumerate(names):
            par = parents.get(n)
            if par is None or str(par).strip() in ("", "-1", "None", "none"):
                continue
            if par not in names:
                raise ParseError(
                    f"parent {par!r} of joint {n!r} is not a joint of the table", file=path, joint=n
                )
            out[i] = names.index(par)
    else:
        out = np.asarray(parents, dtype=np.int64).reshape(-1)
        if out.shape != (j,):
            raise ConfigError(f"expected {j} parent indices, got {out.shape[0]}", file=path)
    bad = np.flatnonzero((out >= np.arange(j)) | (out < -1))
    if bad.size:
        n = names[int(bad[0])]
        raise ParseError(
            "its parent must be an earlier joint (joints are in order of first appearance)",
            file=path,
            joint=n,
        )
    return out


def _long_motion(grid, *, order, frame_rate, parents) -> Motion:
    path = grid.path
    cols = {c: i for i, c in enumerate(grid.columns)}
    for need in ("frame", "joint"):
        if need not in cols:
            raise ParseError(f"long table without a {need!r} column", file=path)
    n = grid.n_rows
    if n == 0:
        raise ParseError("table has no data rows", file=path)
    fval = grid.numeric(cols["frame"])
    bad = ~np.isfinite(fval) | (fval != np.round(fval))
    if bad.any():
        r = int(np.flatnonzero(bad)[0])
        raise ParseError(
            f"frame number must be an integer, got {fval[r]!r}", file=path, **grid.where(r)
        )
    fnum = fval.astype(np.int64)
    jtext = grid.text(cols["joint"])
    empty = jtext == ""
    if empty.any():
        r = int(np.flatnonzero(empty)[0])
        raise ParseError("empty joint name", file=path, **grid.where(r))
    jidx, uniq = pd.factorize(pd.Series(jtext, dtype=object), sort=False)
    names = [str(u) for u in uniq]
    jidx = np.asarray(jidx, dtype=np.int64)
    f0, f1 = int(fnum.min()), int(fnum.max())
    n_frames = f1 - f0 + 1
    if n_frames > 4 * n + 1000:
        raise ParseError(
            f"frame numbers span {f0}..{f1} but the table has only {n} rows", file=path
        )
    fi = fnum - f0
    n_j = len(names)
    lin = fi * n_j + jidx
    rows = np.full(n_frames * n_j, -1, dtype=np.int64)
    order_rows = np.argsort(lin, kind="stable")
    sl = lin[order_rows]
    dup = np.flatnonzero(sl[1:] == sl[:-1])
    if dup.size:
        r = int(order_rows[dup[0] + 1])
        raise ParseError(
            "duplicate row for this (frame, joint)",
            file=path,
            frame=int(fnum[r]),
            joint=names[int(jidx[r])],
            **grid.where(r),
        )
    rows[lin] = np.arange(n)
    rows = rows.reshape(n_frames, n_j)
    frame_numbers = np.arange(f0, f1 + 1, dtype=np.int64)

    # Parents: option first, then a 'parent' column (one value per joint).
    if parents is None and "parent" in cols:
        ptext = grid.text(cols["parent"])
        ptext = np.where(np.isin(ptext, ["", "-1", "None", "none", "nan", "NaN"]), "", ptext)
        pmap = {
            k: (v or None) for k, v in _one_per_joint(jidx, ptext, names, "parents", grid).items()
        }
        par = _resolve_parents(names, pmap, path)
    else:
        par = _resolve_parents(names, parents, path)

    has_q = all(c in cols for c in QUAT_COLUMNS)
    has_e = all(c in cols for c in EULER_COLUMNS)
    if not has_q and not has_e:
        raise ParseError(
            "long table needs quaternion columns w, x, y, z or Euler columns "
            "rx, ry, rz (degrees about X, Y, Z) plus an order",
            file=path,
        )
    quats = np.full((n_frames, n_j, 4), np.nan)
    values = None
    rotation_columns = None
    orders: list[str | None] = [None] * n_j
    if has_q:
        kind = "quaternion"
        qcols = [cols[c] for c in QUAT_COLUMNS]
        comps = np.stack([grid.numeric(c) for c in qcols], axis=1)
        quats[fi, jidx] = _quaternion_cells(
            grid, comps, np.arange(n), frame_numbers, fi, jidx, names
        )
        file_q = np.full((n_frames, n_j, 4), np.nan)
        file_q[fi, jidx] = comps
        cell_cols = [np.asarray(qcols)] * n_j
    else:
        kind = "euler"
        file_q = None
        ecols = [cols[c] for c in EULER_COLUMNS]
        ang = np.stack([grid.numeric(c) for c in ecols], axis=1)  # about X, Y, Z
        omap: dict[str, str] = {}
        if "order" in cols:
            otext = grid.text(cols["order"])
            given = otext != ""  # gap rows may leave the order empty
            omap = _one_per_joint(
                jidx[given], otext[given], names, "Euler orders", grid, rows=np.flatnonzero(given)
            )
        orders = [
            _check_order(omap[nm], nm, path) if nm in omap else _order_for(order, nm, path)
            for nm in names
        ]
        values = np.full((n_frames, 3 * n_j), np.nan)
        rotation_columns = np.arange(3 * n_j, dtype=np.int64).reshape(n_j, 3)
        cell_cols = []
        for j, o in enumerate(orders):
            seq = ["XYZ".index(a) for a in o]
            cell_cols.append(np.asarray([ecols[k] for k in seq]))
            sel = jidx == j
            values[fi[sel][:, None], rotation_columns[j][None, :]] = ang[sel][:, seq]
        ok = np.isfinite(values).reshape(n_frames, n_j, 3).all(axis=-1)
        for o in set(orders):
            js = [j for j in range(n_j) if orders[j] == o]
            block = values.reshape(n_frames, n_j, 3)[:, js]
            m = ok[:, js]
            qq = np.full((*block.shape[:2], 4), np.nan)
            qq[m] = Q.from_euler(o, block[m], degrees=True)
            quats[:, js] = qq

    times = None
    if "time" in cols:
        t = grid.numeric(cols["time"])
        times = np.full(n_frames, np.nan)
        times[fi] = t
    ft = _frame_time(times, frame_rate)
    raw = {
        "layout": "long",
        "kind": kind,
        "grid": grid,
        "rows": rows,
        "cell_columns": cell_cols,
        "file_quaternions": file_q,
        "frame_numbers": frame_numbers,
        "suffix": path.suffix.lower(),
    }
    return _finish(names, par, quats, ft, orders, values, rotation_columns, path, raw)


def _one_per_joint(jidx, text, names, what, grid, rows=None) -> dict[str, str]:
    """The single value a per-row column holds for each joint; ParseError when a joint has two."""
    df = pd.DataFrame({"j": jidx, "v": text}).drop_duplicates()
    dup = df["j"].duplicated(keep=False).to_numpy()
    if dup.any():
        j = int(df["j"].to_numpy()[dup][0])
        vals = df["v"].to_numpy()[df["j"].to_numpy() == j]
        k = int(np.flatnonzero((jidx == j) & (text == vals[1]))[0])
        r = k if rows is None else int(rows[k])
        raise ParseError(
            f"joint has two {what} ({vals[0]!r} and {vals[1]!r})",
            file=grid.path,
            joint=names[j],
            **grid.where(r),
        )
    return {names[int(j)]: str(v) for j, v in zip(df["j"], df["v"], strict=True)}


def _wide_motion(grid, *, order, frame_rate, parents) -> Motion:
    path = grid.path
    cols = {c: i for i, c in enumerate(grid.columns)}
    groups: dict[str, dict[str, int]] = {}
    for i, c in enumerate(grid.columns):
        if c in ("frame", "time"):
            continue
        sp = _wide_split(c)
        if sp is not None:
            groups.setdefault(sp[0], {})[sp[1]] = i
    names: list[str] = []
    kinds: list[str] = []
    for jn, g in groups.items():
        if all(k in g for k in QUAT_COLUMNS):
            kinds.append("quaternion")
        elif all(k in g for k in EULER_COLUMNS):
            kinds.append("euler")
        elif set(g) <= {"x", "y", "z"}:
            continue  # e.g. positions <joint>_x/_y/_z without _w: not a rotation, kept as text
        else:
            missing = [k for k in (QUAT_COLUMNS if "w" in g else EULER_COLUMNS) if k not in g]
            raise ParseError(
                f"incomplete rotation columns: missing {', '.join(jn + '_' + m for m in missing)}",
                file=path,
                joint=jn,
                line=getattr(grid, "column_line", -1) + 1 or None,
            )
        names.append(jn)
    if not names:
        raise ParseError("wide table without rotation columns", file=path)
    n = grid.n_rows
    if n == 0:
        raise ParseError("table has no data rows", file=path)
    n_j = len(names)
    frame_numbers = np.arange(n, dtype=np.int64)
    if "frame" in cols:
        fv = grid.numeric(cols["frame"])
        if np.isfinite(fv).all() and (fv == np.round(fv)).all():
            frame_numbers = fv.astype(np.int64)
    quats = np.full((n, n_j, 4), np.nan)
    file_q = np.full((n, n_j, 4), np.nan)
    orders: list[str | None] = [None] * n_j
    any_euler = "euler" in kinds
    values = np.full((n, 3 * n_j), np.nan) if any_euler else None
    rotation_columns = np.full((n_j, 3), -1, dtype=np.int64)
    cell_cols = []
    all_rows = np.arange(n)
    for j, (jn, kind) in enumerate(zip(names, kinds, strict=True)):
        g = groups[jn]
        if kind == "quaternion":
            qc = [g[k] for k in QUAT_COLUMNS]
            comps = np.stack([grid.numeric(c) for c in qc], axis=1)
            file_q[:, j] = comps
            quats[:, j] = _quaternion_cells(
                grid, comps, all_rows, frame_numbers, all_rows, np.full(n, j), names
            )
            cell_cols.append(np.asarray(qc))
        else:
            o = _order_for(order, jn, path)
            orders[j] = o
            seq = [g["r" + a.lower()] for a in o]
            ang = np.stack([grid.numeric(c) for c in seq], axis=1)
            rotation_columns[j] = np.arange(3 * j, 3 * j + 3)
            values[:, 3 * j : 3 * j + 3] = ang
            ok = np.isfinite(ang).all(axis=1)
            quats[ok, j] = Q.from_euler(o, ang[ok], degrees=True)
            cell_cols.append(np.asarray(seq))
    ft = _frame_time(grid.numeric(cols["time"]) if "time" in cols else None, frame_rate)
    raw = {
        "layout": "wide",
        "kind": "euler" if all(k == "euler" for k in kinds) else "quaternion",
        "joint_kinds": kinds,
        "grid": grid,
        "rows": np.broadcast_to(all_rows[:, None], (n, n_j)).copy(),
        "cell_columns": cell_cols,
        "file_quaternions": file_q,
        "frame_numbers": frame_numbers,
        "suffix": path.suffix.lower(),
    }
    par = _resolve_parents(names, parents, path)
    return _finish(
        names, par, quats, ft, orders, values, rotation_columns if any_euler else None, path, raw
    )
