"""The cleanup stage: test every (frame, joint) cell against its joint's map and correct the invalid ones.

:func:`clean` returns a new :class:`~mocap_clean.Motion` in which only the corrected cells changed
(through :meth:`Motion.replace_rotations`, so writers rewrite only those cells) and a long table with
one row per frame × modelled joint (columns :data:`mocap_clean.reports.FRAMES_COLUMNS`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
import pyarrow as pa

from rigidmap import quaternion as Q
from rigidmap.correction import CorrectionResult

from .models import ModelSet
from .motion import Motion

__all__ = ["TEMPORAL_RULE", "clean", "excursions", "node_coverage"]

#: Temporal evidence (issue 5): a step of a joint's sign-continuous track is a **jump** when its
#: rotation angle exceeds ``max(JUMP_MIN_DEG, JUMP_FACTOR × the median of the STEP_NEIGHBOURS
#: steps on each side of it)`` (per frame; steps across a gap are breaks, not jumps). With 3
#: neighbours a side, two glitches a frame apart (a flip, one clean frame, a flip: three large
#: steps among the six neighbours of each) hid each other's jumps; 4 a side (three among eight)
#: does not. Measured on ``benchmarks/eval_accuracy.py --real``, corruption seeds 0–9, 3 → 4: min
#: recall GAMES-105 0.961 → 1.000, Theia 0.930 → 1.000, CMU 0.967 both (a run next to the T-pose
#: of frame 0), clean cells flagged 0.00 % both. A first pass of tentative jumps (against the
#: slower side) left out of a second pass's medians did as well on the pairs but turned the speed
#: changes of an upsampled take (games105_run_forward, 20 Hz data at 60 Hz) into jumps: 3.86 % of
#: its cells flagged, against 0.00 % with 4 neighbours.
JUMP_MIN_DEG = 5.0
JUMP_FACTOR = 4.0
STEP_NEIGHBOURS = 4
#: A segment between jumps/gaps/take edges is an **excursion** when it lasts at most this long
#: (seconds) and is bounded by jumps on both sides with the frames on either side joining without it
#: (a glitch jumps out of the motion and back: ``angle(x_before, x_after) ≤`` the segment's own path
#: + the two allowed steps), or
#: by one jump and a gap/take edge when the segment across the jump is longer (the motion is the
#: longer part).
MAX_EXCURSION_S = 1.0
#: At most this many consecutive segments form one two-sided excursion (real motion inside a long
#: glitch can hold a spurious jump of its own). Two-sided candidates are taken before one-sided
#: ones, shortest first, without overlaps, and each jump bounds at most one excursion: a candidate
#: one of whose jumps already bounds a taken excursion is not one (its bridge is measured against
#: a glitch). Measured (``--real``, corruption seeds 0–9): shortest first regardless of sides,
#: without the jump rule, flagged 0.64 % / 0.42 % of CMU 12_01's clean cells on seeds 1 / 3 (the
#: stretches between the T-pose of frame 0 and an injected run); the jump rule without taking
#: two-sided candidates first missed runs next to a take's edge (min recall CMU 0.933, GAMES-105
#: 0.947, Theia 0.895: a short edge piece took their jump); both together: max 0.00 % on every
#: pair, recall unchanged. Earlier measurements on the same pairs (CMU 12_01): excursions as
#: "short segment shorter than its jump neighbours" missed 14 % of the corrupted cells; any
#: two-jump short segment, without the bridge test and the failing share, flagged 3.7 % of the
#: clean cells.
MAX_MERGE = 3
#: An excursion is corrected when at least this share of its frames fail the region test (a glitch
#: leaves the learned region; a stretch of real motion split off by spurious jumps mostly does not).
EXCURSION_FAILING_SHARE = 0.5
#: ... or, whatever the region test says, when it **jumps back**: it is two-sided, both its jumps
#: exceed ``max(STRONG_MIN_DEG, STRONG_FACTOR × their typical step)``, and the jump back undoes
#: the jump out — the local-frame offsets to the neighbours at both ends (``x_first⁻¹·x_before``,
#: ``x_last⁻¹·x_after``) differ by at most the two allowed steps and by at most BACK_SHARE of the
#: smaller jump (for a constant offset of the motion they differ by at most its two original
#: steps). Small glitches (20–40°) stay inside the learned region; this is the evidence left.
#: Measured (``--real``, corruption seeds 0–9, the default map trained on seed 0, one constant
#: changed at a time; min recall and max % of clean cells flagged over the seeds):
#: STRONG_FACTOR 6 flagged 0.84 % of the uncorrupted Theia training half, 8–10 nothing, 14 lost
#: recall (min GAMES-105 0.947, Theia 0.965) — injected in-region excursions jump 12–440 × their
#: typical step, the clean two-sided excursions with agreeing offsets at most 7 ×; STRONG_MIN_DEG
#: 5 flagged 0.99 % of Theia's clean cells (5° jumps of the toes), 10–18 nothing (the injected
#: jumps are ≥ 19.8°). The floor is in degrees per frame, not scaled by the frame rate: a
#: glitch's jump does not shrink with the rate while clean steps do, and the factor, against the
#: joint's own steps, carries the rate (60 Hz GAMES-105, 85 Hz Theia, 120 Hz CMU, one setting).
#: BACK_SHARE 0.25 missed an injected Theia excursion (offsets 28 % of its jump apart); without
#: the share test, 0.96 % of Theia's clean cells were flagged on one seed (a stretch between real
#: 25° and 48° jumps of the upper arm, offsets 93 % of the smaller jump apart). Without the rule
#: (the rest as here): min recall CMU 0.933, GAMES-105 0.895, Theia 0.947 (seed 0: GAMES-105
#: 0.947); with it: 0.967, 1.000, 1.000.
STRONG_MIN_DEG = 15.0
STRONG_FACTOR = 10.0
BACK_SHARE = 0.5
#: The rule and its constants, recorded in ``table.attrs["temporal"]``.
TEMPORAL_RULE: dict[str, object] = {
    "jump": "step > max(jump_min_deg, jump_factor * median of the step_neighbours steps on each "
    "side)",
    "jump_min_deg": JUMP_MIN_DEG,
    "jump_factor": JUMP_FACTOR,
    "step_neighbours": STEP_NEIGHBOURS,
    "excursion": "up to max_merge consecutive segments, <= max_excursion_s in all, between two "
    "jumps, whose outer frames join without them (angle(before, after) <= own path + the two "
    "allowed steps); or one segment between a jump and a gap/edge, shorter than the segment "
    "across the jump; two-sided first, shortest first, no overlaps, each jump bounding one "
    "excursion at most",
    "max_excursion_s": MAX_EXCURSION_S,
    "max_merge": MAX_MERGE,
    "excursion_failing_share": EXCURSION_FAILING_SHARE,
    "jumps_back": "two-sided, both jumps > max(strong_min_deg, strong_factor * their typical "
    "step), local-frame offsets to the neighbours at both ends within the two allowed steps "
    "and within back_share * the smaller jump of each other",
    "strong_min_deg": STRONG_MIN_DEG,
    "strong_factor": STRONG_FACTOR,
    "back_share": BACK_SHARE,
    "corrected": "an excursion with >= excursion_failing_share of its frames failing the region "
    "test, or one that jumps back (whatever the region test says)",
    "novel": "fails the region test outside any corrected excursion (smooth): reported, not "
    "corrected",
    "correction": "excursion: local-frame offset to the neighbours at its jumps, slerp-blended "
    "across the run, then the map's correction for what still fails the test",
}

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
    "correction_deg": "float64",
    "halvings": "int32",
}


def _label(motion: Motion, file: str | None) -> str:
    return file if file is not None else motion.name


def _nanmedian_rows(a: np.ndarray) -> np.ndarray:
    """Median of each row ignoring NaN (NaN for an all-NaN row); rows are short, so sort them.

    ``np.nanmedian`` costs ~0.4 ms per call on these windows, half of :func:`excursions`.
    """
    srt = np.sort(a, axis=1)  # NaN last
    count = np.count_nonzero(~np.isnan(a), axis=1)
    lo = np.take_along_axis(srt, np.maximum(count - 1, 0)[:, None] // 2, axis=1)[:, 0]
    hi = np.take_along_axis(srt, (count // 2)[:, None], axis=1)[:, 0]
    return np.where(count > 0, 0.5 * (lo + hi), np.nan)


def _windows(per: np.ndarray, h: int) -> np.ndarray:
    """The ``h`` values before and the ``h`` after each value (itself excluded), NaN-padded.

    Returns shape (m, 2h): columns ``0..h-1`` before (far to near), ``h..2h-1`` after (near to far).
    """
    m = per.size
    pad = np.concatenate([np.full(h, np.nan), per, np.full(h, np.nan)])
    return np.stack([pad[h + o : h + o + m] for o in range(-h, h + 1) if o != 0], axis=1)


def excursions(
    x: np.ndarray, rows: np.ndarray, frame_time: float, *, continuous: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Split one joint's track at its discontinuities and find the excursions (see TEMPORAL_RULE).

    Parameters
    ----------
    x : ndarray, shape (n, 4)
        The joint's present frames, in frame order (any signs; made sign-continuous here).
    rows : ndarray of int, shape (n,)
        Their frame indices (increasing; a difference > 1 is a gap).
    frame_time : float
        Seconds per frame.
    continuous : ndarray, shape (n, 4), optional
        ``make_continuous(x)`` when the caller already has it.

    Returns
    -------
    group : ndarray of int, shape (n,)
        Excursion id of each frame, −1 outside excursions. An excursion is one segment or a few
        consecutive ones (real motion inside a glitch may itself hold a spurious jump).
    left, right : ndarray of bool, shape (n_excursions,)
        Whether the excursion starts / ends at a jump (else at a gap or the take's edge).
    back : ndarray of bool, shape (n_excursions,)
        Whether it **jumps back** (:data:`BACK_SHARE`): two-sided, both jumps strong, and the jump
        back undoes the jump out — a glitch on temporal evidence alone.
    """
    n = x.shape[0]
    group = np.full(n, -1, dtype=np.int64)
    none = np.zeros(0, dtype=bool)
    if n < 2:
        return group, none, none, none
    xc = Q.make_continuous(x) if continuous is None else continuous
    step = np.degrees(Q.angle(xc[:-1], xc[1:]))
    frames = np.diff(rows)
    per = step / frames
    m = per.size
    # Typical step around each step: the median of its STEP_NEIGHBOURS neighbours on each side
    # (itself excluded), so a step is a jump only against the motion's own local speed.
    typical = np.nan_to_num(_nanmedian_rows(_windows(per, STEP_NEIGHBOURS)))
    tau = np.maximum(JUMP_MIN_DEG, JUMP_FACTOR * typical)
    strong = step > np.maximum(STRONG_MIN_DEG, STRONG_FACTOR * typical)
    jump = (frames == 1) & (step > tau)
    cut = jump | (frames > 1)
    starts = np.flatnonzero(np.concatenate([[True], cut]))
    ends = np.concatenate([starts[1:] - 1, [n - 1]])
    n_seg = starts.size
    left_jump = np.concatenate([[False], jump])[starts]
    right_jump = np.concatenate([jump, [False]])[ends]
    length = rows[ends] - rows[starts] + 1
    path = np.concatenate([[0.0], np.cumsum(step)])
    max_frames = MAX_EXCURSION_S / float(frame_time)
    # Two-sided: segments i..k (k - i < MAX_MERGE, joined by jumps) jumping out at i and back at k,
    # the frames on either side joining without them: angle(x_before, x_after) is at most the
    # run's own path plus the two allowed steps (a clean stretch between two glitches fails this).
    seg = np.arange(n_seg)
    cand_i, cand_k, cand_back = [], [], []
    joined = left_jump.copy()  # segments i..k all joined by jumps so far
    for d in range(MAX_MERGE):
        k = seg + d
        inside = k < n_seg
        k = np.minimum(k, n_seg - 1)
        if d > 0:
            joined &= inside & left_jump[k]
        total = rows[ends[k]] - rows[starts] + 1
        before, after = np.maximum(starts - 1, 0), np.minimum(ends[k] + 1, n - 1)
        s_in, s_out = before, np.minimum(ends[k], m - 1)  # the steps of the two jumps
        bridge = np.degrees(Q.angle(xc[before], xc[after]))
        allowed = path[ends[k]] - path[starts] + tau[s_in] + tau[s_out]
        ok = inside & joined & right_jump[k] & (total <= max_frames) & (bridge <= allowed)
        # Jumps back: strong jumps, and the offsets to the neighbours at both ends agree.
        o_l = Q.multiply(Q.inverse(xc[starts]), xc[before])
        o_r = Q.multiply(Q.inverse(xc[ends[k]]), xc[after])
        apart = np.degrees(Q.angle(o_l, o_r))
        back = (
            strong[s_in]
            & strong[s_out]
            & (apart <= tau[s_in] + tau[s_out])
            & (apart <= BACK_SHARE * np.minimum(step[s_in], step[s_out]))
        )
        cand_i.append(seg[ok])
        cand_k.append(k[ok])
        cand_back.append(back[ok])
    # One-sided (a gap or the take's edge on the other side): one segment, shorter than the
    # segment across its jump.
    longer_left = np.concatenate([[True], length[:-1] > length[1:]])
    longer_right = np.concatenate([length[1:] > length[:-1], [True]])
    one = (length <= max_frames) & (
        (left_jump & ~right_jump & longer_left) | (right_jump & ~left_jump & longer_right)
    )
    cand_i.append(seg[one])
    cand_k.append(seg[one])
    cand_back.append(np.zeros(int(one.sum()), dtype=bool))
    ci, ck, cb = np.concatenate(cand_i), np.concatenate(cand_k), np.concatenate(cand_back)
    # Two-sided candidates first (the stronger evidence), shortest first: the glitch itself, not a
    # stretch of motion around it; no overlaps, and each jump bounds one excursion at most (the
    # clean frame between two flips, or a stretch between two glitches, is not one itself).
    one_sided = np.arange(ci.size) >= ci.size - int(one.sum())
    order = np.lexsort((rows[ends[ck]] - rows[starts[ci]], one_sided))
    taken = np.zeros(n_seg, dtype=bool)
    lefts, rights, backs = [], [], []
    for i, k, b in zip(ci[order].tolist(), ck[order].tolist(), cb[order].tolist(), strict=True):
        if taken[i : k + 1].any():  # a few candidates per take: no per-frame loop
            continue
        if (left_jump[i] and taken[i - 1]) or (right_jump[k] and taken[min(k + 1, n_seg - 1)]):
            continue  # one of its jumps already bounds an excursion
        taken[i : k + 1] = True
        group[starts[i] : ends[k] + 1] = len(lefts)
        lefts.append(bool(left_jump[i]))
        rights.append(bool(right_jump[k]))
        backs.append(bool(b))
    return group, *(np.array(v, dtype=bool) for v in (lefts, rights, backs))


def _has_strong_step(xc: np.ndarray) -> bool:
    """Whether some step of the sign-continuous track ``xc`` exceeds STRONG_MIN_DEG (else nothing
    can jump back)."""
    return bool(np.any(Q.angle(xc[:-1], xc[1:]) > math.radians(STRONG_MIN_DEG)))


def _excursion_offsets(
    x: np.ndarray,
    xc: np.ndarray,
    group: np.ndarray,
    pick: np.ndarray,
    left: np.ndarray,
    right: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Track rotations of the frames of the excursions ``pick`` with the jumps removed.

    Each anchored side's offset (local frame, ``x_first⁻¹·x_before``, ``x_last⁻¹·x_after``) maps the
    excursion's end frame onto its neighbour across the jump; offsets are slerp-blended across the
    run (one side only: constant), so the corrected run joins both neighbours without a step.

    ``xc`` is ``make_continuous(x)``.

    Returns
    -------
    idx : ndarray of int, shape (m,)
        Positions (into ``x``) of the excursions' frames.
    y : ndarray, shape (m, 4)
        Their rotations with the offsets applied, in the hemisphere of ``x[idx]``.
    """
    n = x.shape[0]
    idx = np.flatnonzero(np.isin(group, pick))
    g = group[idx]
    first = np.flatnonzero(np.concatenate([[True], g[1:] != g[:-1]]))
    starts = idx[first]
    ends = np.concatenate([idx[first[1:] - 1], [idx[-1]]])
    lj, rj = left[g[first]], right[g[first]]
    o_l = Q.multiply(Q.inverse(xc[starts]), xc[np.maximum(starts - 1, 0)])
    o_r = Q.multiply(Q.inverse(xc[ends]), xc[np.minimum(ends + 1, n - 1)])
    o_l = np.where(lj[:, None], o_l, o_r)  # one anchor only: constant offset
    o_r = np.where(rj[:, None], o_r, o_l)
    counts = ends - starts + 1
    member = np.repeat(np.arange(starts.size), counts)
    span = np.maximum(counts - 1, 1)[member]
    u = np.where(counts[member] > 1, (idx - starts[member]) / span, 0.5)
    off = Q.slerp(o_l[member], o_r[member], u)
    return idx, Q.align_hemisphere(Q.multiply(xc[idx], off), x[idx])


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
    correct_novel: bool = False,
) -> tuple[Motion, pd.DataFrame]:
    """Test every frame of every modelled joint and correct the invalid ones.

    Per joint (vectorised over frames): the valid (non-gap) frames are flipped into the joint's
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
        Also compute each map's node coverage on this take (stored in ``table.attrs["node_coverage"]``
        as ``{(file, joint): fraction}``, read by :func:`mocap_clean.reports.summarize`). Taken from the
        usage winners ``correct`` reports (``CorrectionResult.node``); a map that does not report them
        costs a second nearest-weight query per joint.
    aliases : mapping of str to str, optional
        Motion joint name → model joint name (see :meth:`ModelSet.check`); the table uses model
        names.
    temporal : bool, optional
        Use temporal evidence (:data:`TEMPORAL_RULE`, :func:`excursions`). Default: for the joints
        whose map is in the default mode (``RigidMap(method="default")``), not for paper-mode
        maps (the paper's cleanup, unchanged). Real
        glitches are discontinuities, real novel motion is smooth. Per joint, the sign-continuous
        track is split at **jumps** (a step larger than ``max(5°, 4 × the median of the 4 steps
        on each side of it)``) and gaps; a segment of at most 1 s between two jumps whose outer
        frames join without it (the angle between the frames before and after is at most the
        segment's own path plus the two allowed steps), or between a jump and a gap/take edge
        when the segment across the jump is longer, is an **excursion** (a one-frame flip, a run
        that jumps out and back). An excursion is corrected as a whole when at least half its frames fail the
        region test, or, whatever the region test says, when it **jumps back**: both jumps
        exceed ``max(15°, 10 × the joint's typical step there)`` and the offsets to the
        neighbours at its two ends agree (the run is the motion under one constant offset — a
        small glitch that stays inside the learned region). Its frames get the local-frame offset
        that maps its ends onto the neighbours across its jumps (slerp-blended across the run, so
        the run joins both neighbours smoothly), then the map corrects whatever still fails the
        test; its cells are ``valid`` False, ``corrected`` True. A cell that fails the region
        test outside the corrected excursions is smooth novel motion: ``novel`` True, ``valid``
        False, and not corrected unless ``correct_novel`` (with default-mode maps their
        correction is then not even computed, so ``unresolved`` is False for them; otherwise it
        reports whether the map's correction of the cell would fail). The rule and its constants
        are in ``table.attrs["temporal"]`` (:data:`TEMPORAL_RULE`).
        False: the map's test and correction alone (every failing cell is corrected; ``novel``
        all False).
    correct_novel : bool
        Also correct novel cells with the map's correction (default False).

    Returns
    -------
    cleaned : Motion
        A new Motion; ``cleaned.changed`` marks the corrected cells.
    table : pandas.DataFrame
        One row per frame × joint, frame-major (all joints of frame 0, then frame 1, ...), with columns
        ``file, frame, joint, gap, distance, threshold, valid, novel, corrected, unresolved,
        correction_deg, halvings``. ``distance``, ``threshold`` and ``correction_deg`` are in degrees;
        ``distance`` is the map's (region) distance of the input.
        ``correction_deg`` is the angle between the written rotation and the original: 0 for valid
        and for unresolved and uncorrected novel cells (nothing written), NaN for gaps. ``halvings`` is the
        number the correction used (also for unresolved cells), 0 for valid cells and gaps; for an
        excursion cell, the steps of the map's correction of the input plus those of the final
        correction after the temporal offset (all the steps spent on the cell).

    Raises
    ------
    SkeletonMismatchError
        If the skeletons differ; :class:`MocapError` for an unknown joint.
    """
    names = models.check(motion, joints, aliases=aliases)
    columns = models.joint_indices(motion, names, aliases=aliases)
    label = _label(motion, file)
    n_f, n_j = motion.n_frames, len(names)

    gap = np.ones((n_j, n_f), dtype=bool)
    distance = np.full((n_j, n_f), np.nan)
    threshold = np.empty((n_j, n_f))
    valid = np.zeros((n_j, n_f), dtype=bool)
    corrected = np.zeros((n_j, n_f), dtype=bool)
    unresolved = np.zeros((n_j, n_f), dtype=bool)
    novel = np.zeros((n_j, n_f), dtype=bool)
    correction = np.full((n_j, n_f), np.nan)
    used = np.zeros((n_j, n_f), dtype=np.int32)
    cov: dict[tuple[str, str], float] = {}

    cell_frames: list[np.ndarray] = []
    cell_joints: list[np.ndarray] = []
    cell_quats: list[np.ndarray] = []
    for k, (name, j) in enumerate(zip(names, columns, strict=True)):
        jm = models[name]
        q = motion.quaternions[:, j]
        ok = motion.valid[:, j] & np.isfinite(q).all(axis=1)
        threshold[k] = math.degrees(float(jm.map.threshold_))
        rows = np.flatnonzero(ok)
        if rows.size == 0:
            continue
        x = jm.align(q if rows.size == n_f else q[rows])
        use_t = getattr(jm.map, "method", "paper") == "default" if temporal is None else temporal
        boundary = getattr(jm.map, "boundary_", None)
        if use_t and boundary is not None and not correct_novel:
            # Only excursions get corrected: test every frame, correct none yet (novel cells,
            # most of the failing ones on real data, are never corrected, so never paid for).
            good0, dist0 = boundary.test(x)
            res = CorrectionResult(
                quaternions=np.asarray(x, dtype=np.float64),
                valid=good0,
                distance=dist0,
                halvings=np.zeros(rows.size, dtype=np.int64),
                correction_deg=np.zeros(rows.size),
                resolved=np.ones(rows.size, dtype=bool),  # no correction attempted
            )
        else:
            res = jm.map.correct(x, halvings=halvings)
        good = np.asarray(res.valid, dtype=bool)
        resolved = np.asarray(res.resolved, dtype=bool)
        halv = np.asarray(res.halvings)
        out_q = np.asarray(res.quaternions, dtype=np.float64)
        corr_deg = np.asarray(res.correction_deg, dtype=np.float64)
        is_novel = np.zeros(rows.size, dtype=bool)
        xc = Q.make_continuous(x) if use_t else x
        if use_t and (not good.all() or _has_strong_step(xc)):  # else no excursion can be picked
            good, resolved, is_novel, out_q, corr_deg, halv = _temporal(
                x, xc, rows, float(motion.frame_time), jm.map, halvings, good, resolved, out_q,
                corr_deg, halv, correct_novel,
            )  # fmt: skip
        fix = ~good & resolved & ~(is_novel & (not correct_novel))
        at = slice(None) if rows.size == n_f else rows  # a slice writes faster than a scatter
        gap[k, at] = False
        distance[k, at] = np.degrees(np.asarray(res.distance, dtype=np.float64))
        valid[k, at] = good
        corrected[k, at] = fix
        unresolved[k, at] = ~good & ~resolved  # a correction was attempted and fails the test
        novel[k, at] = is_novel
        correction[k, at] = np.where(fix, corr_deg, 0.0)
        used[k, at] = np.where(good, 0, halv).astype(np.int32)
        if fix.any():
            cell_frames.append(rows[fix])
            cell_joints.append(np.full(int(fix.sum()), j, dtype=np.int64))
            cell_quats.append(out_q[fix])
        if coverage:
            node = getattr(res, "node", None)
            if node is not None:  # the winners of the search behind `distance`: no second search
                n_nodes = int(np.asarray(jm.map.weights_).shape[0])
                used_nodes = np.count_nonzero(np.bincount(np.asarray(node), minlength=n_nodes))
                cov[(label, name)] = float(used_nodes / n_nodes)
            else:
                cov[(label, name)] = float(jm.map.node_coverage(x))

    if cell_frames:
        cleaned = motion.replace_rotations(
            np.concatenate(cell_frames), np.concatenate(cell_joints), np.concatenate(cell_quats)
        )
    else:
        cleaned = motion.replace_rotations(
            np.empty(0, np.int64), np.empty(0, np.int64), np.empty((0, 4))
        )

    def flat(a: np.ndarray) -> np.ndarray:
        return a.T.reshape(-1)  # (J, F) -> frame-major rows

    def strings(values: list[str], codes: np.ndarray) -> pd.Series:
        # pyarrow ``take`` builds a long string column ~10x faster than a numpy/object route.
        return pd.Series(pd.array(pa.array(values).take(pa.array(codes)), dtype="str"))

    table = pd.DataFrame(
        {
            "file": strings([label], np.zeros(n_f * n_j, dtype=np.int32)),
            "frame": np.repeat(np.arange(n_f, dtype=np.int64), n_j),
            "joint": strings(list(names), np.tile(np.arange(n_j, dtype=np.int32), n_f)),
            "gap": flat(gap),
            "distance": flat(distance),
            "threshold": flat(threshold),
            "valid": flat(valid),
            "novel": flat(novel),
            "corrected": flat(corrected),
            "unresolved": flat(unresolved),
            "correction_deg": flat(correction),
            "halvings": flat(used),
        },
        # Every column is a fresh array: no copy, no consolidation into 2-D blocks (on a
        # 100,000-frame take that copy took 0.05-0.4 s, a quarter of clean()).
        copy=False,
    )
    table.attrs["node_coverage"] = cov
    table.attrs["temporal"] = dict(
        TEMPORAL_RULE,
        enabled="default-mode maps" if temporal is None else bool(temporal),
        correct_novel=correct_novel,
    )
    return cleaned, table


def _temporal(
    x: np.ndarray,
    xc: np.ndarray,
    rows: np.ndarray,
    frame_time: float,
    rm: object,
    halvings: int,
    good: np.ndarray,
    resolved: np.ndarray,
    out_q: np.ndarray,
    corr_deg: np.ndarray,
    halv: np.ndarray,
    correct_novel: bool,
) -> tuple[np.ndarray, ...]:
    """Apply the temporal rule of :func:`clean` to one joint (``x`` aligned, in frame order;
    ``xc = make_continuous(x)``)."""
    group, left, right, back = excursions(x, rows, frame_time, continuous=xc)
    inside = group >= 0
    n_fail = np.bincount(group[inside & ~good], minlength=left.size)
    size = np.bincount(group[inside], minlength=left.size)
    failing = (n_fail > 0) & (n_fail >= EXCURSION_FAILING_SHARE * size)
    pick = np.flatnonzero(failing | back)  # back: a glitch even inside the learned region
    in_exc = np.isin(group, pick)
    is_novel = ~good & ~in_exc
    good = good & ~in_exc
    out_q = out_q.copy()
    corr_deg = corr_deg.copy()
    halv = np.asarray(halv).copy()
    resolved = resolved.copy()
    if pick.size:
        idx, y = _excursion_offsets(x, xc, group, pick, left, right)
        res = rm.correct(y, halvings=halvings)
        fixed = np.asarray(res.quaternions, dtype=np.float64)
        out_q[idx] = Q.align_hemisphere(fixed, x[idx])
        resolved[idx] = np.asarray(res.resolved, dtype=bool)
        halv[idx] = halv[idx] + np.asarray(res.halvings)  # steps spent on the cell in all
        corr_deg[idx] = np.degrees(Q.angle(x[idx], out_q[idx]))
    return good, resolved, is_novel, out_q, corr_deg, halv


def node_coverage(
    motion: Motion,
    models: ModelSet,
    *,
    joints: Sequence[str] | None = None,
    file: str | None = None,
    aliases: Mapping[str, str] | None = None,
) -> dict[tuple[str, str], float]:
    """Fraction of each joint's map nodes that win some valid frame of ``motion``.

    Returns
    -------
    dict of (file, joint) to float in [0, 1]
        NaN for a joint without valid frames.
    """
    label = _label(motion, file)
    out: dict[tuple[str, str], float] = {}
    names = models.check(motion, joints, aliases=aliases)
    for name, j in zip(names, models.joint_indices(motion, names, aliases=aliases), strict=True):
        jm = models[name]
        q = motion.quaternions[:, j]
        ok = motion.valid[:, j] & np.isfinite(q).all(axis=1)
        out[(label, name)] = float(jm.map.node_coverage(jm.align(q[ok]))) if ok.any() else math.nan
    return out
