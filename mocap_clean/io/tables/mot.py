"""OpenSim ``.mot`` coordinate files: :func:`read_mot` and :func:`write_mot`, header and unchanged
cells kept as read."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ...errors import ConfigError, ParseError
from ...motion import Motion
from ..atomic import atomic_path, check_not_input
from .assemble import _finish, _frame_time
from .grids import _read_text, _split_lines, _TextGrid
from .opensim import MOT_JOINTS, _axes_order, _chain
from .write import _apply_changes


def read_mot(
    path: str | os.PathLike[str],
    *,
    joints: Sequence[tuple[str, str | None, Sequence[tuple[str, Sequence[float]]]]] | None = None,
) -> Motion:
    """Read an OpenSim ``.mot`` coordinates file (header up to ``endheader``, tab-separated).

    Parameters
    ----------
    path : path-like
    joints : sequence, optional
        ``(joint, parent, ((coordinate, axis), ...))`` entries replacing :data:`MOT_JOINTS`.
        A joint has one coordinate (any axis) or three about distinct ±X/±Y/±Z axes.

    Returns
    -------
    Motion
        ``format="mot"``; one joint per table entry whose coordinates are all present;
        ``channels`` lists each joint's coordinates; ``rotation_orders`` is the intrinsic order of
        3-coordinate joints (``None`` for 1-coordinate joints); ``values`` is None (the angles
        stay in ``raw``); ``valid`` is False where a coordinate is not finite.
    """
    p = Path(path)
    lines, newline, trailing = _split_lines(_read_text(p))
    end = next((i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader"), None)
    if end is None:
        raise ParseError("no 'endheader' line: not an OpenSim .mot/.sto file", file=p)
    header = {}
    for ln in lines[:end]:
        k, eq, v = ln.partition("=")
        if eq:
            header[k.strip().lower()] = v.strip()
    col_line = next((i for i in range(end + 1, len(lines)) if lines[i].strip()), None)
    if col_line is None:
        raise ParseError("no column row after 'endheader'", file=p, line=end + 1)
    delim = "\t" if "\t" in lines[col_line] else None
    grid = _TextGrid(p, lines, newline, trailing, col_line, delim, pad=True)
    ncol_decl = header.get("ncolumns")
    if ncol_decl is not None and ncol_decl.isdigit() and int(ncol_decl) != len(grid.columns):
        raise ParseError(
            f"header says nColumns={ncol_decl} but the column row has {len(grid.columns)} columns",
            file=p,
            line=col_line + 1,
        )
    nrow_decl = header.get("nrows")
    if nrow_decl is not None and nrow_decl.isdigit() and int(nrow_decl) != grid.n_rows:
        raise ParseError(
            f"header says nRows={nrow_decl} but the file has {grid.n_rows} rows",
            file=p,
            line=col_line + 1 + grid.n_rows,
        )
    if grid.n_rows == 0:
        raise ParseError("no data rows", file=p)
    in_degrees = header.get("indegrees", "yes").strip().lower() not in ("no", "false", "0")
    numbers = np.stack([grid.numeric(c) for c in range(len(grid.columns))], axis=1)
    cols = {c: i for i, c in enumerate(grid.columns)}
    table = MOT_JOINTS if joints is None else joints
    present = [
        (jn, par, tuple(coords)) for jn, par, coords in table if all(c in cols for c, _ in coords)
    ]
    if not present:
        raise ParseError(
            "no joint of the coordinate table is complete in this file "
            f"(columns: {', '.join(grid.columns[:10])}...)",
            file=p,
        )
    names = [jn for jn, _, _ in present]
    parent_of = {jn: par for jn, par, _ in table}
    par_idx = []
    for jn in names:
        q = parent_of.get(jn)
        while q is not None and q not in names:
            q = parent_of.get(q)
        par_idx.append(-1 if q is None else names.index(q))
    n = grid.n_rows
    quats = np.empty((n, len(names), 4))
    orders: list[str | None] = []
    axes_list = []
    cell_cols = []
    scale = 1.0 if in_degrees else 180.0 / np.pi
    for j, (jn, _, coords) in enumerate(present):
        axes = np.asarray([a for _, a in coords], dtype=np.float64)
        axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
        ccols = np.asarray([cols[c] for c, _ in coords])
        orders.append(_axes_order(axes, jn, p)[0])
        ang = numbers[:, ccols] * scale
        quats[:, j] = _chain(axes, ang)
        axes_list.append(axes)
        cell_cols.append(ccols)
    times = numbers[:, cols["time"]] if "time" in cols else None
    ft = _frame_time(times, None)
    raw = {
        "format": "mot",
        "layout": "mot",
        "kind": "coordinates",
        "grid": grid,
        "rows": np.broadcast_to(np.arange(n)[:, None], (n, len(names))).copy(),
        "cell_columns": cell_cols,
        "axes": axes_list,
        "in_degrees": in_degrees,
        "header": lines[: end + 1],
        "suffix": ".mot",
    }
    channels = [tuple(c for c, _ in coords) for _, _, coords in present]
    return _finish(
        names, np.asarray(par_idx), quats, ft, orders, None, None, p, raw, channels=channels
    )


def write_mot(
    motion: Motion,
    path: str | os.PathLike[str],
    *,
    overwrite: bool = False,
    precision: int | None = None,
) -> Path:
    """Write a motion read by :func:`read_mot` back to ``.mot``: header and unchanged cells as read.

    Coordinates of changed (frame, joint) cells are recomputed from ``motion.quaternions``
    (see the package docstring for 1-coordinate joints). ``precision`` sets the decimals of new
    cells (default: shortest float64 round trip). Returns the path written. Never writes over the
    motion's own input file.
    """
    target = Path(path)
    check_not_input(target, [motion.path])
    raw = motion.raw
    if raw.get("layout") != "mot" or "grid" not in raw or "frame_index" in raw:
        raise ConfigError(
            "only a motion read from a .mot file (all frames) can be written as "
            ".mot; use write_table for others",
            file=target,
        )
    grid = raw["grid"].copy()
    _apply_changes(grid, motion, precision)
    with atomic_path(target, overwrite=overwrite) as tmp:
        tmp.write_text(grid.dump(), encoding="utf-8", newline="")
    return target
