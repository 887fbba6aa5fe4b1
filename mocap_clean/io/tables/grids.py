"""The tables as read: delimited-text and parquet grids, their cells parsed to numbers and written
back, and the loading of a file into lines or a DataFrame."""

from __future__ import annotations

import csv
import io
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from ...errors import ParseError

_NAN_TOKENS = frozenset({"", "nan", "+nan", "-nan"})
#: Cells read as NaN (gaps) in CSV; any other non-number is an error.
_NAN_SPELLINGS = frozenset({"", "nan", "NaN", "NAN", "-nan", "+nan", "-NaN", "+NaN"})
#: CSV columns read as text (not numbers).
_TEXT_COLUMNS = frozenset({"joint", "parent", "order"})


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
