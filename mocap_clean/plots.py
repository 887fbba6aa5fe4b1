"""PNG plots of a report folder (the ``plot`` extra: matplotlib): one figure per take and joint with
corrected, unresolved or novel cells, and one line for every joint not drawn.

Each figure shows the whole take, before (the input) and after (the cleaned file): on the left the
swing angle (how far the bone turns from its rest direction) and the twist angle (the turn about the
bone) over the frames, with corrected, novel and unresolved spans shaded; on the right the bone
directions on an equal-area projection and twist against swing, with the learned region of the
model when it is given. A twist glitch leaves the bone direction in place, so it shows only in the
twist panels.
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from rigidmap import quaternion as Q

from .errors import MocapError
from .io.atomic import atomic_path
from .models import ModelSet
from .reports import read_reports
from .views import Take, bone_axis, cell_flags, flag_spans, load_takes, swing_twist_deg

__all__ = ["NotDrawn", "PlotSet", "SPAN_COLOURS", "plot_reports", "take_figures"]

#: shading of the spans (the HTML viewer uses the same colours)
SPAN_COLOURS = {"corrected": "#2ca02c", "novel": "#ff7f0e", "unresolved": "#d62728"}
_SPAN_LABELS = {
    "corrected": "corrected (glitch)",
    "novel": "novel (outside the model, smooth)",
    "unresolved": "unresolved",
}
_BEFORE, _AFTER, _TAKE, _REGION = "#d62728", "#1f77b4", "#9ecae1", "0.65"
#: at most this many points per scatter layer (evenly strided): the PNG stays small
_MAX_POINTS = 4000


@dataclass(frozen=True)
class NotDrawn:
    """A joint of a take that has no figure, and why."""

    file: str
    joint: str
    reason: str


@dataclass
class PlotSet:
    """What :func:`plot_reports` wrote: the PNGs, the joints not drawn, and notes per take."""

    written: list[Path] = field(default_factory=list)
    not_drawn: list[NotDrawn] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def lines(self) -> list[str]:
        """Plain lines: the notes, then per take a heading and one indented line per joint not
        drawn (``"  Hips: not tested (...)"``), short enough for 80 columns."""
        out = list(self.notes)
        for file in dict.fromkeys(n.file for n in self.not_drawn):
            rows = [n for n in self.not_drawn if n.file == file]
            out.append(
                f"Not drawn in {file} ({len(rows)} {'joint' if len(rows) == 1 else 'joints'}):"
            )
            out.extend(f"  {n.joint}: {n.reason}" for n in rows)
        return out


def _figure_classes() -> tuple[Any, Any]:
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise MocapError(
            "plots need matplotlib: install the plot extra (pip install 'mocap-clean[plot]')"
        ) from None
    return Figure, FigureCanvasAgg


def _stride(a: NDArray[Any]) -> NDArray[Any]:
    return a[:: max(1, math.ceil(len(a) / _MAX_POINTS))]


def _lambert(v: NDArray[np.float64], center: NDArray[np.float64]) -> NDArray[np.float64]:
    """Lambert azimuthal equal-area projection of unit vectors ``(n, 3)`` about ``center`` (disk r ≤ 2)."""
    c = center / np.linalg.norm(center)
    helper = np.array([1.0, 0.0, 0.0]) if abs(c[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(c, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(c, e1)
    k = np.sqrt(2.0 / np.maximum(1.0 + v @ c, 1e-12))
    return np.stack([k * (v @ e1), k * (v @ e2)], axis=-1)


def _region(models: ModelSet | None, joint: str) -> NDArray[np.float64] | None:
    """The learned region of a joint as quaternions: the training exemplars of the local
    boundary, else the map's weights; None without a model of the joint."""
    if models is None or joint not in models:
        return None
    rm = models[joint].map
    boundary = getattr(rm, "boundary_", None)
    pts = getattr(boundary, "exemplars_", None) if boundary is not None else None
    return np.asarray(pts if pts is not None else rm.weights_, dtype=np.float64)


def _counts_title(flags: Mapping[str, NDArray[np.bool_]], j: int) -> str:
    nov = int(flags["novel"][:, j].sum())
    nov_c = int((flags["novel"][:, j] & flags["corrected"][:, j]).sum())
    parts = [f"{int(flags['corrected'][:, j].sum() - nov_c)} corrected"]
    if nov:
        parts.append(f"{nov} novel" + (f" ({nov_c} corrected)" if nov_c else " (left as they are)"))
    parts.append(f"{int(flags['unresolved'][:, j].sum())} unresolved")
    return ", ".join(parts)


def _time_panel(
    ax: Any,
    x: NDArray[np.int64],
    before: NDArray[np.float64] | None,
    after: NDArray[np.float64] | None,
    spans: list[Any],
    ylabel: str,
) -> None:
    from matplotlib.ticker import MaxNLocator

    order = {"novel": 0, "corrected": 1, "unresolved": 2}  # a glitch inside novel motion shows
    least = len(x) / 400  # a one-frame span of a long take is still a visible band
    for s in sorted(spans, key=lambda s: order[s.kind]):  # frame k covers k - ½ .. k + ½
        grow = max(0.0, least - (s.stop - s.start)) / 2
        ax.axvspan(s.start - 0.5 - grow, s.stop - 0.5 + grow, color=SPAN_COLOURS[s.kind],
                   alpha=0.3, lw=0)  # fmt: skip
    if before is not None:
        ax.plot(x, before, color=_BEFORE, lw=1.0, label="before (input)")
    if after is not None:
        ax.plot(x, after, color=_AFTER, lw=1.0, label="after (cleaned)")
    ax.set_ylabel(ylabel)
    ax.set_xlim(-0.5, len(x) - 0.5)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.grid(alpha=0.3, lw=0.5)


def _joint_figure(
    take: Take,
    j: int,
    flags: Mapping[str, NDArray[np.bool_]],
    region: NDArray[np.float64] | None,
) -> Any:
    """The figure of joint ``j`` of ``take`` (a matplotlib Figure, not yet saved)."""
    from matplotlib.patches import Patch

    Figure, Canvas = _figure_classes()
    m = take.motion
    joint = m.joint_names[j]
    axis = bone_axis(m, j)
    qb = take.before.quaternions[:, j] if take.before is not None else None
    qa = take.after.quaternions[:, j] if take.after is not None else None
    sb, tb = swing_twist_deg(qb, axis) if qb is not None else (None, None)
    sa, ta = swing_twist_deg(qa, axis) if qa is not None else (None, None)
    if tb is not None and ta is not None:
        # Unwrapping cannot tell +180° from −180° (a twist flip): draw the input's twist at the
        # turn nearest the cleaned track, so the two coincide wherever the rotations do.
        tb = tb + 360.0 * np.round(np.nan_to_num(ta - tb) / 360.0)
    spans = flag_spans(flags, m.joint_names, joint=j)
    x = np.arange(m.n_frames)

    fig = Figure(figsize=(13, 6.4))
    Canvas(fig)
    grid = fig.add_gridspec(2, 3, width_ratios=[2.2, 1, 1])
    ax_s = fig.add_subplot(grid[0, 0])
    ax_t = fig.add_subplot(grid[1, 0], sharex=ax_s)
    _time_panel(ax_s, x, sb, sa, spans, "swing (degrees)")
    _time_panel(ax_t, x, tb, ta, spans, "twist (degrees)")
    ax_t.set_xlabel(f"frame (0 … {m.n_frames - 1}, {m.frame_rate:.4g} Hz)")
    handles, _ = ax_s.get_legend_handles_labels()
    kinds = dict.fromkeys(s.kind for s in spans)
    handles += [Patch(color=SPAN_COLOURS[k], alpha=0.35, label=_SPAN_LABELS[k]) for k in kinds]
    ax_s.legend(handles=handles, fontsize=7, ncol=3, loc="lower left", bbox_to_anchor=(0, 1),
                frameon=False)  # fmt: skip

    # Scatter panels: the take (after), the learned region, flagged cells before → after.
    flagged = flags["corrected"][:, j] | flags["novel"][:, j] | flags["unresolved"][:, j]
    ax_b = fig.add_subplot(grid[0, 1:])
    ax_w = fig.add_subplot(grid[1, 1:])
    track = qa if qa is not None else qb
    ok = np.isfinite(track).all(axis=-1)
    dirs = Q.rotate(track[ok], axis)
    if region is not None:
        center = Q.rotate(Q.mean(region), axis)
    else:
        center = dirs.mean(axis=0) if len(dirs) else axis
    if np.linalg.norm(center) < 1e-9:
        center = axis
    layers = []
    if region is not None:
        rs, rt = swing_twist_deg(region, axis, unwrap=False)
        layers.append(
            (Q.rotate(region, axis), rs, rt, dict(c=_REGION, s=2, label="learned region"))
        )
    st = swing_twist_deg(track[ok], axis, unwrap=False)
    layers.append((dirs, *st, dict(c=_TAKE, s=3, label="this take")))
    for q, colour, label, marker in ((qb, _BEFORE, "flagged, before", "x"),
                                     (qa, _AFTER, "flagged, after", ".")):  # fmt: skip
        if q is None:
            continue
        sel = flagged & np.isfinite(q).all(axis=-1)
        if sel.any():
            s, t = swing_twist_deg(q[sel], axis, unwrap=False)
            layers.append((Q.rotate(q[sel], axis), s, t, dict(c=colour, s=10, marker=marker,
                                                             label=label, lw=0.8)))  # fmt: skip
    for d, s, t, style in layers:
        p = _lambert(_stride(d), center)
        ax_b.scatter(p[:, 0], p[:, 1], **style)
        ax_w.scatter(_stride(s), _stride(t), **style)
    circle = np.linspace(0, 2 * np.pi, 256)
    ax_b.plot(2 * np.cos(circle), 2 * np.sin(circle), "k-", lw=0.5)
    ax_b.set_aspect("equal")
    ax_b.set_xlim(-2.05, 2.05)
    ax_b.set_ylim(-2.05, 2.05)
    ax_b.set_xticks([])
    ax_b.set_yticks([])
    ax_b.set_title("bone direction (equal-area, about the region's centre)", fontsize=9)
    ax_b.legend(fontsize=7, loc="lower right", markerscale=2)
    ax_w.set_xlabel("swing (degrees)")
    ax_w.set_ylabel("twist (degrees)")
    ax_w.set_title("twist against swing (a twist glitch moves only up or down)", fontsize=9)
    ax_w.grid(alpha=0.3, lw=0.5)

    title = f"{joint} in {take.relative}: {_counts_title(flags, j)}"
    if region is None:
        title += " (no model given: learned region not drawn)"
    if take.before is None:
        title += "\ninput not found: only the cleaned take is drawn"
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return fig


def take_figures(take: Take, *, models: ModelSet | None = None) -> tuple[list[Any], list[NotDrawn]]:
    """The figures of one take, and a reason for every joint not drawn.

    Parameters
    ----------
    take : Take
        A take of a report folder (:func:`mocap_clean.views.load_takes`).
    models : ModelSet, optional
        The model the take was cleaned with, to draw the learned region.

    Returns
    -------
    figures : list of (str, Figure)
        ``(joint, figure)`` for each joint with corrected, unresolved or novel cells, in skeleton
        order.
    not_drawn : list of NotDrawn
        Every other joint of the skeleton, with its reason.
    """
    m = take.motion
    if m is None:
        return [], [NotDrawn(take.relative, "(all joints)", "; ".join(take.notes))]
    flags = cell_flags(take)
    hit = (flags["corrected"] | flags["novel"] | flags["unresolved"]).any(axis=0)
    tested = flags["tested"].sum(axis=0)
    gaps = flags["gap"].sum(axis=0)
    figures, not_drawn = [], []
    for j, joint in enumerate(m.joint_names):
        if hit[j]:
            figures.append((joint, _joint_figure(take, j, flags, _region(models, joint))))
            continue
        if tested[j] == 0 and gaps[j] == 0:
            reason = "not tested (no map for it in the model, e.g. the root)"
        elif tested[j] == 0:
            reason = f"all {int(gaps[j])} frames are gaps"
        else:
            reason = f"all {int(tested[j])} tested frames inside the model"
            if gaps[j]:
                reason += f" ({int(gaps[j])} gaps)"
        not_drawn.append(NotDrawn(take.relative, joint, reason))
    return figures, not_drawn


def figure_png(fig: Any, *, dpi: int = 90, colours: int | None = None) -> bytes:
    """The figure as PNG bytes; with ``colours``, reduced to that many colours (a palette PNG a
    third the size, for pages that embed many)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    if colours is None:
        return buf.getvalue()
    from PIL import Image  # matplotlib's own dependency

    small = io.BytesIO()
    Image.open(buf).convert("RGB").quantize(colors=colours).save(small, format="png", optimize=True)
    return small.getvalue()


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def plot_reports(
    out_dir: str | os.PathLike[str],
    plots_dir: str | os.PathLike[str],
    *,
    models: ModelSet | str | os.PathLike[str] | None = None,
    overwrite: bool = False,
    reports: Mapping[str, pd.DataFrame] | None = None,
    read_options: Mapping[str, Mapping[str, Any]] | None = None,
) -> PlotSet:
    """Write one PNG per take and joint with corrected, unresolved or novel cells.

    The PNGs go to ``plots_dir/<cleaned file>/<joint>.png`` (the cleaned file's path inside
    ``out_dir``). What each shows: the module docstring.

    Parameters
    ----------
    out_dir : path-like
        A folder written by ``mocap-clean clean`` (cleaned files, ``frames.parquet``,
        ``manifest.parquet``).
    plots_dir : path-like
        Where the PNGs go (created if missing).
    models : ModelSet or path-like, optional
        The model used for cleaning, to draw the learned region.
    overwrite : bool
        Replace existing PNGs.
    reports : mapping of str to DataFrame, optional
        The tables of ``out_dir`` when the caller has already read them.
    read_options : mapping, optional
        Reader options per format, as in a pipeline's ``[read]``.

    Returns
    -------
    PlotSet
        The PNGs written, every joint not drawn with its reason, and notes (an input that is gone).

    Raises
    ------
    MocapError
        If matplotlib is not installed, or the reports are missing.
    """
    _figure_classes()
    if reports is None:
        reports = read_reports(out_dir)
    if models is not None and not isinstance(models, ModelSet):
        models = ModelSet.load(models)
    out = Path(plots_dir)
    result = PlotSet()
    for take in load_takes(out_dir, reports, read_options=read_options):
        figures, not_drawn = take_figures(take, models=models)
        result.notes.extend(f"{take.relative}: {n}" for n in take.notes)
        result.not_drawn.extend(not_drawn)
        folder = out / _safe(take.relative)
        for joint, fig in figures:
            folder.mkdir(parents=True, exist_ok=True)
            target = folder / f"{_safe(joint)}.png"
            with atomic_path(target, overwrite=overwrite) as tmp:
                Path(tmp).write_bytes(figure_png(fig))
            result.written.append(target)
    return result
