"""Reports: the frames / summary / manifest tables as parquet, a rich summary and optional plots.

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

from rigidmap import quaternion as Q

from . import __version__
from .errors import MocapError
from .io import read_motion
from .io.atomic import atomic_path
from .models import ModelSet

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
    "plot_reports",
    "print_summary",
    "read_reports",
    "summarize",
    "write_table_parquet",
]

QUATERNION_CONVENTION = "wxyz, scalar first"
ANGLE_UNITS = "degrees"

SCHEMAS: dict[str, pa.Schema] = {
    "frames": pa.schema(
        [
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
        ]
    ),
    "summary": pa.schema(
        [
            ("file", pa.string()),
            ("joint", pa.string()),
            ("frames", pa.int64()),
            ("tested", pa.int64()),
            ("gaps", pa.int64()),
            ("invalid", pa.int64()),
            ("corrected", pa.int64()),
            ("unresolved", pa.int64()),
            ("novel", pa.int64()),
            ("novel_corrected", pa.int64()),
            ("one_sided", pa.int64()),
            ("mean_correction_deg", pa.float64()),
            ("max_correction_deg", pa.float64()),
            ("node_coverage", pa.float64()),
            ("threshold", pa.float64()),
        ]
    ),
    "manifest": pa.schema(
        [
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
        ]
    ),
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
    "invalid",
    "corrected",
    "unresolved",
    "novel",
    "novel_corrected",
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
        sums of the frames table's flags. ``frames``: rows (frames of the take); ``tested``:
        cells with data (``frames - gaps``); ``invalid``: tested cells not ``valid``
        (``corrected + unresolved`` + the novel cells left as they are); ``novel``: novel cells
        (corrected or not); ``novel_corrected``: those corrected (``novel="correct"``; they are
        also counted in ``corrected``); ``one_sided``: cells of corrected excursions with a jump
        on one side only. ``mean/max_correction_deg`` are over the corrected cells (0 when
        none); ``threshold`` is the joint's threshold in degrees.
    """
    missing = [c for c in FRAMES_COLUMNS if c not in frames.columns]
    if missing:
        raise ValueError(f"frames table lacks columns {missing}")
    coverage = coverage or {}
    gap = frames["gap"].to_numpy(bool)
    corrected = frames["corrected"].to_numpy(bool)
    novel = frames["novel"].to_numpy(bool)
    work = pd.DataFrame(
        {
            "file": frames["file"],
            "joint": frames["joint"],
            "tested": ~gap,
            "gaps": gap,
            "invalid": ~frames["valid"].to_numpy(bool) & ~gap,
            "corrected": corrected,
            "unresolved": frames["unresolved"].to_numpy(bool),
            "novel": novel,
            "novel_corrected": novel & corrected,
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
    out["file"] = out["file"].astype("str")
    out["joint"] = out["joint"].astype("str")
    return out[SUMMARY_COLUMNS]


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

    Raises
    ------
    MocapError
        If the folder does not exist, holds none of the report files, or one cannot be read.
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
    return out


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
        per joint: summed over the files), ``joints`` (per file) and the counts of
        :data:`SUMMARY_COUNTS` that ``summary`` has (an older summary may lack some).
    """
    if by not in ("file", "joint"):
        raise ValueError(f"Expected `by` to be 'file' or 'joint', got {by!r}.")
    counts = [c for c in SUMMARY_COUNTS if c in summary.columns]
    spec: dict[str, tuple[str, str]] = {"frames": ("frames", "max" if by == "file" else "sum")}
    if by == "file":
        spec["joints"] = ("joint", "size")
    spec.update({c: (c, "sum") for c in counts})
    out = summary.groupby(by, sort=False).agg(**spec)
    return out.astype("int64")


def print_summary(
    out_dir: str | os.PathLike[str],
    console: Any,
    *,
    top: int = 10,
    reports: Mapping[str, pd.DataFrame] | None = None,
) -> None:
    """Print the reports of ``out_dir`` as rich tables.

    Per file: frames and the cell counts (tested, gaps, invalid, corrected, unresolved, novel,
    novel corrected when some were, one-sided; summed over joints); per joint, the ``top`` joints
    with the most invalid cells over all files; a line on novel and one-sided cells; and the
    files that failed. The tables fit 80 columns for the usual counts (joint names are never
    cut; long file names fold).

    Parameters
    ----------
    out_dir : path-like
        A folder written by ``mocap-clean clean``.
    console : rich.console.Console
    top : int
        Joints listed among the top offenders.
    reports : mapping of str to DataFrame, optional
        The tables of ``out_dir`` when the caller has already read them (:func:`read_reports`).
    """
    if reports is None:
        reports = read_reports(out_dir)
    summary = _summary_of(reports)
    if summary is not None and len(summary):
        console.print(_files_table(summary))
        joints = _joints_table(summary, top)
        console.print(joints if joints is not None else "No invalid frames.")
        for line in _evidence_lines(summary):  # sentences: wrapped at words, not cut
            console.print(line, markup=False, highlight=False, soft_wrap=False)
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
    "invalid": "invalid",
    "corrected": "cor-\nrected",
    "unresolved": "unre-\nsolved",
    "novel": "novel",
    "novel_corrected": "novel\ncorr.",
    "one_sided": "one-\nsided",
}
#: the count columns of the per-file and per-joint tables, in order
_FILE_COLUMNS = ("frames", "tested", "gaps", "invalid", "corrected", "unresolved", "novel",
                 "novel_corrected", "one_sided")  # fmt: skip
_JOINT_COLUMNS = ("tested", "invalid", "corrected", "unresolved", "novel", "novel_corrected",
                  "one_sided", "gaps")  # fmt: skip


def _count_table(title: str, first: str, rows: pd.DataFrame, columns: Sequence[str]) -> Any:
    """A compact rich Table: ``first`` (the index of ``rows``) and the count ``columns`` present
    (``novel_corrected`` only when some novel cell was corrected), numbers never cut."""
    from rich import box
    from rich.table import Table  # rich costs start-up time; tables are only built to print

    shown = [c for c in columns if c in rows.columns]
    if "novel_corrected" in shown and not rows["novel_corrected"].any():
        shown.remove("novel_corrected")
    # Header rule only, columns one space apart: ten count columns and the names fit 80.
    t = Table(title=title, box=box.SIMPLE_HEAD, show_edge=False, padding=(0, 0))
    names = [str(i) for i in rows.index]
    if first == "joint":
        t.add_column(first, no_wrap=True, min_width=max(len(n) for n in names))
    else:
        t.add_column(first, overflow="fold")
    for c in shown:
        width = max(len(str(v)) for v in [*rows[c].tolist(), *_HEADERS[c].split("\n")])
        t.add_column(_HEADERS[c], justify="right", no_wrap=True, min_width=width)
    for name, r in zip(names, rows[shown].itertuples(index=False), strict=True):
        cells = [str(int(v)) for v in r]
        if "unresolved" in shown and int(r[shown.index("unresolved")]):
            cells[shown.index("unresolved")] = f"[red]{cells[shown.index('unresolved')]}[/]"
        t.add_row(name, *cells)
    return t


def _common_folder(labels: Sequence[str]) -> str:
    """The folder every file label lies in ('' when none worth naming)."""
    try:
        folder = os.path.commonpath([os.path.dirname(str(f)) for f in labels])
    except ValueError:  # absolute and relative labels mixed
        return ""
    return "" if folder in ("", os.sep, ".") else folder


def _files_table(summary: pd.DataFrame) -> Any:
    """Per file: frames and cell counts, with a total row for several files (a rich Table)."""
    per_file = count_rows(summary, "file")
    folder = _common_folder([str(f) for f in per_file.index])
    joints = sorted(set(per_file["joints"]))
    title = f"Cleaned files ({len(per_file)}, " + (
        f"{joints[0]} joints" if len(joints) == 1 else f"{joints[0]}-{joints[-1]} joints"
    )
    title += f") in {folder}" if folder else ")"
    rows = per_file.copy()
    if folder:
        rows.index = [os.path.relpath(str(f), folder) for f in rows.index]
    if len(per_file) > 1:
        rows.loc["[b]total[/]"] = rows.sum()
    return _count_table(title, "file", rows, _FILE_COLUMNS)


def _joints_table(summary: pd.DataFrame, top: int) -> Any:
    """The ``top`` joints with the most invalid cells over all files (a rich Table), or None
    when no cell is invalid."""
    per_joint = count_rows(summary, "joint")
    per_joint = per_joint[per_joint.invalid > 0].sort_values(
        "invalid", ascending=False, kind="stable"
    )
    if not len(per_joint):
        return None
    title = f"Joints with the most invalid cells (top {min(top, len(per_joint))})"
    return _count_table(title, "joint", per_joint.head(top), _JOINT_COLUMNS)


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


def _failed_table(failed: pd.DataFrame) -> Any:
    """The failed files and their errors (a rich Table)."""
    from rich.table import Table

    t = Table(title=f"Failed files ({len(failed)})")
    t.add_column("file", overflow="fold")
    t.add_column("error", overflow="fold")
    for f, e in zip(failed["file"], failed["error"], strict=True):
        t.add_row(str(f), str(e))
    return t


# ---------------------------------------------------------------------------------- plotting
def _bone_direction(motion: Any, j: int) -> np.ndarray:
    """Rest direction of joint ``j``'s bone in its own frame: the first child's (or End Site's)
    offset, else +Y."""
    if motion is not None:
        offsets = np.asarray(motion.offsets, dtype=np.float64)
        for c in np.flatnonzero(np.asarray(motion.parents) == j):
            n = np.linalg.norm(offsets[c])
            if n > 1e-9:
                return offsets[c] / n
        end = motion.end_sites.get(j) if motion.end_sites else None
        if end is not None and np.linalg.norm(end) > 1e-9:
            return np.asarray(end, dtype=np.float64) / np.linalg.norm(end)
    return np.array([0.0, 1.0, 0.0])


def _lambert(v: np.ndarray, center: np.ndarray) -> np.ndarray:
    """Lambert azimuthal equal-area projection of unit vectors ``(n, 3)`` about ``center`` (disk r ≤ 2)."""
    c = center / np.linalg.norm(center)
    helper = np.array([1.0, 0.0, 0.0]) if abs(c[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(c, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(c, e1)
    k = np.sqrt(2.0 / np.maximum(1.0 + v @ c, 1e-12))
    return np.stack([k * (v @ e1), k * (v @ e2)], axis=-1)


def _as_motion_map(motions: Any, files: Sequence[str]) -> dict[str, Any]:
    if motions is None:
        out = {}
        for f in files:
            if Path(f).is_file():
                try:
                    out[f] = read_motion(f)
                except MocapError:
                    continue
        return out
    if isinstance(motions, Mapping):
        return dict(motions)
    return {m.name: m for m in motions}


def _sphere_panel(
    fig: Any,
    joint: str,
    jm: Any,
    jh: pd.DataFrame,
    motion_map: Mapping[str, Any],
    stride: Any,
) -> None:
    """The right panel of a joint's figure: the learned region and the corrected frames before
    and after correction, as bone directions on an equal-area projection about the region."""
    bx = fig.add_subplot(1, 2, 2)
    m0 = next(iter(motion_map.values()), None)
    j0 = m0.joint_index(joint) if m0 is not None else jm.index
    bone = _bone_direction(m0, j0)
    region = Q.rotate(np.asarray(jm.map.weights_), bone)
    center = Q.rotate(jm.reference, bone)
    p = _lambert(stride(region), center)
    bx.plot(p[:, 0], p[:, 1], ".", color="0.6", ms=2, label="learned (map weights)")
    before, after = [], []
    for f in dict.fromkeys(jh["file"]):
        m = motion_map.get(f)
        if m is None:
            continue
        rows = jh[(jh["file"] == f) & jh["corrected"]]
        fr = rows["frame"].to_numpy(np.int64)
        fr = fr[fr < m.n_frames]
        if not len(fr):
            continue
        x = jm.align(m.quaternions[fr, m.joint_index(joint)])
        h = int(rows["halvings"].max()) if len(rows) else 20
        res = jm.map.correct(x, halvings=max(h, 1))
        before.append(Q.rotate(x, bone))
        after.append(Q.rotate(np.asarray(res.quaternions), bone))
    if before:
        b = _lambert(stride(np.concatenate(before)), center)
        a = _lambert(stride(np.concatenate(after)), center)
        bx.plot(b[:, 0], b[:, 1], ".", color="tab:red", ms=3, label="before correction")
        bx.plot(a[:, 0], a[:, 1], ".", color="tab:green", ms=3, label="after correction")
    t = np.linspace(0, 2 * np.pi, 256)
    bx.plot(2 * np.cos(t), 2 * np.sin(t), "k-", lw=0.5)
    bx.set_aspect("equal")
    bx.set_xlim(-2.05, 2.05)
    bx.set_ylim(-2.05, 2.05)
    bx.set_xticks([])
    bx.set_yticks([])
    bx.set_title(f"{joint}: bone direction (equal-area)")
    bx.legend(fontsize=7, loc="lower right")


def plot_reports(
    out_dir: str | os.PathLike[str],
    plots_dir: str | os.PathLike[str],
    *,
    models: Any = None,
    motions: Any = None,
    overwrite: bool = False,
    max_points: int = 5000,
    reports: Mapping[str, pd.DataFrame] | None = None,
) -> list[Path]:
    """Write one PNG per joint that had corrections (needs the ``plot`` extra: matplotlib).

    Each figure shows the correction angle (degrees) over the frames of every file and, when
    ``models`` is given, the learned region against the corrected frames as bone directions (the
    joint's rest bone direction — first child's offset, else +Y — rotated by the joint rotation) on a
    Lambert azimuthal equal-area projection centred on the region: the map's weights (grey), the
    corrected frames before (red) and after (green) correction.

    Parameters
    ----------
    out_dir : path-like
        Folder holding ``frames.parquet`` (and ``manifest.parquet``).
    plots_dir : path-like
        Where the PNGs go (created if missing).
    models : ModelSet or path-like, optional
        The model used for cleaning; without it only the correction panel is drawn.
    motions : sequence of Motion or mapping of file label to Motion, optional
        The original (uncleaned) inputs, matched to the ``file`` column by key or ``motion.name``.
        Default: the files named in the reports that exist on disk are read.
    overwrite : bool
        Replace existing PNGs.
    max_points : int
        At most this many points per scatter layer (evenly strided).
    reports : mapping of str to DataFrame, optional
        The tables of ``out_dir`` when the caller has already read them (:func:`read_reports`).

    Returns
    -------
    list of Path
        The PNGs written.

    Raises
    ------
    MocapError
        If matplotlib is not installed, or the reports are missing.
    """
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise MocapError(
            "plots need matplotlib: install the plot extra (pip install 'mocap-clean[plot]')"
        ) from None
    if reports is None:
        reports = read_reports(out_dir)
    if "frames" not in reports:
        raise MocapError("no frames.parquet: nothing to plot", file=out_dir)
    frames = reports["frames"]
    if models is not None and not isinstance(models, ModelSet):
        models = ModelSet.load(models)
    out = Path(plots_dir)
    out.mkdir(parents=True, exist_ok=True)
    hit = frames[frames["corrected"] | frames["unresolved"]]
    joints = list(dict.fromkeys(hit["joint"]))
    files = list(dict.fromkeys(frames["file"]))
    motion_map = _as_motion_map(motions, files) if models is not None else {}

    def stride(a: np.ndarray) -> np.ndarray:
        return a[:: max(1, math.ceil(len(a) / max_points))]

    written: list[Path] = []
    for joint in joints:
        sphere = models is not None and joint in models
        fig = Figure(figsize=(11 if sphere else 7, 4.5))
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 2 if sphere else 1, 1)
        jh = hit[hit["joint"] == joint]
        for f in dict.fromkeys(jh["file"]):
            rows = jh[jh["file"] == f]
            ok = rows["corrected"].to_numpy(bool)
            ax.plot(
                rows["frame"].to_numpy()[ok],
                rows["correction_deg"].to_numpy()[ok],
                ".",
                ms=3,
                label=Path(f).name,
            )
            if (~ok).any():
                ax.plot(rows["frame"].to_numpy()[~ok], np.zeros(int((~ok).sum())), "kx", ms=4)
        ax.set_xlabel("frame")
        ax.set_ylabel("correction (degrees)")
        ax.set_title(f"{joint}: corrections (x = unresolved)")
        if len(set(jh["file"])) <= 8:
            ax.legend(fontsize=7)
        if sphere:
            _sphere_panel(fig, joint, models[joint], jh, motion_map, stride)
        fig.tight_layout()
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in joint)
        target = out / f"{safe}.png"
        with atomic_path(target, overwrite=overwrite) as tmp:
            fig.savefig(tmp, format="png", dpi=100)
        written.append(target)
    return written
