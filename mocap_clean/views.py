"""What the plots and the HTML report look at: each cleaned take before and after, its flags as
(frame × joint) grids and spans, bone axes, swing–twist tracks and forward kinematics.

A report folder (written by ``mocap-clean clean``) holds the cleaned files and the parquet
reports; the "before" of a take is its input file, named in ``manifest.parquet`` (it may be gone:
:attr:`Take.notes` says so).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from rigidmap import quaternion as Q
from rigidmap.limits.decomposition import swing_angle, twist_angle

from .errors import MocapError
from .io import normalise_read_options, read_motion
from .motion import Motion
from .reports import STATUS_CLEANED, STATUS_SKIPPED

__all__ = [
    "FLAG_CODES",
    "Span",
    "Take",
    "bone_axis",
    "cell_flags",
    "flag_spans",
    "forward_kinematics",
    "load_takes",
    "root_translation",
    "swing_twist_deg",
]

#: per-cell flag codes of the viewer (one digit per cell), in increasing precedence
FLAG_CODES = {"none": 0, "corrected": 1, "novel": 2, "novel_corrected": 3, "unresolved": 4}


@dataclass
class Take:
    """One cleaned file of a report folder.

    Attributes
    ----------
    label : str
        The ``file`` column of the reports (the input as it was named when cleaned).
    relative : str
        The cleaned file's path inside the report folder (the manifest's ``output``).
    output : Path
        The cleaned file.
    before, after : Motion or None
        The input and the cleaned file as read; None when the file cannot be read (see ``notes``).
    frames : DataFrame
        The rows of ``frames.parquet`` for this file.
    notes : list of str
        Plain lines on what is missing (an input no longer on disk, a file that does not read).
    """

    label: str
    relative: str
    output: Path
    before: Motion | None
    after: Motion | None
    frames: pd.DataFrame
    notes: list[str] = field(default_factory=list)

    @property
    def motion(self) -> Motion | None:
        """The take's skeleton: the cleaned file, else the input."""
        return self.after if self.after is not None else self.before


def _read(path: Path, what: str, options: Mapping[str, Any], notes: list[str]) -> Motion | None:
    if not path.is_file():
        notes.append(
            f"{what} {path} not found: {'before' if what == 'input' else 'after'} not shown"
        )
        return None
    try:
        return read_motion(path, **options.get(path.suffix.lower(), {}))
    except MocapError as exc:
        notes.append(f"{what} {path} does not read: {exc}")
        return None


def load_takes(
    out_dir: str | os.PathLike[str],
    reports: Mapping[str, pd.DataFrame],
    *,
    read_options: Mapping[str, Mapping[str, Any]] | None = None,
) -> list[Take]:
    """The cleaned takes of a report folder, in manifest order.

    Parameters
    ----------
    out_dir : path-like
        The folder ``mocap-clean clean`` wrote.
    reports : mapping of str to DataFrame
        Its tables (:func:`mocap_clean.reports.read_reports`); needs ``manifest`` and ``frames``.
    read_options : mapping, optional
        Reader options per format (``{"c3d": {"kind": "rotations"}}``), as in a pipeline's ``[read]``.

    Returns
    -------
    list of Take
        One per manifest row cleaned now or earlier (``ok`` or ``skipped``) whose output is named.
        Relative input labels are read relative to the current folder.

    Raises
    ------
    MocapError
        If the folder has no manifest or no frames table.
    """
    folder = Path(out_dir)
    for kind in ("manifest", "frames"):
        if kind not in reports:
            raise MocapError(f"no {kind}.parquet: cannot show the takes", file=folder)
    options = normalise_read_options(read_options)
    manifest, frames = reports["manifest"], reports["frames"]
    by_file = dict(tuple(frames.groupby("file", sort=False)))
    takes = []
    for row in manifest.itertuples(index=False):
        if row.status not in (STATUS_CLEANED, STATUS_SKIPPED) or not isinstance(row.output, str):
            continue
        notes: list[str] = []
        output = folder / row.output
        after = _read(output, "cleaned file", options, notes)
        before = _read(Path(row.file), "input", options, notes)
        if (
            before is not None
            and after is not None
            and (before.n_frames != after.n_frames or before.joint_names != after.joint_names)
        ):
            notes.append(
                f"input {row.file} no longer matches the cleaned file (frames or joints differ): "
                "before not shown"
            )
            before = None
        rows = by_file.get(row.file, frames.iloc[:0])
        takes.append(
            Take(
                str(row.file), row.output, output, before, after, rows.reset_index(drop=True), notes
            )
        )
    return takes


# ------------------------------------------------------------------------------------- flags
def cell_flags(take: Take) -> dict[str, NDArray[np.bool_]]:
    """The take's report flags as ``(frames, joints)`` grids in the skeleton's joint order.

    Returns
    -------
    dict of str to ndarray of bool, shape (F, J)
        ``tested`` (joints the model tested, cells with data), ``invalid``, ``corrected``,
        ``novel``, ``unresolved``, ``gap``. Joints the model did not test are False throughout.
    """
    m = take.motion
    if m is None:
        raise MocapError("neither the input nor the cleaned file reads", file=take.label)
    shape = (m.n_frames, m.n_joints)
    out = {k: np.zeros(shape, bool) for k in ("tested", "invalid", "corrected", "novel",
                                             "unresolved", "gap")}  # fmt: skip
    f = take.frames
    if not len(f):
        return out
    index = {n: i for i, n in enumerate(m.joint_names)}
    j = f["joint"].map(index)
    fr = f["frame"].to_numpy(np.int64)
    keep = j.notna().to_numpy() & (fr >= 0) & (fr < m.n_frames)
    j = j.to_numpy()[keep].astype(np.int64)
    fr = fr[keep]
    gap = f["gap"].to_numpy(bool)[keep]
    out["gap"][fr, j] = gap
    out["tested"][fr, j] = ~gap
    out["invalid"][fr, j] = ~f["valid"].to_numpy(bool)[keep] & ~gap
    for k in ("corrected", "novel", "unresolved"):
        out[k][fr, j] = f[k].to_numpy(bool)[keep]
    return out


def flag_codes(flags: Mapping[str, NDArray[np.bool_]]) -> NDArray[np.uint8]:
    """One code of :data:`FLAG_CODES` per cell, ``(F, J)``: the most telling flag of the cell."""
    code = np.zeros(flags["corrected"].shape, np.uint8)
    code[flags["corrected"]] = FLAG_CODES["corrected"]
    code[flags["novel"]] = FLAG_CODES["novel"]
    code[flags["novel"] & flags["corrected"]] = FLAG_CODES["novel_corrected"]
    code[flags["unresolved"]] = FLAG_CODES["unresolved"]
    return code


@dataclass(frozen=True)
class Span:
    """A run of consecutive frames with one kind of flag: frames ``start .. stop - 1``."""

    start: int
    stop: int
    kind: str  # "corrected", "novel" or "unresolved"
    joints: tuple[str, ...] = ()


def runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """``(start, stop)`` of every run of True in a 1-D mask (stop exclusive)."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.flatnonzero(np.diff(m.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(d[::2], d[1::2], strict=True)]


def flag_spans(
    flags: Mapping[str, NDArray[np.bool_]], joint_names: Sequence[str], *, joint: int | None = None
) -> list[Span]:
    """Runs of frames with a corrected, novel or unresolved cell (in one joint, or in any).

    A novel cell counts as ``novel`` whether corrected or not; ``corrected`` spans are the
    glitch corrections (corrected, not novel). Spans are sorted by start, then kind.
    """
    sel = slice(None) if joint is None else slice(joint, joint + 1)
    kinds = {
        "corrected": flags["corrected"][:, sel] & ~flags["novel"][:, sel],
        "novel": flags["novel"][:, sel],
        "unresolved": flags["unresolved"][:, sel],
    }
    names = list(joint_names) if joint is None else [joint_names[joint]]
    spans = []
    for kind, grid in kinds.items():
        for a, b in runs(grid.any(axis=1)):
            hit = np.flatnonzero(grid[a:b].any(axis=0))
            spans.append(Span(a, b, kind, tuple(names[i] for i in hit)))
    return sorted(spans, key=lambda s: (s.start, s.kind))


# ------------------------------------------------------------------------------ geometry
def bone_axis(motion: Motion, joint: int) -> NDArray[np.float64]:
    """The rest direction of joint ``joint``'s bone in its own frame, unit ``(3,)``.

    The first child's offset (or the End Site's) with a length; +Y where the skeleton has none
    (formats without offsets).
    """
    offsets = np.asarray(motion.offsets, dtype=np.float64)
    for c in np.flatnonzero(np.asarray(motion.parents) == joint):
        n = np.linalg.norm(offsets[c])
        if n > 1e-9:
            return offsets[c] / n
    end = motion.end_sites.get(joint) if motion.end_sites else None
    if end is not None and np.linalg.norm(end) > 1e-9:
        return np.asarray(end, dtype=np.float64) / np.linalg.norm(end)
    return np.array([0.0, 1.0, 0.0])


def swing_twist_deg(
    q: NDArray[np.float64], axis: NDArray[np.float64], *, unwrap: bool = True
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Swing and twist angles about ``axis`` in degrees, ``(n,)`` each; NaN where ``q`` is NaN.

    Swing: the angle between the rest bone direction and the rotated one, ``[0, 180]``. Twist:
    the signed rotation about the bone (rigidmap's swing–twist decomposition), in ``[-180,
    180]``, or with ``unwrap`` (``q`` a track over time) unwrapped so that a track turning past
    ±180° stays continuous.
    """
    q = np.asarray(q, dtype=np.float64)
    ok = np.isfinite(q).all(axis=-1)
    swing = np.full(q.shape[0], np.nan)
    twist = np.full(q.shape[0], np.nan)
    if ok.any():
        swing[ok] = np.degrees(swing_angle(q[ok], axis))
        t = twist_angle(q[ok], axis)
        twist[ok] = np.degrees(np.unwrap(t) if unwrap else t)
    return swing, twist


def root_translation(motion: Motion) -> NDArray[np.float64] | None:
    """Per-frame position of the first root ``(F, 3)`` in file units, or None when the file has none.

    BVH: the root's position channels (added to its offset); C3D segment poses: the root segment's
    origin. Other formats hold no translation.
    """
    root = int(np.flatnonzero(np.asarray(motion.parents) < 0)[0])
    if motion.format == "bvh" and motion.values is not None:
        start = int(sum(len(c) for c in motion.channels[:root]))
        chans = list(motion.channels[root])
        cols = [start + chans.index(a) for a in ("Xposition", "Yposition", "Zposition")
                if a in chans]  # fmt: skip
        if len(cols) == 3 and max(cols) < motion.values.shape[1]:
            return motion.values[:, cols].astype(np.float64) + motion.offsets[root]
        return None
    raw = motion.raw
    if raw.get("kind") == "rotations" and "segment_translations" in raw:
        seg = int(np.asarray(raw["segment_index"])[root])
        idx = raw.get("frame_index")
        t = raw["segment_translations"][:, seg]
        return np.asarray(t if idx is None else t[np.asarray(idx)], dtype=np.float64)
    return None


def display_offsets(motion: Motion) -> tuple[NDArray[np.float64], str]:
    """The offsets the viewer draws bones with, ``(J, 3)``, and one line saying what they are."""
    offsets = np.asarray(motion.offsets, dtype=np.float64)
    has = np.linalg.norm(offsets, axis=1) > 1e-9
    if motion.format == "bvh":
        return offsets, "bones from the file's offsets (forward kinematics of its rotations)"
    if motion.raw.get("kind") == "rotations":
        return offsets, (
            "bones from the mean position of each segment origin in its parent's frame over the "
            "take (the C3D stores global segment poses), rotations chained from the root"
        )
    if has.any():
        return offsets, "bones from the file's offsets (forward kinematics of its rotations)"
    unit = np.zeros_like(offsets)
    unit[np.asarray(motion.parents) >= 0, 1] = 1.0
    return unit, (
        "the file has no bone offsets: every bone is drawn one unit long along its parent's +Y "
        "axis, so the figure shows the rotations, not the body's proportions"
    )


def forward_kinematics(
    quaternions: NDArray[np.float64],
    parents: Sequence[int],
    offsets: NDArray[np.float64],
    root: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Global joint positions from local rotations and offsets.

    Parameters
    ----------
    quaternions : ndarray, shape (F, J, 4)
        Rotations relative to the parent, scalar first (NaN at gaps propagates to the subtree).
    parents : sequence of int, length J
        Parent indices (``-1`` for a root); parents come before children.
    offsets : ndarray, shape (J, 3)
        Each joint's offset from its parent in the parent's frame.
    root : ndarray, shape (F, 3), optional
        Root positions (default: the roots' offsets).

    Returns
    -------
    ndarray, shape (F, J, 3)
        ``p_j = p_parent + R_parent · offset_j`` with ``R_j = R_parent · q_j``.
    """
    q = np.asarray(quaternions, dtype=np.float64)
    n_f, n_j = q.shape[:2]
    glob = np.empty_like(q)
    pos = np.empty((n_f, n_j, 3))
    for j, p in enumerate(parents):  # a loop over joints (tens), each vectorised over frames
        if p < 0:
            glob[:, j] = q[:, j]
            pos[:, j] = offsets[j] if root is None else root
        else:
            glob[:, j] = Q.multiply(glob[:, p], q[:, j])
            pos[:, j] = pos[:, p] + Q.rotate(glob[:, p], offsets[j])
    return pos
