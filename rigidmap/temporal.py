"""The temporal rule on quaternion tracks: glitches are discontinuities, novel motion is smooth.

A joint's track is split at its jumps and gaps; the short pieces that jump out of the motion and
back (:func:`excursions`) are the glitches a region test alone misses or cannot tell from novel
motion. :class:`TemporalRule` holds the rule's values; every function here takes it as an argument.

Arrays in, arrays out: tracks are ``(n, 4)`` unit quaternions (scalar first) of one joint, in frame
order, with their frame indices (a difference above 1 is a gap).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from . import quaternion as Q

__all__ = [
    "Excursions",
    "TemporalRule",
    "corrected_excursions",
    "excursion_offsets",
    "excursions",
    "has_strong_step",
    "swap_stretches",
    "swapped_frames",
    "toggle_levels",
]


@dataclass(frozen=True)
class TemporalRule:
    """The temporal rule: which pieces of a joint's track are glitches, and how they are corrected.

    **Jumps.** The track (its present frames, made sign-continuous) is split at every step whose
    rotation angle exceeds ``max(jump_min_deg, jump_factor × the median of the step_neighbours
    steps on each side of it)`` (per frame), and at gaps (a step across a gap is a break, not a
    jump).

    **Excursions** have no length limit but the user's ``max_excursion_s`` (a glitch is a glitch
    at any length), except that one that jumps back on temporal evidence alone, or a one-sided
    one, is at most ``max_share`` of the joint's present frames (the motion is the majority).
    Two-sided: up to ``max_merge`` consecutive segments between two jumps that both exceed
    ``jump_factor`` × the run's own mean step (for runs longer than ``step_neighbours``), whose
    outer frames join without them (``angle(x_before, x_after) ≤`` the run's own path + the two allowed steps).
    One-sided: one segment between a jump and a gap or the take's edge, shorter than the segment
    across the jump (the motion is the longer part), the jump exceeding ``jump_factor`` × the
    segment's own mean step. Taken without overlaps, each jump bounding at
    most one excursion: first the runs that jump back (below), then the other two-sided ones, then
    one-sided ones, shortest first within each, held poses (below) first among the runs that
    jump back (a clean stretch beside a held pose may jump back by chance, and be shorter) but
    for a held pose between two one-frame runs that jump back (a still joint's clean frames
    between two pops).

    **Jumping back.** A run between two strong jumps (each above ``max(strong_min_deg,
    strong_factor × its typical step)``) with fewer than ``max_merge`` strong jumps inside (real
    motion inside a long glitch may jump strongly too), however many segments and frames it
    spans, jumps back when
    the local-frame offsets to the neighbours at its two ends (``x_first⁻¹·x_before``,
    ``x_last⁻¹·x_after``) differ by at most the two allowed steps and by at most ``back_share`` ×
    the smaller jump: the run is the motion under one constant offset (a glitch whether or not it
    leaves the learned region). A single segment between two strong jumps that does not move at
    all, on a joint that does, jumps back too: a pose held while the cameras lost the limb.
    A run with strong jumps inside it is an excursion whose jump back undoes its jump out, but
    does not jump back on temporal evidence alone: the region test must fail it (real motion
    whose jumps are solver noise may leave and return under offsets that agree by chance).

    **Hidden return.** A glitch that ends while the joint moves fast shows no jump back: the
    offset's return is one more fast step. The failing frames outside every excursion beside a
    strong jump (the frame across it passing) are corrected one-sided up to the step that removing
    the jump's offset shortens most, to within the allowed step, when every frame up to it passes
    the region test with the offset removed (``mocap_clean.cleanup``; at most ``max_share`` of
    the frames). Real motion that left the region smoothly joins worse without the offset.

    **Correction.** An excursion is corrected when it jumps back, whatever the region test says,
    or when at least ``excursion_failing_share`` of its frames fail the region test and either
    its jump back undoes its jump out (the offsets agree as for jumping back, one of the two
    jumps strong) or, with its jumps removed (below), at least that share pass it (what removing
    the jumps does not explain is motion the model has not seen). Its frames
    get the local-frame offset that maps its ends onto the neighbours across its jumps
    (slerp-blended across the run; constant with one jump), so the run joins both neighbours;
    then the map corrects what still fails. A cell that fails the region test outside the
    corrected excursions is **novel** (smooth motion the training did not show): reported, not
    corrected.

    Each default was chosen by measurement on real captures (docs/tuning.md, "Temporal rule").
    """

    #: Floor of a jump (degrees per frame): a step below it is never a jump.
    jump_min_deg: float = 5.0
    #: A jump exceeds this many times the typical (median neighbouring) step.
    jump_factor: float = 4.0
    #: Steps on each side whose median is the typical step (3 let two flips a frame apart hide).
    step_neighbours: int = 4
    #: Largest share of the joint's present frames in one excursion (the motion is the majority).
    max_share: float = 0.5
    #: Longest excursion (seconds), a user's cap; None: no cap beyond ``max_share``.
    max_excursion_s: float | None = None
    #: Most consecutive segments in one two-sided excursion (real motion inside a long glitch).
    max_merge: int = 3
    #: Share of an excursion's frames that must fail the region test for it to be corrected.
    excursion_failing_share: float = 0.5
    #: Floor of a strong jump (degrees per frame, not scaled by the rate: glitches do not shrink).
    strong_min_deg: float = 15.0
    #: A strong jump exceeds this many times the typical step (the factor carries the rate).
    strong_factor: float = 10.0
    #: The two end offsets of a run that jumps back differ by at most this share of its jumps.
    back_share: float = 0.5

    def __post_init__(self) -> None:
        for name in ("step_neighbours", "max_merge"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"Expected `{name}` to be an integer >= 1, got {value!r}.")
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if value is None and f.name == "max_excursion_s":
                continue
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"Expected `{f.name}` to be a finite number >= 0, got {value!r}.")

    def record(self) -> dict[str, object]:
        """The rule as manifests record it: its values (``dataclasses.asdict``) and, before each
        group of values, the part of the rule they set, in words."""
        record: dict[str, object] = {}
        for name, value in dataclasses.asdict(self).items():
            if name in _WORDS_BEFORE:
                key, words = _WORDS_BEFORE[name]
                record[key] = words
            record[name] = value
        record.update(_WORDS_AFTER)
        return record


_WORDS_BEFORE = {
    "jump_min_deg": (
        "jump",
        "step > max(jump_min_deg, jump_factor * median of the step_neighbours steps on each side)",
    ),
    "max_share": (
        "excursion",
        "any length (<= max_excursion_s if set; jumping back or one-sided: <= max_share of the "
        "joint's present frames): up to "
        "max_merge consecutive segments between two jumps whose outer frames join without them "
        "(angle(before, after) <= own path + the two allowed steps); or one segment between a "
        "jump and a gap/edge, shorter than the segment across the jump; runs that jump back "
        "first (held poses first among them, but for one between two one-frame runs that jump "
        "back), then two-sided, then one-sided, shortest first, no overlaps, each jump bounding "
        "one excursion at most",
    ),
    "strong_min_deg": (
        "jumps_back",
        "any run between two jumps > max(strong_min_deg, strong_factor * their typical step), "
        "with fewer than max_merge such jumps inside, whose local-frame offsets to the "
        "neighbours at both ends agree within the two allowed steps and within back_share * the "
        "smaller jump (with such jumps inside: undone, not jumping back); or one segment "
        "between two such jumps that does not move, on a joint that does (a held pose)",
    ),
}
_WORDS_AFTER = {
    "corrected": "an excursion that jumps back (whatever the region test says), or one with >= "
    "excursion_failing_share of its frames failing the region test whose jump back undoes its "
    "jump out (one of them strong) or with >= that share passing once its jumps are removed",
    "hidden_return": "failing frames outside the excursions beside a strong jump (across it a "
    "frame that passes): one-sided, up to the step that removing the jump's offset shortens "
    "most, to within the allowed step, every frame up to it passing with the offset removed (at "
    "most max_share of the frames)",
    "novel": "fails the region test outside any corrected excursion (smooth): reported, and "
    "corrected only when the user asks (clean(novel='correct'))",
    "correction": "excursion: local-frame offset to the neighbours at its jumps, slerp-blended "
    "across the run, then the map's correction for what still fails the test",
    "swap": "mirror joints (by name): a step toggles the labels where crossing over is an "
    "allowed step and shorter than going straight (weak), besides one track jumps and going "
    "straight is longer by more than an allowed step (jumping), besides crossing over is "
    "jump_factor times shorter (strong); stretches between two jumping toggles, or a jumping one "
    "and one of its max_merge nearest weak ones, are swapped back where both jump and one is "
    "strong, or the region test fails no more of their frames swapped back (one strong) or "
    "swapping back removes >= excursion_failing_share of their failures; of these the set without "
    "overlaps with the strongest toggles in all, then the most failures removed, then the fewest "
    "frames; then one-sided: a stretch to the take's edge from an unpaired strong toggle where the "
    "region test fails fewer of its frames swapped back, and beside an unpaired jumping toggle the "
    "frames that fail both regions as they are and pass swapped back",
}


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


def track_steps(
    continuous: np.ndarray, rows: np.ndarray, rule: TemporalRule = TemporalRule()
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Each step of a sign-continuous track: its angle (degrees), the typical step around it,
    the allowed step, and whether it jumps (adjacent frames, above the allowed step).

    Returns
    -------
    step, typical, tau : ndarray of float, shape (n - 1,)
    jump : ndarray of bool, shape (n - 1,)
    """
    step = np.degrees(Q.angle(continuous[:-1], continuous[1:]))
    frames = np.diff(rows)
    # Typical step around each step: the median of its neighbours on each side (itself
    # excluded), so a step is a jump only against the motion's own local speed.
    typical = np.nan_to_num(_nanmedian_rows(_windows(step / frames, rule.step_neighbours)))
    tau = np.maximum(rule.jump_min_deg, rule.jump_factor * typical)
    return step, typical, tau, (frames == 1) & (step > tau)


def excursions(
    x: np.ndarray,
    rows: np.ndarray,
    frame_time: float,
    *,
    rule: TemporalRule = TemporalRule(),
    continuous: np.ndarray | None = None,
) -> Excursions:
    """Split one joint's track at its discontinuities and find the excursions (:class:`TemporalRule`).

    Parameters
    ----------
    x : ndarray, shape (n, 4)
        The joint's present frames, in frame order (any signs; made sign-continuous here).
    rows : ndarray of int, shape (n,)
        Their frame indices (increasing; a difference > 1 is a gap).
    frame_time : float
        Seconds per frame.
    rule : TemporalRule
        The rule's values.
    continuous : ndarray, shape (n, 4), optional
        ``make_continuous(x)`` when the caller already has it.

    Returns
    -------
    Excursions
        ``(group, left, right, back, undone)``.
    """
    n = x.shape[0]
    group = np.full(n, -1, dtype=np.int64)
    none = np.zeros(0, dtype=bool)
    if n < 2:
        return Excursions(group, none, none, none, none)
    xc = Q.make_continuous(x) if continuous is None else continuous
    step, typical, tau, jump = track_steps(xc, rows, rule)
    frames = np.diff(rows)
    strong = step > np.maximum(rule.strong_min_deg, rule.strong_factor * typical)
    cut = jump | (frames > 1)
    starts = np.flatnonzero(np.concatenate([[True], cut]))
    ends = np.concatenate([starts[1:] - 1, [n - 1]])
    left_jump = np.concatenate([[False], jump])[starts]
    right_jump = np.concatenate([jump, [False]])[ends]
    length = rows[ends] - rows[starts] + 1
    path = np.concatenate([[0.0], np.cumsum(step)])
    # A run the region test fails may be any length (up to the user's cap); what temporal
    # evidence alone corrects, or a one-sided piece, is the minority of the joint's frames.
    max_frames = float(n)
    if rule.max_excursion_s is not None:
        max_frames = min(max_frames, rule.max_excursion_s / float(frame_time))
    minority = min(max_frames, rule.max_share * n)
    seg = np.arange(starts.size)
    track = _Track(xc, rows, starts, ends, left_jump, right_jump, path, step, tau)
    cand_i, cand_k, cand_back, cand_undone = _two_sided(track, strong, max_frames, minority, rule)
    # Runs that jump back (any length) and held poses: the strongest evidence, taken first.
    first_i, first_k, first_held, first_inside = _jumping_back(track, strong & jump, minority, rule)
    # One-sided (a gap or the take's edge on the other side): one segment, shorter than the
    # segment across its jump.
    longer_left = np.concatenate([[True], length[:-1] > length[1:]])
    longer_right = np.concatenate([length[1:] > length[:-1], [True]])
    one = (length <= minority) & (
        (left_jump & ~right_jump & longer_left) | (right_jump & ~left_jump & longer_right)
    )
    # Its one jump (the step before its first frame or after its last) stands out from it too.
    the_jump = np.where(
        left_jump, step[np.maximum(starts - 1, 0)], step[np.minimum(ends, step.size - 1)]
    )
    one &= _stand_out(the_jump, the_jump, path[ends] - path[starts], length, rule)
    n_two = sum(c.size for c in cand_i)
    ci = np.concatenate([first_i, *cand_i, seg[one]])
    ck = np.concatenate([first_k, *cand_k, seg[one]])
    # A run with strong jumps inside it jumps back only with the region's word too: real motion
    # whose jumps are solver noise may leave and return under offsets that agree by chance.
    cb = np.concatenate([~first_inside, *cand_back, np.zeros(int(one.sum()), dtype=bool)])
    cu = np.concatenate(
        [np.ones(first_i.size, dtype=bool), *cand_undone, np.zeros(int(one.sum()), dtype=bool)]
    )
    # Evidence ranks: jumping back, then two-sided runs whose jump back undoes the jump out, then
    # the other two-sided ones, then one-sided (a stretch between two glitches is not taken
    # before the glitches themselves).
    rank = np.repeat([0, 2, 3], [first_i.size, n_two, int(one.sum())])
    rank[first_i.size : first_i.size + n_two] -= cu[first_i.size : first_i.size + n_two]
    # A run with strong jumps inside undoes its jump out, no more (the region must fail it).
    rank[: first_i.size][first_inside] = 1
    held = np.concatenate([first_held, np.zeros(ci.size - first_i.size, dtype=bool)])
    return _take(ci, ck, cb, cu, rank, held, rows, starts, ends, left_jump, right_jump)


class Excursions(NamedTuple):
    """The excursions of one joint's track (:func:`excursions`)."""

    #: (n,) excursion id of each frame, −1 outside excursions. An excursion is one segment or a
    #: few consecutive ones (real motion inside a glitch may itself hold a spurious jump).
    group: np.ndarray
    #: (n_excursions,) whether it starts at a jump (else at a gap or the take's edge).
    left: np.ndarray
    #: (n_excursions,) whether it ends at a jump.
    right: np.ndarray
    #: (n_excursions,) whether it **jumps back**: two-sided, both jumps strong, and the jump back
    #: undoes the jump out — a glitch on temporal evidence alone.
    back: np.ndarray
    #: (n_excursions,) whether the jump back undoes the jump out (the run is the motion under one
    #: offset) and one of the two is strong: with the region test failing, a glitch even where
    #: the motion beneath it is itself outside the learned region.
    undone: np.ndarray


class _Track(NamedTuple):
    """One joint's track split at its jumps and gaps, as the candidate rules read it."""

    xc: np.ndarray  # (n, 4) sign-continuous rotations
    rows: np.ndarray  # (n,) frame indices
    starts: np.ndarray  # (n_seg,) first position of each segment
    ends: np.ndarray  # (n_seg,) last position of each segment
    left_jump: np.ndarray  # (n_seg,) the segment starts at a jump (else a gap or the edge)
    right_jump: np.ndarray  # (n_seg,) it ends at a jump
    path: np.ndarray  # (n,) cumulative step (degrees) up to each position
    step: np.ndarray  # (n - 1,) step angles (degrees)
    tau: np.ndarray  # (n - 1,) the allowed step (degrees) at each step


def _two_sided(
    track: _Track, strong: np.ndarray, max_frames: float, minority: float, rule: TemporalRule
) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """The two-sided candidates, by number of merged segments: first and last segment of each,
    whether it jumps back and whether its jump back undoes its jump out (lists of arrays, one
    entry per merge count)."""
    xc, rows, starts, ends, left_jump, right_jump, path, step, tau = track
    n, m, n_seg = xc.shape[0], step.size, starts.size
    # Two-sided: segments i..k (k - i < max_merge, joined by jumps) jumping out at i and back at k,
    # the frames on either side joining without them: angle(x_before, x_after) is at most the
    # run's own path plus the two allowed steps (a clean stretch between two glitches fails this).
    seg = np.arange(n_seg)
    cand_i, cand_k, cand_back, cand_undone = [], [], [], []
    joined = left_jump.copy()  # segments i..k all joined by jumps so far
    for d in range(rule.max_merge):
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
        ok &= _stand_out(step[s_in], step[s_out], path[ends[k]] - path[starts], total, rule)
        # Jumps back: strong jumps, and the offsets to the neighbours at both ends agree.
        o_l = Q.multiply(Q.inverse(xc[starts]), xc[before])
        o_r = Q.multiply(Q.inverse(xc[ends[k]]), xc[after])
        apart = np.degrees(Q.angle(o_l, o_r))
        undone = (
            (apart <= tau[s_in] + tau[s_out])
            & (apart <= rule.back_share * np.minimum(step[s_in], step[s_out]))
            & (strong[s_in] | strong[s_out])
        )
        back = undone & (total <= minority) & strong[s_in] & strong[s_out]
        cand_i.append(seg[ok])
        cand_k.append(k[ok])
        cand_back.append(back[ok])
        cand_undone.append(undone[ok])
    return cand_i, cand_k, cand_back, cand_undone


def _stand_out(
    jump_in: np.ndarray,
    jump_out: np.ndarray,
    inner_path: np.ndarray,
    frames: np.ndarray,
    rule: TemporalRule,
) -> np.ndarray:
    """Whether both jumps of a run exceed ``jump_factor`` × the run's own mean step: a
    discontinuity stands out from the motion inside the run too, not only from its neighbours
    (motion that speeds up past the frames around it is not a glitch). Runs of at most
    ``step_neighbours`` frames pass: their steps are in the jumps' typical-step windows."""
    mean_inner = inner_path / np.maximum(frames - 1, 1)
    # A run within the typical-step window was already judged against its own steps there.
    short = frames <= rule.step_neighbours
    return short | (np.minimum(jump_in, jump_out) > rule.jump_factor * mean_inner)


def _jumping_back(
    track: _Track, strong_jump: np.ndarray, max_frames: float, rule: TemporalRule
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Runs between strong jumps that jump back (offsets agree) or hold a pose: first and last
    segment of each, whether it is a held pose, and whether strong jumps lie inside it."""
    xc, rows, starts, ends, left_jump, right_jump, path, step, tau = track
    none = np.zeros(0, dtype=np.int64)
    s = np.flatnonzero(strong_jump)  # step s joins frames s and s + 1
    # Offsets to the neighbour across each jump, seen from the run's side: leaving at s (the run
    # starts at s + 1) and returning at s (the run ends at s).
    o_out = Q.multiply(Q.inverse(xc[s + 1]), xc[s])
    o_ret = Q.multiply(Q.inverse(xc[s]), xc[s + 1])
    # Each strong jump paired with the next max_merge ones: real motion inside a long glitch may
    # itself jump strongly, as it may jump inside a two-sided run (pairing every jump with every
    # other finds offsets that agree by chance on long takes).
    pairs = [(np.arange(s.size - 1 - d), np.arange(1 + d, s.size)) for d in range(rule.max_merge)]
    a = np.concatenate([none, *(p[0] for p in pairs)])
    b = np.concatenate([none, *(p[1] for p in pairs)])
    jumps_inside = b - a > 1
    apart = np.degrees(
        2.0 * np.arccos(np.clip(np.abs(np.einsum("ij,ij->i", o_out[a], o_ret[b])), 0.0, 1.0))
    )
    sa, sb = s[a], s[b]
    span = rows[sb] - rows[sa + 1] + 1
    # The frames on either side join without the run (as for any two-sided excursion): a
    # constant offset keeps the run's own path, so a real glitch always passes this.
    bridge = np.degrees(Q.angle(xc[sa], xc[sb + 1]))
    agree = (
        (span <= max_frames)
        & (apart <= tau[sa] + tau[sb])
        & (apart <= rule.back_share * np.minimum(step[sa], step[sb]))
        & (bridge <= path[sb] - path[sa + 1] + tau[sa] + tau[sb])
        & _stand_out(step[sa], step[sb], path[sb] - path[sa + 1], span, rule)
    )
    i = np.searchsorted(starts, sa[agree] + 1)
    k = np.searchsorted(ends, sb[agree])
    inside = jumps_inside[agree]
    # A held pose: one segment of two or more frames between strong jumps, with no motion inside,
    # on a joint whose typical step is not zero (constant joints hold every pose).
    frozen = none
    if np.median(step) > _STILL_DEG:
        inner = path[ends] - path[starts]
        seg_strong_l = left_jump & np.concatenate([[False], strong_jump])[starts]
        seg_strong_r = right_jump & np.concatenate([strong_jump, [False]])[ends]
        length = rows[ends] - rows[starts] + 1
        frozen = np.flatnonzero(
            seg_strong_l
            & seg_strong_r
            & (length >= 2)
            & (length <= max_frames)
            & (inner <= _STILL_DEG)
        )
    return (
        np.concatenate([i, frozen]),
        np.concatenate([k, frozen]),
        np.concatenate([np.zeros(i.size, dtype=bool), np.ones(frozen.size, dtype=bool)]),
        np.concatenate([inside, np.zeros(frozen.size, dtype=bool)]),
    )


#: A step below this (degrees) is no motion: the rounding of a repeated pose.
_STILL_DEG = 1e-6


def _take(
    ci: np.ndarray,
    ck: np.ndarray,
    cb: np.ndarray,
    cu: np.ndarray,
    rank: np.ndarray,
    held: np.ndarray,
    rows: np.ndarray,
    starts: np.ndarray,
    ends: np.ndarray,
    left_jump: np.ndarray,
    right_jump: np.ndarray,
) -> Excursions:
    """Choose among the candidates (segments ``ci..ck``, ``rank`` 0 jumping back, 1 two-sided
    undone, 2 other two-sided, 3 one-sided; ``held``: a held pose): the
    :func:`excursions` result."""
    n, n_seg = int(rows.size), starts.size
    group = np.full(n, -1, dtype=np.int64)
    # The stronger evidence first, shortest first within a rank: the glitch itself, not a stretch
    # of motion around it; no overlaps, and each jump bounds one excursion at most (the clean
    # frame between two flips, or a stretch between two glitches, is not one itself).
    # A held pose is surer than offsets that agree within the allowed steps: a clean stretch
    # beside one may jump back by chance, and be shorter. But a still joint's clean frames
    # between two pops hold a pose too: a held pose with a one-frame run that jumps back on
    # each side is not taken first.
    length = rows[ends[ck]] - rows[starts[ci]]
    pops = ci[(rank == 0) & ~held & (ci == ck) & (length == 0)]
    held = held & ~(np.isin(ci - 1, pops) & np.isin(ck + 1, pops))
    # Within a rank, the runs that jump back (temporal evidence alone) first.
    order = np.lexsort((length, ~held, ~cb, rank))
    taken = np.zeros(n_seg, dtype=bool)
    lefts, rights, backs, undones = [], [], [], []
    for i, k, b, u in zip(
        ci[order].tolist(), ck[order].tolist(), cb[order].tolist(), cu[order].tolist(), strict=True
    ):
        if taken[i : k + 1].any():  # a few candidates per take: no per-frame loop
            continue
        if (left_jump[i] and taken[i - 1]) or (right_jump[k] and taken[min(k + 1, n_seg - 1)]):
            continue  # one of its jumps already bounds an excursion
        taken[i : k + 1] = True
        group[starts[i] : ends[k] + 1] = len(lefts)
        lefts.append(bool(left_jump[i]))
        rights.append(bool(right_jump[k]))
        backs.append(bool(b))
        undones.append(bool(u))
    return Excursions(group, *(np.array(v, dtype=bool) for v in (lefts, rights, backs, undones)))


def has_strong_step(continuous: np.ndarray, rule: TemporalRule = TemporalRule()) -> bool:
    """Whether some step of the sign-continuous track ``continuous`` (shape (n, 4)) exceeds
    ``rule.strong_min_deg`` (else no excursion can jump back)."""
    xc = continuous
    return bool(np.any(Q.angle(xc[:-1], xc[1:]) > math.radians(rule.strong_min_deg)))


def corrected_excursions(
    group: np.ndarray, back: np.ndarray, failing: np.ndarray, rule: TemporalRule = TemporalRule()
) -> np.ndarray:
    """The excursions the rule corrects: enough failing frames, or jumping back.

    Parameters
    ----------
    group : ndarray of int, shape (n,)
        Excursion id of each frame (−1 outside), from :func:`excursions`.
    back : ndarray of bool, shape (n_excursions,)
        Whether each excursion jumps back, from :func:`excursions`.
    failing : ndarray of bool, shape (n,)
        Frames that fail the region test.
    rule : TemporalRule

    Returns
    -------
    ndarray of int
        Ids of the corrected excursions, increasing.
    """
    inside = group >= 0
    n_fail = np.bincount(group[inside & failing], minlength=back.size)
    size = np.bincount(group[inside], minlength=back.size)
    enough = (n_fail > 0) & (n_fail >= rule.excursion_failing_share * size)
    return np.flatnonzero(enough | back)  # back: a glitch even inside the learned region


def excursion_offsets(
    x: np.ndarray,
    continuous: np.ndarray,
    group: np.ndarray,
    pick: np.ndarray,
    left: np.ndarray,
    right: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Track rotations of the frames of the excursions ``pick`` with the jumps removed.

    Each anchored side's offset (local frame, ``x_first⁻¹·x_before``, ``x_last⁻¹·x_after``) maps the
    excursion's end frame onto its neighbour across the jump; offsets are slerp-blended across the
    run (one side only: constant), so the corrected run joins both neighbours without a step.

    Parameters
    ----------
    x : ndarray, shape (n, 4)
        The track, in frame order.
    continuous : ndarray, shape (n, 4)
        ``make_continuous(x)``.
    group, left, right
        From :func:`excursions`.
    pick : ndarray of int
        The excursions to correct (non-empty), e.g. :func:`corrected_excursions`.

    Returns
    -------
    idx : ndarray of int, shape (m,)
        Positions (into ``x``) of the excursions' frames.
    y : ndarray, shape (m, 4)
        Their rotations with the offsets applied, in the hemisphere of ``x[idx]``.
    """
    xc = continuous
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


def swapped_frames(
    a: np.ndarray,
    b: np.ndarray,
    rows: np.ndarray,
    *,
    rule: TemporalRule = TemporalRule(),
    levels: np.ndarray | None = None,
) -> np.ndarray:
    """Frames where two joints' rotations are exchanged (a left/right labelling swap).

    A labelling swap shows on both tracks at once: at one step each track moves by more than
    ``jump_min_deg``, one of them by a jump (the rule's jump test), while crossing over
    (``angle(a_t, b_t+1)``, ``angle(b_t, a_t+1)``) would be an allowed step of either joint and
    ``jump_factor`` times shorter in all: the labels toggle there. The state held by fewer frames
    is the swapped one (the labels are right most of the time).

    Parameters
    ----------
    a, b : ndarray, shape (n, 4)
        The two joints' rotations on the frames where both are present, in frame order.
    rows : ndarray of int, shape (n,)
        Their frame indices (a difference > 1 is a gap: no toggle is seen across it).
    rule : TemporalRule
    levels : ndarray of int, shape (n - 1,), optional
        ``toggle_levels(a, b, rows, rule=rule)`` when the caller already has it.

    Returns
    -------
    ndarray of bool, shape (n,)
        True where the rotations of ``a`` and ``b`` are exchanged.
    """
    n = a.shape[0]
    out = np.zeros(n, dtype=bool)
    if n < 2:
        return out
    if levels is None:
        levels = toggle_levels(a, b, rows, rule=rule)
    toggle = levels == TOGGLE_STRONG
    if not toggle.any():
        return out
    # Each toggle flips the labels; the state held by fewer frames is the swapped one.
    state = np.concatenate([[0], np.cumsum(toggle)]) % 2 == 1
    return state if 2 * int(state.sum()) < n else ~state


#: :func:`toggle_levels`: how strongly a step shows the two labels exchanged.
TOGGLE_NONE, TOGGLE_WEAK, TOGGLE_JUMP, TOGGLE_STRONG = 0, 1, 2, 3


def toggle_levels(
    a: np.ndarray, b: np.ndarray, rows: np.ndarray, *, rule: TemporalRule = TemporalRule()
) -> np.ndarray:
    """How strongly each step of two mirror joints' tracks shows their labels exchanged.

    ``TOGGLE_WEAK``: both tracks move by more than ``jump_min_deg`` and crossing over
    (``angle(a_t, b_t+1)``, ``angle(b_t, a_t+1)``) is an allowed step of either joint and shorter
    in all than going straight: the two pairings of the step are told apart by path alone.
    ``TOGGLE_JUMP``: besides, one track jumps against its own motion (two joints passing each
    other at speed, as knees do in a run, cross over too, but neither jumps) and going straight
    is longer than crossing over by more than an allowed step of either joint. ``TOGGLE_STRONG``:
    one track jumps and crossing over is ``jump_factor`` times shorter in all
    (:func:`swapped_frames` needs no other evidence).

    Parameters
    ----------
    a, b : ndarray, shape (n, 4)
        The two joints' rotations on the frames where both are present, in frame order.
    rows : ndarray of int, shape (n,)
        Their frame indices (no toggle is seen across a gap).
    rule : TemporalRule

    Returns
    -------
    ndarray of int8, shape (n - 1,)
        The level of each step (``TOGGLE_NONE`` .. ``TOGGLE_STRONG``).
    """
    n = a.shape[0]
    if n < 2:
        return np.zeros(0, dtype=np.int8)
    levels = np.zeros(n - 1, dtype=np.int8)
    step_a = np.degrees(Q.angle(a[:-1], a[1:]))
    step_b = np.degrees(Q.angle(b[:-1], b[1:]))
    # Only steps where both tracks move by more than the floor can toggle: the rest of the
    # test on those alone (a small share of a take's steps).
    at = np.flatnonzero(
        (np.diff(rows) == 1) & (step_a > rule.jump_min_deg) & (step_b > rule.jump_min_deg)
    )
    if at.size == 0:
        return levels
    steps, taus = [], []
    for step in (step_a, step_b):
        typical = np.nan_to_num(_nanmedian_rows(_windows_at(step, at, rule.step_neighbours)))
        steps.append(step[at])
        taus.append(np.maximum(rule.jump_min_deg, rule.jump_factor * typical))
    # Crossing over continues the other track: an allowed step of either joint's motion.
    allowed = np.maximum(*taus)
    over_ab = np.degrees(Q.angle(a[at], b[at + 1]))
    over_ba = np.degrees(Q.angle(b[at], a[at + 1]))
    straight, over = steps[0] + steps[1], over_ab + over_ba
    weak = (over_ab <= allowed) & (over_ba <= allowed) & (over < straight)
    # Besides, going straight is longer than crossing over by more than an allowed step: the
    # difference is more than the motion could make (two fast joints close to each other
    # differ by less).
    jumping = weak & ((steps[0] > taus[0]) | (steps[1] > taus[1]))
    strong = jumping & (straight > rule.jump_factor * over)
    jump = strong | (jumping & (straight - over > allowed))
    levels[at] = weak.astype(np.int8) + jump + strong
    return levels


def _windows_at(per: np.ndarray, at: np.ndarray, h: int) -> np.ndarray:
    """The rows ``at`` of ``_windows(per, h)`` without building the others."""
    offsets = np.concatenate([np.arange(-h, 0), np.arange(1, h + 1)])
    idx = at[:, None] + offsets
    inside = (idx >= 0) & (idx < per.size)
    return np.where(inside, per[np.clip(idx, 0, per.size - 1)], np.nan)


def swap_stretches(
    levels: np.ndarray, *, rule: TemporalRule = TemporalRule()
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The candidate stretches of a labelling swap between two toggles (:func:`toggle_levels`).

    A swap's two toggles need not both pass the strong test: where the two joints are close, or
    fast, one of them is weaker. Candidates: each two consecutive toggles of level
    ``TOGGLE_JUMP`` or above (weak ones between them are two fast joints crossing by chance),
    and each such toggle with each of the ``max_merge`` nearest ``TOGGLE_WEAK`` toggles on either
    side of it (before the next jumping one); at most ``max_share`` of the frames (the labels are
    right most of the time). Which are swaps is for the caller to decide (shortest first among
    the strongest, each toggle bounding one stretch, the region test where the toggles alone do
    not suffice).

    Parameters
    ----------
    levels : ndarray of int, shape (n - 1,)
        From :func:`toggle_levels`.
    rule : TemporalRule

    Returns
    -------
    first, last : ndarray of int
        Positions of each candidate's first and last frame (candidates overlap).
    low, high : ndarray of int
        The levels of its weaker and its stronger toggle.
    """
    n = levels.size + 1
    jumps = np.flatnonzero(levels >= TOGGLE_JUMP)
    weak = np.flatnonzero(levels == TOGGLE_WEAK)
    lo = [jumps[:-1]]
    hi = [jumps[1:]]
    if jumps.size and weak.size:
        at = np.searchsorted(weak, jumps)  # the weak toggles after each jumping one start here
        before = np.concatenate([[-1], jumps[:-1]])
        after = np.concatenate([jumps[1:], [n]])
        for d in range(1, rule.max_merge + 1):
            i = at - d  # the d-th weak toggle before
            ok = i >= 0
            w = weak[np.maximum(i, 0)]
            ok &= w > before
            lo.append(w[ok])
            hi.append(jumps[ok])
            i = at + d - 1  # the d-th weak toggle after
            ok = i < weak.size
            w = weak[np.minimum(i, weak.size - 1)]
            ok &= w < after
            lo.append(jumps[ok])
            hi.append(w[ok])
    lo_s, hi_s = np.concatenate(lo).astype(np.int64), np.concatenate(hi).astype(np.int64)
    # Step s joins frames s and s + 1: the stretch is lo + 1 .. hi.
    keep = hi_s - lo_s <= rule.max_share * n
    lo_s, hi_s = lo_s[keep], hi_s[keep]
    a, b = levels[lo_s].astype(np.int64), levels[hi_s].astype(np.int64)
    return lo_s + 1, hi_s, np.minimum(a, b), np.maximum(a, b)
