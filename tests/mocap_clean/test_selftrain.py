"""Self-training: a folder cleaned with models trained on itself, each take held out."""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mocap_clean import ConfigError, MocapError, ModelSet, read_motion
from mocap_clean.cleanup import clean, clean_stretches
from mocap_clean.pipeline import load_pipeline, run_pipeline
from mocap_clean.selftrain import (
    SelfTraining,
    fold_stretches,
    fold_training_takes,
    self_clean,
    self_train,
    skeleton_key,
    temporal_glitches,
    training_key,
)
from rigidmap import quaternion as Q

ROOT = Path(__file__).resolve().parents[2]
FIXTURES = ROOT / "fixtures"
#: Small maps: the fixtures' tracks are smooth and short.
SMALL = {"n_nodes": 100, "max_epochs": 5, "n_jobs": 1, "seed": 0}


def _truth() -> set[tuple[str, int, str]]:
    with open(FIXTURES / "corruptions.csv", newline="") as fh:
        return {(Path(r["file"]).name, int(r["frame"]), r["joint"]) for r in csv.DictReader(fh)}


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A session folder: the fixture takes (take_01 with known glitches) and the clean
    training takes, side by side, with no model."""
    folder = tmp_path_factory.mktemp("session")
    for f in [
        *sorted((FIXTURES / "takes").glob("*.bvh")),
        *sorted((FIXTURES / "train").glob("*.bvh")),
    ]:
        shutil.copy(f, folder / f.name)
    return folder


@pytest.fixture(scope="module")
def cleaned(session: Path, tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("out") / "cleaned"
    lines: list[str] = []
    done = self_clean(
        [session], out, train_options=SMALL, workers=1, progress=False, log=lines.append
    )
    return out, done, lines


def test_folder_without_model_corrects_the_known_glitches(cleaned):
    out, done, _ = cleaned
    f = done.batch.frames
    got = {
        (Path(a).name, int(b), c)
        for a, b, c in f.loc[f["corrected"], ["file", "frame", "joint"]].itertuples(index=False)
    }
    assert got == _truth()  # the corrections are exactly the listed corruptions
    # The corrected cells land near the take before corruption.
    fixed = read_motion(out / "take_01.bvh")
    truth = read_motion(FIXTURES / "truth" / "take_01_clean.bvh")
    bad = read_motion(FIXTURES / "takes" / "take_01.bvh")
    for _, frame, joint in _truth():
        j = fixed.joint_index(joint)
        now = Q.angle(fixed.quaternions[frame, j], truth.quaternions[frame, j])
        was = Q.angle(bad.quaternions[frame, j], truth.quaternions[frame, j])
        assert now < was


def test_clean_takes_are_written_back_unchanged(cleaned, session: Path):
    out, done, _ = cleaned
    for name in ("take_02.bvh", "train_01.bvh", "train_04.bvh"):
        assert (out / name).read_bytes() == (session / name).read_bytes()
    assert (done.batch.manifest["status"] == "ok").all()


def test_the_model_is_saved_for_reuse_and_the_manifest_says_how(cleaned, session: Path):
    out, done, lines = cleaned
    assert done.models == {"model": out / "model"}
    models = ModelSet.load(out / "model")
    record = models.manifest["self_training"]
    assert record["rounds"] == done.trained["model"]["rounds"] >= 1
    assert record["folds"] == 2 and len(record["takes"]) == 6
    assert [e["file"] for e in record["inputs"]] == sorted(p.name for p in session.glob("*.bvh"))
    for k in (1, 2):
        assert ModelSet.load(out / "model" / "folds" / f"fold_{k}").manifest["self_training"] == {
            "fold": k,
            "of": 2,
            "key": record["key"],
        }
    manifest = pd.read_parquet(out / "manifest.parquet")
    assert manifest["training"].str.startswith("self-trained (model, fold").all()
    assert manifest["training"].str.contains("round").all()
    # Relative to the output folder: it stays valid when the folder moves.
    assert set(manifest["model"]) == {"model/folds/fold_1", "model/folds/fold_2"}
    assert any(line.endswith("self-training on 6 takes of one skeleton") for line in lines)
    assert any(line.startswith("round 1:") for line in lines)


def test_reuse_of_the_saved_model_finds_the_same_glitches(cleaned, session: Path):
    out, _, _ = cleaned
    models = ModelSet.load(out / "model")
    res = clean(read_motion(session / "take_01.bvh"), models, file="take_01.bvh")
    f = res.frames
    got = {
        ("take_01.bvh", int(a), b)
        for a, b in f.loc[f["corrected"], ["frame", "joint"]].itertuples(index=False)
    }
    assert got == _truth()


@pytest.mark.slow
def test_a_second_run_reuses_the_models_and_skips_every_file(cleaned, session: Path):
    out, _, _ = cleaned
    stamp = (out / "model" / "manifest.json").stat().st_mtime_ns
    lines: list[str] = []
    again = self_clean(
        [session], out, train_options=SMALL, workers=1, progress=False, log=lines.append
    )
    assert (again.batch.manifest["status"] == "skipped").all()
    assert again.trained["model"]["reused"]
    assert any("reusing the models trained on the same 6 takes" in line for line in lines)
    assert not any(line.startswith("round") for line in lines)  # nothing trained
    assert (out / "model" / "manifest.json").stat().st_mtime_ns == stamp


def test_other_settings_are_refused_before_training_when_an_earlier_clean_is_there(
    cleaned, session: Path
):
    out, _, _ = cleaned
    lines: list[str] = []
    with pytest.raises(MocapError, match="earlier clean with another model or settings"):
        self_clean(
            [session], out, settings=SelfTraining(max_rounds=1), train_options=SMALL,
            workers=1, progress=False, log=lines.append,
        )  # fmt: skip
    assert not any(line.startswith("round") for line in lines)
    assert any(line.endswith("trained on other takes or settings; it will be trained again")
               for line in lines)  # fmt: skip


def test_an_existing_output_is_refused_before_training(session: Path, tmp_path: Path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "take_02.bvh").write_text("not ours")
    lines: list[str] = []
    with pytest.raises(MocapError, match="output exists"):
        self_clean([session], out, train_options=SMALL, workers=1, progress=False,
                   log=lines.append)  # fmt: skip
    assert not any(line.startswith("round") for line in lines)
    assert not (out / "model").exists()
    assert (out / "take_02.bvh").read_text() == "not ours"


def test_training_key_follows_the_contents_and_the_settings(session: Path, tmp_path: Path):
    paths = sorted(session.glob("*.bvh"))
    key = training_key(paths, SelfTraining(), SMALL, {})
    assert training_key(paths, SelfTraining(), dict(SMALL), {}) == key
    assert training_key(paths, SelfTraining(max_rounds=1), SMALL, {}) != key
    assert training_key(paths, SelfTraining(), {**SMALL, "seed": 1}, {}) != key
    assert training_key(paths[::-1], SelfTraining(), SMALL, {}) != key
    edited = tmp_path / paths[0].name
    edited.write_bytes(paths[0].read_bytes() + b"\n")
    assert training_key([edited, *paths[1:]], SelfTraining(), SMALL, {}) != key


# ------------------------------------------------------------------------ the pieces
def test_temporal_glitches_marks_the_listed_glitches_without_a_model():
    m = read_motion(FIXTURES / "takes" / "take_01.bvh")
    marked = temporal_glitches(m)
    for _, frame, joint in _truth():
        assert marked[frame, m.joint_index(joint)]
    assert marked.sum() < 0.01 * marked.size  # the tracks' own motion is not marked
    assert not temporal_glitches(read_motion(FIXTURES / "takes" / "take_02.bvh")).any()


def test_temporal_glitches_back_marks_a_subset_and_none_marks_nothing():
    m = read_motion(FIXTURES / "takes" / "take_01.bvh")
    every = temporal_glitches(m)
    back = temporal_glitches(m, which="back")
    assert not (back & ~every).any()
    assert not temporal_glitches(m, which="none").any()
    with pytest.raises(ValueError, match="which"):
        temporal_glitches(m, which="some")


def test_fold_stretches_of_takes_and_of_one_take():
    m = read_motion(FIXTURES / "takes" / "take_02.bvh")
    many = fold_stretches([m] * 7, SelfTraining(folds=3))
    assert [s[0][0] for s in many] == [0, 1, 2, 0, 1, 2, 0]
    assert all(s == [(s[0][0], 0, m.n_frames)] for s in many)
    assert [s[0][0] for s in fold_stretches([m] * 2, SelfTraining(folds=3))] == [0, 1]
    (one,) = fold_stretches([m], SelfTraining(time_folds=4, block_s=None))
    assert [f for f, _, _ in one] == [0, 1, 2, 3]
    assert one[0][1] == 0 and one[-1][2] == m.n_frames
    assert all(a[2] == b[1] for a, b in itertools.pairwise(one))


def test_a_lone_take_is_folded_in_interleaved_blocks():
    m = read_motion(FIXTURES / "takes" / "take_02.bvh")
    block = 0.25
    (one,) = fold_stretches([m], SelfTraining(time_folds=2, block_s=block))
    per = block / m.frame_time
    assert len(one) == round(m.n_frames / per) > 2
    assert [f for f, _, _ in one] == [i % 2 for i in range(len(one))]
    assert one[0][1] == 0 and one[-1][2] == m.n_frames
    assert all(a[2] == b[1] for a, b in itertools.pairwise(one))
    assert all(abs((b - a) - per) <= 1 for _, a, b in one)
    # Blocks longer than the take: one per fold.
    (few,) = fold_stretches([m], SelfTraining(time_folds=3, block_s=1e6))
    assert [f for f, _, _ in few] == [0, 1, 2]


def test_interleaved_stretches_clean_once_per_model():
    m = read_motion(FIXTURES / "takes" / "take_01.bvh")
    a = ModelSet.train([read_motion(FIXTURES / "train" / "train_01.bvh")], **SMALL)
    b = ModelSet.train([read_motion(FIXTURES / "train" / "train_02.bvh")], **SMALL)
    n = m.n_frames
    cuts = [0, n // 4, n // 2, 3 * n // 4, n]
    sets = [a, b, a, b]
    mixed = clean_stretches(m, [(s, x, y) for s, x, y in zip(sets, cuts, cuts[1:], strict=False)])
    whole = {id(s): clean(m, s) for s in (a, b)}
    n_j = len(mixed.frames) // n
    for s, x, y in zip(sets, cuts, cuts[1:], strict=False):
        pd.testing.assert_frame_equal(
            mixed.frames.iloc[x * n_j : y * n_j].reset_index(drop=True),
            whole[id(s)].frames.iloc[x * n_j : y * n_j].reset_index(drop=True),
        )
        fix = mixed.frames["corrected"].to_numpy()[x * n_j : y * n_j].reshape(y - x, n_j)
        cols = [m.joint_index(j) for j in mixed.frames["joint"].iloc[:n_j]]
        got = mixed.motion.quaternions[x:y][:, cols]
        # (written through the take's Euler channels: equal to rounding)
        np.testing.assert_allclose(
            got[fix], whole[id(s)].motion.quaternions[x:y][:, cols][fix], atol=1e-9
        )
        assert np.array_equal(got[~fix], m.quaternions[x:y][:, cols][~fix])
    assert mixed.frames["corrected"].any()


def test_fold_training_takes_leave_out_the_held_stretch_and_the_glitches():
    m = read_motion(FIXTURES / "takes" / "take_02.bvh")
    (one,) = fold_stretches([m], SelfTraining(time_folds=3))
    left = np.zeros(m.valid.shape, dtype=bool)
    left[5, 2] = True
    (kept,) = fold_training_takes([m], [left], [one], 1)
    _, a, b = one[1]
    assert not kept.valid[a:b].any()
    assert not kept.valid[5, 2]
    assert kept.valid[:a].sum() + kept.valid[b:].sum() == m.valid[:a].sum() + m.valid[b:].sum() - 1
    many = fold_training_takes(
        [m, m, m], [left] * 3, fold_stretches([m] * 3, SelfTraining(folds=3)), 0
    )
    assert len(many) == 2  # the take of fold 0 is held out


def test_one_take_alone_is_cleaned_by_models_of_its_other_stretches():
    m = read_motion(FIXTURES / "takes" / "take_01.bvh")
    st = self_train([m], settings=SelfTraining(time_folds=3, max_rounds=1), **SMALL)
    assert len(st.folds) == 3 and st.rounds == 1
    res = st.clean(0, m)
    f = res.frames
    got = {
        ("take_01.bvh", int(a), b)
        for a, b in f.loc[f["corrected"], ["frame", "joint"]].itertuples(index=False)
    }
    assert got <= _truth() and len(got) >= 0.9 * len(_truth())
    # Frames are the take's, in order, every joint once per frame.
    assert list(f["frame"].iloc[:: len(st.folds[0])]) == list(range(m.n_frames))
    changed = ~(res.motion.quaternions == m.quaternions).all(axis=-1)
    assert changed.sum() == len(got)


def test_clean_stretches_checks_the_cover():
    m = read_motion(FIXTURES / "takes" / "take_02.bvh")
    models = ModelSet.train([read_motion(FIXTURES / "train" / "train_01.bvh")], **SMALL)
    with pytest.raises(ValueError, match="do not cover"):
        clean_stretches(m, [(models, 0, 10), (models, 11, m.n_frames)])
    with pytest.raises(ValueError, match="do not cover"):
        clean_stretches(m, [])
    whole = clean(m, models)
    split = clean_stretches(m, [(models, 0, 100), (models, 100, m.n_frames)])
    pd.testing.assert_frame_equal(whole.frames, split.frames)  # one model: the same cleaning
    assert np.array_equal(whole.motion.quaternions, split.motion.quaternions)


def test_skeleton_key_ignores_joint_order():
    m = read_motion(FIXTURES / "takes" / "take_02.bvh")
    order = [*range(1, m.n_joints), 0]
    moved = m.select_joints([m.joint_names[i] for i in order])
    assert skeleton_key(moved) == skeleton_key(m)
    assert moved.signature != m.signature


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("folds", 1),
        ("time_folds", 0),
        ("max_rounds", 0),
        ("min_gain", 1.5),
        ("block_s", 0.0),
        ("block_s", True),
        ("leave_out", "all"),
    ],
)
def test_self_training_settings_are_checked(field: str, value: float):
    with pytest.raises(ConfigError, match=field):
        dataclasses.replace(SelfTraining(), **{field: value})


@pytest.mark.slow
def test_two_skeletons_train_one_model_each(tmp_path: Path):
    folder = tmp_path / "in"
    folder.mkdir()
    for f in ("takes/take_02.bvh", "train/train_01.bvh", "bvh/orders_mixed.bvh"):
        shutil.copy(FIXTURES / f, folder / Path(f).name)
    done = self_clean([folder], tmp_path / "out", train_options=SMALL, workers=1, progress=False)
    assert set(done.models) == {"model/skeleton_1", "model/skeleton_2"}
    takes = {label: info["takes"] for label, info in done.trained.items()}
    assert sorted(takes.values()) == [1, 2]
    for folder_ in done.models.values():
        assert (folder_ / "manifest.json").is_file()
    assert (done.batch.manifest["status"] == "ok").all()


# ------------------------------------------------------------------------- pipeline
@pytest.mark.slow
def test_pipeline_without_training_inputs_trains_on_the_clean_inputs(session: Path, tmp_path: Path):
    pipe = tmp_path / "self.toml"
    pipe.write_text(
        f"""
[train]
seed = 0
jobs = 1
folds = 2
rounds = 1
[train.map]
n_nodes = 100
max_epochs = 5
[clean]
inputs = ["{session}"]
out = "out"
workers = 1
"""
    )
    p = load_pipeline(pipe)
    assert p.clean.self_trained and p.train.inputs is None
    assert p.train.self_training == SelfTraining(folds=2, time_folds=2, max_rounds=1)
    lines: list[str] = []
    result = run_pipeline(pipe, progress=False, log=lines.append)
    assert result.exit_code == 0
    models = ModelSet.load(tmp_path / "out" / "model")
    assert models.manifest["self_training"]["folds"] == 2
    f = result.clean.frames
    assert int(f["corrected"].sum()) == len(_truth())
    assert any("train on themselves" in line for line in lines)


def test_pipeline_clean_without_model_or_train_is_self_trained(tmp_path: Path):
    pipe = tmp_path / "p.toml"
    pipe.write_text('[clean]\ninputs = ["in"]\nout = "out"\n')
    p = load_pipeline(pipe)
    assert p.clean.self_trained and p.clean.model == tmp_path / "out" / "model"


@pytest.mark.parametrize(
    ("train", "key"),
    [
        ('inputs = ["t"]\nmodel = "m"\nfolds = 3', "folds"),
        ('model = "m"', "model"),
        ('exclude = ["Head"]', "exclude"),
    ],
)
def test_pipeline_self_training_keys_are_checked(tmp_path: Path, train: str, key: str):
    pipe = tmp_path / "p.toml"
    pipe.write_text(f'[train]\n{train}\n[clean]\ninputs = ["in"]\nout = "out"\n')
    with pytest.raises(ConfigError, match=rf"\[train\] {key}"):
        load_pipeline(pipe)


def test_manifest_of_a_given_model_says_given(tmp_path: Path):
    from mocap_clean.batch import clean_batch

    models = ModelSet.train([read_motion(FIXTURES / "train" / "train_01.bvh")], **SMALL)
    models.save(tmp_path / "m")
    res = clean_batch(
        [FIXTURES / "takes" / "take_02.bvh"],
        tmp_path / "m",
        tmp_path / "o",
        workers=1,
        progress=False,
    )
    assert list(res.manifest["training"]) == ["given"]
    assert list(res.manifest["model"]) == [str((tmp_path / "m").absolute())]
    assert json.loads(json.dumps(res.to_dict()))["manifest"][0]["training"] == "given"


# ------------------------------------------------------------------------------ CLI
def _cli(*args: object):
    from typer.testing import CliRunner

    from mocap_clean import cli

    return CliRunner().invoke(cli.app, [str(a) for a in args])


def test_cli_dry_run_without_model_says_it_would_self_train(session: Path, tmp_path: Path):
    result = _cli("clean", session, "--out", tmp_path / "out", "--dry-run")
    assert result.exit_code == 0, result.output
    assert "no --model: training on the inputs themselves" in result.output
    assert "would self-train and clean 6 files" in result.output
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_cli_clean_without_model_is_the_one_command(session: Path, tmp_path: Path):
    out = tmp_path / "out"
    result = _cli("clean", session, "--out", out, "--workers", "1")
    assert result.exit_code == 0, result.output
    assert "no --model: training on the inputs themselves" in result.output
    assert f"reuse with --model {out / 'model'}" in result.output
    frames = pd.read_parquet(out / "frames.parquet")
    got = {
        (Path(a).name, int(b), c)
        for a, b, c in frames.loc[frames["corrected"], ["file", "frame", "joint"]].itertuples(
            index=False
        )
    }
    assert got == _truth()
    again = _cli("clean", session, "--model", out / "model", "--out", tmp_path / "reuse")
    assert again.exit_code == 0, again.output
    assert "23 glitch cells corrected in 1 file" in again.output
