"""The cleanup stage: test every (frame, joint) cell against its joint's map and correct the invalid ones.

:func:`clean` returns a :class:`CleanResult`: a new :class:`~mocap_clean.Motion` in which only the
corrected cells changed (through :meth:`Motion.replace_rotations`, so writers rewrite only those
cells), a long table with one row per frame × modelled joint (columns :data:`FRAMES_DTYPES`) and
each joint's node coverage.

What happens to **novel** cells (smooth motion outside the learned region, not a glitch) is the
user's choice: ``clean(..., novel="report")`` (the default) reports them and leaves them as they
are; ``novel="correct"`` corrects them with the joint map's correction like the other invalid
cells (they stay ``novel`` True in the table, so they can be told from corrected glitches).
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
import pyarrow as pa

from rigidmap import quaternion as Q
from rigidmap.correction import CorrectionResult
from rigidmap.temporal import (
    TemporalRule,
    corrected_excursions,
    excursion_offsets,
    excursions,
    has_strong_step,
    track_steps,
)

from .models import ModelSet
from .motion import FrameRange, Motion
from .swaps import labelling_swaps, uses_temporal

__all__ = [
    "FRAMES_DTYPES",
    "NOVEL_MODES",
    "CleanResult",
    "clean",
    "clean_stretches",
    "node_coverage",
]

#: What :func:`clean` does with novel cells: ``"report"`` (report them, leave them as they are;
#: the default) or ``"correct"`` (correct them with the map's correction, still marked novel).
NOVEL_MODES: tuple[str, ...] = ("report", "correct")

#: dtypes of the frames table, in column order.
FRAMES_DTYPES: dict[str, str] = {
    "file": "str",
    "frame": "int64",
    "joint": "str",
    "gap": "bool",
    "distance": "float64",
    "threshold": "float64",
    "valid": "bool",
    "novel": "bool",
    "corrected": "bool",
    "unresolved": "bool",
    "one_sided": "bool",
    "correction_deg": "float64",
    "halvings": "int32",
}


@dataclass(frozen=True)
class CleanResult:
    """What :func:`clean` returns.

    Attributes
    ----------
    motion : Motion
        The cleaned take, a new Motion; ``motion.changed`` marks the corrected cells.
    frames : pandas.DataFrame
        One row per frame × joint, frame-major (all joints of frame 0, then frame 1, ...), with
        the columns of :data:`FRAMES_DTYPES`. ``distance``, ``threshold`` and ``correction_deg``
        are in degrees; ``distance`` is the map's (region) distance of the input.
        ``gap``: no data (never tested or filled). ``valid``: passes the region test outside any
        corrected excursion. ``novel``: fails the test outside the corrected excursions (smooth
        motion the training did not show); with ``novel="correct"`` such a cell is also
        ``corrected`` (still ``novel`` True: ``novel & corrected`` are the novel cells corrected).
        ``corrected``: its rotation was replaced. ``unresolved``: the correction still fails
        the test, nothing written. ``one_sided``: the cell lies in a corrected excursion that
        has a jump on one side only (a jump out, then a gap or the take's edge): corrected on
        one-sided temporal evidence, like the others (the flag only says so).
        ``correction_deg`` is the angle between the written rotation and the original: 0 for
        valid and for unresolved and uncorrected novel cells (nothing written), NaN for gaps.
        ``halvings`` is the number the correction used (also for unresolved cells), 0 for valid
        cells and gaps; for an excursion cell, the steps of the map's correction of the input
        plus those of the final correction after the temporal offset.
    coverage : dict of str to float
        Model joint → fraction of its map's nodes that win some present frame of the take
        (joints without present frames are left out; empty with ``coverage=False``).
    temporal : dict
        The temporal rule applied: :meth:`TemporalRule.record` with ``enabled`` (True, False, or
        ``"local-method maps"``), ``novel_mode`` (the ``novel`` argument) and ``correct_novel``
        (``novel_mode == "correct"``).
    """

    motion: Motion
    frames: pd.DataFrame
    coverage: dict[str, float]
    temporal: dict[str, object]


@dataclass
class _JointCells:
    """One joint's outcome on its present frames (arrays of shape (n,), quaternions (n, 4))."""

    distance: np.ndarray  # radians: the map's distance of the input
    good: np.ndarray  # passes the region test, outside any corrected excursion
    resolved: np.ndarray  # the correction (when one was computed) passes the test
    novel: np.ndarray  # fails the test outside the corrected excursions
    one_sided: np.ndarray  # in a corrected excursion with a jump on one side only
    quaternions: np.ndarray  # the corrected rotations (the input where nothing was corrected)
    correction_deg: np.ndarray
    halvings: np.ndarray
    node: np.ndarray | None  # winning node per frame, when the map reports it


def _label(motion: Motion, file: str | None) -> str:
    return file if file is not None else motion.name


def clean(
    motion: Motion,
    models: ModelSet,
    *,
    halvings: int = 20,
    joints: Sequence[str] | None = None,
    file: str | None = None,
    coverage: bool = True,
    aliases: Mapping[str, str] | None = None,
    temporal: bool | None = None,
    novel: str = "report",
    rule: TemporalRule = TemporalRule(),
    correct_novel: bool | None = None,
    frames: FrameRange | slice | None = None,
    progress: Callable[[int, int, str], None] | None = None,
) -> CleanResult:
    """Test every frame of every modelled joint and correct the invalid ones.

    Per joint (vectorised over frames): the present (non-gap) frames are flipped into the joint's
    reference hemisphere and passed to the map's ``correct``; cells whose input fails the test are
    replaced by the correction, all in one :meth:`Motion.replace_rotations` call.

    A correction that itself fails the test (``result.resolved`` False) is marked ``unresolved`` and
    **its rotation is not written**: the cell keeps its original value, so nothing is hidden and
    nothing is made up. Gaps stay gaps (``gap`` True, ``distance`` NaN, ``valid``/``corrected``
    False); they are never tested or filled.

    Parameters
    ----------
    motion : Motion
    models : ModelSet
        Its skeleton must match the motion's.
    halvings : int
        Bisection steps of the dichotomic correction.
    joints : sequence of str, optional
        A subset of the modelled joints (default: all).
    file : str, optional
        The ``file`` value in the table (default: ``motion.name``).
    coverage : bool
        Also compute each map's node coverage on this take (:attr:`CleanResult.coverage`). Taken
        from the usage winners ``correct`` reports (``CorrectionResult.node``); a map that does not
        report them costs a second nearest-weight query per joint.
    aliases : mapping of str to str, optional
        Motion joint name → model joint name (see :meth:`ModelSet.check`); the table uses model
        names.
    temporal : bool, optional
        Apply the temporal rule (:class:`rigidmap.temporal.TemporalRule`, which states it).
        Default: for the joints whose map has a local boundary (the local method), not for
        paper-method maps (the paper's cleanup, unchanged). Cells of the corrected excursions are
        ``valid`` False, ``corrected`` True; a cell that fails the region test outside them is
        ``novel`` True, ``valid`` False, and not corrected unless ``novel="correct"`` (with
        local-method maps their correction is then not even computed, so ``unresolved`` is False
        for them; otherwise it reports whether the map's correction of the cell would fail).
        Cells of a corrected excursion with a jump on one side only are ``one_sided`` True.
        False: the map's test and correction alone (every failing cell is corrected; ``novel``
        and ``one_sided`` all False).
    novel : {"report", "correct"}
        What happens to novel cells (:data:`NOVEL_MODES`): ``"report"`` (default) reports them
        and leaves them as they are; ``"correct"`` corrects them with the map's correction like
        the other invalid cells (``corrected`` True, or ``unresolved`` when that correction
        fails; ``novel`` stays True). The corrected excursions are the same in both modes.
    rule : TemporalRule
        The temporal rule's values.
    correct_novel : bool, optional
        Deprecated: ``correct_novel=True`` is ``novel="correct"``.
    frames : FrameRange or slice, optional
        Test and correct only these frames (a contiguous range; its edges are the take's edges
        for the temporal rule). The cleaned motion keeps every frame, changed only inside the
        range; the table holds the range's rows, numbered as the file's frames.
    progress : callable(done, total, joint), optional
        Called after each joint: ``done`` of ``total`` joints cleaned, the last one ``joint``
        (a long take's progress bar advances by joints).

    Returns
    -------
    CleanResult
        The cleaned motion, the frames table and the node coverage.

    Raises
    ------
    SkeletonMismatchError
        If the skeletons differ; :class:`MocapError` for an unknown joint.
    ValueError
        For a ``novel`` mode not in :data:`NOVEL_MODES`.
    """
    if frames is not None:
        span = frames.indices(motion) if isinstance(frames, FrameRange) else frames
        start, stop, step = span.indices(motion.n_frames)
        if step != 1 or stop <= start:
            raise ValueError(f"Expected a range of frames with step 1, got {span}.")
        if (start, stop) != (0, motion.n_frames):
            part = clean(
                motion.select_frames(slice(start, stop)),
                models,
                halvings=halvings,
                joints=joints,
                file=_label(motion, file),
                coverage=coverage,
                aliases=aliases,
                temporal=temporal,
                novel=novel,
                rule=rule,
                correct_novel=correct_novel,
            )
            return _in_take(motion, part, start)
    correct_novel = _correct_novel(novel, correct_novel)
    names = models.check(motion, joints, aliases=aliases)
    columns = models.joint_indices(motion, names, aliases=aliases)
    n_f, n_j = motion.n_frames, len(names)

    gap = np.ones((n_j, n_f), dtype=bool)
    distance = np.full((n_j, n_f), np.nan)
    threshold = np.empty((n_j, n_f))
    valid = np.zeros((n_j, n_f), dtype=bool)
    corrected = np.zeros((n_j, n_f), dtype=bool)
    unresolved = np.zeros((n_j, n_f), dtype=bool)
    novel_cells = np.zeros((n_j, n_f), dtype=bool)
    one_sided = np.zeros((n_j, n_f), dtype=bool)
    correction = np.full((n_j, n_f), np.nan)
    used = np.zeros((n_j, n_f), dtype=np.int32)
    cov: dict[str, float] = {}

    cell_frames: list[np.ndarray] = []
    cell_joints: list[np.ndarray] = []
    cell_quats: list[np.ndarray] = []
    swaps = labelling_swaps(motion, models, names, columns, temporal, rule)
    for k, (name, j) in enumerate(zip(names, columns, strict=True)):
        if progress is not None and k:  # the joints before this one are done
            progress(k, n_j, names[k - 1])
        jm = models[name]
        q = motion.quaternions[:, j]
        ok = motion.valid[:, j] & np.isfinite(q).all(axis=1)
        swapped = edge_swap = np.zeros(n_f, dtype=bool)
        if k in swaps:  # the mirror joint's rotations, where the labels were exchanged
            swapped, mirror, edge_swap = swaps[k]
            q = q.copy()
            q[swapped] = motion.quaternions[swapped, mirror]
        threshold[k] = math.degrees(float(jm.map.threshold_))
        rows = np.flatnonzero(ok)
        if rows.size == 0:
            continue
        x = jm.align(q if rows.size == n_f else q[rows])
        cells = _clean_joint(
            jm.map, x, rows, float(motion.frame_time), halvings, temporal, correct_novel, rule
        )
        sw = swapped[rows]
        good = cells.good & ~sw
        fix = (~cells.good & cells.resolved & ~(cells.novel & (not correct_novel))) | sw
        at = slice(None) if rows.size == n_f else rows  # a slice writes faster than a scatter
        gap[k, at] = False
        distance[k, at] = np.degrees(np.asarray(cells.distance, dtype=np.float64))
        valid[k, at] = good
        corrected[k, at] = fix
        unresolved[k, at] = ~cells.good & ~cells.resolved & ~sw  # a correction attempted, fails
        novel_cells[k, at] = cells.novel & ~sw
        one_sided[k, at] = cells.one_sided | edge_swap[rows]
        if sw.any():  # measured from the rotation the file holds, not the swapped-in one
            orig = jm.align(motion.quaternions[rows[sw], j])
            cells.correction_deg = cells.correction_deg.copy()
            cells.correction_deg[sw] = np.degrees(Q.angle(orig, cells.quaternions[sw]))
        correction[k, at] = np.where(fix, cells.correction_deg, 0.0)
        used[k, at] = np.where(good, 0, cells.halvings).astype(np.int32)
        if fix.any():
            cell_frames.append(rows[fix])
            cell_joints.append(np.full(int(fix.sum()), j, dtype=np.int64))
            cell_quats.append(cells.quaternions[fix])
        if coverage:
            cov[name] = _node_coverage(jm.map, cells.node, x)

    if progress is not None and n_j:
        progress(n_j, n_j, names[-1])
    if cell_frames:
        cleaned = motion.replace_rotations(
            np.concatenate(cell_frames), np.concatenate(cell_joints), np.concatenate(cell_quats)
        )
    else:
        cleaned = motion.replace_rotations(
            np.empty(0, np.int64), np.empty(0, np.int64), np.empty((0, 4))
        )
    columns_jf = {
        "gap": gap,
        "distance": distance,
        "threshold": threshold,
        "valid": valid,
        "novel": novel_cells,
        "corrected": corrected,
        "unresolved": unresolved,
        "one_sided": one_sided,
        "correction_deg": correction,
        "halvings": used,
    }
    table = _frames_table(_label(motion, file), names, n_f, columns_jf)
    record = {
        **rule.record(),
        "enabled": "local-method maps" if temporal is None else bool(temporal),
        "novel_mode": "correct" if correct_novel else "report",
        "correct_novel": correct_novel,
    }
    return CleanResult(motion=cleaned, frames=table, coverage=cov, temporal=record)


def _in_take(motion: Motion, part: CleanResult, start: int) -> CleanResult:
    """The result of cleaning frames ``start:`` of ``motion`` as a result on the whole take."""
    before = motion.changed[start : start + part.motion.n_frames]
    rows, cols = np.nonzero(part.motion.changed & ~before)
    cleaned = motion.replace_rotations(rows + start, cols, part.motion.quaternions[rows, cols])
    table = part.frames.copy()
    table["frame"] = table["frame"].to_numpy() + np.int64(start)
    return CleanResult(motion=cleaned, frames=table, coverage=part.coverage, temporal=part.temporal)


def clean_stretches(
    motion: Motion,
    stretches: Sequence[tuple[ModelSet, int, int]],
    **options: object,
) -> CleanResult:
    """Clean each stretch of frames of ``motion`` with its own model set.

    Each model cleans the whole take (the temporal rule sees the frames around its stretch), and
    only its stretch ``start:stop`` is kept: a take is cleaned by models that did not see the
    stretch being cleaned (:mod:`mocap_clean.selftrain`).

    Parameters
    ----------
    motion : Motion
    stretches : sequence of (ModelSet, int, int)
        Model set, first frame and end frame (exclusive); together they cover every frame once,
        and the model sets model the same joints.
    **options
        Passed to :func:`clean`.

    Returns
    -------
    CleanResult
        As :func:`clean`; ``coverage`` is that of the model of the longest stretch.

    Raises
    ------
    ValueError
        When the stretches do not cover the frames once or their models differ in joints.
    """
    if options.get("frames") is not None:
        raise ValueError("a frame range cannot be cleaned by several models, one per stretch")
    order = sorted(stretches, key=lambda s: s[1])
    bounds = [(int(a), int(b)) for _, a, b in order]
    if (
        not order
        or bounds[0][0] != 0
        or bounds[-1][1] != motion.n_frames
        or any(b0[1] != b1[0] for b0, b1 in itertools.pairwise(bounds))
    ):
        raise ValueError(f"stretches {bounds} do not cover frames 0..{motion.n_frames} once")
    if len(order) == 1:
        return clean(motion, order[0][0], **options)  # type: ignore[arg-type]
    # One clean per model set: a take's interleaved stretches share their fold's models.
    done: dict[int, CleanResult] = {}
    results = []
    for models, _, _ in order:
        if id(models) not in done:
            done[id(models)] = clean(motion, models, **options)  # type: ignore[arg-type]
        results.append(done[id(models)])
    n_j = len(results[0].frames) // max(motion.n_frames, 1)
    joints = {tuple(r.frames["joint"].iloc[:n_j]) for r in results}
    if len(joints) != 1:
        raise ValueError("the stretches' model sets do not model the same joints")
    table = pd.concat(
        [r.frames.iloc[a * n_j : b * n_j] for r, (a, b) in zip(results, bounds, strict=True)],
        ignore_index=True,
    )
    names = list(results[0].frames["joint"].iloc[:n_j])
    aliases = options.get("aliases")
    cols = np.asarray(order[0][0].joint_indices(motion, names, aliases=aliases), dtype=np.int64)  # type: ignore[arg-type]
    cells_f, cells_j, cells_q = [], [], []
    for r, (a, b) in zip(results, bounds, strict=True):
        # The table says which cells were corrected (the input's own `changed` may be set).
        fix = r.frames["corrected"].to_numpy()[a * n_j : b * n_j].reshape(b - a, n_j)
        f, k = np.nonzero(fix)
        cells_f.append(f + a)
        cells_j.append(cols[k])
        cells_q.append(r.motion.quaternions[f + a, cols[k]])
    cleaned = motion.replace_rotations(
        np.concatenate(cells_f), np.concatenate(cells_j), np.concatenate(cells_q)
    )
    longest = int(np.argmax([b - a for a, b in bounds]))
    return CleanResult(
        motion=cleaned,
        frames=table,
        coverage=results[longest].coverage,
        temporal=results[longest].temporal,
    )


def _correct_novel(novel: str, correct_novel: bool | None) -> bool:
    """Whether :func:`clean` corrects novel cells, from ``novel`` and the deprecated flag."""
    if novel not in NOVEL_MODES:
        raise ValueError(f"Expected `novel` to be one of {', '.join(NOVEL_MODES)}, got {novel!r}.")
    if correct_novel is None:
        return novel == "correct"
    warnings.warn(
        'clean(correct_novel=...) is deprecated; use novel="correct" or novel="report"',
        DeprecationWarning,
        stacklevel=3,
    )
    if novel == "correct" and not correct_novel:
        raise ValueError('novel="correct" contradicts correct_novel=False; pass only `novel`.')
    return bool(correct_novel) or novel == "correct"


def _node_coverage(rm: object, node: np.ndarray | None, x: np.ndarray) -> float:
    """Share of the map's nodes that win some frame of ``x``: from the winners ``node`` of the
    search behind the distances when the map reported them (no second search)."""
    if node is not None:
        n_nodes = int(np.asarray(rm.weights_).shape[0])
        used_nodes = np.count_nonzero(np.bincount(np.asarray(node), minlength=n_nodes))
        return float(used_nodes / n_nodes)
    return float(rm.node_coverage(x))


def _frames_table(
    label: str, names: Sequence[str], n_f: int, cells: Mapping[str, np.ndarray]
) -> pd.DataFrame:
    """The frames table from per-cell arrays of shape (joints, frames), frame-major rows."""
    n_j = len(names)

    def strings(values: list[str], codes: np.ndarray) -> pd.Series:
        # pyarrow ``take`` builds a long string column ~10x faster than a numpy/object route.
        return pd.Series(pd.array(pa.array(values).take(pa.array(codes)), dtype="str"))

    data: dict[str, object] = {
        "file": strings([label], np.zeros(n_f * n_j, dtype=np.int32)),
        "frame": np.repeat(np.arange(n_f, dtype=np.int64), n_j),
        "joint": strings(list(names), np.tile(np.arange(n_j, dtype=np.int32), n_f)),
    }
    data.update({c: a.T.reshape(-1) for c, a in cells.items()})  # (J, F) -> frame-major rows
    # Every column is a fresh array: no copy, no consolidation into 2-D blocks (on a
    # 100,000-frame take that copy took 0.05-0.4 s, a quarter of clean()).
    return pd.DataFrame(data, copy=False)


def _clean_joint(
    rm: object,
    x: np.ndarray,
    rows: np.ndarray,
    frame_time: float,
    halvings: int,
    temporal: bool | None,
    correct_novel: bool,
    rule: TemporalRule,
) -> _JointCells:
    """Test and correct one joint's present frames ``x`` (aligned, in frame order; frame indices
    ``rows``): the map alone, or with the temporal rule."""
    boundary = getattr(rm, "boundary_", None)
    use_t = uses_temporal(rm, temporal)
    if use_t and boundary is not None and not correct_novel:
        # Only excursions get corrected: test every frame, correct none yet (novel cells,
        # most of the failing ones on real data, are never corrected, so never paid for).
        good0, dist0 = boundary.test(x)
        res = CorrectionResult(
            quaternions=np.asarray(x, dtype=np.float64),
            valid=good0,
            distance=dist0,
            halvings=np.zeros(rows.size, dtype=np.int64),
            correction=np.zeros(rows.size),
            resolved=np.ones(rows.size, dtype=bool),  # no correction attempted
        )
    else:
        res = rm.correct(x, halvings=halvings)
    cells = _JointCells(
        distance=res.distance,
        good=np.asarray(res.valid, dtype=bool),
        resolved=np.asarray(res.resolved, dtype=bool),
        novel=np.zeros(rows.size, dtype=bool),
        one_sided=np.zeros(rows.size, dtype=bool),
        quaternions=np.asarray(res.quaternions, dtype=np.float64),
        correction_deg=np.degrees(np.asarray(res.correction, dtype=np.float64)),
        halvings=np.asarray(res.halvings),
        node=getattr(res, "node", None),
    )
    xc = Q.make_continuous(x) if use_t else x
    if use_t and (not cells.good.all() or has_strong_step(xc, rule)):
        _apply_temporal(cells, rm, x, xc, rows, frame_time, halvings, rule)
    return cells


def _apply_temporal(
    cells: _JointCells,
    rm: object,
    x: np.ndarray,
    xc: np.ndarray,
    rows: np.ndarray,
    frame_time: float,
    halvings: int,
    rule: TemporalRule,
) -> None:
    """Apply the temporal rule to one joint's cells in place (``x`` aligned, in frame order;
    ``xc = make_continuous(x)``): the corrected excursions get their offsets and the map's
    correction, the failing frames outside them become novel; the frames of a corrected excursion
    with a jump on one side only are marked one-sided."""
    group, left, right, back, undone = excursions(x, rows, frame_time, rule=rule, continuous=xc)
    pick = corrected_excursions(group, back, ~cells.good, rule)
    if pick.size:
        # Each excursion's offsets come from its own ends, so dropping some keeps the others'.
        idx, y = excursion_offsets(x, xc, group, pick, left, right)
    if pick.size and not back[pick].all():
        # An excursion picked by the region test is a glitch when its jump back undoes its jump
        # out (the motion under one offset), or when removing its jumps explains it: most of its
        # frames then pass the test. Otherwise it is motion the model has not seen, entered and
        # left through discontinuities (a seam between takes), and it stays novel.
        passing = np.bincount(group[idx], weights=rm.is_valid(y), minlength=back.size)
        size = np.bincount(group[idx], minlength=back.size)
        explained = back | undone | (passing >= rule.excursion_failing_share * np.maximum(size, 1))
        pick = pick[explained[pick]]
        keep = explained[group[idx]]
        idx, y = idx[keep], y[keep]
    in_exc = np.isin(group, pick)
    cells.one_sided = np.isin(group, pick[left[pick] != right[pick]])
    more, y_more = _region_bounded_excursions(xc, rows, cells.good, in_exc, rm, rule)
    if more.size:
        in_exc[more] = cells.one_sided[more] = True
        idx = np.concatenate([idx, more]) if pick.size else more
        y = np.concatenate([y, y_more]) if pick.size else y_more
    cells.novel = ~cells.good & ~in_exc
    cells.good = cells.good & ~in_exc
    if not in_exc.any():
        return
    res = rm.correct(y, halvings=halvings)
    fixed = np.asarray(res.quaternions, dtype=np.float64)
    cells.quaternions = cells.quaternions.copy()
    cells.quaternions[idx] = Q.align_hemisphere(fixed, x[idx])
    cells.resolved = cells.resolved.copy()
    cells.resolved[idx] = np.asarray(res.resolved, dtype=bool)
    cells.halvings = np.asarray(cells.halvings).copy()
    cells.halvings[idx] = cells.halvings[idx] + np.asarray(res.halvings)  # all steps spent
    cells.correction_deg = cells.correction_deg.copy()
    cells.correction_deg[idx] = np.degrees(Q.angle(x[idx], cells.quaternions[idx]))


def _region_bounded_excursions(
    xc: np.ndarray,
    rows: np.ndarray,
    good: np.ndarray,
    in_exc: np.ndarray,
    rm: object,
    rule: TemporalRule,
) -> tuple[np.ndarray, np.ndarray]:
    """Glitches among the failing frames outside every excursion that leave the region through
    a strong jump and return hidden in the motion: their frames, and their rotations with the
    jump's offset removed.

    A glitch that ends while the joint moves fast shows no jump back: the offset's return is one
    more fast step. The strong jump is the evidence on one side. On the other, the return is
    the step that the offset's removal shortens, to within the allowed step, the frames up to it
    passing the region test with the offset removed (real motion that left the region smoothly
    joins worse without its offset at every step). Of a run of failing frames beside the jump,
    the frames up to the step shortened most; at most ``max_share`` of the joint's frames."""
    n = xc.shape[0]
    failing = ~good & ~in_exc
    empty = np.zeros(0, dtype=np.intp), np.zeros((0, 4))
    if n < 2 or not failing.any():
        return empty
    step, typical, tau, jump = track_steps(xc, rows, rule)
    # One side's evidence is a strong jump, as for runs that jump back: a joint leaving rest for
    # fast motion steps by more than its allowed step (a finger: 8° after steps of 1°).
    strong = jump & (step > np.maximum(rule.strong_min_deg, rule.strong_factor * typical))
    anchor_ok = good & ~in_exc  # across the jump: passes as it is and is not being corrected
    joined = np.concatenate([np.diff(rows) == 1, [False]])  # frame i and i + 1 adjacent
    edges = np.flatnonzero(np.diff(np.concatenate([[0], failing.astype(np.int8), [0]])))
    idx, ys = [], []
    for a, b in zip(edges[::2].tolist(), (edges[1::2] - 1).tolist(), strict=True):
        if b - a + 1 > rule.max_share * n or not joined[a:b].all():
            continue
        best: tuple[float, int, int, np.ndarray] | None = None
        # side 1: the jump before the run, the return at its far end; side -1: mirrored.
        for side in (1, -1):
            s, anchor, near = (a - 1, a - 1, a) if side > 0 else (b, b + 1, b)
            if not (0 <= s < n - 1 and strong[s] and anchor_ok[anchor]):
                continue
            y = Q.multiply(xc[a : b + 1], Q.multiply(Q.inverse(xc[near]), xc[anchor]))
            ok = np.asarray(rm.is_valid(y), dtype=bool)
            # From the jump outward: run frames in that order, and the frame beyond each.
            at = np.arange(a, b + 1) if side > 0 else np.arange(b, a - 1, -1)
            through = np.logical_and.accumulate(ok[at - a])
            beyond = at + side
            inside = (beyond >= 0) & (beyond < n)
            bt = np.clip(beyond, 0, n - 1)
            has = inside & joined[np.minimum(at, bt)]
            as_is = np.degrees(Q.angle(xc[at], xc[bt]))
            now = np.degrees(Q.angle(y[at - a], xc[bt]))
            step_tau = tau[np.minimum(at, bt).clip(0, n - 2)]
            gain = np.where(has & through & (now < as_is) & (now <= step_tau), as_is - now, -np.inf)
            # To the take's edge with every frame passing: one-sided as well.
            if through.all() and not inside[-1]:
                gain[-1] = max(gain[-1], 0.0)
            e = int(np.argmax(gain))
            if np.isfinite(gain[e]) and (best is None or gain[e] > best[0]):
                lo, hi = sorted((int(at[0]), int(at[e])))
                best = (float(gain[e]), lo, hi, y[lo - a : hi - a + 1])
        if best is not None:
            idx.append(np.arange(best[1], best[2] + 1))
            ys.append(best[3])
    if not idx:
        return empty
    return np.concatenate(idx), np.concatenate(ys)


def node_coverage(
    motion: Motion,
    models: ModelSet,
    *,
    joints: Sequence[str] | None = None,
    aliases: Mapping[str, str] | None = None,
) -> dict[str, float]:
    """Fraction of each joint's map nodes that win some valid frame of ``motion``.

    Returns
    -------
    dict of str to float in [0, 1]
        Model joint → coverage; NaN for a joint without valid frames.
    """
    out: dict[str, float] = {}
    names = models.check(motion, joints, aliases=aliases)
    for name, j in zip(names, models.joint_indices(motion, names, aliases=aliases), strict=True):
        jm = models[name]
        q = motion.quaternions[:, j]
        ok = motion.valid[:, j] & np.isfinite(q).all(axis=1)
        out[name] = float(jm.map.node_coverage(jm.align(q[ok]))) if ok.any() else math.nan
    return out
