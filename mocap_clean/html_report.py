"""One self-contained ``report.html`` for a report folder: summary tables, warnings, the plots and
a skeleton viewer per cleaned take, readable offline (no server, no network; the script, the data
and the PNGs are inline).

The viewer draws each take as a stick figure, before (the input) and after (the cleaned file) side
by side, from the joint rotations embedded in the page (quaternions, float32, base64) and the
skeleton's offsets; its forward kinematics run in the page. A take longer than
``full_take_frames`` embeds only its flagged spans with ``context_s`` seconds on each side; the
page says so.
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from . import __version__, glossary
from .io.atomic import atomic_path
from .models import ModelSet
from .motion import mirror_pairs
from .plots import SPAN_COLOURS, figure_png, take_figures
from .reports import (
    STATUS_FAILED,
    SUMMARY_COUNTS,
    count_rows,
    coverage_messages,
    read_reports,
    summarize,
)
from .views import (
    Take,
    cell_flags,
    display_offsets,
    flag_codes,
    flag_spans,
    forward_kinematics,
    load_takes,
    root_translation,
    runs,
)

__all__ = ["ViewerLimits", "viewer_data", "write_html_report"]

REPORT_NAME = "report.html"


@dataclass(frozen=True)
class ViewerLimits:
    """How much of a take the viewer embeds.

    Attributes
    ----------
    full_take_frames : int
        Takes with at most this many frames are embedded whole.
    context_s : float
        Seconds of context on each side of a flagged span in a longer take (at least 10 frames).
    max_frames : int
        At most this many frames per take; the spans beyond are left out (the page says which).
    """

    full_take_frames: int = 1800
    context_s: float = 1.0
    max_frames: int = 6000


#: the words of the tables, defined once in the glossary
WORDS = {
    term.replace("_", "-"): glossary.define(term)
    for term in ("tested", "gaps", "valid", "invalid", "corrected", "unresolved", "novel",
                 "novel_left", "one_sided", "max_correction_deg")
}  # fmt: skip


# ------------------------------------------------------------------------------ viewer data
def _b64(a: np.ndarray, dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype=dtype).tobytes()).decode("ascii")


def _windows(
    flagged: np.ndarray, n_frames: int, rate: float, limits: ViewerLimits
) -> tuple[list[tuple[int, int]], str]:
    """The frame windows to embed and one line saying what they are."""
    if n_frames <= limits.full_take_frames:
        return [(0, n_frames)], f"the whole take ({n_frames} frames)"
    pad = max(10, round(limits.context_s * rate)) if math.isfinite(rate) else 10
    grown = np.zeros(n_frames + 1, np.int64)  # flagged frames widened by the context, merged
    for a, b in runs(flagged):
        grown[max(0, a - pad)] += 1
        grown[min(n_frames, b + pad)] -= 1
    windows = runs(np.cumsum(grown)[:n_frames] > 0)
    if not windows:
        first = min(n_frames, limits.full_take_frames)
        return [(0, first)], (
            f"the first {first} of {n_frames} frames (no flagged frame; the take is long)"
        )
    kept, total = [], 0
    for a, b in windows:
        if total + (b - a) > limits.max_frames:
            break
        kept.append((a, b))
        total += b - a
    if total == n_frames:
        note = (
            f"the whole take ({n_frames} frames): its flagged spans with {pad} frames of context "
            "on each side cover all of it"
        )
    else:
        note = (
            f"{total} of {n_frames} frames: the flagged spans with {pad} frames of context on "
            "each side (the take is long; frames between them are left out)"
        )
    if len(kept) < len(windows):
        left = windows[len(kept)][0]
        note += (
            f"; the spans from frame {left} on are not embedded (over {limits.max_frames} frames)"
        )
    return kept, note


def _facing_yaw(positions: np.ndarray, names: Sequence[str], up: int) -> float:
    """The view angle that shows the body from the front at the start: the left→right axis of
    mirrored joints made screen-right-to-left, averaged over the frames ``(F, J, 3)`` where it
    is known; 0 when the skeleton has no mirrored joints."""
    pairs = mirror_pairs(names)
    h = [a for a in range(3) if a != up]
    if not pairs:
        return 0.0
    left, right = np.array(pairs).T
    d = (positions[:, right] - positions[:, left]).reshape(-1, 3)
    d = d[np.isfinite(d).all(axis=1)]
    if not len(d):
        return 0.0
    a, b = d.mean(axis=0)[h]
    if not np.isfinite(a + b) or math.hypot(a, b) < 1e-9:
        return 0.0
    # screen x = cos(yaw)·a − sin(yaw)·b; the body's right on the screen's left: seen from the front
    return float(-math.atan2(b, a) + math.pi)


def viewer_data(take: Take, *, limits: ViewerLimits | None = None) -> dict[str, Any]:
    """What the viewer of one take needs, JSON-serialisable.

    Returns
    -------
    dict
        ``joints, parents, offsets`` (flat ``J*3``), ``ends`` (``[joint, x, y, z]``), ``up`` (the
        vertical axis index), ``yaw``, ``frame_time``, ``n_frames``, ``windows`` (``[start, stop)``
        take frames embedded, in order), ``before`` (float32 base64 ``(N, J, 4)`` of the input,
        or None), ``after_full`` (the cleaned rotations in full when there is no input) or
        ``after_cells``/``after_quats`` (int32 cell indices ``i*J + j`` into the embedded frames
        and their float32 quaternions: the cells where the cleaned file differs from the input),
        ``root`` (float32 ``(N, 3)`` root positions or None), ``codes`` (one digit per embedded
        cell, :data:`mocap_clean.views.FLAG_CODES`), ``spans`` (``[start, stop, kind,
        joints]``), ``embedded`` and ``draws`` (lines for the page).
    """
    limits = limits or ViewerLimits()
    m = take.motion
    flags = cell_flags(take)
    codes = flag_codes(flags)
    windows, embedded = _windows(codes.any(axis=1), m.n_frames, m.frame_rate, limits)
    idx = np.concatenate([np.arange(a, b) for a, b in windows])
    offsets, draws = display_offsets(m)
    up = 2 if m.format == "c3d" else 1  # C3D labs are Z-up; BVH and the tables' skeletons Y-up
    root = root_translation(m)
    root = None if root is None else root[idx]
    after = None if take.after is None else take.after.quaternions[idx]
    before = None if take.before is None else take.before.quaternions[idx]
    data: dict[str, Any] = {
        "joints": list(m.joint_names),
        "parents": [int(p) for p in m.parents],
        "offsets": [float(v) for v in offsets.reshape(-1)],
        "ends": [[int(j), *map(float, v)] for j, v in sorted(m.end_sites.items())],
        "up": up,
        "frame_time": float(m.frame_time),
        "n_frames": int(m.n_frames),
        "windows": [[int(a), int(b)] for a, b in windows],
        "before": None if before is None else _b64(before, "<f4"),
        "after_full": None,
        "after_cells": None,
        "after_quats": None,
        "root": None if root is None else _b64(root, "<f4"),
        "codes": "".join(map(str, codes[idx].reshape(-1).tolist())),
        "spans": [
            [s.start, s.stop, s.kind, list(s.joints)] for s in flag_spans(flags, m.joint_names)
        ],
        "embedded": embedded,
        "draws": draws,
    }
    if before is None:
        data["after_full"] = _b64(after, "<f4")
    elif after is not None:
        # q and −q are one rotation: a track whose sign the reader flipped after a correction
        # is the input's there.
        gap = np.isnan(before) & np.isnan(after)
        same = ((before == after) | gap).all(axis=-1) | ((before == -after) | gap).all(axis=-1)
        cells = np.flatnonzero(~same.reshape(-1))
        data["after_cells"] = _b64(cells, "<i4")
        data["after_quats"] = _b64(after.reshape(-1, 4)[cells], "<f4")
    else:
        data["after_cells"] = _b64(np.zeros(0), "<i4")
        data["after_quats"] = _b64(np.zeros((0, 4)), "<f4")
    start = slice(0, min(len(idx), 60))  # the first embedded frames (the first may be a gap)
    first = forward_kinematics((after if after is not None else before)[start], m.parents,
                               offsets, None if root is None else root[start])  # fmt: skip
    data["yaw"] = _facing_yaw(first, m.joint_names, up)
    return data


# ----------------------------------------------------------------------------------- page
_CSS = """
body { font: 14px/1.45 system-ui, sans-serif; color: #222; margin: 0 auto; max-width: 1100px;
       padding: 0 16px 40px; }
h1 { font-size: 22px; margin: 18px 0 4px; } h2 { font-size: 18px; margin-top: 28px;
     border-bottom: 1px solid #ddd; } h3 { font-size: 15px; }
table { border-collapse: collapse; margin: 8px 0; font-variant-numeric: tabular-nums; }
th, td { padding: 2px 8px; border-bottom: 1px solid #eee; text-align: right; }
th:first-child, td:first-child { text-align: left; }
.meta, .note { color: #555; } .status { color: #888; font-size: 12px; }
.warn li { color: #8a4b00; } dl { display: grid; grid-template-columns: max-content auto;
     gap: 2px 12px; } dt { font-weight: 600; } dd { margin: 0; }
.viewer canvas { border: 1px solid #ddd; display: block; outline: none; }
.controls { display: flex; gap: 6px; align-items: center; margin: 6px 0; }
.controls input[type=range] { flex: 1; } .frame-info { font-size: 13px; min-height: 1.4em; }
.spans button { font-size: 12px; margin: 2px; border: 1px solid #ccc; background: #fafafa;
     border-radius: 3px; cursor: pointer; }
.swatch { display: inline-block; width: 10px; height: 10px; margin-right: 4px; }
figure { margin: 10px 0; } figure img { max-width: 100%; border: 1px solid #eee; }
"""


def _e(s: Any) -> str:
    return html.escape(str(s), quote=True)


def _table(
    rows: pd.DataFrame,
    first: str,
    columns: Sequence[str],
    extra: Mapping[str, Any] | None = None,
) -> str:
    """An HTML table: ``first`` (the index of ``rows``), the integer ``columns``, and ``extra``
    columns formatted by a function of the row name."""
    extra = extra or {}
    head = "".join(f"<th>{_e(c.replace('_', ' '))}</th>" for c in [first, *columns, *extra])
    body = []
    for name, r in zip(rows.index, rows.itertuples(index=False), strict=True):
        cells = [f"<td>{_e(name)}</td>"] + [f"<td>{int(getattr(r, c))}</td>" for c in columns]
        cells += [f"<td>{fmt(name)}</td>" for fmt in extra.values()]
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _warnings(
    summary: pd.DataFrame | None, manifest: pd.DataFrame | None, takes: Sequence[Take]
) -> list[str]:
    """Plain lines: failed files, missing inputs, unresolved cells and poor coverage (one line
    per file, naming the joints)."""
    out = []
    names = {t.label: t.relative for t in takes}
    if manifest is not None:
        failed = manifest[manifest["status"] == STATUS_FAILED]
        out.extend(f"{f} failed: {e}" for f, e in zip(failed["file"], failed["error"], strict=True))
    for t in takes:
        out.extend(f"{t.relative}: {n}" for n in t.notes)
    if summary is None or not len(summary):
        return out
    out.extend(coverage_messages(summary))
    for file, rows in summary.groupby("file", sort=False):
        name = names.get(file, Path(str(file)).name)
        bad = rows[rows["unresolved"] > 0]
        if len(bad):
            joints = ", ".join(
                f"{j} {n}" for j, n in zip(bad["joint"], bad["unresolved"], strict=True)
            )
            out.append(
                f"{name}: {int(bad['unresolved'].sum())} cells unresolved (left outside the "
                f"learned region): {joints}"
            )
    return out


def _legend() -> str:
    swatches = "".join(
        f'<span class="swatch" style="background:{c}"></span>{_e(k)} &nbsp; '
        for k, c in [*SPAN_COLOURS.items(), ("novel, corrected", "#9467bd")]
    )
    words = "".join(f"<dt>{_e(k)}</dt><dd>{_e(v)}</dd>" for k, v in WORDS.items())
    return f"<dl>{words}</dl><p>Colours in the plots and the viewer: {swatches}</p>"


def _take_section(
    n: int, take: Take, models: ModelSet | None, limits: ViewerLimits, plots: bool
) -> str:
    m = take.motion
    parts = [f'<section class="take" id="take-{n}"><h2>{_e(take.relative)}</h2>']
    if m is None:
        parts.append(f"<p class='note'>{_e('; '.join(take.notes))}</p></section>")
        return "".join(parts)
    data = viewer_data(take, limits=limits)
    parts.append(
        f"<p class='meta'>input {_e(take.label)} · {m.n_frames} frames at {m.frame_rate:.4g} Hz · "
        f"{m.n_joints} joints</p>"
    )
    spans = data["spans"]
    parts.append(
        "<h3>Skeleton</h3><p class='note'>Embedded: "
        + _e(data["embedded"])
        + ". Drawn: "
        + _e(data["draws"])
        + ". Bones turned by a flagged joint take its colour. Drag the figure to turn it; the "
        "bar under it is the embedded timeline (click to go there; black ticks: frames left "
        "out). Keys: space, ←/→, n/p.</p>"
    )
    links = "".join(
        f'<button type="button" class="span-link" data-frame="{a}" style="border-left:4px solid '
        f'{SPAN_COLOURS[k]}">{a}–{b - 1} {_e(k)}: {_e(", ".join(j))}</button>'
        for a, b, k, j in spans[:200]
    )
    more = f" (the first 200 of {len(spans)})" if len(spans) > 200 else ""
    # A short list is open; a long one folds under its count (click to list).
    listing = f"{len(spans)} spans{more}"
    listing = (
        f"<details{' open' if len(spans) <= 20 else ''}><summary>{listing}</summary>{links}</details>"
        if spans
        else "no flagged span"
    )
    parts.append(
        f'<div class="viewer" id="viewer-{n}"><div class="stage"></div>'
        f'<div class="spans">{listing}</div></div>'
    )
    payload = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    parts.append(
        f'<script type="application/json" class="viewer-data" data-for="viewer-{n}">'
        f"{payload}</script>"
    )
    if plots:
        figures, not_drawn = take_figures(take, models=models)
        parts.append(f"<h3>Plots ({len(figures)})</h3>")
        for joint, fig in figures:
            png = base64.b64encode(figure_png(fig, dpi=72, colours=128)).decode("ascii")
            parts.append(
                f'<figure><img alt="{_e(joint)}: swing and twist over time, bone direction" '
                f'src="data:image/png;base64,{png}"></figure>'
            )
        if not_drawn:
            items = "".join(f"<li>{_e(d.joint)}: {_e(d.reason)}</li>" for d in not_drawn)
            parts.append(
                f"<details><summary>Joints not drawn ({len(not_drawn)})</summary>"
                f"<ul>{items}</ul></details>"
            )
    parts.append("</section>")
    return "".join(parts)


def _viewer_script() -> str:
    text = resources.files("mocap_clean").joinpath("report_assets/viewer.js").read_text("utf-8")
    return text.replace("</", "<\\/")


def build_html(
    out_dir: str | os.PathLike[str],
    *,
    models: ModelSet | None = None,
    reports: Mapping[str, pd.DataFrame] | None = None,
    read_options: Mapping[str, Mapping[str, Any]] | None = None,
    limits: ViewerLimits | None = None,
    plots: bool = True,
) -> str:
    """The report page of ``out_dir`` as one HTML string (arguments: :func:`write_html_report`)."""
    limits = limits or ViewerLimits()
    if reports is None:
        reports = read_reports(out_dir)
    summary = reports.get("summary")
    if summary is None and "frames" in reports:
        summary = summarize(reports["frames"])
    manifest = reports.get("manifest")
    takes = load_takes(out_dir, reports, read_options=read_options) if (
        "manifest" in reports and "frames" in reports
    ) else []  # fmt: skip
    if plots:
        try:
            import matplotlib  # noqa: F401
        except ImportError:
            plots = False
    body = [
        "<h1>mocap-clean report</h1>",
        f"<p class='meta'>{_e(Path(out_dir))} · {len(takes)} cleaned files · mocap-clean "
        f"{_e(__version__)} · model: {'given' if models is not None else 'not given (the plots show no learned region)'}</p>",
        '<p id="script-status" class="status">The skeleton viewers need JavaScript.</p>',
        "<h2>What the words mean</h2>",
        _legend(),
    ]
    warnings = _warnings(summary, manifest, takes)
    if not plots:
        warnings.append("plots need matplotlib (pip install 'mocap-clean[plot]'): none drawn")
    body.append(f"<h2>Warnings ({len(warnings)})</h2>")
    body.append(
        "<ul class='warn'>" + "".join(f"<li>{_e(w)}</li>" for w in warnings) + "</ul>"
        if warnings
        else "<p>None.</p>"
    )
    body.append("<h2>Summary</h2>")
    if summary is not None and len(summary):
        counts = [c for c in SUMMARY_COUNTS if c in summary.columns]
        per_file = count_rows(summary, "file")
        names = {t.label: t.relative for t in takes}  # as inside the report folder
        per_file.index = [names.get(f, f) for f in per_file.index]
        body.append("<h3>Per file</h3>" + _table(per_file, "file", ["frames", "joints", *counts]))
        per_joint = count_rows(summary, "joint")
        per_joint = per_joint[per_joint["invalid"] > 0].sort_values(
            "invalid", ascending=False, kind="stable"
        )
        largest = summary.groupby("joint")["max_correction_deg"].max()
        body.append(
            "<h3>Joints with invalid cells</h3>"
            + (
                _table(
                    per_joint,
                    "joint",
                    counts,
                    {"largest correction (°)": lambda j: f"{largest.get(j, 0.0):.1f}"},
                )
                if len(per_joint)
                else "<p>No invalid cell.</p>"
            )
        )
    else:
        body.append("<p>No summary table in this folder.</p>")
    for n, take in enumerate(takes):
        body.append(_take_section(n, take, models, limits, plots))
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>mocap-clean report: {_e(Path(out_dir).name)}</title>"
        f"<style>{_CSS}</style></head><body>\n"
        + "\n".join(body)
        + f"\n<script>{_viewer_script()}</script>\n</body></html>\n"
    )


def write_html_report(
    out_dir: str | os.PathLike[str],
    *,
    path: str | os.PathLike[str] | None = None,
    models: ModelSet | str | os.PathLike[str] | None = None,
    reports: Mapping[str, pd.DataFrame] | None = None,
    read_options: Mapping[str, Mapping[str, Any]] | None = None,
    limits: ViewerLimits | None = None,
    plots: bool = True,
    overwrite: bool = True,
) -> Path:
    """Write the self-contained HTML report of a report folder.

    Parameters
    ----------
    out_dir : path-like
        A folder written by ``mocap-clean clean``.
    path : path-like, optional
        Where the page goes (default ``out_dir/report.html``).
    models : ModelSet or path-like, optional
        The model used for cleaning, to draw the learned region in the plots.
    reports : mapping of str to DataFrame, optional
        The tables of ``out_dir`` when the caller has already read them.
    read_options : mapping, optional
        Reader options per format, as in a pipeline's ``[read]``.
    limits : ViewerLimits, optional
        How much of a long take the viewer embeds.
    plots : bool
        Embed the PNG plots (needs matplotlib; without it the page says none were drawn).
    overwrite : bool
        Replace an existing page (it is derived from the folder: the default replaces it).

    Returns
    -------
    Path
        The page written.
    """
    if models is not None and not isinstance(models, ModelSet):
        models = ModelSet.load(models)
    target = Path(path) if path is not None else Path(out_dir) / REPORT_NAME
    text = build_html(
        out_dir, models=models, reports=reports, read_options=read_options, limits=limits,
        plots=plots,
    )  # fmt: skip
    with atomic_path(target, overwrite=overwrite) as tmp:
        Path(tmp).write_text(text, encoding="utf-8")
    return target
