"""ModelSet: training on synthetic motions, constant joints, skeleton checks, save/load, determinism."""

from __future__ import annotations

import hashlib
import json
import os
import time

import numpy as np
import pytest
from conftest import FIXTURES

from mocap_clean import (
    ConfigError,
    MocapError,
    ModelError,
    ModelSet,
    Motion,
    SkeletonMismatchError,
    clean,
    read_motion,
)
from mocap_clean.models import (
    CONSTANT_THRESHOLD_FLOOR_DEG,
    FORMAT_VERSION,
    build_map,
    canonical_method,
)
from rigidmap import quaternion as Q

SMALL = {"n_nodes": 300, "max_epochs": 5}
NAMES = ["Hips", "Spine", "Head", "LArm", "LHand", "LFinger"]
PARENTS = [-1, 0, 1, 1, 3, 4]


def synth(n: int = 600, seed: int = 0, path=None, names=NAMES, parents=PARENTS) -> Motion:
    """Root random; Spine/LArm/LHand swing in cones of 20–60°; Head nearly fixed; LFinger constant."""
    rng = np.random.default_rng(seed)
    q = np.empty((n, len(names), 4))
    q[:, 0] = Q.random(n, seed=rng)
    spans = {"Spine": 20.0, "LArm": 60.0, "LHand": 30.0, "Head": 0.1}
    t = np.linspace(0, 8 * np.pi, n)
    for j, name in enumerate(names[1:], 1):
        span = spans.get(name, 0.0)
        v = np.deg2rad(span) * np.stack(
            [np.sin(t + j), np.cos(1.3 * t + j), 0.3 * np.sin(0.7 * t)], axis=-1
        )
        v += np.deg2rad(span) * 0.05 * rng.normal(size=(n, 3))
        base = Q.from_euler("ZXY", [0.0, 10.0 * j, 0.0], degrees=True)
        q[:, j] = Q.multiply(base, Q.exp_map(v))
    return Motion(list(names), parents, Q.make_continuous(q), 1 / 120, path=path)


@pytest.fixture(scope="module")
def trained() -> tuple[Motion, ModelSet]:
    m = synth()
    return m, ModelSet.train([m], n_jobs=1, **SMALL)


def test_train_models_every_joint_but_the_root(trained):
    m, models = trained
    assert models.joint_names == NAMES[1:]
    assert models.skeleton == (tuple(NAMES), tuple(PARENTS))
    for name in models.joint_names:
        jm = models[name]
        assert jm.index == NAMES.index(name)
        assert np.linalg.norm(jm.reference) == pytest.approx(1.0)
        assert jm.reference[0] >= 0
        s = jm.summary
        assert s["training_frames"] == m.n_frames
        assert s["threshold_deg"] == pytest.approx(jm.threshold_deg)
        assert s["epochs"] >= 1
        for key in ("converged", "seconds", "spread_deg", "patterns", "constant"):
            assert key in s
    assert models["LArm"].summary["spread_deg"] > 30
    man = models.manifest
    assert man["format_version"] == FORMAT_VERSION
    assert man["skeleton"] == {"names": NAMES, "parents": PARENTS}
    assert set(man["joints"]) == set(NAMES[1:])
    e = man["joints"]["LArm"]
    for key in (
        "reference",
        "layout",
        "parameters",
        "method",
        "threshold_deg",
        "training_frames",
        "seed",
    ):
        assert key in e
    json.dumps(man)  # JSON-serialisable


def test_training_frames_pass_their_own_test(trained):
    m, models = trained
    table = clean(m, models).frames
    assert table.valid.all(), table[~table.valid].groupby("joint").size()


def test_constant_joint_is_fast_and_valid(trained):
    m, models = trained
    finger = models["LFinger"]
    assert finger.summary["constant"] is True
    assert finger.summary["spread_deg"] < 1e-6
    assert finger.summary["patterns"] <= 256
    assert finger.threshold_deg == pytest.approx(CONSTANT_THRESHOLD_FLOOR_DEG)
    assert models["Head"].summary["constant"] is True  # 0.1° of wobble
    assert models["LArm"].summary["constant"] is False
    # the constant joint's frames, and the same constant rounded or slightly off, are valid
    x = m.quaternions[:, NAMES.index("LFinger")]
    assert finger.map.is_valid(finger.align(x)).all()
    off = Q.multiply(x, Q.exp_map([np.deg2rad(0.5), 0.0, 0.0]))
    assert finger.map.is_valid(finger.align(off)).all()
    far = Q.multiply(x[:5], Q.exp_map([np.deg2rad(30.0), 0.0, 0.0]))
    assert not finger.map.is_valid(finger.align(far)).any()


def test_constant_only_training_is_fast():
    m = synth(n=3000)
    t0 = time.perf_counter()
    models = ModelSet.train([m], joints=["LFinger", "Head"], n_jobs=1, n_nodes=2000, max_epochs=50)
    assert time.perf_counter() - t0 < 10.0
    assert models["LFinger"].summary["seconds"] < 5.0


def test_explicit_joints_and_root(trained):
    m, _ = trained
    models = ModelSet.train([m], joints=["LHand", "Hips"], n_jobs=1, **SMALL)
    assert models.joint_names == ["Hips", "LHand"]  # skeleton order
    models = ModelSet.train([m], exclude_root=False, n_jobs=1, **SMALL)
    assert models.joint_names == NAMES


def test_unknown_joint(trained):
    m, models = trained
    with pytest.raises(MocapError, match="'Tail'"):
        ModelSet.train([m], joints=["Tail"], n_jobs=1, **SMALL)
    with pytest.raises(MocapError, match="'Tail'"):
        models.check(m, joints=["Tail"])
    with pytest.raises(MocapError, match=r"'Hips' is not modelled"):
        models.check(m, joints=["Hips"])
    assert models.check(m, joints=["LHand", "Spine"]) == ["Spine", "LHand"]
    with pytest.raises(MocapError, match="'Tail'"):
        models["Tail"]


def test_skeleton_mismatch_in_training_names_file_and_joints(tmp_path):
    a = synth(path=tmp_path / "a.bvh")
    names = [*NAMES[:-1], "LThumb"]
    b = synth(seed=1, path=tmp_path / "b.bvh", names=names)
    with pytest.raises(SkeletonMismatchError) as err:
        ModelSet.train([a, b], n_jobs=1, **SMALL)
    msg = str(err.value)
    assert "b.bvh" in msg and "a.bvh" in msg
    assert "LFinger" in msg and "LThumb" in msg
    c = synth(seed=2, path=tmp_path / "c.bvh", parents=[-1, 0, 1, 1, 3, 3])
    with pytest.raises(
        SkeletonMismatchError, match=r"c\.bvh.*LFinger \(parent 'LArm', expected 'LHand'\)"
    ):
        ModelSet.train([a, c], n_jobs=1, **SMALL)


def test_check_skeleton_mismatch_lists_joints(trained, tmp_path):
    _, models = trained
    other = synth(
        path=tmp_path / "other.bvh", names=["Hips", "Spine", "Neck", "LArm", "LHand", "LFinger"]
    )
    with pytest.raises(SkeletonMismatchError, match=r"other\.bvh.*missing Head.*extra Neck"):
        models.check(other)
    with pytest.raises(SkeletonMismatchError):
        clean(other, models)


def test_joint_order_may_differ(trained):
    m, models = trained
    order = [0, 3, 4, 5, 1, 2]
    names = [NAMES[i] for i in order]
    pos = {old: new for new, old in enumerate(order)}
    parents = [pos[PARENTS[i]] if PARENTS[i] >= 0 else -1 for i in order]
    shuffled = Motion(names, parents, m.quaternions[:, order], m.frame_time)
    t1 = clean(m, models).frames
    t2 = clean(shuffled, models).frames
    t1 = t1.sort_values(["joint", "frame"]).reset_index(drop=True)
    t2 = t2.sort_values(["joint", "frame"]).reset_index(drop=True)
    assert t1.equals(t2)


def test_no_valid_frames_skipped_with_reason(trained):
    m, _ = trained
    valid = m.valid.copy()
    valid[:, NAMES.index("Head")] = False
    q = m.quaternions.copy()
    q[:, NAMES.index("Head")] = np.nan
    gappy = Motion(m.joint_names, m.parents, q, m.frame_time, valid=valid)
    models = ModelSet.train([gappy], n_jobs=1, **SMALL)
    assert "Head" not in models.joint_names
    assert "valid frames" in models.manifest["skipped"]["Head"]
    with pytest.raises(MocapError, match=r"'Head' is not modelled.*valid frames"):
        models.check(gappy, joints=["Head"])
    with pytest.raises(MocapError, match=r"joint 'Head'.*no valid frames"):
        ModelSet.train([gappy], joints=["Head"], n_jobs=1, **SMALL)


def test_gaps_are_not_trained_on():
    m = synth()
    q = m.quaternions.copy()
    valid = m.valid.copy()
    j = NAMES.index("LArm")
    q[100:200, j] = np.nan
    valid[100:200, j] = False
    models = ModelSet.train(
        [Motion(NAMES, PARENTS, q, m.frame_time, valid=valid)], n_jobs=1, **SMALL
    )
    assert models["LArm"].summary["training_frames"] == m.n_frames - 100


def test_subsampling_is_deterministic_and_strided():
    m = synth(n=1000)
    a = ModelSet.train([m], joints=["LArm"], max_patterns=100, n_jobs=1, **SMALL)
    b = ModelSet.train([m], joints=["LArm"], max_patterns=100, n_jobs=1, **SMALL)
    assert a["LArm"].summary["patterns"] == 100
    assert a["LArm"].summary["training_frames"] == 1000
    assert a.config_hash() == b.config_hash()
    c = ModelSet.train([m], joints=["LArm"], max_patterns=100, n_jobs=1, seed=1, **SMALL)
    assert c.config_hash() != a.config_hash()


@pytest.mark.slow
def test_same_result_for_any_n_jobs_and_pool():
    m = synth(n=300)
    calls = []
    serial = ModelSet.train([m], n_jobs=1, **SMALL)
    pooled = ModelSet.train(
        [m], n_jobs=2, pool="process", progress=lambda d, t, j: calls.append((d, t, j)), **SMALL
    )
    threaded = ModelSet.train([m], n_jobs=2, pool="thread", **SMALL)
    auto = ModelSet.train([m], n_jobs=2, **SMALL)
    assert pooled.config_hash() == serial.config_hash()
    assert threaded.config_hash() == serial.config_hash() == auto.config_hash()
    assert sorted(c[2] for c in calls) == sorted(serial.joint_names)
    assert [c[0] for c in calls] == list(range(1, len(calls) + 1))
    assert all(c[1] == len(serial.joint_names) for c in calls)
    for name in serial.joint_names:
        np.testing.assert_array_equal(pooled[name].map.weights_, serial[name].map.weights_)


def test_save_load_round_trip(trained, tmp_path):
    m, models = trained
    path = models.save(tmp_path / "model")
    files = sorted(p.name for p in path.iterdir())
    assert "manifest.json" in files
    assert len([f for f in files if f.endswith(".npz")]) == len(models.joint_names)
    loaded = ModelSet.load(path)
    assert loaded.joint_names == models.joint_names
    assert loaded.skeleton == models.skeleton
    assert loaded.config_hash() == models.config_hash()
    for name in models.joint_names:
        np.testing.assert_array_equal(loaded[name].reference, models[name].reference)
        assert loaded[name].map.threshold_ == models[name].map.threshold_
    bad = m.quaternions.copy()
    bad[10:20, 3] = Q.multiply(Q.exp_map([np.pi * 0.9, 0, 0]), bad[10:20, 3])
    probe = Motion(NAMES, PARENTS, bad, m.frame_time)
    r1, r2 = clean(probe, models), clean(probe, loaded)
    assert r1.frames.equals(r2.frames)
    assert r1.frames.corrected.any()
    np.testing.assert_array_equal(r1.motion.quaternions, r2.motion.quaternions)


def test_method_names_and_the_old_default_name(trained):
    m, models = trained  # the default method: local
    assert models.manifest["training"]["method"] == "local"
    entry = models.manifest["joints"]["LArm"]
    assert entry["method"] == "local"
    assert entry["parameters"]["boundary"]["seed"] == entry["parameters"]["seed"]
    assert "cleanup" in models.manifest
    old = ModelSet.train([m], method="default", n_jobs=1, **SMALL)  # still read: means local
    assert old.manifest["training"]["method"] == "local"
    assert old.config_hash() == models.config_hash()
    paper = ModelSet.train([m], method="paper", n_jobs=1, **SMALL)
    assert paper.manifest["joints"]["LArm"]["parameters"]["boundary"] is None
    assert "cleanup" not in paper.manifest
    for name in models.joint_names:  # the same maps, with and without their boundary
        np.testing.assert_array_equal(paper[name].map.weights_, models[name].map.weights_)
        assert paper[name].map.boundary_ is None and models[name].map.boundary_ is not None


def test_canonical_method_and_build_map():
    assert canonical_method("default") == canonical_method("local") == "local"
    assert canonical_method("paper") == "paper"
    with pytest.raises(ConfigError, match=r"'boundary'.*local, paper"):
        canonical_method("boundary")
    assert build_map("paper", n_nodes=10).boundary is None
    local = build_map("local", n_nodes=10, k=8, seed=3)
    assert local.boundary.k == 8 and local.boundary.seed == local.seed == 3
    with pytest.raises(TypeError):
        build_map("paper", k=8)  # a boundary parameter without a boundary


def test_models_saved_in_map_format_1_load_the_same(trained, tmp_path):
    """A model folder whose joint files predate the method names ("default" in format 1)."""
    m, models = trained
    path = models.save(tmp_path / "model")
    for jm in models.models.values():
        with np.load(path / jm.file, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
        manifest = json.loads(str(arrays["manifest"]))
        method = manifest.pop("method")
        manifest["parameters"]["method"] = "default" if method == "local" else method
        manifest["format_version"] = 1
        arrays["manifest"] = np.array(json.dumps(manifest, sort_keys=True))
        np.savez(path / jm.file, **arrays)
    loaded = ModelSet.load(path)
    assert loaded.config_hash() == models.config_hash()
    bad = m.quaternions.copy()
    bad[10:20, 3] = Q.multiply(Q.exp_map([np.pi * 0.9, 0, 0]), bad[10:20, 3])
    probe = Motion(NAMES, PARENTS, bad, m.frame_time)
    assert clean(probe, loaded).frames.equals(clean(probe, models).frames)


def test_save_refuses_to_overwrite(trained, tmp_path):
    _, models = trained
    path = models.save(tmp_path / "model")
    with pytest.raises(ModelError, match="overwrite"):
        models.save(path)
    models.save(path, overwrite=True)
    assert ModelSet.load(path).joint_names == models.joint_names
    other = tmp_path / "notes"
    other.mkdir()
    (other / "thesis.txt").write_text("keep me")
    with pytest.raises(ModelError, match="not a model folder"):
        models.save(other, overwrite=True)
    assert (other / "thesis.txt").read_text() == "keep me"
    with pytest.raises(ModelError, match="does not exist"):
        models.save(tmp_path / "no" / "such" / "dir")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model", "notes"]  # no temporaries left


def test_load_errors_name_the_file(trained, tmp_path):
    _, models = trained
    with pytest.raises(ModelError, match="not found"):
        ModelSet.load(tmp_path / "missing")
    path = models.save(tmp_path / "model")
    manifest = json.loads((path / "manifest.json").read_text())

    manifest["format_version"] = 99
    (path / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ModelError, match=rf"{path}.*version 99.*version {FORMAT_VERSION}"):
        ModelSet.load(path)
    manifest["format_version"] = FORMAT_VERSION
    (path / "manifest.json").write_text(json.dumps(manifest))

    npz = path / models["LArm"].file
    data = npz.read_bytes()
    npz.write_bytes(data[: len(data) // 2])
    with pytest.raises(ModelError, match=rf"{npz.name}.*joint 'LArm'"):
        ModelSet.load(path)
    npz.unlink()
    with pytest.raises(ModelError, match=rf"{npz.name}.*missing"):
        ModelSet.load(path)

    (path / "manifest.json").write_text("{not json")
    with pytest.raises(ModelError, match=r"manifest\.json"):
        ModelSet.load(path)
    (path / "manifest.json").unlink()
    with pytest.raises(ModelError, match=r"manifest\.json is missing"):
        ModelSet.load(path)


def test_input_hashes_recorded(tmp_path):
    f = tmp_path / "take.bvh"
    f.write_bytes(b"pretend capture")
    models = ModelSet.train([synth(n=200, path=f)], joints=["Spine"], n_jobs=1, **SMALL)
    (entry,) = models.manifest["inputs"]
    assert entry["file"] == str(f)
    assert entry["sha256"] == hashlib.sha256(b"pretend capture").hexdigest()


def test_no_motions():
    with pytest.raises(MocapError, match="no training motions"):
        ModelSet.train([])


def test_all_roots_need_exclude_root_false():
    m = synth(n=100, parents=[-1] * len(NAMES))
    with pytest.raises(MocapError, match="exclude_root=False"):
        ModelSet.train([m], n_jobs=1, method="paper", **SMALL)
    # the paper's method: 100 frames (1 s) is one leave-out block, too few to calibrate the local one
    assert (
        ModelSet.train([m], exclude_root=False, n_jobs=1, method="paper", **SMALL).joint_names
        == NAMES
    )


def test_bad_map_parameters_are_config_errors():
    m = synth(n=50)
    with pytest.raises(ConfigError, match="n_node"):
        ModelSet.train([m], n_jobs=1, n_node=10)
    with pytest.raises(ConfigError, match="n_nodes"):
        ModelSet.train([m], n_jobs=1, n_nodes=-3)
    with pytest.raises(ConfigError, match="method"):
        ModelSet.train([m], n_jobs=1, method="magic")


def test_failing_joint_stops_training(monkeypatch):
    import mocap_clean.training as training

    real_fit = training._fit

    def fit(task):
        if task.name == "LArm":
            raise ValueError("boom")
        return real_fit(task)

    monkeypatch.setattr(training, "_fit", fit)
    with pytest.raises(ValueError, match="boom"):
        ModelSet.train([synth(n=100)], n_jobs=2, pool="thread", **SMALL)


def test_bad_pool():
    with pytest.raises(ValueError, match="pool"):
        ModelSet.train([synth(n=50)], n_jobs=2, pool="fork", **SMALL)
    with pytest.raises(ConfigError, match="pool"):
        ModelSet.train([synth(n=50)], n_jobs=1, pool="fork", **SMALL)


def test_train_takes_paths_of_motion_files_too():
    path = FIXTURES / "bvh" / "six_channels.bvh"
    small = {"n_nodes": 100, "max_epochs": 2, "n_jobs": 1, "method": "paper"}
    by_path = ModelSet.train([path, str(path)], **small)
    by_motion = ModelSet.train([read_motion(path)] * 2, **small)
    assert by_path.joint_names == by_motion.joint_names
    for name in by_path.joint_names:
        np.testing.assert_array_equal(by_path[name].map.weights_, by_motion[name].map.weights_)
    with pytest.raises(TypeError, match="Motions or paths of motion files, got int"):
        ModelSet.train([3], **small)


def test_model_folder_mode_follows_the_umask(trained, tmp_path):
    _, models = trained
    old = os.umask(0o022)
    try:
        models.save(tmp_path / "m")
        assert (tmp_path / "m").stat().st_mode & 0o777 == 0o755
        os.umask(0o077)
        models.save(tmp_path / "n")
        assert (tmp_path / "n").stat().st_mode & 0o777 == 0o700
    finally:
        os.umask(old)


# ------------------------------------------------------------- the local method's map
def test_local_and_paper_map_defaults_and_the_manifest_records_them():
    from mocap_clean.training import LOCAL_MAP_DEFAULTS
    from rigidmap import RigidMap

    local, paper = build_map("local"), build_map("paper")
    assert (local.n_nodes, local.max_epochs, local.map_patterns) == (250, 10, 1000)
    assert LOCAL_MAP_DEFAULTS == {"n_nodes": 250, "max_epochs": 10, "map_patterns": 1000}
    assert local.boundary is not None
    # The paper's method keeps the published map: RigidMap's own defaults.
    defaults = RigidMap()
    assert (paper.n_nodes, paper.max_epochs) == (defaults.n_nodes, defaults.max_epochs)
    assert (paper.n_nodes, paper.max_epochs, paper.map_patterns) == (2000, 30, None)
    assert build_map("local", n_nodes=40).n_nodes == 40  # a given parameter wins
    assert build_map("local", n_nodes=40).max_epochs == 10
    m = synth(300)
    models = ModelSet.train([m], joints=["LArm"], n_jobs=1, max_epochs=2)
    entry = models.manifest["joints"]["LArm"]["parameters"]
    assert (entry["n_nodes"], entry["max_epochs"], entry["map_patterns"]) == (250, 2, 1000)
    assert models.manifest["training"]["map_params"] == {"max_epochs": 2}
    paper = ModelSet.train([m], joints=["LArm"], n_jobs=1, method="paper", n_nodes=50)
    assert "map_patterns" not in paper.manifest["joints"]["LArm"]["parameters"]  # as before


def test_local_method_cleans_the_same_whatever_the_map():
    """The local method tests and corrects with the boundary alone: maps of any size give the
    same cleaned rotations and flags, bit for bit (only the node coverage may differ)."""
    train = [read_motion(p) for p in sorted((FIXTURES / "train").glob("*.bvh"))]
    small = ModelSet.train(train, n_jobs=1, seed=0, n_nodes=40, max_epochs=2, map_patterns=100)
    large = ModelSet.train(train, n_jobs=1, seed=0, n_nodes=600, max_epochs=12, map_patterns=None)
    name = small.joint_names[2]
    assert small[name].map.weights_.shape != large[name].map.weights_.shape
    for path in sorted((FIXTURES / "takes").glob("*.bvh")):
        take = read_motion(path)
        for options in ({}, {"novel": "correct"}, {"temporal": False}):
            a, b = clean(take, small, **options), clean(take, large, **options)
            np.testing.assert_array_equal(a.motion.quaternions, b.motion.quaternions)
            assert a.frames.equals(b.frames), options
            assert int((~a.frames["valid"] & ~a.frames["gap"]).sum()) > 0  # something to fix
        assert a.coverage.keys() == b.coverage.keys()
