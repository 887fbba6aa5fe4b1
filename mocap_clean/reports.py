"""Reports: the frames / summary / manifest tables as parquet and a rich summary (plots:
:mod:`mocap_clean.plots`; the web page: :mod:`mocap_clean.html_report`).

Tables are long form (one row per frame × joint, per file × joint, per input file). Parquet files carry
schema metadata: the tool version, the quaternion convention (``"wxyz, scalar first"``) and the angle
units (degrees); they read with pandas, pyarrow and duckdb alike.

``frames.parquet`` has the columns of :data:`mocap_clean.cleanup.FRAMES_DTYPES`, described in
:class:`mocap_clean.cleanup.CleanResult` (among them ``novel``, smooth motion outside the learned
region, and ``one_sided``, a cell corrected on one-sided temporal evidence). ``summary.parquet``
counts them per file × joint (:func:`summarize`).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from . import __version__, glossary
from .errors import MocapError
from .io.atomic import atomic_path

__all__ = [
    "FRAMES_COLUMNS",
    "MANIFEST_COLUMNS",
    "MANIFEST_STATUSES",
    "QUATERNION_CONVENTION",
    "REPORT_FILES",
    "SCHEMAS",
    "STATUS_CLEANED",
    "STATUS_FAILED",
    "STATUS_PLANNED",
    "STATUS_SKIPPED",
    "SUMMARY_COLUMNS",
    "SUMMARY_COUNTS",
    "count_rows",
    "print_summary",
    "read_reports",
    "summarize",
    "write_table_parquet",
]

QUATERNION_CONVENTION = "wxyz, scalar first"
ANGLE_UNITS = "degrees"

#: the columns of each report table: (name, arrow type), in order
_COLUMNS: dict[str, list[tuple[str, pa.DataType]]] = {
    "frames": [
        ("file", pa.string()),
        ("frame", pa.int64()),
        ("joint", pa.string()),
        ("gap", pa.bool_()),
        ("distance", pa.float64()),
        ("threshold", pa.float64()),
        ("valid", pa.bool_()),
        ("novel", pa.bool_()),
        ("corrected", pa.bool_()),
        ("unresolved", pa.bool_()),
        ("one_sided", pa.bool_()),
        ("correction_deg", pa.float64()),
        ("halvings", pa.int32()),
    ],
    "summary": [
        ("file", pa.string()),
        ("joint", pa.string()),
        ("frames", pa.int64()),
        ("tested", pa.int64()),
        ("gaps", pa.int64()),
        ("valid", pa.int64()),
        ("invalid", pa.int64()),
        ("corrected", pa.int64()),
        ("unresolved", pa.int64()),
        ("novel", pa.int64()),
        ("novel_corrected", pa.int64()),
        ("novel_left", pa.int64()),
        ("one_sided", pa.int64()),
        ("mean_correction_deg", pa.float64()),
        ("max_correction_deg", pa.float64()),
        ("node_coverage", pa.float64()),
        ("threshold", pa.float64()),
        ("poor_coverage", pa.bool_()),
    ],
    "manifest": [
        ("file", pa.string()),
        ("sha256", pa.string()),
        ("status", pa.string()),
        ("error", pa.string()),
        ("output", pa.string()),
        ("seconds", pa.float64()),
        ("config_hash", pa.string()),
        ("tool_version", pa.string()),
        ("model", pa.string()),
        ("training", pa.string()),
    ],
}


def _description(kind: str, name: str, kind_of: pa.DataType) -> str:
    """A column's ``description`` field metadata, from the glossary: a frames flag is one cell's
    membership of the count of the same name."""
    text = glossary.define(name)
    if kind == "frames" and pa.types.is_boolean(kind_of) and name != "gap":
        return f"True for a cell counted as {name}. {name}: {text}"
    return text


SCHEMAS: dict[str, pa.Schema] = {
    kind: pa.schema(
        [
            pa.field(name, t, metadata={"description": _description(kind, name, t)})
            for name, t in cols
        ]
    )
    for kind, cols in _COLUMNS.items()
}


def pandas_dtypes(kind: str) -> dict[str, str]:
    """Column → pandas dtype of a report table, derived from :data:`SCHEMAS` (strings as object)."""
    return {
        f.name: "object" if pa.types.is_string(f.type) else f.type.to_pandas_dtype().__name__
        for f in SCHEMAS[kind]
    }


FRAMES_COLUMNS: list[str] = SCHEMAS["frames"].names
SUMMARY_COLUMNS: list[str] = SCHEMAS["summary"].names
MANIFEST_COLUMNS: list[str] = SCHEMAS["manifest"].names
#: kind → file name inside an output folder
REPORT_FILES: dict[str, str] = {k: f"{k}.parquet" for k in SCHEMAS}

#: manifest ``status`` values
STATUS_CLEANED = "ok"
STATUS_SKIPPED = "skipped"
STATUS_FAILED = "failed"
STATUS_PLANNED = "planned"  # dry run: would be cleaned
#: the statuses :func:`print_summary` counts, in its order
MANIFEST_STATUSES = (STATUS_CLEANED, STATUS_FAILED, STATUS_SKIPPED)
#: the cell counts of a summary row (:func:`summarize`), in column order
SUMMARY_COUNTS = (
    "tested",
    "gaps",
    "valid",
    "invalid",
    "corrected",
    "unresolved",
    "novel",
    "novel_corrected",
    "novel_left",
    "one_sided",
)

_UNITS = {
    "frames": {"distance": "degrees", "threshold": "degrees", "correction_deg": "degrees"},
    "summary": {
        "mean_correction_deg": "degrees",
        "max_correction_deg": "degrees",
        "threshold": "degrees",
        "node_coverage": "fraction of map nodes",
    },
    "manifest": {"seconds": "seconds"},
}


# ------------------------------------------------------------------------------------ summary
def summarize(
    frames: pd.DataFrame, coverage: Mapping[str, Mapping[str, float]] | None = None
) -> pd.DataFrame:
    """Per (file, joint) summary rows from a frames table.

    Parameters
    ----------
    frames : DataFrame
        Columns :data:`FRAMES_COLUMNS` (one or many files).
    coverage : mapping of str to (mapping of str to float), optional
        Map node coverage: file → joint → fraction (``CleanResult.coverage`` of each file);
        NaN where missing.

    Returns
    -------
    DataFrame
        Columns :data:`SUMMARY_COLUMNS`, in order of first appearance; the cell counts are the
        sums of the frames table's flags, named and related as :mod:`mocap_clean.glossary`
        defines them: ``frames = tested + gaps``, ``tested = valid + invalid``, ``invalid =
        corrected + unresolved + novel_left``; ``novel`` (corrected or not) is part of
        ``invalid``, ``novel_corrected`` (``novel="correct"``) of ``novel`` and of
        ``corrected``. ``mean/max_correction_deg`` are over the corrected cells (0 when none);
        ``threshold`` is the joint's threshold in degrees; ``poor_coverage`` is True when more
        than :data:`~mocap_clean.glossary.POOR_COVERAGE_SHARE` of the tested cells are invalid.
    """
    missing = [c for c in FRAMES_COLUMNS if c not in frames.columns]
    if missing:
        raise ValueError(f"frames table lacks columns {missing}")
    coverage = coverage or {}
    gap = frames["gap"].to_numpy(bool)
    valid = frames["valid"].to_numpy(bool)
    corrected = frames["corrected"].to_numpy(bool)
    unresolved = frames["unresolved"].to_numpy(bool)
    novel = frames["novel"].to_numpy(bool)
    work = pd.DataFrame(
        {
            "file": frames["file"],
            "joint": frames["joint"],
            "tested": ~gap,
            "gaps": gap,
            "valid": valid,
            "invalid": ~valid & ~gap,
            "corrected": corrected,
            "unresolved": unresolved,
            "novel": novel,
            "novel_corrected": novel & corrected,
            "novel_left": novel & ~corrected & ~unresolved,
            "one_sided": frames["one_sided"].to_numpy(bool),
            "corr": np.where(corrected, frames["correction_deg"].to_numpy(np.float64), np.nan),
            "threshold": frames["threshold"].to_numpy(np.float64),
        }
    )
    g = work.groupby(["file", "joint"], sort=False, observed=True)
    out = g.agg(
        frames=("gaps", "size"),
        **{c: (c, "sum") for c in SUMMARY_COUNTS},
        mean_correction_deg=("corr", "mean"),
        max_correction_deg=("corr", "max"),
        threshold=("threshold", "first"),
    ).reset_index()
    for c in ("frames", *SUMMARY_COUNTS):
        out[c] = out[c].astype("int64")
    for c in ("mean_correction_deg", "max_correction_deg"):
        out[c] = out[c].fillna(0.0).astype("float64")
    out["node_coverage"] = np.array(
        [
            float(coverage.get(f, {}).get(j, math.nan))
            for f, j in zip(out["file"], out["joint"], strict=True)
        ],
        dtype=np.float64,
    )
    out["poor_coverage"] = poor_coverage(out["invalid"], out["tested"])
    out["file"] = out["file"].astype("str")
    out["joint"] = out["joint"].astype("str")
    return out[SUMMARY_COLUMNS]


def poor_coverage(invalid: Any, tested: Any) -> np.ndarray:
    """Whether the share of invalid cells in the tested ones exceeds
    :data:`~mocap_clean.glossary.POOR_COVERAGE_SHARE` (arrays of counts, same shape; False
    where nothing was tested)."""
    invalid = np.asarray(invalid, dtype=np.int64)
    tested = np.asarray(tested, dtype=np.int64)
    return invalid > glossary.POOR_COVERAGE_SHARE * tested


def coverage_warnings(summary: pd.DataFrame) -> pd.DataFrame:
    """The (file, joint) rows of a summary table the model covers poorly.

    Returns
    -------
    DataFrame
        Columns ``file, joint, tested, invalid, novel, invalid_share`` in summary order; judged
        again from the counts, so an older summary without ``poor_coverage`` works too.
    """
    cols = ["file", "joint", "tested", "invalid", "novel", "invalid_share"]
    summary = _with_derived_counts(summary)
    if not len(summary) or not {"invalid", "tested"} <= set(summary.columns):
        return pd.DataFrame(columns=cols)
    rows = summary[poor_coverage(summary["invalid"], summary["tested"])]
    out = pd.DataFrame(
        {
            "file": rows["file"].astype(str),
            "joint": rows["joint"].astype(str),
            "tested": rows["tested"].astype("int64"),
            "invalid": rows["invalid"].astype("int64"),
            "novel": rows["novel"].astype("int64") if "novel" in rows else 0,
        }
    ).reset_index(drop=True)
    out["invalid_share"] = out["invalid"] / out["tested"]
    return out[cols]


def coverage_messages(summary: pd.DataFrame) -> list[str]:
    """One warning line per file whose model covers some joints poorly
    (:func:`mocap_clean.glossary.poor_coverage_advice`), files relative to their shared folder."""
    warn = coverage_warnings(summary)
    if not len(warn):
        return []
    folder = _common_folder([str(f) for f in dict.fromkeys(summary["file"])])
    n_joints = summary.groupby("file", sort=False)["joint"].size()
    lines = []
    for file, rows in warn.groupby("file", sort=False):
        rows = rows.sort_values("invalid_share", ascending=False, kind="stable")
        shares = list(zip(rows["joint"], rows["invalid_share"], strict=True))
        lines.append(
            glossary.poor_coverage_advice(_relative(file, folder), shares, int(n_joints[file]))
        )
    return lines


# ------------------------------------------------------------------------------------ parquet
def _metadata(kind: str) -> dict[bytes, bytes]:
    info = {
        "kind": kind,
        "tool_version": __version__,
        "quaternion_convention": QUATERNION_CONVENTION,
        "angle_units": ANGLE_UNITS,
        "units": _UNITS[kind],
    }
    return {
        b"mocap_clean": json.dumps(info).encode(),
        b"mocap_clean.kind": kind.encode(),
        b"mocap_clean.tool_version": __version__.encode(),
        b"mocap_clean.quaternion_convention": QUATERNION_CONVENTION.encode(),
        b"mocap_clean.angle_units": ANGLE_UNITS.encode(),
    }


def to_arrow(df: pd.DataFrame, kind: str) -> pa.Table:
    """The table as a pyarrow Table with the report schema of ``kind`` and its metadata.

    Raises
    ------
    ValueError
        For an unknown kind, missing columns, or values that do not fit the schema.
    """
    if kind not in SCHEMAS:
        raise ValueError(f"Expected `kind` to be one of {sorted(SCHEMAS)}, got {kind!r}.")
    schema = SCHEMAS[kind]
    missing = [c for c in schema.names if c not in df.columns]
    if missing:
        raise ValueError(f"{kind} table lacks columns {missing}")
    sel = df[schema.names]
    sel.attrs = {}  # a caller's attrs are not part of the report (pyarrow would store them)
    try:
        table = pa.Table.from_pandas(sel, schema=schema, preserve_index=False)
    except (pa.ArrowInvalid, pa.ArrowTypeError) as exc:
        raise ValueError(f"{kind} table does not fit the report schema: {exc}") from None
    meta = dict(table.schema.metadata or {})
    meta.update(_metadata(kind))
    return table.replace_schema_metadata(meta)


def write_table_parquet(
    df: pd.DataFrame, path: str | os.PathLike[str], *, kind: str, overwrite: bool = False
) -> Path:
    """Write a report table as parquet, atomically (temporary file + rename).

    Parameters
    ----------
    df : DataFrame
        Holds at least the columns of ``kind`` (others are dropped; order follows the schema).
    path : path-like
    kind : {"frames", "summary", "manifest"}
    overwrite : bool
        Replace an existing file.

    Returns
    -------
    Path
        The path written.

    Raises
    ------
    MocapError
        If the file exists and ``overwrite`` is False, or its folder does not exist.
    ValueError
        For an unknown kind or missing columns.
    """
    table = to_arrow(df, kind)
    target = Path(path)
    with atomic_path(target, overwrite=overwrite) as tmp:
        pq.write_table(table, tmp)
    return target


def read_reports(out_dir: str | os.PathLike[str]) -> dict[str, pd.DataFrame]:
    """Read the report tables present in ``out_dir``: ``{"frames": ..., "summary": ..., "manifest": ...}``.

    A frames table an older version wrote gets the flags it did not have (``novel``,
    ``one_sided``) as False.

    Raises
    ------
    MocapError
        If the folder does not exist, holds none of the report files, or one cannot be read
        (or is not a frames table this version reads).
    """
    folder = Path(out_dir)
    if not folder.is_dir():
        raise MocapError("report folder not found", file=folder)
    out: dict[str, pd.DataFrame] = {}
    for kind, name in REPORT_FILES.items():
        p = folder / name
        if p.is_file():
            try:
                out[kind] = pq.read_table(p).to_pandas()
            except (OSError, pa.ArrowException) as exc:
                raise MocapError(f"cannot read the report: {exc}", file=p) from None
    if not out:
        raise MocapError(
            f"no reports here (expected {', '.join(REPORT_FILES.values())})", file=folder
        )
    if "frames" in out:
        out["frames"] = _frames_read_back(out["frames"], folder / REPORT_FILES["frames"])
    return out


#: frames columns added after the first reports: an older table lacks them, and had no such cells
_LATER_FLAGS = ("novel", "one_sided")


def _frames_read_back(frames: pd.DataFrame, path: Path) -> pd.DataFrame:
    """A frames table read from disk, with the flags an older version did not write (False:
    it had no such cells).

    Raises
    ------
    MocapError
        When it lacks other columns (not a frames table this version reads).
    """
    for c in _LATER_FLAGS:
        if c not in frames.columns:
            frames = frames.assign(**{c: np.zeros(len(frames), dtype=bool)})
    missing = [c for c in FRAMES_COLUMNS if c not in frames.columns]
    if missing:
        raise MocapError(
            f"not a frames table this version reads: no column {', '.join(missing)}", file=path
        )
    return frames


def report_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The ``mocap_clean`` schema metadata of a report parquet file."""
    meta = pq.read_schema(path).metadata or {}
    raw = meta.get(b"mocap_clean")
    return json.loads(raw) if raw else {}


# ---------------------------------------------------------------------------------- printing
def _summary_of(reports: Mapping[str, pd.DataFrame]) -> pd.DataFrame | None:
    if "summary" in reports:
        return reports["summary"]
    if "frames" in reports:
        return summarize(reports["frames"])
    return None


def count_rows(summary: pd.DataFrame, by: str) -> pd.DataFrame:
    """The cell counts of a summary table summed per ``"file"`` or per ``"joint"``.

    Returns
    -------
    DataFrame
        Indexed by ``by``, in order of first appearance: ``frames`` (per file: the take's frames;
        per joint: summed over the files), ``joints`` (per file), the counts of
        :data:`SUMMARY_COUNTS` that ``summary`` has (an older summary may lack some; ``valid``
        and ``novel_left`` are then derived from the others when they can be),
        ``max_correction_deg`` (the largest correction, degrees) and ``poor_coverage`` (joints
        or files the model covers poorly).
    """
    if by not in ("file", "joint"):
        raise ValueError(f"Expected `by` to be 'file' or 'joint', got {by!r}.")
    summary = _with_derived_counts(summary)
    counts = [c for c in SUMMARY_COUNTS if c in summary.columns]
    spec: dict[str, tuple[str, str]] = {"frames": ("frames", "max" if by == "file" else "sum")}
    if by == "file":
        spec["joints"] = ("joint", "size")
    spec.update({c: (c, "sum") for c in counts})
    work = summary
    if {"invalid", "tested"} <= set(summary.columns):
        work = summary.assign(poor_coverage=poor_coverage(summary["invalid"], summary["tested"]))
        spec["poor_coverage"] = ("poor_coverage", "sum")
    out = work.groupby(by, sort=False).agg(**spec).astype("int64")
    if "max_correction_deg" in summary.columns:
        largest = summary.groupby(by, sort=False)["max_correction_deg"].max()
        out["max_correction_deg"] = largest.astype("float64")
    return out


def _with_derived_counts(summary: pd.DataFrame) -> pd.DataFrame:
    """``summary`` with ``tested``, ``valid`` and ``novel_left`` where an older summary lacks
    them, from the glossary's identities."""
    out = summary
    if "tested" not in out.columns and {"frames", "gaps"} <= set(out.columns):
        out = out.assign(tested=out["frames"] - out["gaps"])
    if "valid" not in out.columns and {"tested", "invalid"} <= set(out.columns):
        out = out.assign(valid=out["tested"] - out["invalid"])
    if "novel_left" not in out.columns and {"invalid", "corrected", "unresolved"} <= set(
        out.columns
    ):
        out = out.assign(novel_left=out["invalid"] - out["corrected"] - out["unresolved"])
    return out


def print_summary(
    out_dir: str | os.PathLike[str],
    console: Any,
    *,
    top: int = 10,
    reports: Mapping[str, pd.DataFrame] | None = None,
    legend: bool = True,
) -> None:
    """Print the reports of ``out_dir`` as rich tables.

    Per file: frames and the cell counts (summed over joints) and the largest correction; per
    joint, the ``top`` joints with the most invalid cells over all files; a line on novel and
    one-sided cells; the joints the model covers poorly; a short legend of the words
    (:mod:`mocap_clean.glossary`); and the files that failed. The tables fit the console's
    width: columns are dropped (the legend names them), joint names are never cut, long file
    names fold; file names are shown relative to the folder they share.

    Parameters
    ----------
    out_dir : path-like
        A folder written by ``mocap-clean clean``.
    console : rich.console.Console
    top : int
        Joints listed among the top offenders.
    reports : mapping of str to DataFrame, optional
        The tables of ``out_dir`` when the caller has already read them (:func:`read_reports`).
    legend : bool
        Print the legend under the tables.
    """
    if reports is None:
        reports = read_reports(out_dir)
    summary = _summary_of(reports)
    width = int(getattr(console, "width", 80) or 80)
    if summary is not None and len(summary):
        table, shown, dropped = _files_table(summary, width)
        console.print(table)
        joints = _joints_table(summary, top, width)
        if joints is None:
            console.print("No invalid cells.")
        else:
            console.print(joints[0])
            shown, dropped = shown | joints[1], dropped | joints[2]
        plain = {"markup": False, "highlight": False, "soft_wrap": False}
        for line in _evidence_lines(summary):  # sentences: wrapped at words, not cut
            console.print(line, **plain)
        for line in _coverage_lines(summary):
            console.print(line, **plain)
        if legend:
            for line in _legend(summary, shown, dropped - shown):
                console.print(line, style="dim", **plain)
    manifest = reports.get("manifest")
    if manifest is not None and len(manifest):
        counts = manifest["status"].value_counts()
        console.print(
            "Files: " + ", ".join(f"{int(counts.get(s, 0))} {s}" for s in MANIFEST_STATUSES)
        )
        failed = manifest[manifest["status"] == STATUS_FAILED]
        if len(failed):
            console.print(_failed_table(failed))


#: table header of each count column (two short lines where the word is long: 80 columns)
_HEADERS = {
    "frames": "frames",
    "tested": "tested",
    "gaps": "gaps",
    "valid": "valid",
    "invalid": "invalid",
    "corrected": "cor-\nrected",
    "unresolved": "unre-\nsolved",
    "novel": "novel",
    "novel_corrected": "novel\ncorr.",
    "one_sided": "one-\nsided",
    "max_correction_deg": "max°",
}
#: the columns of the per-file and per-joint tables, in order
_FILE_COLUMNS = ("frames", "tested", "gaps", "valid", "invalid", "corrected", "unresolved",
                 "novel", "novel_corrected", "one_sided", "max_correction_deg")  # fmt: skip
_JOINT_COLUMNS = ("tested", "valid", "invalid", "corrected", "unresolved", "novel",
                  "novel_corrected", "one_sided", "gaps", "max_correction_deg")  # fmt: skip
#: the order in which columns go when a table is too wide (first gone first): those that
#: follow from the others, then the rare kinds; tested, invalid, corrected, unresolved and
#: novel always stay
_DROP_ORDER = ("valid", "frames", "one_sided", "gaps", "novel_corrected", "max_correction_deg")
#: the longest file name kept whole by dropping columns (longer ones fold)
_MAX_FILE_WIDTH = 32


def _cell_text(column: str, value: Any) -> str:
    return f"{float(value):.1f}" if column == "max_correction_deg" else str(int(value))


def _plain_len(text: str) -> int:
    from rich.text import Text

    return Text.from_markup(text).cell_len


def _fit_columns(
    names: Sequence[str], rows: pd.DataFrame, columns: Sequence[str], first: str, width: int
) -> tuple[list[str], dict[str, int]]:
    """The count columns that fit ``width`` beside the name column (whole joint names; file
    names may fold down to :data:`_MIN_FILE_WIDTH`), and each shown column's width."""
    shown = [c for c in columns if c in rows.columns]
    if "novel_corrected" in shown and not rows["novel_corrected"].any():
        shown.remove("novel_corrected")
    widths = {c: max(_plain_len(_cell_text(c, v)) for v in rows[c].tolist()) for c in shown}
    for c in shown:
        widths[c] = max(widths[c], *(len(h) for h in _HEADERS[c].split("\n")))
    name_width = max(_plain_len(n) for n in [*names, first])
    if first == "file":  # columns go before a file name folds, down to a width
        name_width = min(name_width, _MAX_FILE_WIDTH)

    def total() -> int:  # one space between columns
        return name_width + sum(widths[c] + 1 for c in shown)

    for c in _DROP_ORDER:
        if total() <= width:
            break
        if c in shown:
            shown.remove(c)
    return shown, {c: widths[c] for c in shown}


def _count_table(
    title: str, first: str, rows: pd.DataFrame, columns: Sequence[str], width: int
) -> tuple[Any, set[str], set[str]]:
    """A compact rich Table: ``first`` (the index of ``rows``) and the count ``columns`` present
    that fit ``width`` (``novel_corrected`` only when some novel cell was corrected), numbers
    and joint names never cut; with the columns shown and those dropped for width."""
    from rich import box
    from rich.table import Table  # rich costs start-up time; tables are only built to print

    names = [str(i) for i in rows.index]
    shown, widths = _fit_columns(names, rows, columns, first, width)
    wanted = {c for c in columns if c in rows.columns}
    if "novel_corrected" in wanted and not rows["novel_corrected"].any():
        wanted.discard("novel_corrected")
    # Header rule only, columns one space apart.
    t = Table(title=title, box=box.SIMPLE_HEAD, show_edge=False, padding=(0, 0))
    if first == "joint":
        t.add_column(first, no_wrap=True, min_width=max(len(n) for n in names))
    else:
        t.add_column(first, overflow="fold")
    for c in shown:
        t.add_column(_HEADERS[c], justify="right", no_wrap=True, min_width=widths[c])
    for name, r in zip(names, rows[shown].itertuples(index=False), strict=True):
        cells = [_cell_text(c, v) for c, v in zip(shown, r, strict=True)]
        if "unresolved" in shown and int(r[shown.index("unresolved")]):
            cells[shown.index("unresolved")] = f"[red]{cells[shown.index('unresolved')]}[/]"
        t.add_row(name, *cells)
    return t, set(shown), wanted - set(shown)


def _common_folder(labels: Sequence[str]) -> str:
    """The folder every file label lies in ('' when none worth naming)."""
    try:
        folder = os.path.commonpath([os.path.dirname(str(f)) for f in labels])
    except ValueError:  # absolute and relative labels mixed
        return ""
    return "" if folder in ("", os.sep, ".") else folder


def _relative(label: str, folder: str) -> str:
    """A file label relative to ``folder`` (the label itself when ``folder`` is '')."""
    return os.path.relpath(label, folder) if folder else label


def _files_table(summary: pd.DataFrame, width: int = 80) -> tuple[Any, set[str], set[str]]:
    """Per file: frames, cell counts and the largest correction, with a total row for several
    files (a rich Table, and the columns shown and dropped)."""
    per_file = count_rows(summary, "file")
    folder = _common_folder([str(f) for f in per_file.index])
    joints = sorted(set(per_file["joints"]))
    title = f"Cleaned files ({len(per_file)}, " + (
        f"{joints[0]} modelled joints"
        if len(joints) == 1
        else f"{joints[0]}-{joints[-1]} modelled joints"
    )
    title += f") in {folder}" if folder else ")"
    rows = per_file.copy()
    rows.index = [_relative(str(f), folder) for f in rows.index]
    if len(per_file) > 1:
        total = rows.sum()
        if "max_correction_deg" in rows.columns:
            total["max_correction_deg"] = rows["max_correction_deg"].max()
        rows.loc["[b]total[/]"] = total
    return _count_table(title, "file", rows, _FILE_COLUMNS, width)


def _joints_table(
    summary: pd.DataFrame, top: int, width: int = 80
) -> tuple[Any, set[str], set[str]] | None:
    """The ``top`` joints with the most invalid cells over all files (a rich Table, and the
    columns shown and dropped), or None when no cell is invalid."""
    per_joint = count_rows(summary, "joint")
    per_joint = per_joint[per_joint.invalid > 0].sort_values(
        "invalid", ascending=False, kind="stable"
    )
    if not len(per_joint):
        return None
    title = f"Joints with the most invalid cells (top {min(top, len(per_joint))})"
    return _count_table(title, "joint", per_joint.head(top), _JOINT_COLUMNS, width)


def _cells(n: int) -> str:
    return f"{n} cell" if n == 1 else f"{n} cells"


def _evidence_lines(summary: pd.DataFrame) -> list[str]:
    """Plain lines on the novel cells (corrected or left) and the one-sided corrections."""
    lines = []
    if "novel" in summary.columns:
        novel = int(summary["novel"].sum())
        fixed = int(summary["novel_corrected"].sum()) if "novel_corrected" in summary else 0
        if fixed:
            lines.append(
                f"{fixed} novel {'cell' if fixed == 1 else 'cells'} corrected (new motion "
                "outside the model, corrected as asked: --novel correct)."
            )
        if novel - fixed:
            lines.append(
                f"{novel - fixed} novel {'cell' if novel - fixed == 1 else 'cells'} left as "
                "they are (new motion outside the model; --novel correct corrects them)."
            )
    one = int(summary["one_sided"].sum()) if "one_sided" in summary.columns else 0
    if one:
        lines.append(
            f"{_cells(one)} of corrected excursions rest on one-sided evidence (a jump, then a "
            "gap or the take's edge; one_sided in frames.parquet)."
        )
    return lines


def _coverage_lines(summary: pd.DataFrame, most: int = 10) -> list[str]:
    """The files whose model covers some joints poorly, one line each (``most`` of them), and
    what to do."""
    lines = [f"Poor coverage: {line}." for line in coverage_messages(summary)]
    if len(lines) > most:
        more = len(lines) - most
        files = "file" if more == 1 else "files"
        tail = f"Poor coverage: {more} more {files} (poor_coverage in summary.parquet)."
        lines = [*lines[:most], tail]
    return lines


def _legend(summary: pd.DataFrame, shown: set[str], dropped: set[str]) -> list[str]:
    """The short legend of the words in the tables (those the summary has), and the columns
    left out for width."""
    has = set(summary.columns)
    terms = ["tested"]
    if {"novel", "novel_left"} <= has:  # an older summary has no novel counts
        terms += ["invalid", "novel"]
    terms.append("unresolved")
    if "one_sided" in shown and summary["one_sided"].any():
        terms.append("one_sided")
    if "max_correction_deg" in shown:
        terms.append("max_correction_deg")
    lines = glossary.legend_lines(terms, short=True)
    if dropped:
        names = {"one_sided": "one-sided", "novel_corrected": "novel corr.",
                 "max_correction_deg": "max°"}  # fmt: skip
        left = ", ".join(names.get(c, c) for c in _HEADERS if c in dropped)
        lines.append(f"Not shown at this width: {left}.")
    lines.append("Full definitions: mocap-clean report --help, or the parquet column metadata.")
    return lines


def _failed_table(failed: pd.DataFrame) -> Any:
    """The failed files and their errors (a rich Table)."""
    from rich.table import Table

    t = Table(title=f"Failed files ({len(failed)})")
    t.add_column("file", overflow="fold")
    t.add_column("error", overflow="fold")
    for f, e in zip(failed["file"], failed["error"], strict=True):
        t.add_row(str(f), str(e))
    return t
