"""rigidmap.temporal: the temporal rule on quaternion tracks (jumps, excursions, jumping back),
on analytic tracks; the rule as data."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from rigidmap import quaternion as Q
from rigidmap.temporal import (
    TemporalRule,
    _windows,
    corrected_excursions,
    excursion_offsets,
    excursions,
    has_strong_step,
    swap_stretches,
    swapped_frames,
    toggle_levels,
)


def _spin(n: int, deg_per_frame: float) -> np.ndarray:
    """A rotation about z at a constant speed (degrees per frame), shape (n, 4)."""
    return Q.exp_map(np.outer(np.deg2rad(deg_per_frame) * np.arange(n), [0.0, 0.0, 1.0]))


def _by_speed(deg_per_frame: np.ndarray) -> np.ndarray:
    """A rotation about z whose step before frame i is ``deg_per_frame[i]`` (first value unused)."""
    return Q.exp_map(np.outer(np.deg2rad(np.cumsum(deg_per_frame)), [0.0, 0.0, 1.0]))


def _offset(x: np.ndarray, frames, deg: float, axis=(1.0, 0.0, 0.0)) -> np.ndarray:
    """``x`` with a constant local-frame offset (``q·r``) on ``frames``."""
    out = x.copy()
    out[frames] = Q.multiply(out[frames], Q.exp_map(np.deg2rad(deg) * np.asarray(axis)))
    return out


def _found(x: np.ndarray, frame_time: float = 1 / 60) -> list[tuple[int, int, bool, bool, bool]]:
    """(first, last, left jump, right jump, jumps back) of each excursion of a gap-free track."""
    group, left, right, back, _ = excursions(x, np.arange(x.shape[0]), frame_time)
    out = []
    for e in range(left.size):
        at = np.flatnonzero(group == e)
        out.append((int(at[0]), int(at[-1]), bool(left[e]), bool(right[e]), bool(back[e])))
    return sorted(out)


@pytest.mark.parametrize(
    ("speed", "offset_deg", "back"),
    [
        (1.0, 25.0, True),  # 25° jumps: above the 15° floor and 10 x the 1°/frame steps
        (0.2, 20.0, True),
        (3.0, 25.0, False),  # a jump (> 4 x 3°), but not 10 x the local step: motion could do it
        (3.0, 40.0, True),
        (0.2, 10.0, False),  # a jump (> 5°), but below the 15° floor
    ],
)
def test_offset_run_jumps_back_only_far_beyond_the_local_step(speed, offset_deg, back):
    # Four frames under one constant offset: jump out, jump back. For a spin about z the two
    # offsets to the neighbours differ by exactly 2 steps (Rz(s)·Rz(s)), well within the allowed.
    x = _offset(_spin(120, speed), slice(50, 54), offset_deg)
    rule = TemporalRule()
    assert rule.strong_min_deg == 15.0 and rule.strong_factor == 10.0  # the cases are set on these
    assert _found(x) == [(50, 53, True, True, back)]


@pytest.mark.parametrize(
    ("speed", "offset_deg", "drift"),
    [
        (3.0, 40.0, None),  # inside, the joint turns about x instead of z: ~40° apart
        (1.0, 100.0, 2.5),  # 20° apart: within half the jump, beyond the two allowed steps (~15°)
        (2.0, 40.0, 3.0),  # 25° apart: within the two allowed steps (~26°), beyond half the jump
    ],
)
def test_a_run_that_is_not_the_motion_under_one_offset_does_not_jump_back(speed, offset_deg, drift):
    # Ten frames jump out and back (the outer frames join), but the offsets to the neighbours at
    # the two ends disagree: no constant offset explains the run, so it is left to the region
    # test. ``drift``: the run drifts about y (degrees per frame) on top of the motion.
    x = _spin(120, speed)
    if drift is None:
        turn = np.outer(np.deg2rad(offset_deg + speed * np.arange(10)), [1.0, 0.0, 0.0])
        x[50:60] = Q.multiply(x[50], Q.exp_map(turn))
    else:
        x = _offset(x, slice(50, 60), offset_deg)
        drifting = np.outer(np.deg2rad(drift) * np.arange(10), [0.0, 1.0, 0.0])
        x[50:60] = Q.multiply(x[50:60], Q.exp_map(drifting))
    assert _found(x) == [(50, 59, True, True, False)]


def test_a_run_at_the_take_edge_is_taken_before_the_edge_piece():
    # Frame 0 is clean, frames 1..3 jump out and back: the two-sided run is the excursion, not the
    # one-frame piece at the edge (a one-sided candidate, shorter, sharing the run's first jump).
    x = _offset(_spin(120, 1.0), slice(1, 4), 25.0)
    assert _found(x) == [(1, 3, True, True, True)]


def test_two_flips_one_clean_frame_apart_are_two_excursions():
    # Four large steps in a row: each has three large ones among its neighbours, which a median
    # of 3 + 3 neighbours does not survive (no jump found), 4 + 4 does. The clean frame between is
    # not an excursion of its own (its jumps bound the flips), though its neighbours agree.
    x = _offset(_offset(_spin(120, 1.0), [50], 150.0), [52], 150.0)
    assert _found(x) == [(50, 50, True, True, True), (52, 52, True, True, True)]


@pytest.mark.parametrize(
    "speeds",
    [
        0.3 + 19.7 * np.sin(np.linspace(0.0, np.pi, 120)) ** 2,  # smooth, up to 20°/frame
        np.where(np.arange(120) < 60, 0.5, 8.0),  # abrupt onset: slow, then fast
        np.where((np.arange(120) >= 50) & (np.arange(120) < 54), 20.0, 1.0),  # a burst, no return
    ],
    ids=["smooth-fast", "onset", "burst"],
)
def test_fast_motion_without_a_return_has_no_excursion(speeds):
    assert _found(_by_speed(speeds)) == []


# ------------------------------------------------------------------------------ the rule as data
def test_rule_is_frozen_and_its_record_holds_every_value_and_the_words():
    rule = TemporalRule()
    with pytest.raises(dataclasses.FrozenInstanceError):
        rule.jump_factor = 5.0  # type: ignore[misc]
    record = rule.record()
    assert {k: record[k] for k in dataclasses.asdict(rule)} == dataclasses.asdict(rule)
    words = [k for k in record if k not in dataclasses.asdict(rule)]
    assert words == [
        "jump",
        "excursion",
        "jumps_back",
        "corrected",
        "hidden_return",
        "novel",
        "correction",
        "swap",
    ]
    assert list(record)[:4] == ["jump", "jump_min_deg", "jump_factor", "step_neighbours"]
    assert json.loads(json.dumps(record)) == record
    assert TemporalRule(strong_factor=6.0).record()["strong_factor"] == 6.0


@pytest.mark.parametrize(
    ("field", "value"),
    [("step_neighbours", 0), ("max_merge", 2.5), ("jump_factor", -1.0), ("back_share", np.nan)],
)
def test_rule_rejects_bad_values(field, value):
    with pytest.raises(ValueError, match=field):
        TemporalRule(**{field: value})


def test_a_larger_strong_floor_turns_jumping_back_off():
    x = _offset(_spin(120, 1.0), slice(50, 54), 25.0)
    _, left, _, back, _ = excursions(
        x, np.arange(120), 1 / 60, rule=TemporalRule(strong_min_deg=30.0)
    )
    assert left.tolist() == [True] and not back.any()
    assert not has_strong_step(Q.make_continuous(x), TemporalRule(strong_min_deg=30.0))
    assert has_strong_step(Q.make_continuous(x), TemporalRule())


def test_corrected_excursions_and_their_offsets():
    # Frames 50..53 under a 25° offset: jumping back, corrected even with no failing frame;
    # their offsets put them back on the spin.
    clean = _spin(120, 1.0)
    x = _offset(clean, slice(50, 54), 25.0)
    xc = Q.make_continuous(x)
    group, left, right, back, _ = excursions(x, np.arange(120), 1 / 60, continuous=xc)
    none_failing = np.zeros(120, dtype=bool)
    pick = corrected_excursions(group, back, none_failing)
    assert pick.tolist() == [0]
    quiet = corrected_excursions(group, np.zeros_like(back), none_failing)
    assert quiet.size == 0  # not jumping back and nothing fails: left alone
    half = none_failing.copy()
    half[50:52] = True  # half of its frames fail: corrected at the default share
    assert corrected_excursions(group, np.zeros_like(back), half).tolist() == [0]
    stricter = TemporalRule(excursion_failing_share=0.75)
    assert corrected_excursions(group, np.zeros_like(back), half, stricter).size == 0
    idx, y = excursion_offsets(x, xc, group, pick, left, right)
    assert idx.tolist() == [50, 51, 52, 53]
    assert np.degrees(Q.angle(y, clean[idx])).max() < 2.5  # within the two spin steps


def _wander(n: int, seed: int = 0, deg_per_frame: float = 1.0) -> np.ndarray:
    """A smooth random motion: a rotation vector drifting at about ``deg_per_frame``."""
    rng = np.random.default_rng(seed)
    v = np.cumsum(rng.normal(size=(n, 3)), axis=0)
    v = np.cumsum(v / np.linalg.norm(v, axis=1, keepdims=True), axis=0)
    return Q.exp_map(np.deg2rad(deg_per_frame) * 0.3 * v)


@pytest.mark.parametrize("seconds", [0.05, 1.5, 4.0, 9.0])
def test_a_constant_offset_run_of_any_length_jumps_back(seconds):
    rate = 60
    x = _wander(20 * rate)
    first = 3 * rate
    last = first + max(1, int(seconds * rate)) - 1
    found = _found(_offset(x, slice(first, last + 1), 90.0), 1 / rate)
    assert (first, last, True, True, True) in found


def test_the_user_cap_in_seconds_applies():
    rate = 60
    y = _offset(_wander(20 * rate), slice(120, 420), 90.0)  # 5 s
    assert any(f[:2] == (120, 419) for f in _found(y, 1 / rate))
    group, *_ = excursions(y, np.arange(y.shape[0]), 1 / rate, rule=TemporalRule(max_excursion_s=2))
    assert not (group[120:420] >= 0).all()


def test_an_offset_over_most_of_the_take_does_not_jump_back():
    x = _wander(600)
    found = _found(_offset(x, slice(100, 500), 90.0))
    # The stretch is an excursion (corrected if the region test fails it), but temporal evidence
    # alone does not correct the majority of a joint's frames.
    assert found == [(100, 499, True, True, False)]


def test_a_held_pose_between_two_strong_jumps_jumps_back():
    x = _wander(900, deg_per_frame=2.0)
    y = x.copy()
    y[300:420] = Q.multiply(x[299], Q.exp_map(np.deg2rad(60.0) * np.array([0.0, 1.0, 0.0])))
    assert (300, 419, True, True, True) in _found(y)


def test_a_held_pose_wins_over_a_clean_frame_beside_it_that_jumps_back_by_chance():
    # A real 40° step into frame 100, then a pose held from 101 that returns within 6° of the
    # pose before that step: the one clean frame between the two strong jumps jumps back too
    # (offsets 6° apart), and is shorter. The held pose is the better explanation of the shared
    # jump; the clean frame is left alone.
    speeds = np.full(200, 1.0)
    speeds[100] = 40.0
    x = _by_speed(speeds)
    back = Q.multiply(Q.inverse(x[100]), x[99])
    y = x.copy()
    y[101:121] = Q.multiply(
        x[100], Q.multiply(back, Q.exp_map(np.deg2rad(6.0) * np.array([1.0, 0.0, 0.0])))
    )
    assert _found(y) == [(101, 120, True, True, True)]


def test_a_long_offset_run_with_a_strong_real_step_inside_is_found_for_the_region_to_decide():
    # Forty frames under a 90° offset; the motion beneath steps by 8° twice and by 40° once (a
    # strong jump inside the run, four segments): the offsets at the run's ends still agree, so
    # the run is one excursion whose jump back undoes its jump out. With a strong jump inside it
    # does not jump back on its own: the region test must fail it (real motion whose jumps are
    # solver noise may leave and return under offsets that agree by chance).
    speeds = np.full(200, 1.0)
    speeds[[70, 80, 90]] = [8.0, 8.0, 40.0]
    x = _offset(_by_speed(speeds), slice(60, 100), 90.0)
    assert _found(x) == [(60, 99, True, True, False)]


def test_of_two_ways_to_explain_a_chain_of_jumps_the_better_agreeing_is_taken():
    # Two runs under one 30° offset and, from frame 200 on, the motion itself under about that
    # offset (a real step, 5° off it): the two runs jump back, and so do the clean stretches
    # between them and up to the step. Either pair bounds four jumps; the runs' offsets agree to
    # the two 1° steps at their ends, the last stretch's only to the 5° as well: the runs win.
    x = _offset(_offset(_spin(300, 1.0), slice(40, 60), 30.0), slice(80, 92), 30.0)
    x = _offset(_offset(x, slice(200, 300), 30.0), slice(200, 300), 5.0, axis=(0.0, 1.0, 0.0))
    assert _found(x)[:2] == [(40, 59, True, True, True), (80, 91, True, True, True)]


def test_a_constant_joint_holds_its_pose_without_a_glitch():
    x = np.repeat(Q.identity(1), 300, axis=0)
    x[100:110] = Q.exp_map(np.deg2rad(60.0) * np.array([[1.0, 0.0, 0.0]]))
    assert all(not f[4] for f in _found(x) if f[:2] != (100, 109))


def test_a_labelling_swap_is_found_on_both_tracks():
    a = _wander(600, seed=1)
    b = Q.multiply(_wander(600, seed=2), Q.exp_map(np.deg2rad(70.0) * np.array([0.0, 0.0, 1.0])))
    rows = np.arange(600)
    assert not swapped_frames(a, b, rows).any()
    sa, sb = a.copy(), b.copy()
    sa[200:260], sb[200:260] = b[200:260], a[200:260]
    np.testing.assert_array_equal(np.flatnonzero(swapped_frames(sa, sb, rows)), np.arange(200, 260))
    # Through the take's edge: the labels are right for most of the take.
    sa, sb = a.copy(), b.copy()
    sa[500:], sb[500:] = b[500:], a[500:]
    np.testing.assert_array_equal(np.flatnonzero(swapped_frames(sa, sb, rows)), np.arange(500, 600))
    # A jump of one track alone is no swap.
    assert not swapped_frames(_offset(a, slice(200, 260), 90.0), b, rows).any()


def _drifting_apart(n: int = 600) -> tuple[np.ndarray, np.ndarray]:
    """Two joints turning about z at 3°/frame, 12° apart up to frame 200 and 60° apart from frame
    260 on (their difference grows in between)."""
    t = np.arange(n, dtype=float)
    apart = np.interp(t, [0.0, 200.0, 260.0, n], [12.0, 12.0, 60.0, 60.0])
    z = np.array([0.0, 0.0, 1.0])
    return Q.exp_map(np.outer(np.deg2rad(3.0 * t), z)), Q.exp_map(
        np.outer(np.deg2rad(3.0 * t + apart), z)
    )


def test_a_swap_whose_entry_toggle_is_weak_is_a_candidate_stretch():
    a, b = _drifting_apart()
    rows = np.arange(a.shape[0])
    sa, sb = a.copy(), b.copy()
    sa[200:260], sb[200:260] = b[200:260], a[200:260]
    levels = toggle_levels(sa, sb, rows)
    # Entering 12° apart at 3°/frame: a jump of one track, but crossing over is only ~3x shorter.
    assert levels[199] == 2
    assert levels[259] == 3  # leaving 60° apart: a strong toggle
    assert np.count_nonzero(levels) == 2
    # The strong toggle alone gives the shorter side of it, from the take's start.
    np.testing.assert_array_equal(np.flatnonzero(swapped_frames(sa, sb, rows)), np.arange(260))
    first, last, low, high = swap_stretches(levels)
    assert (first.tolist(), last.tolist(), low.tolist(), high.tolist()) == ([200], [259], [2], [3])
    # Without the swap neither step toggles.
    assert not toggle_levels(a, b, rows).any()


def _levels_reference(a: np.ndarray, b: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """toggle_levels written out over every step (the typical steps from the full windows)."""
    rule = TemporalRule()
    steps = [np.degrees(Q.angle(p[:-1], p[1:])) for p in (a, b)]
    taus = []
    for step in steps:
        window = _windows(step, rule.step_neighbours)
        typical = np.array(
            [np.median(w[~np.isnan(w)]) if (~np.isnan(w)).any() else 0.0 for w in window]
        )
        taus.append(np.maximum(rule.jump_min_deg, rule.jump_factor * typical))
    allowed = np.maximum(*taus)
    over_ab, over_ba = (np.degrees(Q.angle(p[:-1], q[1:])) for p, q in ((a, b), (b, a)))
    straight, over = steps[0] + steps[1], over_ab + over_ba
    weak = (np.diff(rows) == 1) & (steps[0] > 5.0) & (steps[1] > 5.0)
    weak &= (over_ab <= allowed) & (over_ba <= allowed) & (over < straight)
    jumping = weak & ((steps[0] > taus[0]) | (steps[1] > taus[1]))
    strong = jumping & (straight > 4.0 * over)
    jump = strong | (jumping & (straight - over > allowed))
    return weak.astype(int) + jump + strong


@pytest.mark.parametrize("seed", range(6))
def test_toggle_levels_match_the_test_written_out(seed):
    rng = np.random.default_rng(seed)
    n = 400
    a = _wander(n, seed=seed, deg_per_frame=rng.uniform(1, 20))
    b = Q.multiply(
        _wander(n, seed=seed + 50, deg_per_frame=rng.uniform(1, 20)),
        _offset(Q.identity(1), 0, rng.uniform(5, 60))[0],
    )
    for start in rng.integers(0, n - 40, size=4):  # a few swaps
        stop = start + int(rng.integers(2, 40))
        a[start:stop], b[start:stop] = b[start:stop].copy(), a[start:stop].copy()
    rows = np.flatnonzero(rng.random(n) > 0.03)  # gaps
    got = toggle_levels(a[rows], b[rows], rows)
    np.testing.assert_array_equal(got, _levels_reference(a[rows], b[rows], rows))
    assert (got > 0).any()


def _candidates(levels: np.ndarray, **rule) -> list[tuple[int, int, int, int]]:
    return sorted(
        zip(*(v.tolist() for v in swap_stretches(levels, rule=TemporalRule(**rule))), strict=True)
    )


def test_swap_candidates_need_a_jumping_toggle():
    levels = np.zeros(99, dtype=np.int8)
    levels[[20, 40]] = 1
    assert _candidates(levels) == []  # two weak toggles: no evidence
    levels[40] = 2
    assert _candidates(levels) == [(21, 40, 1, 2)]
    assert _candidates(levels, max_share=0.1) == []  # at most max_share of the frames


def test_swap_candidates_pair_jumping_toggles_and_their_nearest_weak_ones():
    levels = np.zeros(199, dtype=np.int8)
    levels[[10, 20, 30, 40, 50, 60, 70, 80]] = [1, 1, 3, 1, 1, 1, 3, 1]
    got = _candidates(levels, max_merge=2)
    # The two strong toggles pair whatever weak ones lie between; each pairs with its two
    # nearest weak ones on either side, not past the other.
    assert got == [
        (11, 30, 1, 3), (21, 30, 1, 3), (31, 40, 1, 3), (31, 50, 1, 3), (31, 70, 3, 3),
        (51, 70, 1, 3), (61, 70, 1, 3), (71, 80, 1, 3),
    ]  # fmt: skip


def test_motion_that_speeds_up_past_its_neighbours_is_not_an_excursion():
    # 1°/frame, then 30 frames at 6–16°/frame entered and left by 7–8° steps: each end step is a
    # jump against its slow neighbours, but not against the run's own motion.
    speeds = np.full(200, 1.0)
    speeds[80:112] = np.concatenate([[7.8], 6 + 10 * np.sin(np.linspace(0, np.pi, 30)), [7.2]])
    assert _found(_by_speed(speeds), 1 / 30) == []
    # The same run under a 60° offset is one (corrected if the region test fails it).
    y = _offset(_by_speed(speeds), slice(81, 111), 60.0)
    assert [f[:4] for f in _found(y, 1 / 30)] == [(81, 110, True, True)]


def test_two_glitches_close_together_keep_their_jumps():
    # Two runs under opposite offsets with four fast-moving clean frames between them; each run
    # has one strong jump (from the slow side) and one that is only a jump (into the fast
    # frames), so neither jumps back. The clean stretch between them is bounded by jumps too,
    # shorter, and its outer frames join through its fast path, but its two offsets do not undo
    # each other; the glitches' do, and they are taken first.
    speed = np.full(150, 1.0)
    speed[56:70] = 10.0
    x = _offset(_offset(_by_speed(speed), slice(50, 60), 55.0), slice(64, 73), -45.0)
    found = excursions(x, np.arange(150), 1 / 30)
    runs = {
        (int(at[0]), int(at[-1])): bool(found.undone[e])
        for e in range(found.left.size)
        for at in [np.flatnonzero(found.group == e)]
    }
    assert runs == {(50, 59): True, (64, 72): True}
    assert not found.back.any()
