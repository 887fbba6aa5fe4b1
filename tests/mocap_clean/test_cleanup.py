"""clean(): the frames table, untouched valid cells, gaps, unresolved corrections, joint subsets;
the temporal rule on local-method models (excursions that jump back, also inside the learned
region; one-sided excursions); what happens to novel cells (novel="report" or "correct")."""

from __future__ import annotations

import copy

import numpy as np
import pandas as pd
import pytest

from mocap_clean import MocapError, ModelSet, Motion, SkeletonMismatchError, clean
from mocap_clean.cleanup import FRAMES_DTYPES, NOVEL_MODES, node_coverage
from mocap_clean.models import set_threshold
from mocap_clean.reports import FRAMES_COLUMNS, summarize
from rigidmap import quaternion as Q
from rigidmap.temporal import TemporalRule

SMALL = {"n_nodes": 300, "max_epochs": 5}
NAMES = ["Root", "Thigh", "Shin", "Foot"]
PARENTS = [-1, 0, 1, 2]


def synth(n: int, seed: int, speed: float = 1.0, t: np.ndarray | None = None) -> Motion:
    """A 100 Hz take; ``speed`` runs through the same poses that many times faster (``t``: the
    curve's parameter at each frame instead)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 6 * np.pi * speed, n) if t is None else t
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
    table = clean(m, models).frames
    assert list(table.columns) == FRAMES_COLUMNS
    assert {c: str(t) for c, t in table.dtypes.items()} == FRAMES_DTYPES
    assert len(table) == m.n_frames * 3
    # frame-major rows
    assert table.frame.tolist()[:6] == [0, 0, 0, 1, 1, 1]
    assert table.joint.tolist()[:3] == ["Thigh", "Shin", "Foot"]
    assert (table.file == "take1.bvh").all()
    assert not table.novel.any() and not table.one_sided.any()
    thr = {j: models[j].threshold_deg for j in models.joint_names}
    assert np.allclose(table.threshold, table.joint.map(thr))
    labelled = clean(m, models, file="batch/take1.bvh").frames
    assert (labelled.file == "batch/take1.bvh").all()


def test_valid_cells_bitwise_unchanged_and_invalid_corrected(models):
    m = synth(300, 2)
    bad = corrupt(m, {1: slice(40, 41), 2: slice(100, 130), 3: slice(200, 205)})
    result = clean(bad, models)
    cleaned, table = result.motion, result.frames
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
    result = clean(gappy, models)
    cleaned, table = result.motion, result.frames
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
    result = clean(m, strict)
    cleaned, table = result.motion, result.frames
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
    result = clean(m, models, joints=["Foot"])
    cleaned, table = result.motion, result.frames
    assert set(table.joint) == {"Foot"}
    assert len(table) == 100
    assert not cleaned.changed[:, 1].any()
    assert cleaned.changed[10:12, 3].all()
    with pytest.raises(MocapError, match="'Toe'"):
        clean(m, models, joints=["Toe"])
    with pytest.raises(MocapError, match="'Root' is not modelled"):
        clean(m, models, joints=["Root"])


def test_progress_is_called_after_every_joint_and_changes_nothing(models):
    m = corrupt(synth(100, 5), {1: slice(10, 12)})
    calls = []
    result = clean(m, models, progress=lambda *a: calls.append(a))
    names = list(result.frames.joint.unique())
    assert calls == [(k + 1, len(names), name) for k, name in enumerate(names)]
    pd.testing.assert_frame_equal(result.frames, clean(m, models).frames)


def test_aliases_rename_joints_of_the_take(models):
    m = corrupt(synth(100, 7), {2: slice(30, 35)})
    names = ["Root", "Thigh", "Knee", "Foot"]
    other = Motion(names, PARENTS, m.quaternions, m.frame_time, path="other.bvh")
    with pytest.raises(SkeletonMismatchError, match=r"missing Shin; extra Knee"):
        clean(other, models)
    result = clean(other, models, aliases={"Knee": "Shin"})
    cleaned, table = result.motion, result.frames
    expected = clean(m, models).frames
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
    result = clean(m, models)
    cleaned, table = result.motion, result.frames
    assert table.valid.all() and not table.corrected.any()
    assert np.array_equal(cleaned.quaternions, m.quaternions)
    assert not cleaned.changed.any()


def test_node_coverage(models):
    m = synth(300, 6)
    result = clean(m, models)
    cov = result.coverage
    assert set(cov) == set(models.joint_names)
    assert all(0.0 < v <= 1.0 for v in cov.values())
    assert node_coverage(m, models) == cov
    s = summarize(result.frames, {"take6.bvh": cov})
    assert (s.node_coverage > 0).all()
    assert summarize(result.frames).node_coverage.isna().all()  # not given: NaN
    assert clean(m, models, coverage=False).coverage == {}
    assert result.frames.attrs == {}


def test_empty_motion(models):
    m = Motion(NAMES, PARENTS, np.empty((0, 4, 4)), 0.01)
    result = clean(m, models)
    cleaned, table = result.motion, result.frames
    assert len(table) == 0 and list(table.columns) == FRAMES_COLUMNS
    assert cleaned.n_frames == 0
    assert isinstance(table, pd.DataFrame)


# ------------------------------------------------------------------ default mode + temporal evidence


@pytest.fixture(scope="module")
def default_models() -> ModelSet:
    return ModelSet.train([synth(800, 0), synth(400, 5)], n_jobs=1, method="local", **SMALL)


def test_default_model_set_calibrates_by_take_blocks(default_models):
    entry = default_models.manifest["joints"]["Thigh"]
    cal = entry["calibration"]
    assert entry["method"] == "local"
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
    result = clean(bad, default_models)
    cleaned, table = result.motion, result.frames
    assert result.temporal["jump_min_deg"] == TemporalRule().jump_min_deg > 0
    assert result.temporal["enabled"] == "local-method maps"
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
    # temporal=False: the map alone, nothing novel, every failing cell corrected
    plain = clean(bad, default_models, temporal=False).frames
    assert not plain.novel.any()
    assert (plain.corrected | plain.valid | plain.unresolved).all()


def _novel_take() -> tuple[Motion, Motion]:
    """The clean take and one with a flip, a run and a smooth novel stretch of the foot."""
    m = synth(300, 2)
    q = m.quaternions.copy()
    q[40, 1] = Q.multiply(q[40, 1], Q.exp_map([0.0, 0.0, np.deg2rad(150.0)]))
    q[100:130, 2] = Q.multiply(q[100:130, 2], Q.exp_map([np.deg2rad(120.0), 0.0, 0.0]))
    ramp = np.deg2rad(70.0) * np.sin(np.linspace(0.0, np.pi, 120))
    q[150:270, 3] = Q.multiply(q[150:270, 3], Q.exp_map(np.outer(ramp, [0.0, 1.0, 0.0])))
    return m, Motion(m.joint_names, m.parents, q, m.frame_time, valid=m.valid.copy(), path=m.path)


def test_novel_correct_corrects_the_novel_cells_report_leaves_them(default_models):
    _, bad = _novel_take()
    assert NOVEL_MODES == ("report", "correct")
    reported = clean(bad, default_models)  # novel="report", the default
    fixed = clean(bad, default_models, novel="correct")
    a, b = reported.frames, fixed.frames
    assert reported.temporal["novel_mode"] == "report" and not reported.temporal["correct_novel"]
    assert fixed.temporal["novel_mode"] == "correct" and fixed.temporal["correct_novel"]
    assert fixed.temporal["novel"] == reported.temporal["novel"]  # the rule's words stay
    novel = a.novel.to_numpy()
    assert novel.sum() > 10
    # the same cells are novel, valid and one-sided in both modes: only what is done differs
    for c in ("novel", "valid", "gap", "one_sided"):
        np.testing.assert_array_equal(b[c].to_numpy(), a[c].to_numpy(), err_msg=c)
    # report: novel cells are not corrected and stay bitwise as they were
    assert not a[a.novel].corrected.any() and not a[a.novel].unresolved.any()
    assert (a[a.novel].correction_deg == 0).all()
    shape = (bad.n_frames, 3)
    cells = novel.reshape(shape)
    joints = np.array([1, 2, 3])
    rows, cols = np.nonzero(cells)
    np.testing.assert_array_equal(
        reported.motion.quaternions[rows, joints[cols]], bad.quaternions[rows, joints[cols]]
    )
    assert not reported.motion.changed[rows, joints[cols]].any()
    # correct: every novel cell is corrected (or unresolved), still marked novel
    nb = b[b.novel]
    assert (nb.corrected | nb.unresolved).all() and nb.corrected.sum() > 10
    assert (nb[nb.corrected].correction_deg > 0).all() and not nb.valid.any()
    done = rows[nb.corrected.to_numpy()], joints[cols[nb.corrected.to_numpy()]]
    assert fixed.motion.changed[done].all()
    jm = default_models["Foot"]
    foot = np.flatnonzero(cells[:, 2] & b.corrected.to_numpy().reshape(shape)[:, 2])
    assert jm.map.is_valid(jm.align(fixed.motion.quaternions[foot, 3])).all()
    # the glitches are corrected the same way in both modes, bitwise
    glitch = ~novel
    np.testing.assert_array_equal(b.corrected[glitch], a.corrected[glitch])
    other = ~cells
    np.testing.assert_array_equal(
        fixed.motion.quaternions[:, 1:][other], reported.motion.quaternions[:, 1:][other]
    )
    # summary: novel corrected counted apart, also inside corrected
    s = summarize(b).set_index("joint")
    assert s.loc["Foot", "novel_corrected"] == nb[nb.joint == "Foot"].corrected.sum() > 0
    assert (summarize(a).novel_corrected == 0).all()
    with pytest.raises(ValueError, match="novel"):
        clean(bad, default_models, novel="fix")


def test_correct_novel_flag_is_deprecated_for_novel(default_models):
    _, bad = _novel_take()
    fixed = clean(bad, default_models, novel="correct").frames
    with pytest.warns(DeprecationWarning, match='novel="correct"'):
        old = clean(bad, default_models, correct_novel=True).frames
    pd.testing.assert_frame_equal(old, fixed)
    with pytest.warns(DeprecationWarning):
        off = clean(bad, default_models, correct_novel=False).frames
    pd.testing.assert_frame_equal(off, clean(bad, default_models).frames)
    with pytest.raises(ValueError, match="contradicts"), pytest.warns(DeprecationWarning):
        clean(bad, default_models, novel="correct", correct_novel=False)


def test_one_sided_excursions_at_the_edge_and_before_a_gap(default_models):
    m = synth(300, 2)
    q = m.quaternions.copy()
    valid = m.valid.copy()
    turn = Q.exp_map([np.deg2rad(120.0), 0.0, 0.0])
    q[40, 1] = Q.multiply(q[40, 1], Q.exp_map([0.0, 0.0, np.deg2rad(150.0)]))  # two-sided
    q[288:, 2] = Q.multiply(q[288:, 2], turn)  # a glitch that runs into the last frame
    q[150:160, 3] = Q.multiply(q[150:160, 3], turn)  # a glitch that runs into a gap
    q[160:170, 3] = np.nan
    valid[160:170, 3] = False
    bad = Motion(m.joint_names, m.parents, q, m.frame_time, valid=valid, path=m.path)
    plain = clean(bad, default_models, temporal=False).frames
    assert not plain.one_sided.any()  # no temporal rule, no excursions
    table = clean(bad, default_models).frames
    one = table[table.one_sided]
    assert set(zip(one.frame, one.joint, strict=True)) == {(f, "Shin") for f in range(288, 300)} | {
        (f, "Foot") for f in range(150, 160)
    }
    assert (one.corrected | one.unresolved).all() and not (one.valid | one.novel | one.gap).any()
    cell = table.set_index(["frame", "joint"])
    assert cell.loc[(40, "Thigh"), "corrected"] and not cell.loc[(40, "Thigh"), "one_sided"]
    # exactly the glitch cells are corrected, one-sided or not
    assert table.corrected.sum() == 1 + 12 + 10
    s = summarize(table).set_index("joint")
    assert s.one_sided.to_dict() == {"Thigh": 0, "Shin": 12, "Foot": 10}


def test_default_model_set_save_load_cleans_the_same(default_models, tmp_path):
    assert default_models.manifest["cleanup"]["temporal"] == TemporalRule().record()
    default_models.save(tmp_path / "models")
    back = ModelSet.load(tmp_path / "models")
    assert back["Shin"].map.boundary_ is not None
    m = synth(200, 7)
    q = m.quaternions.copy()
    q[60:70, 2] = Q.multiply(q[60:70, 2], Q.exp_map([np.deg2rad(120.0), 0.0, 0.0]))
    bad = Motion(m.joint_names, m.parents, q, m.frame_time, valid=m.valid.copy(), path=m.path)
    result = clean(bad, default_models)
    a_motion, a = result.motion, result.frames
    result = clean(bad, back)
    b_motion, b = result.motion, result.frames
    pd.testing.assert_frame_equal(a, b)
    np.testing.assert_array_equal(a_motion.quaternions, b_motion.quaternions)
    assert a.corrected.sum() >= 10


def test_in_region_jump_excursion_is_corrected_and_joins_its_neighbours(default_models):
    # A time-shift glitch: frames 100..103 of the shin hold the poses of frames 130..133 (in the
    # learned region by construction), so the region test alone passes them; the temporal rule
    # sees two strong jumps (86° and 103° against steps of ~3°) whose offsets agree.
    m = synth(300, 2)
    q = m.quaternions.copy()
    q[100:104, 2] = m.quaternions[130:134, 2]
    bad = Motion(m.joint_names, m.parents, q, m.frame_time, valid=m.valid.copy(), path=m.path)
    plain = clean(bad, default_models, temporal=False).frames
    shin = (plain.joint == "Shin") & plain.frame.between(100, 103)
    assert plain[shin].valid.all()  # the premise: inside the learned region
    result = clean(bad, default_models)
    cleaned, table = result.motion, result.frames
    run = table[(table.joint == "Shin") & table.frame.between(100, 103)]
    assert run.corrected.all() and not run.valid.any() and not run.novel.any()
    assert table.corrected.sum() == 4  # nothing else
    assert result.temporal["strong_factor"] == TemporalRule().strong_factor
    err = np.degrees(Q.angle(cleaned.quaternions[100:104, 2], m.quaternions[100:104, 2]))
    was = np.degrees(Q.angle(bad.quaternions[100:104, 2], m.quaternions[100:104, 2]))
    assert err.max() < 5.0 and (err < was).all()
    track = cleaned.quaternions[97:108, 2]
    assert np.degrees(Q.angle(track[:-1], track[1:])).max() < 6.0  # joins without a jump
    # without the jump-back evidence (an unreachable floor) the run is left alone
    without = clean(bad, default_models, rule=TemporalRule(strong_min_deg=1e9)).frames
    assert not without.corrected.any()


@pytest.mark.parametrize("speed", [3.0, 6.0])
def test_fast_smooth_take_is_not_flagged(default_models, speed):
    # The trained curve run 3x / 6x faster (steps up to 13° / 22° per frame at 100 Hz): much of
    # it is novel, none of it is a glitch.
    fast = synth(300, 2, speed=speed)
    x = Q.make_continuous(fast.quaternions[:, 1])
    assert np.degrees(Q.angle(x[:-1], x[1:])).max() > 10.0  # fast: > 1000°/s at 100 Hz
    result = clean(fast, default_models)
    cleaned, table = result.motion, result.frames
    assert not table.corrected.any()
    assert (table.valid | table.novel).all()  # nothing flagged invalid
    assert not cleaned.changed.any()


def _arms(n: int, seed: int) -> Motion:
    """A 100 Hz take of two mirror arms moving differently (and a root)."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 6 * np.pi, n)
    q = np.empty((n, 3, 4))
    q[:, 0] = Q.identity(n)
    for j, (span, phase, tilt) in ((1, (50.0, 0.0, 40.0)), (2, (35.0, 1.3, -40.0))):
        v = np.deg2rad(span) * np.stack([np.sin(t + phase), 0.4 * np.cos(t), 0 * t], axis=-1)
        v[:, 2] += np.deg2rad(tilt)
        q[:, j] = Q.exp_map(v + np.deg2rad(0.5) * rng.normal(size=(n, 3)))
    return Motion(["Root", "LeftArm", "RightArm"], [-1, 0, 0], Q.make_continuous(q), 1 / 100)


def test_a_labelling_swap_is_swapped_back():
    ms = ModelSet.train([_arms(800, 0)], n_jobs=1, method="local", **SMALL)
    m = _arms(400, 1)
    q = m.quaternions.copy()
    q[150:200, 1], q[150:200, 2] = m.quaternions[150:200, 2], m.quaternions[150:200, 1]
    bad = Motion(m.joint_names, m.parents, q, m.frame_time)
    result = clean(bad, ms)
    table = result.frames
    swapped = table[table.frame.between(150, 199)]
    assert swapped.corrected.all() and not swapped.novel.any()
    assert (swapped.correction_deg > 10).all()
    err = np.degrees(Q.angle(result.motion.quaternions[:, 1:], m.quaternions[:, 1:]))
    assert err.max() < 1e-6
    # Without the temporal rule the region test alone moves them to its boundary, not back.
    plain = clean(bad, ms, temporal=False).motion.quaternions[150:200, 1:]
    assert np.degrees(Q.angle(plain, m.quaternions[150:200, 1:])).min() > 1.0
    # The same take without a swap: nothing changes.
    assert not clean(m, ms).frames.corrected.any()


def _swap(m: Motion, frames: slice) -> Motion:
    q = m.quaternions.copy()
    q[frames, 1], q[frames, 2] = m.quaternions[frames, 2], m.quaternions[frames, 1]
    return Motion(m.joint_names, m.parents, q, m.frame_time)


def test_a_swap_from_the_take_start_is_swapped_back_on_one_sided_evidence():
    # The labels are wrong from the first frame to frame 59: one toggle only. The region test
    # fails the exchanged arms (their regions are apart), so they are swapped back, one-sided.
    ms = ModelSet.train([_arms(800, 0)], n_jobs=1, method="local", **SMALL)
    m = _arms(400, 1)
    table = clean(_swap(m, slice(0, 60)), ms).frames
    start = table[table.frame < 60]
    assert start.corrected.all() and start.one_sided.all()
    assert not table[table.frame >= 60].corrected.any()


def test_a_stretch_to_the_take_edge_left_by_a_missed_toggle_is_not_swapped():
    # A swap of frames 150-199 whose end toggle is hidden (the labels cross back over a gap of
    # the tracks, where no toggle is seen): one toggle, so the state held by fewer frames, the
    # clean frames 0-149, would be "swapped"; the region test passes them as they are and fails
    # them exchanged, so the clean stretches are left alone.
    ms = ModelSet.train([_arms(800, 0)], n_jobs=1, method="local", **SMALL)
    m = _arms(400, 1)
    bad = _swap(m, slice(150, 200))
    valid = bad.valid.copy()
    valid[199:201, 1:] = False  # the end toggle falls in a gap of both arms
    bad = Motion(bad.joint_names, bad.parents, bad.quaternions, bad.frame_time, valid=valid)
    table = clean(bad, ms).frames
    clean_part = table[~table.frame.between(150, 200) & (table.joint != "Root")]
    assert not clean_part.corrected.any() and not clean_part.one_sided.any()


def _turning_arms(n: int, apart_deg: np.ndarray) -> Motion:
    """Two mirror joints turning about z at 3°/frame, ``apart_deg`` (per frame) apart."""
    t = np.arange(n, dtype=float)
    z = np.array([0.0, 0.0, 1.0])
    q = np.empty((n, 3, 4))
    q[:, 0] = Q.identity(n)
    q[:, 1] = Q.exp_map(np.outer(np.deg2rad(3.0 * t), z))
    q[:, 2] = Q.exp_map(np.outer(np.deg2rad(3.0 * t + apart_deg), z))
    return Motion(["Root", "LeftArm", "RightArm"], [-1, 0, 0], q, 1 / 100)


def _tilted_turns(n: int, seed: int) -> Motion:
    """Both arms anywhere about z, tilted about x and y by up to 25°: a region that holds every
    rotation of :func:`_turning_arms`."""
    rng = np.random.default_rng(seed)
    q = np.empty((n, 3, 4))
    q[:, 0] = Q.identity(n)
    for j in (1, 2):
        turn = Q.exp_map(np.outer(rng.uniform(-np.pi, np.pi, n), [0.0, 0.0, 1.0]))
        tilt = np.deg2rad(25.0) * rng.uniform(-1, 1, (n, 3)) * [1.0, 1.0, 0.0]
        q[:, j] = Q.multiply(turn, Q.exp_map(tilt))
    return Motion(["Root", "LeftArm", "RightArm"], [-1, 0, 0], q, 1 / 100)


def test_a_swap_entered_where_the_joints_are_close_is_swapped_back():
    # Entered 12° apart (crossing over is a third of the straight steps: no strong toggle), left
    # 60° apart (strong). Both arms' regions hold either rotation, so the region test cannot
    # tell; the strong toggle and the weaker one bound the stretch.
    t = np.arange(600, dtype=float)
    apart = np.interp(t, [0.0, 200.0, 260.0, 600.0], [12.0, 12.0, 60.0, 60.0])
    ms = ModelSet.train([_tilted_turns(4000, 0)], n_jobs=1, method="local", **SMALL)
    m = _turning_arms(600, apart)
    bad = _swap(m, slice(200, 260))
    assert not clean(bad, ms, temporal=False).frames.corrected.any()  # the premise
    result = clean(bad, ms)
    table = result.frames
    arms = table.joint != "Root"
    assert table[arms & table.frame.between(200, 259)].corrected.all()
    assert not table[arms & ~table.frame.between(200, 259)].corrected.any()
    err = np.degrees(Q.angle(result.motion.quaternions[:, 1:], m.quaternions[:, 1:]))
    assert err.max() < 1e-6
    assert not clean(m, ms).frames.corrected.any()


def test_two_swaps_of_a_pair_with_one_toggle_weak_are_both_swapped_back():
    # Swaps 300-359 (entered 12° apart: no strong toggle) and 400-439: counting the strong
    # toggles alone would take the clean frames 360-399 between them for the swapped ones.
    t = np.arange(600, dtype=float)
    apart = np.interp(t, [0.0, 300.0, 360.0, 600.0], [12.0, 12.0, 60.0, 60.0])
    ms = ModelSet.train([_tilted_turns(4000, 0)], n_jobs=1, method="local", **SMALL)
    m = _turning_arms(600, apart)
    bad = _swap(_swap(m, slice(300, 360)), slice(400, 440))
    result = clean(bad, ms)
    table = result.frames
    arms = table.joint != "Root"
    swapped = table.frame.between(300, 359) | table.frame.between(400, 439)
    assert table[arms & swapped].corrected.all()
    assert not table[arms & ~swapped].corrected.any()
    err = np.degrees(Q.angle(result.motion.quaternions[:, 1:], m.quaternions[:, 1:]))
    assert err.max() < 1e-6


def _mirror_tilts(tilt_deg: np.ndarray, spread_deg: float = 0.0, seed: int = 0) -> Motion:
    """LeftArm tilted by ``tilt_deg`` (≥ 0) about x, RightArm by its negative; ``spread_deg``
    of random tilt about y and z (training: a blob around each arm's range)."""
    rng = np.random.default_rng(seed)
    n = tilt_deg.size
    q = np.empty((n, 3, 4))
    q[:, 0] = Q.identity(n)
    for j, sign in ((1, 1.0), (2, -1.0)):
        v = np.zeros((n, 3))
        v[:, 0] = sign * tilt_deg
        v[:, 1:] = spread_deg * rng.uniform(-1, 1, (n, 2))
        q[:, j] = Q.exp_map(np.deg2rad(v))
    return Motion(["Root", "LeftArm", "RightArm"], [-1, 0, 0], q, 1 / 100)


def test_a_swap_entered_where_the_joints_meet_is_bounded_by_the_region_test():
    # The arms meet (both untilted) at frame 200, where the swap starts: that toggle cannot be
    # seen. It ends 41° apart (a strong toggle); the frames before it fail both arms' regions as
    # they are and pass swapped back, back to where the arms meet.
    rng = np.random.default_rng(0)
    ms = ModelSet.train(
        [_mirror_tilts(rng.uniform(0, 60, 4000), 10.0)], n_jobs=1, method="local", **SMALL
    )
    m = _mirror_tilts(30.0 - 30.0 * np.cos(2 * np.pi * np.arange(400) / 200))
    bad = _swap(m, slice(200, 240))
    result = clean(bad, ms)
    table = result.frames
    arms = table.joint != "Root"
    fixed = table[arms & table.corrected]
    # Frames 200-209 hold tilts below 2°, inside both regions either way: left as they are.
    assert fixed.frame.max() == 239 and fixed.frame.min() <= 210
    assert not table[arms & ~table.frame.between(200, 239)].corrected.any()
    swapped_back = table[arms & table.frame.between(210, 239)]
    assert swapped_back.corrected.all() and swapped_back.one_sided.all()
    err = np.degrees(Q.angle(result.motion.quaternions[210:240, 1:], m.quaternions[210:240, 1:]))
    assert err.max() < 1e-6
    assert not clean(m, ms).frames.corrected.any()


def test_unseen_motion_between_two_discontinuities_stays_novel(default_models):
    # The foot leaves its trained range by a slow 80° drift, entered and left through jumps
    # about different axes: removing the jumps does not bring it back, so it is motion the
    # model has not seen (novel), not a glitch.
    m = synth(400, 3)
    q = m.quaternions.copy()
    u = np.linspace(0.0, 1.0, 150)
    drift = Q.exp_map(np.outer(np.deg2rad(80.0) * np.sin(np.pi * u), [0.0, 1.0, 0.0]))
    enter = Q.exp_map(np.outer(np.deg2rad(30.0) * (1 - u), [1.0, 0.0, 0.0]))
    leave = Q.exp_map(np.outer(np.deg2rad(30.0) * u, [0.0, 0.0, 1.0]))
    q[100:250, 3] = Q.multiply(Q.multiply(q[100:250, 3], drift), Q.multiply(enter, leave))
    bad = Motion(m.joint_names, m.parents, q, m.frame_time, valid=m.valid.copy(), path=m.path)
    foot = clean(bad, default_models).frames.query("joint == 'Foot' and 100 <= frame < 250")
    assert foot.novel.sum() > 0.5 * len(foot)
    assert not foot.corrected.any()


def _speeding_up(n: int, seed: int, switch: int, fast: float) -> Motion:
    """:func:`synth`'s curve, at its own speed up to frame ``switch``, then ``fast`` times
    faster (the same poses)."""
    rate = np.where(np.arange(n) < switch, 1.0, fast)
    return synth(n, seed, t=np.concatenate([[0.0], np.cumsum(rate[:-1])]) * 6 * np.pi / 800)


def test_a_glitch_that_ends_in_fast_motion_is_corrected_one_sided(default_models):
    # The shin is offset by 45° from frame 100, entered by a strong jump against ~3° steps; the
    # take speeds up 12x at frame 106, so the offset's return at frame 110 is one more fast step
    # (no jump). The region test fails the offset frames; the jump and the return that removing
    # the offset shortens bound them.
    m = _speeding_up(240, 4, switch=106, fast=12.0)
    x = Q.make_continuous(m.quaternions[:, 2])
    steps = np.degrees(Q.angle(x[:-1], x[1:]))
    bad = corrupt(m, {2: slice(100, 110)}, angle_deg=45.0)
    y = Q.make_continuous(bad.quaternions[:, 2])
    bad_steps = np.degrees(Q.angle(y[:-1], y[1:]))
    assert bad_steps[99] > 10 * np.median(steps[90:99])  # the jump in
    assert bad_steps[109] < 4 * np.median(steps[106:118])  # the return: within the motion's steps
    result = clean(bad, default_models)
    table = result.frames
    run = table[(table.joint == "Shin") & table.frame.between(100, 109)]
    assert run.corrected.all() and run.one_sided.all() and not run.novel.any()
    assert table.corrected.sum() == 10  # nothing else
    err = np.degrees(Q.angle(result.motion.quaternions[100:110, 2], m.quaternions[100:110, 2]))
    assert err.max() < 5.0
    # the same take without the glitch: nothing changed, nothing flagged
    as_is = clean(m, default_models)
    assert not as_is.frames.corrected.any() and not as_is.motion.changed.any()
