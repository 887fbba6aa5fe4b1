"""clean(): the frames table, untouched valid cells, gaps, unresolved corrections, joint subsets;
the temporal rule (excursions that jump back, also inside the learned region)."""

from __future__ import annotations

import copy

import numpy as np
import pandas as pd
import pytest

from mocap_clean import MocapError, ModelSet, Motion, SkeletonMismatchError, clean, cleanup
from mocap_clean.cleanup import (
    FRAMES_DTYPES,
    STRONG_FACTOR,
    STRONG_MIN_DEG,
    excursions,
    node_coverage,
)
from mocap_clean.models import set_threshold
from mocap_clean.reports import FRAMES_COLUMNS, summarize
from rigidmap import quaternion as Q

SMALL = {"n_nodes": 300, "max_epochs": 5}
NAMES = ["Root", "Thigh", "Shin", "Foot"]
PARENTS = [-1, 0, 1, 2]


def synth(n: int, seed: int, speed: float = 1.0) -> Motion:
    """A 100 Hz take; ``speed`` runs through the same poses that many times faster."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 6 * np.pi * speed, n)
    q = np.empty((n, 4, 4))
    q[:, 0] = Q.random(n, seed=rng)
    for j, span in ((1, 45.0), (2, 60.0), (3, 25.0)):
        v = np.deg2rad(span) * np.stack(
            [np.sin(t * (1 + 0.1 * j)), 0.5 * np.cos(0.7 * t + j), 0.2 * np.sin(t)], axis=-1
        )
        v += np.deg2rad(1.0) * rng.normal(size=(n, 3))
        q[:, j] = Q.exp_map(v)
    return Motion(NAMES, PARENTS, Q.make_continuous(q), 1 / 100, path=f"take{seed}.bvh")


@pytest.fixture(scope="module")
def models() -> ModelSet:
    return ModelSet.train([synth(800, 0)], n_jobs=1, method="paper", **SMALL)


def corrupt(m: Motion, cells: dict[int, slice], angle_deg: float = 150.0) -> Motion:
    q = m.quaternions.copy()
    for j, frames in cells.items():
        q[frames, j] = Q.multiply(q[frames, j], Q.exp_map([0.0, 0.0, np.deg2rad(angle_deg)]))
    return Motion(m.joint_names, m.parents, q, m.frame_time, valid=m.valid.copy(), path=m.path)


def test_table_columns_dtypes_and_order(models):
    m = synth(120, 1)
    _, table = clean(m, models)
    assert list(table.columns) == FRAMES_COLUMNS
    assert {c: str(t) for c, t in table.dtypes.items()} == FRAMES_DTYPES
    assert len(table) == m.n_frames * 3
    # frame-major rows
    assert table.frame.tolist()[:6] == [0, 0, 0, 1, 1, 1]
    assert table.joint.tolist()[:3] == ["Thigh", "Shin", "Foot"]
    assert (table.file == "take1.bvh").all()
    assert not table.novel.any()
    thr = {j: models[j].threshold_deg for j in models.joint_names}
    assert np.allclose(table.threshold, table.joint.map(thr))
    _, labelled = clean(m, models, file="batch/take1.bvh")
    assert (labelled.file == "batch/take1.bvh").all()


def test_valid_cells_bitwise_unchanged_and_invalid_corrected(models):
    m = synth(300, 2)
    bad = corrupt(m, {1: slice(40, 41), 2: slice(100, 130), 3: slice(200, 205)})
    cleaned, table = clean(bad, models)
    flagged = np.zeros((bad.n_frames, bad.n_joints), dtype=bool)
    rows = table[table.corrected]
    flagged[rows.frame.to_numpy(), [NAMES.index(j) for j in rows.joint]] = True
    # every corrupted cell was flagged and corrected
    assert flagged[40, 1] and flagged[100:130, 2].all() and flagged[200:205, 3].all()
    np.testing.assert_array_equal(cleaned.changed, flagged)
    # untouched cells: bitwise equal (the root, never modelled, included)
    keep = ~flagged
    assert np.array_equal(cleaned.quaternions[keep], bad.quaternions[keep])
    assert cleaned.quaternions is not bad.quaternions
    assert not bad.changed.any()  # the input is not modified
    # corrected cells pass the test and moved towards the learned region
    damaged = bad.quaternions != m.quaternions
    for j in (1, 2, 3):
        jm = models[NAMES[j]]
        f = np.flatnonzero(flagged[:, j])
        assert jm.map.is_valid(jm.align(cleaned.quaternions[f, j])).all()
        f = np.flatnonzero(flagged[:, j] & damaged[:, j].any(-1))
        before = Q.angle(bad.quaternions[f, j], m.quaternions[f, j])
        after = Q.angle(cleaned.quaternions[f, j], m.quaternions[f, j])
        assert (after < before).all()
    assert (rows.correction_deg > 0).all()
    assert (rows.distance > rows.threshold).all()
    assert (rows.halvings > 0).all()
    ok = table[table.valid]
    assert (ok.correction_deg == 0).all() and (ok.halvings == 0).all()
    assert (ok.distance <= ok.threshold + 1e-9).all()


def test_gaps_stay_gaps(models):
    m = synth(200, 3)
    q = m.quaternions.copy()
    valid = m.valid.copy()
    q[50:70, 2] = np.nan
    valid[50:70, 2] = False
    valid[0, 1] = False  # masked but finite: still a gap, never tested
    gappy = Motion(NAMES, PARENTS, q, m.frame_time, valid=valid)
    cleaned, table = clean(gappy, models)
    g = table[table.gap]
    assert len(g) == 21
    assert set(zip(g.frame, g.joint, strict=True)) == {(0, "Thigh")} | {
        (f, "Shin") for f in range(50, 70)
    }
    assert g.distance.isna().all() and g.correction_deg.isna().all()
    assert not (g.valid | g.corrected | g.unresolved).any()
    assert (g.halvings == 0).all()
    np.testing.assert_array_equal(cleaned.valid, gappy.valid)
    assert np.isnan(cleaned.quaternions[50:70, 2]).all()
    assert np.array_equal(cleaned.quaternions[0, 1], gappy.quaternions[0, 1])
    assert not cleaned.changed[~valid].any()
    s = summarize(table)
    assert s.set_index("joint").gaps.to_dict() == {"Thigh": 1, "Shin": 20, "Foot": 0}


def test_unresolved_is_marked_and_not_written(models):
    """A correction that fails the test is reported and the cell keeps its value."""
    m = corrupt(synth(100, 4), {2: slice(10, 20)})
    strict = ModelSet(models.skeleton, dict(models.models), models.manifest)
    shin = models["Shin"]
    # A map whose threshold nothing can pass: every correction fails its own test.
    jm = copy.copy(shin)
    jm.map = copy.deepcopy(shin.map)
    set_threshold(jm.map, -1.0)
    strict.models["Shin"] = jm
    cleaned, table = clean(m, strict)
    shin_rows = table[table.joint == "Shin"]
    assert shin_rows.unresolved.all()
    assert not shin_rows.corrected.any() and not shin_rows.valid.any()
    assert (shin_rows.correction_deg == 0).all()
    assert (shin_rows.halvings > 0).all()
    assert np.array_equal(cleaned.quaternions[:, 2], m.quaternions[:, 2])
    assert not cleaned.changed[:, 2].any()
    assert summarize(table).set_index("joint").unresolved["Shin"] == 100


def test_joint_subset(models):
    m = corrupt(synth(100, 5), {1: slice(10, 12), 3: slice(10, 12)})
    cleaned, table = clean(m, models, joints=["Foot"])
    assert set(table.joint) == {"Foot"}
    assert len(table) == 100
    assert not cleaned.changed[:, 1].any()
    assert cleaned.changed[10:12, 3].all()
    with pytest.raises(MocapError, match="'Toe'"):
        clean(m, models, joints=["Toe"])
    with pytest.raises(MocapError, match="'Root' is not modelled"):
        clean(m, models, joints=["Root"])


def test_aliases_rename_joints_of_the_take(models):
    m = corrupt(synth(100, 7), {2: slice(30, 35)})
    names = ["Root", "Thigh", "Knee", "Foot"]
    other = Motion(names, PARENTS, m.quaternions, m.frame_time, path="other.bvh")
    with pytest.raises(SkeletonMismatchError, match=r"missing Shin; extra Knee"):
        clean(other, models)
    cleaned, table = clean(other, models, aliases={"Knee": "Shin"})
    _, expected = clean(m, models)
    assert set(table.joint) == {"Thigh", "Shin", "Foot"}  # model names
    cols = [c for c in table.columns if c != "file"]
    assert table[cols].equals(expected[cols])
    assert cleaned.changed[30:35, 2].all()
    assert cleaned.joint_names == names  # the take keeps its own names
    with pytest.raises(MocapError, match="'Ankle'"):
        clean(other, models, aliases={"Ankle": "Foot"})
    with pytest.raises(MocapError, match="same name: Foot"):
        clean(other, models, aliases={"Knee": "Foot"})


def test_nothing_to_correct_returns_an_equal_copy(models):
    m = synth(800, 0)  # the training take itself
    cleaned, table = clean(m, models)
    assert table.valid.all() and not table.corrected.any()
    assert np.array_equal(cleaned.quaternions, m.quaternions)
    assert not cleaned.changed.any()


def test_node_coverage(models):
    m = synth(300, 6)
    _, table = clean(m, models)
    cov = table.attrs["node_coverage"]
    assert set(cov) == {("take6.bvh", j) for j in models.joint_names}
    assert all(0.0 < v <= 1.0 for v in cov.values())
    assert node_coverage(m, models) == cov
    s = summarize(table)
    assert (s.node_coverage > 0).all()
    _, t2 = clean(m, models, coverage=False)
    assert t2.attrs["node_coverage"] == {}


def test_empty_motion(models):
    m = Motion(NAMES, PARENTS, np.empty((0, 4, 4)), 0.01)
    cleaned, table = clean(m, models)
    assert len(table) == 0 and list(table.columns) == FRAMES_COLUMNS
    assert cleaned.n_frames == 0
    assert isinstance(table, pd.DataFrame)


# ------------------------------------------------------------------ default mode + temporal evidence


@pytest.fixture(scope="module")
def default_models() -> ModelSet:
    return ModelSet.train([synth(800, 0), synth(400, 5)], n_jobs=1, method="default", **SMALL)


def test_default_model_set_calibrates_by_take_blocks(default_models):
    entry = default_models.manifest["joints"]["Thigh"]
    cal = entry["calibration"]
    assert entry["method"] == "default"
    assert cal["leave_out"] == "±0.5 s within group" and cal["leave_out_s"] == 0.5
    assert cal["leave_out_block_max"] >= 100  # ±0.5 s at 100 Hz
    assert default_models["Thigh"].map.threshold_ == pytest.approx(cal["epsilon"])


def test_temporal_flip_and_run_corrected_smooth_novel_reported(default_models):
    m = synth(300, 2)
    q = m.quaternions.copy()
    q[40, 1] = Q.multiply(q[40, 1], Q.exp_map([0.0, 0.0, np.deg2rad(150.0)]))  # one-frame flip
    q[100:130, 2] = Q.multiply(q[100:130, 2], Q.exp_map([np.deg2rad(120.0), 0.0, 0.0]))  # a run
    # smooth novel motion: the foot drifts slowly out of its trained range and back
    ramp = np.deg2rad(70.0) * np.sin(np.linspace(0.0, np.pi, 120))
    q[150:270, 3] = Q.multiply(q[150:270, 3], Q.exp_map(np.outer(ramp, [0.0, 1.0, 0.0])))
    bad = Motion(m.joint_names, m.parents, q, m.frame_time, valid=m.valid.copy(), path=m.path)
    cleaned, table = clean(bad, default_models)
    assert table.attrs["temporal"]["jump_min_deg"] > 0
    cell = table.set_index(["frame", "joint"])
    assert cell.loc[(40, "Thigh"), "corrected"] and not cell.loc[(40, "Thigh"), "novel"]
    run = table[(table.joint == "Shin") & table.frame.between(100, 129)]
    assert run.corrected.all() and not run.novel.any()
    foot = table[(table.joint == "Foot") & table.frame.between(150, 269)]
    assert foot.novel.any() and not foot.corrected.any()
    assert (foot[foot.novel].valid == False).all()  # noqa: E712 - novel is not valid
    np.testing.assert_array_equal(cleaned.quaternions[150:270, 3], bad.quaternions[150:270, 3])
    # the corrected run is near the original and joins its neighbours without a jump
    err = np.degrees(Q.angle(cleaned.quaternions[100:130, 2], m.quaternions[100:130, 2]))
    assert err.max() < 10.0
    track = cleaned.quaternions[98:133, 2]
    steps = np.degrees(Q.angle(track[:-1], track[1:]))
    assert steps.max() < 10.0
    assert np.degrees(Q.angle(cleaned.quaternions[40, 1], m.quaternions[40, 1])) < 10.0
    # correct_novel=True also corrects the novel cells
    _, table2 = clean(bad, default_models, correct_novel=True)
    foot2 = table2[(table2.joint == "Foot") & table2.frame.between(150, 269)]
    assert foot2[foot2.novel].corrected.all()
    # temporal=False: the map alone, nothing novel, every failing cell corrected
    _, plain = clean(bad, default_models, temporal=False)
    assert not plain.novel.any()
    assert (plain.corrected | plain.valid | plain.unresolved).all()


def test_default_model_set_save_load_cleans_the_same(default_models, tmp_path):
    assert default_models.manifest["cleanup"]["temporal"]["jump_min_deg"] > 0
    default_models.save(tmp_path / "models")
    back = ModelSet.load(tmp_path / "models")
    assert back["Shin"].map.method == "default"
    m = synth(200, 7)
    q = m.quaternions.copy()
    q[60:70, 2] = Q.multiply(q[60:70, 2], Q.exp_map([np.deg2rad(120.0), 0.0, 0.0]))
    bad = Motion(m.joint_names, m.parents, q, m.frame_time, valid=m.valid.copy(), path=m.path)
    a_motion, a = clean(bad, default_models)
    b_motion, b = clean(bad, back)
    pd.testing.assert_frame_equal(a, b)
    np.testing.assert_array_equal(a_motion.quaternions, b_motion.quaternions)
    assert a.corrected.sum() >= 10


# ------------------------------------------- temporal rule: excursions that jump back (analytic)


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
    group, left, right, back = excursions(x, np.arange(x.shape[0]), frame_time)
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
    assert STRONG_MIN_DEG == 15.0 and STRONG_FACTOR == 10.0  # the cases are set on these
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


def test_in_region_jump_excursion_is_corrected_and_joins_its_neighbours(default_models):
    # A time-shift glitch: frames 100..103 of the shin hold the poses of frames 130..133 (in the
    # learned region by construction), so the region test alone passes them; the temporal rule
    # sees two strong jumps (86° and 103° against steps of ~3°) whose offsets agree.
    m = synth(300, 2)
    q = m.quaternions.copy()
    q[100:104, 2] = m.quaternions[130:134, 2]
    bad = Motion(m.joint_names, m.parents, q, m.frame_time, valid=m.valid.copy(), path=m.path)
    _, plain = clean(bad, default_models, temporal=False)
    shin = (plain.joint == "Shin") & plain.frame.between(100, 103)
    assert plain[shin].valid.all()  # the premise: inside the learned region
    cleaned, table = clean(bad, default_models)
    run = table[(table.joint == "Shin") & table.frame.between(100, 103)]
    assert run.corrected.all() and not run.valid.any() and not run.novel.any()
    assert table.corrected.sum() == 4  # nothing else
    assert table.attrs["temporal"]["strong_factor"] == STRONG_FACTOR
    err = np.degrees(Q.angle(cleaned.quaternions[100:104, 2], m.quaternions[100:104, 2]))
    was = np.degrees(Q.angle(bad.quaternions[100:104, 2], m.quaternions[100:104, 2]))
    assert err.max() < 5.0 and (err < was).all()
    track = cleaned.quaternions[97:108, 2]
    assert np.degrees(Q.angle(track[:-1], track[1:])).max() < 6.0  # joins without a jump
    # without the jump-back evidence (an unreachable floor) the run is left alone
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(cleanup, "STRONG_MIN_DEG", 1e9)
        _, without = clean(bad, default_models)
    assert not without.corrected.any()


@pytest.mark.parametrize("speed", [3.0, 6.0])
def test_fast_smooth_take_is_not_flagged(default_models, speed):
    # The trained curve run 3x / 6x faster (steps up to 13° / 22° per frame at 100 Hz): much of
    # it is novel, none of it is a glitch.
    fast = synth(300, 2, speed=speed)
    x = Q.make_continuous(fast.quaternions[:, 1])
    assert np.degrees(Q.angle(x[:-1], x[1:])).max() > 10.0  # fast: > 1000°/s at 100 Hz
    cleaned, table = clean(fast, default_models)
    assert not table.corrected.any()
    assert (table.valid | table.novel).all()  # nothing flagged invalid
    assert not cleaned.changed.any()
