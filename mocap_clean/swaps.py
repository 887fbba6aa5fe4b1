"""Left/right labelling swaps between mirror joints: the toggles of each pair graded, paired by
their evidence and the region test, and the one-sided stretches beside unpaired toggles (the
cleanup's swap stage, before each joint is cleaned)."""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence

import numpy as np

from rigidmap.temporal import (
    TOGGLE_JUMP,
    TOGGLE_STRONG,
    TemporalRule,
    swap_stretches,
    toggle_levels,
)

from .models import JointModel, ModelSet
from .motion import Motion, mirror_pairs


def uses_temporal(rm: object, temporal: bool | None) -> bool:
    """Whether a joint's map gets the temporal rule: as asked, else when it has a local boundary
    (only local-method maps carry one; paper-method maps and the baseline have none)."""
    return getattr(rm, "boundary_", None) is not None if temporal is None else bool(temporal)


def labelling_swaps(
    motion: Motion,
    models: ModelSet,
    names: Sequence[str],
    columns: Sequence[int],
    temporal: bool | None,
    rule: TemporalRule,
) -> dict[int, tuple[np.ndarray, int, np.ndarray]]:
    """Left/right labelling swaps between the modelled mirror joints (by name) that both get the
    temporal rule: for each joint position ``k`` in ``names``, the frames (bool, shape
    (n_frames,)) where its rotation is its mirror's, the mirror's column, and the frames of those
    swaps that reach the take's edge (one-sided evidence).

    A swapped stretch between two toggles is a swap on temporal evidence. One that runs to the
    take's edge has a toggle on one side only: it may be a swap from the start (or to the end),
    or the other toggle was missed and the stretch is clean motion. It is swapped back only
    where the region test then fails fewer of its frames (over both joints) than as it is."""
    out: dict[int, tuple[np.ndarray, int, np.ndarray]] = {}
    for ka, kb in mirror_pairs(names):
        if not all(uses_temporal(models[names[k]].map, temporal) for k in (ka, kb)):
            continue
        ja, jb = columns[ka], columns[kb]
        qa, qb = motion.quaternions[:, ja], motion.quaternions[:, jb]
        both = motion.valid[:, ja] & motion.valid[:, jb]
        both &= np.isfinite(qa).all(axis=1) & np.isfinite(qb).all(axis=1)
        rows = np.flatnonzero(both)
        a, b = qa[rows], qb[rows]
        levels = toggle_levels(a, b, rows, rule=rule)
        if not (levels >= TOGGLE_JUMP).any():
            continue
        fails = functools.partial(_pair_fails, a, b, models[names[ka]], models[names[kb]])
        sw = np.zeros(rows.size, dtype=bool)
        edge = np.zeros(rows.size, dtype=bool)
        used = _paired_swaps(sw, levels, fails, rule)
        _edge_swaps(sw, edge, levels, used, fails, rule)
        _region_bounded_swaps(sw, edge, levels, used, fails, rule)
        if sw.any():
            mask = np.zeros(motion.n_frames, dtype=bool)
            mask[rows[sw]] = True
            at_edge = np.zeros(motion.n_frames, dtype=bool)
            at_edge[rows[edge]] = True
            out[ka], out[kb] = (mask, jb, at_edge), (mask, ja, at_edge)
    return out


def _pair_fails(
    qa: np.ndarray, qb: np.ndarray, ma: JointModel, mb: JointModel, at: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Region-test failures (0–2) of the two mirror joints at the positions ``at`` of their
    tracks ``qa``, ``qb``: as they are, and swapped back."""
    a, b = qa[at], qb[at]
    as_is = (~ma.map.is_valid(ma.align(a))).astype(np.int64)
    as_is += ~mb.map.is_valid(mb.align(b))
    back = (~ma.map.is_valid(ma.align(b))).astype(np.int64)
    back += ~mb.map.is_valid(mb.align(a))
    return as_is, back


def _paired_swaps(
    sw: np.ndarray,
    levels: np.ndarray,
    fails: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    rule: TemporalRule,
) -> np.ndarray:
    """Mark in ``sw`` (in place) the swapped stretches between two toggles; return the steps
    (shape ``(n - 1,)``, bool) that bound one.

    A candidate (:func:`rigidmap.temporal.swap_stretches`) is a swap when both its toggles jump
    and one is strong (temporal evidence alone); when one is strong and the other weak (the two
    joints close at that step, or fast) and the region test fails no more of its frames swapped
    back than as they are; otherwise when swapping back removes at least
    ``excursion_failing_share`` of its region-test failures (two close joints moving fast toggle
    weakly at many steps, and fail as often either way). Of these, the set without overlaps
    (each toggle bounding one stretch) whose toggles are strongest in all, then whose region
    failures swapping back removes most, then shortest (:func:`_best_pairing`): every toggle
    explained where it can be, and a missed toggle does not turn the rest of the take over, as
    counting toggles would."""
    used = np.zeros(levels.size, dtype=bool)
    first, last, low, high = swap_stretches(levels, rule=rule)
    if first.size == 0:
        return used
    temporal = (high == TOGGLE_STRONG) & (low >= TOGGLE_JUMP)
    removed = np.zeros(first.size, dtype=np.int64)
    ok = temporal.copy()
    for i in np.flatnonzero(~temporal).tolist():  # a few candidates per pair
        as_is, back = (int(v.sum()) for v in fails(np.arange(first[i], last[i] + 1)))
        removed[i] = as_is - back
        ok[i] = (high[i] == TOGGLE_STRONG and back <= as_is) or (
            removed[i] > 0 and removed[i] >= rule.excursion_failing_share * as_is
        )
    for i in _best_pairing(first[ok] - 1, last[ok], (low + high)[ok], removed[ok]):
        lo, hi = int(first[ok][i]) - 1, int(last[ok][i])
        sw[lo + 1 : hi + 1] = True
        used[lo] = used[hi] = True
    return used


def _best_pairing(
    lo: np.ndarray, hi: np.ndarray, evidence: np.ndarray, removed: np.ndarray
) -> list[int]:
    """The candidates (toggle steps ``lo`` < ``hi``) to take: no two overlapping or sharing a
    toggle, the largest total ``evidence``, then ``removed``, then the fewest frames (weighted
    interval scheduling; a few candidates per pair, so a loop)."""
    order = np.argsort(hi, kind="stable")
    lo, hi = lo[order], hi[order]
    # prev[i]: how many candidates (in ``hi`` order) end before candidate i starts.
    prev = np.searchsorted(hi, lo, side="left")
    best: list[tuple[int, int, int]] = [(0, 0, 0)]
    take: list[bool] = []
    for i in range(lo.size):
        e, r, f = best[int(prev[i])]
        with_i = (e + int(evidence[order[i]]), r + int(removed[order[i]]), f - int(hi[i] - lo[i]))
        take.append(with_i > best[i])
        best.append(max(with_i, best[i]))
    out: list[int] = []
    i = lo.size
    while i > 0:
        if take[i - 1]:
            out.append(int(order[i - 1]))
            i = int(prev[i - 1])
        else:
            i -= 1
    return out


def _edge_swaps(
    sw: np.ndarray,
    edge: np.ndarray,
    levels: np.ndarray,
    used: np.ndarray,
    fails: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    rule: TemporalRule,
) -> None:
    """Mark in ``sw`` and ``edge`` (in place) a swap from the take's start to its first unpaired
    strong toggle, or from its last to the end: one toggle (one-sided evidence). It may be a
    swap from the start (or to the end), or the other toggle was missed and the stretch is clean
    motion: it is swapped back only where the region test then fails fewer of its frames (over
    both joints) than as it is, up to ``max_share`` of the frames."""
    n = sw.size
    free = np.flatnonzero((levels == TOGGLE_STRONG) & ~used)
    if free.size == 0:
        return
    runs = [
        (int(free[0]), slice(0, int(free[0]) + 1)),
        (int(free[-1]), slice(int(free[-1]) + 1, n)),
    ]
    for t, r in sorted(runs, key=lambda tr: tr[1].stop - tr[1].start):  # the shorter side first
        if used[t] or r.stop - r.start > rule.max_share * n or sw[r].any():
            continue
        as_is, back = fails(np.arange(r.start, r.stop))
        if back.sum() < as_is.sum():
            sw[r] = edge[r] = True
            used[t] = True


def _region_bounded_swaps(
    sw: np.ndarray,
    edge: np.ndarray,
    levels: np.ndarray,
    used: np.ndarray,
    fails: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    rule: TemporalRule,
) -> None:
    """Swap back (in place; one-sided, in ``edge``) the frames beside a toggle that jumps and
    bounds no stretch, where the region test fails the two joints as they are and passes both
    swapped back.

    Where a swap starts with the two joints nearly equal, crossing over and going straight are
    the same step: that toggle cannot be seen at all. The toggle says the labels change there;
    the frames on one side of it, from it to the first that swapping back does not make pass,
    are the swapped ones (the side whose frames lose more failures; at most ``max_share`` of the
    frames, up to the nearest stretch already swapped)."""
    n = sw.size
    for s in np.flatnonzero((levels >= TOGGLE_JUMP) & ~used).tolist():
        best: tuple[int, int, int] | None = None  # (failures removed, first, last)
        for side in (-1, 1):
            # The frames from the toggle outward: s, s - 1, ... or s + 1, s + 2, ...
            start = s if side < 0 else s + 1
            reach = int(min(rule.max_share * n, start + 1 if side < 0 else n - start))
            at = start + side * np.arange(reach)
            hit = np.flatnonzero(sw[at])
            at = at[: hit[0]] if hit.size else at
            stop, removed = 0, 0
            # In growing chunks: the run usually ends within a few frames of a long take.
            while stop < at.size:
                chunk = at[stop : stop + max(16, stop)]
                as_is, back = fails(chunk)
                helps = (back == 0) & (as_is > 0)  # fails as it is and passes swapped back
                good = int(np.argmin(helps)) if not helps.all() else helps.size
                removed += int(as_is[:good].sum())
                stop += good
                if good < chunk.size:
                    break
            if stop and (best is None or removed > best[0]):
                lo, hi = sorted((int(at[0]), int(at[stop - 1])))
                best = (removed, lo, hi)
        if best is not None:
            sw[best[1] : best[2] + 1] = edge[best[1] : best[2] + 1] = True
            used[s] = True
