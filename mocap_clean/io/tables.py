"""Tables in and out: long/wide CSV and parquet, Xsens DOT exports, OpenSim ``.mot`` coordinates.

Table rules
-----------
Long form
    One row per (frame, joint): columns ``frame`` (integer) and ``joint`` (name), then either a
    quaternion ``w, x, y, z`` (scalar first) or three Euler angles ``rx, ry, rz`` in degrees.
    **``rx, ry, rz`` are always the angles about the X, Y and Z axes**, whatever the order; the
    order (intrinsic, upper case, e.g. ``"ZXY"``: rotate about Z, then the new X, then the new Y)
    comes from an ``order`` column (one value per joint) or the ``order=`` argument (a string
    for every joint or a dict ``{joint: order}``); the column wins when both are given.
    Optional columns: ``time`` (seconds, gives the frame time) and ``parent`` (the joint's
    parent name, empty for a root). Frames run from the smallest to the largest frame number;
    a (frame, joint) without a row, or with a NaN/empty value, is a gap (``valid`` False).
Wide form
    One row per frame: optional ``frame`` and ``time``, then per joint ``<joint>_w, <joint>_x,
    <joint>_y, <joint>_z`` or ``<joint>_rx, <joint>_ry, <joint>_rz``. Joint names may contain
    underscores: the suffix is taken from the right. Other columns are kept and written back.
    Parents come from ``parents=`` (a dict ``{joint: parent}`` or a list of indices); without it
    every joint is a root (``-1``). Row ``i`` is frame ``i``.
Xsens DOT export
    ``key:,value`` header lines, then a column row starting ``PacketCounter``/``SampleTimeFine``;
    ``Quat_W, Quat_X, Quat_Y, Quat_Z`` give one joint, named by ``joint=`` or from the file name
    (``xsens_dot_pelvis_quat.csv`` → ``"pelvis"``: the stem's ``_``/``-`` parts without
    ``xsens``, ``dot``, ``quat``, ``quaternion``, ``export``). Frame time from ``SampleTimeFine``
    (µs), else the ``OutputRate`` header, else ``frame_rate=``, else 60 Hz. All other columns
    (``FreeAcc_*``, ``Status``, ...) stay in ``motion.raw`` and are written back as read.

Quaternions are normalised (those already unit to within a few ulps keep their bits, so a
write → read round trip is exact) and made sign-continuous along time. A NaN (``nan``/``NaN``) or
empty component makes the cell a gap; a zero-norm quaternion or an infinite value is malformed
input and raises :class:`~mocap_clean.ParseError` naming the file, the line (CSV; the row for
parquet), the frame and the joint; any other non-number in a column the reader interprets (frame,
time, rotations; Xsens ``PacketCounter``/``SampleTimeFine``) raises a ParseError naming the line
and the column. Other columns are carried as text. CSV cells are split on the delimiter (``,``;
a leading Excel ``sep=`` line sets another); quotes are not interpreted, so a quoted cell holding
the delimiter is not supported.

Writing back (:func:`write_table` on a motion read from a table, same suffix and form): every line
is reproduced from the text as read, and only the rotation cells of changed (frame, joint) cells
are replaced — quaternions with the sign nearest the file's original value, Euler angles with
the triple nearest the original angles. Changed values are written with ``repr`` (float64 round
trip) or ``precision`` decimals. Parquet values are float64, so they round-trip exactly anyway.

OpenSim ``.mot``
----------------
Header lines up to ``endheader`` are kept verbatim; ``inDegrees=no`` means radians. Coordinates
map to joints through :data:`MOT_JOINTS`, a table of OpenSim's gait models (gait2392 / gait2354 /
Hamner 2010 full body). An OpenSim ``CustomJoint`` applies its rotation axes as a
body-fixed (intrinsic) sequence ``rotation1, rotation2, rotation3``, so a joint's rotation is
``exp(a1·q1) · exp(a2·q2) · exp(a3·q3)``. Checked against ``Gait2392_Simbody/subject01.osim``
(opensim-models): ``ground_pelvis`` = tilt about Z, list about X, rotation about Y; ``hip_r`` =
flexion Z, adduction X, rotation Y (intrinsic ``"ZXY"``); ``knee_r`` = Z. The ankle and subtalar
axes are the model's oblique axes (``ankle_angle_r`` about (−0.10501355, −0.17402245, 0.97912632),
``subtalar_angle_r`` about (0.78717961, 0.60474746, −0.12094949), the gait2392 values as quoted
in public analysis scripts of that model, not read from the ``.osim`` here);
the left side mirrors the right through the sagittal (XY) plane, so an axis (x, y, z) becomes
(−x, −y, z): ``hip_l`` adduction about −X and rotation about −Y (the mirror rule is how the
models are built; the left-side axes were not read from the ``.osim`` here). The mtp axis
(−0.5809544, 0, 0.81393611) and the shoulder (``arm_flex/add/rot``, Z/X/Y like the hip) follow the
same models but were not re-checked against the ``.osim`` files here. Elbow, forearm and wrist
coordinates (``elbow_flex``, ``pro_sup``, ``wrist_*``) are model-specific oblique axes and are not
mapped; like translations (``pelvis_tx``) and every coordinate missing from the table, they are
carried in ``motion.raw`` and written back untouched. A joint is built only when all of its
coordinates are present. Pass ``joints=`` to :func:`read_mot` for another model.

:func:`write_mot` writes the header verbatim and every cell as read, except the coordinates of
changed joints: a 3-coordinate joint gets the Euler triple nearest the original angles; **a
1-coordinate joint gets the twist of the corrected rotation about its axis** (the corrected
rotation is projected onto the joint's axis: the nearest rotation that joint can take; any
off-axis part of the correction is dropped), unwrapped to the turn nearest the original angle.
New cells are right-aligned to the original cell width. ``valid`` is False for a joint in a frame
where any of its coordinates is not finite. Every column of a ``.mot`` must be numeric.
"""

from __future__ import annotations

import csv
import io
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from rigidmap import quaternion as Q

from ..errors import ConfigError, ParseError
from ..motion import Motion
from .atomic import atomic_path, check_not_input

__all__ = [
    "EULER_COLUMNS",
    "MOT_JOINTS",
    "QUAT_COLUMNS",
    "read_mot",
    "read_table",
    "write_mot",
    "write_table",
]

#: Long-form quaternion columns (scalar first) and wide-form suffixes ``<joint>_w`` ...
QUAT_COLUMNS: tuple[str, ...] = ("w", "x", "y", "z")
#: Long-form Euler columns: angles in degrees about the X, Y and Z axes (not in order sequence).
EULER_COLUMNS: tuple[str, ...] = ("rx", "ry", "rz")
XSENS_QUAT_COLUMNS: tuple[str, ...] = ("Quat_W", "Quat_X", "Quat_Y", "Quat_Z")

_X = (1.0, 0.0, 0.0)
_Y = (0.0, 1.0, 0.0)
_Z = (0.0, 0.0, 1.0)
_NX = (-1.0, 0.0, 0.0)
_NY = (0.0, -1.0, 0.0)

#: OpenSim coordinates → joints: ``(joint, parent, ((coordinate, axis), ...))``; axes in the
#: parent frame, applied as a body-fixed sequence. See the module docstring for the sources.
MOT_JOINTS: tuple[
    tuple[str, str | None, tuple[tuple[str, tuple[float, float, float]], ...]], ...
] = (
    ("pelvis", None, (("pelvis_tilt", _Z), ("pelvis_list", _X), ("pelvis_rotation", _Y))),
    ("hip_r", "pelvis", (("hip_flexion_r", _Z), ("hip_adduction_r", _X), ("hip_rotation_r", _Y))),
    ("knee_r", "hip_r", (("knee_angle_r", _Z),)),
    ("ankle_r", "knee_r", (("ankle_angle_r", (-0.10501355, -0.17402245, 0.97912632)),)),
    ("subtalar_r", "ankle_r", (("subtalar_angle_r", (0.78717961, 0.60474746, -0.12094949)),)),
    ("mtp_r", "subtalar_r", (("mtp_angle_r", (-0.5809544, 0.0, 0.81393611)),)),
    ("hip_l", "pelvis", (("hip_flexion_l", _Z), ("hip_adduction_l", _NX), ("hip_rotation_l", _NY))),
    ("knee_l", "hip_l", (("knee_angle_l", _Z),)),
    ("ankle_l", "knee_l", (("ankle_angle_l", (0.10501355, 0.17402245, 0.97912632)),)),
    ("subtalar_l", "ankle_l", (("subtalar_angle_l", (-0.78717961, -0.60474746, -0.12094949)),)),
    ("mtp_l", "subtalar_l", (("mtp_angle_l", (0.5809544, 0.0, 0.81393611)),)),
    (
        "lumbar",
        "pelvis",
        (("lumbar_extension", _Z), ("lumbar_bending", _X), ("lumbar_rotation", _Y)),
    ),
    ("shoulder_r", "lumbar", (("arm_flex_r", _Z), ("arm_add_r", _X), ("arm_rot_r", _Y))),
    ("shoulder_l", "lumbar", (("arm_flex_l", _Z), ("arm_add_l", _NX), ("arm_rot_l", _NY))),
)

_NAN_TOKENS = frozenset({"", "nan", "+nan", "-nan"})
#: Cells read as NaN (gaps) in CSV; any other non-number is an error.
_NAN_SPELLINGS = frozenset({"", "nan", "NaN", "NAN", "-nan", "+nan", "-NaN", "+NaN"})
#: CSV columns read as text (not numbers).
_TEXT_COLUMNS = frozenset({"joint", "parent", "order"})
_XSENS_FIRST = ("PacketCounter", "SampleTimeFine")
_NAME_NOISE = frozenset({"xsens", "dot", "quat", "quaternion", "quaternions", "export"})
_FORMS = ("auto", "long", "wide", "xsens")
#: A quaternion shorter than this is malformed (not a gap).
_ZERO_NORM = 1e-9
#: Quaternions whose norm is within this of 1 are not rescaled (a few float64 ulps).
_UNIT_TOL = 8 * np.finfo(np.float64).eps


# ----------------------------------------------------------------------------------------- grids
class _TextGrid:
    """A delimited text table: its lines as read, parsed columns, and edits to rows.

    The numbers are parsed once by pandas' C reader (correctly rounded float64); a row is split
    into tokens only when one of its cells is replaced, and only edited rows are rebuilt on
    output, so every other line is written back exactly as read.
    """

    def __init__(
        self,
        path: Path,
        lines: list[str],
        newline: str,
        trailing: bool,
        column_line: int,
        delim: str | None,
        pad: bool = False,
    ) -> None:
        self.path = path
        self.lines = lines
        self.newline = newline
        self.trailing = trailing
        self.column_line = column_line
        self.delim = delim
        self.pad = pad
        header = lines[column_line].lstrip("\ufeff")
        self.columns = [c.strip() for c in _split(header, delim)]
        n_col = len(self.columns)
        idx = [i for i in range(column_line + 1, len(lines)) if lines[i].strip()]
        self.line_index = np.asarray(idx, dtype=np.int64)
        data = [lines[i].rstrip("\r") for i in idx]
        if delim is None:
            lens = np.fromiter((len(ln.split()) for ln in data), np.int64, len(data))
        else:
            lens = np.fromiter((ln.count(delim) for ln in data), np.int64, len(data)) + 1
        bad = np.flatnonzero(lens != n_col)
        if bad.size:
            r = int(bad[0])
            raise ParseError(
                f"expected {n_col} values (one per column), found {int(lens[r])}",
                file=path,
                line=int(self.line_index[r]) + 1,
            )
        cr = [k for k, ln in enumerate(data) if "\r" in ln]
        if cr:
            raise ParseError(
                "carriage return inside a line", file=path, line=int(self.line_index[cr[0]]) + 1
            )
        if data:
            text_cols = {i: str for i, c in enumerate(self.columns) if c in _TEXT_COLUMNS}
            if delim is None:
                sep, engine = r"\s+", "c"
            elif len(delim) == 1:
                sep, engine = delim, "c"
            else:
                sep, engine = re.escape(delim), "python"
            try:
                self.df = pd.read_csv(
                    io.StringIO("\n".join(data)),
                    sep=sep,
                    engine=engine,
                    header=None,
                    names=list(range(n_col)),
                    dtype=text_cols or None,
                    na_values=sorted(_NAN_SPELLINGS),
                    keep_default_na=False,
                    quoting=csv.QUOTE_NONE,
                    skip_blank_lines=False,
                )
            except (pd.errors.ParserError, ValueError) as exc:
                raise ParseError(
                    f"cannot split the table into columns ({exc})", file=path
                ) from None
            if len(self.df) != len(data):
                raise ParseError(
                    f"{len(data)} data lines but {len(self.df)} rows were read", file=path
                )
        else:
            self.df = pd.DataFrame({i: pd.Series(dtype=object) for i in range(n_col)})
        self.edits: dict[int, list[str]] = {}
        self.extra: list[list[str]] = []

    @property
    def n_rows(self) -> int:
        return len(self.df)

    def copy(self) -> _TextGrid:
        new = object.__new__(_TextGrid)
        new.__dict__.update(self.__dict__)
        new.edits = {r: list(t) for r, t in self.edits.items()}
        new.extra = [list(t) for t in self.extra]
        return new

    def where(self, row: int) -> dict[str, Any]:
        return {"line": int(self.line_index[row]) + 1} if row < len(self.line_index) else {}

    def text(self, col: int) -> NDArray[np.object_]:
        s = self.df[col]
        return s.astype(object).where(s.notna(), "").astype(str).str.strip().to_numpy(dtype=object)

    def numeric(self, col: int) -> NDArray[np.float64]:
        """Column as float64; NaN for empty/NaN cells; ParseError at the first other bad cell."""
        s = self.df[col]
        if pd.api.types.is_numeric_dtype(s) and not pd.api.types.is_bool_dtype(s):
            out = s.to_numpy(dtype=np.float64, na_value=np.nan)
            _check_finite(out, self, col)
            return out
        tok = s.astype(object).where(s.notna(), "").to_numpy(dtype=object)
        return _to_float(tok, self, col)

    def _row(self, r: int) -> list[str]:
        if r >= len(self.line_index):
            return self.extra[r - len(self.line_index)]
        if r not in self.edits:
            self.edits[r] = _split(self.lines[int(self.line_index[r])].rstrip("\r"), self.delim)
        return self.edits[r]

    def set_numbers(
        self, rows: NDArray[np.int64], col: int, values: NDArray[np.float64], precision: int | None
    ) -> None:
        for r, v in zip(rows.tolist(), values.tolist(), strict=True):
            tok = self._row(r)
            s = _format(v, precision)
            tok[col] = s.rjust(len(tok[col])) if self.pad else s

    def append_row(self, cells: Mapping[int, str]) -> int:
        self.extra.append([cells.get(c, "") for c in range(len(self.columns))])
        return len(self.line_index) + len(self.extra) - 1

    def dump(self) -> str:
        lines = list(self.lines)
        joiner = "\t" if self.delim is None else self.delim
        for r, tok in self.edits.items():
            lines[int(self.line_index[r])] = joiner.join(tok)
        lines.extend(joiner.join(t) for t in self.extra)
        out = self.newline.join(lines)
        return out + self.newline if self.trailing or self.extra else out


class _FrameGrid:
    """A parquet table (a DataFrame); values are float64 already, so no token bookkeeping."""

    def __init__(self, path: Path, df: pd.DataFrame) -> None:
        self.path = path
        self.df = df.reset_index(drop=True)
        self.columns = [str(c).strip() for c in self.df.columns]

    @property
    def n_rows(self) -> int:
        return len(self.df)

    def copy(self) -> _FrameGrid:
        return _FrameGrid(self.path, self.df.copy())

    def where(self, row: int) -> dict[str, Any]:
        return {}

    def text(self, col: int) -> NDArray[np.object_]:
        s = self.df.iloc[:, col]
        return s.astype(object).where(s.notna(), "").astype(str).str.strip().to_numpy(dtype=object)

    def numeric(self, col: int) -> NDArray[np.float64]:
        s = self.df.iloc[:, col]
        if pd.api.types.is_bool_dtype(s) or not pd.api.types.is_numeric_dtype(s):
            tok = s.astype(object).where(s.notna(), "").astype(str).to_numpy(dtype=object)
            return _to_float(tok, self, col)
        out = s.to_numpy(dtype=np.float64, na_value=np.nan)
        _check_finite(out, self, col)
        return out

    def set_numbers(
        self, rows: NDArray[np.int64], col: int, values: NDArray[np.float64], precision: int | None
    ) -> None:
        name = self.df.columns[col]
        if not pd.api.types.is_float_dtype(self.df[name]):
            self.df[name] = self.df[name].astype(np.float64)
        if precision is not None:
            values = np.round(values, precision)
        self.df.loc[rows, name] = values

    def append_row(self, cells: Mapping[int, str]) -> int:
        row = {}
        for c, name in enumerate(self.df.columns):
            v = cells.get(c)
            if v is None:
                row[name] = np.nan if pd.api.types.is_numeric_dtype(self.df[name]) else None
            elif pd.api.types.is_numeric_dtype(self.df[name]):
                row[name] = float(v)
            else:
                row[name] = v
        self.df = pd.concat([self.df, pd.DataFrame([row])], ignore_index=True)
        return self.n_rows - 1


def _split(line: str, delim: str | None) -> list[str]:
    return line.split() if delim is None else line.rstrip("\r").split(delim)


def _to_float(
    tok: NDArray[np.object_], grid: _TextGrid | _FrameGrid, col: int
) -> NDArray[np.float64]:
    vals = pd.to_numeric(pd.Series(tok, dtype=object), errors="coerce").to_numpy(dtype=np.float64)
    nan = np.isnan(vals)
    if nan.any():
        spelled = pd.Series(tok[nan], dtype=object).astype(str).str.strip().str.lower()
        bad = ~spelled.isin(_NAN_TOKENS).to_numpy()
        if bad.any():
            r = int(np.flatnonzero(nan)[np.flatnonzero(bad)[0]])
            where = grid.where(r)
            row_txt = "" if where else f"row {r}, "
            raise ParseError(
                f"{row_txt}non-numeric value {str(tok[r]).strip()!r} in column "
                f"{grid.columns[col]!r}",
                file=grid.path,
                **where,
            )
    _check_finite(vals, grid, col)
    return vals


def _check_finite(vals: NDArray[np.float64], grid: _TextGrid | _FrameGrid, col: int) -> None:
    inf = np.isinf(vals)
    if inf.any():
        r = int(np.flatnonzero(inf)[0])
        where = grid.where(r)
        raise ParseError(
            f"{'' if where else f'row {r}, '}infinite value in column {grid.columns[col]!r}",
            file=grid.path,
            **where,
        )


def _format(v: float, precision: int | None) -> str:
    if not np.isfinite(v):
        return "NaN"
    return repr(float(v)) if precision is None else f"{v:.{precision}f}"


def _read_text(path: Path) -> str:
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ParseError(f"cannot read: {exc.strerror or exc}", file=path) from None
    if not data.strip():
        raise ParseError("empty file", file=path)
    if b"\x00" in data[:65536]:
        raise ParseError("binary file, expected a text table", file=path)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return data.decode("latin-1")


def _split_lines(text: str) -> tuple[list[str], str, bool]:
    trailing = text.endswith("\n")
    lines = text.split("\n")
    if trailing:
        lines.pop()
    crlf = bool(lines) and all(ln.endswith("\r") for ln in lines[: min(len(lines), 50)] if ln)
    if crlf:
        lines = [ln[:-1] if ln.endswith("\r") else ln for ln in lines]
    return lines, ("\r\n" if crlf else "\n"), trailing


def _read_parquet(path: Path) -> _FrameGrid:
    try:
        df = pd.read_parquet(path, engine="pyarrow")
    except Exception as exc:  # pyarrow raises several types for damaged files
        raise ParseError(
            f"not a readable parquet file ({type(exc).__name__}: {exc})", file=path
        ) from None
    if df.shape[1] == 0:
        raise ParseError("parquet table has no columns", file=path)
    return _FrameGrid(path, df)


# --------------------------------------------------------------------------------------- readers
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
        Table layout (see the module docstring); ``"auto"`` detects it.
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


def _frame_time(times: NDArray[np.float64] | None, frame_rate: float | None) -> float:
    """Seconds per frame: the median step of ``times``, else ``1 / frame_rate``, else NaN."""
    if times is not None:
        d = np.diff(times)
        d = d[np.isfinite(d)]
        if d.size:
            return float(np.median(d))
    return 1.0 / float(frame_rate) if frame_rate else float("nan")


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


def _quaternion_cells(
    grid: _TextGrid | _FrameGrid,
    comps: NDArray[np.float64],
    row_of_cell: NDArray[np.int64],
    frame_numbers: NDArray[np.int64],
    cell_frame: NDArray[np.int64],
    cell_joint: NDArray[np.int64],
    names: list[str],
) -> NDArray[np.float64]:
    """Normalise quaternion rows ``(n, 4)``; NaN rows stay NaN; zero norm is a ParseError."""
    gap = ~np.isfinite(comps).all(axis=1)
    norm = np.linalg.norm(np.where(gap[:, None], 0.0, comps), axis=1)
    zero = ~gap & (norm < _ZERO_NORM)
    if zero.any():
        k = int(np.flatnonzero(zero)[0])
        where = grid.where(int(row_of_cell[k]))
        raise ParseError(
            ("" if where else f"row {int(row_of_cell[k])}: ") + "zero-norm quaternion",
            file=grid.path,
            frame=int(frame_numbers[cell_frame[k]]),
            joint=names[int(cell_joint[k])],
            **where,
        )
    out = np.full_like(comps, np.nan)
    ok = ~gap
    # Unit to rounding already: keep the bits, so write → read round trips are exact.
    scale = np.where(np.abs(norm - 1.0) <= _UNIT_TOL, 1.0, norm)
    out[ok] = comps[ok] / scale[ok, None]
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


def _finish(
    names, parents, quats, frame_time, orders, values, rotation_columns, path, raw, channels=None
) -> Motion:
    valid = np.isfinite(quats).all(axis=-1)
    quats = Q.make_continuous(quats, axis=0)
    return Motion(
        joint_names=names,
        parents=parents,
        quaternions=quats,
        frame_time=frame_time,
        channels=channels,
        rotation_orders=orders,
        valid=valid,
        values=values,
        rotation_columns=rotation_columns,
        path=path,
        format=raw.pop("format", "table"),
        raw=raw,
    )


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


# -------------------------------------------------------------------------------------- .mot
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


def _axes_order(
    axes: NDArray[np.float64], joint: str, path: Path
) -> tuple[str | None, NDArray[np.float64]]:
    """``(order, signs)`` for three signed unit axes; ``(None, [])`` for one axis."""
    if axes.shape[0] == 1:
        return None, np.ones(0)
    if axes.shape[0] == 3:
        k = np.argmax(np.abs(axes), axis=1)
        unit = np.isclose(np.abs(axes[np.arange(3), k]), 1.0, atol=1e-9)
        if unit.all() and len(set(k.tolist())) == 3:
            return "".join("XYZ"[i] for i in k), np.sign(axes[np.arange(3), k])
    raise ConfigError(
        f"joint {joint!r}: only one coordinate (any axis) or three about distinct ±X/±Y/±Z "
        f"axes are supported, got {axes.shape[0]} axes",
        file=path,
    )


def _chain(axes: NDArray[np.float64], angles_deg: NDArray[np.float64]) -> NDArray[np.float64]:
    """Body-fixed product ``exp(a1·θ1)·exp(a2·θ2)·...``: axes ``(k, 3)``, angles ``(F, k)``."""
    half = np.deg2rad(angles_deg) / 2.0
    q = Q.identity(angles_deg.shape[0])
    for i in range(axes.shape[0]):
        qi = np.concatenate(
            [np.cos(half[:, i : i + 1]), np.sin(half[:, i : i + 1]) * axes[i]], axis=1
        )
        q = Q.multiply(q, qi)
    return q


def _coordinates_of(
    q: NDArray[np.float64],
    axes: NDArray[np.float64],
    ref_deg: NDArray[np.float64],
    joint: str,
    path: Path,
) -> NDArray[np.float64]:
    """Coordinates (degrees) of rotations ``q (n, 4)`` for a joint, nearest ``ref_deg (n, k)``."""
    order, signs = _axes_order(axes, joint, path)
    ref = np.where(np.isfinite(ref_deg), ref_deg, 0.0)
    if order is None:
        # Twist about the axis: the nearest rotation about it (maximises |<q, twist>|).
        theta = np.rad2deg(2.0 * np.arctan2(q[:, 1:] @ axes[0], q[:, 0]))[:, None]
        return theta + 360.0 * np.round((ref - theta) / 360.0)
    return Q.euler_nearest(q, order, ref * signs, degrees=True) * signs


def write_mot(
    motion: Motion,
    path: str | os.PathLike[str],
    *,
    overwrite: bool = False,
    precision: int | None = None,
) -> Path:
    """Write a motion read by :func:`read_mot` back to ``.mot``: header and unchanged cells as read.

    Coordinates of changed (frame, joint) cells are recomputed from ``motion.quaternions``
    (see the module docstring for 1-coordinate joints). ``precision`` sets the decimals of new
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


# --------------------------------------------------------------------------------------- writers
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
