"""The batch engine: many files, broken ones, worker crashes, resume, safety, both engines."""

from __future__ import annotations

import hashlib
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import FIXTURES

from mocap_clean import MocapError, MocapWarning, read_motion
from mocap_clean import batch as batch_mod
from mocap_clean.batch import clean_batch
from mocap_clean.errors import ConfigError
from mocap_clean.io.discovery import discover_inputs
from mocap_clean.pipeline import train_model
from mocap_clean.reports import STATUS_CLEANED, STATUS_FAILED, STATUS_PLANNED, STATUS_SKIPPED

SMALL_MAP = {"layout": "superfib", "n_nodes": 64, "max_epochs": 3}  # fast, not accurate


def _takes() -> list[Path]:
    takes = sorted((FIXTURES / "takes").glob("*.bvh"))
    if not takes:
        pytest.skip("fixtures/takes has no BVH files (run fixtures/make_fixtures.py)")
    return takes


@pytest.fixture(scope="module")
def model_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    train = FIXTURES / "train"
    if not any(train.glob("*.bvh")):
        pytest.skip("fixtures/train has no BVH files (run fixtures/make_fixtures.py)")
    target = tmp_path_factory.mktemp("model") / "model"
    train_model([train], target, map_params=SMALL_MAP, max_patterns=300, progress=False)
    return target


def _copy_takes(folder: Path, n: int) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    takes = _takes()
    out = []
    for i in range(n):
        dst = folder / f"take_{i:03d}.bvh"
        shutil.copyfile(takes[i % len(takes)], dst)
        out.append(dst)
    return out


def _break_files(folder: Path) -> dict[str, str]:
    """Write broken takes beside the good ones; returns name -> kind."""
    src = _takes()[0].read_text()
    broken = {}
    # truncated in the middle of a MOTION line
    (folder / "broken_truncated.bvh").write_text(src[: int(len(src) * 0.6)].rstrip("\n")[:-3])
    broken["broken_truncated.bvh"] = "truncated"
    rng = np.random.default_rng(0)
    (folder / "broken_garbage.bvh").write_bytes(
        rng.integers(0, 256, 4000, dtype=np.uint8).tobytes()
    )
    broken["broken_garbage.bvh"] = "garbage"
    # another skeleton: one joint renamed
    m = read_motion(_takes()[0])
    victim = m.joint_names[1]
    renamed = re.sub(rf"(JOINT\s+){re.escape(victim)}\b", r"\1RenamedJoint", src, count=1)
    assert renamed != src
    (folder / "broken_skeleton.bvh").write_text(renamed)
    broken["broken_skeleton.bvh"] = "skeleton"
    (folder / "broken_empty.bvh").write_text("")
    broken["broken_empty.bvh"] = "empty"
    return broken


def _untouched_cells_equal(inp: Path, out: Path, frames: pd.DataFrame) -> None:
    a = read_motion(inp)
    b = read_motion(out)
    assert a.joint_names == b.joint_names and a.n_frames == b.n_frames
    changed = np.zeros((a.n_frames, a.n_joints), dtype=bool)
    rows = frames[frames["corrected"]]
    if len(rows):
        j = np.array([a.joint_names.index(n) for n in rows["joint"]])
        changed[rows["frame"].to_numpy(), j] = True
    # every value column of a joint that was not corrected in that frame is the same number
    cols_changed = np.zeros(a.values.shape, dtype=bool)
    for jj in range(a.n_joints):
        cols = a.rotation_columns[jj]
        if (cols >= 0).all():
            cols_changed[:, cols] |= changed[:, jj][:, None]
    same = (a.values == b.values) | (np.isnan(a.values) & np.isnan(b.values))
    assert same[~cols_changed].all()
    # and the corrected cells really changed
    if changed.any():
        assert (~same[cols_changed]).any()


# ------------------------------------------------------------------------------ discovery
def test_discover_inputs_recursive_known_suffixes(tmp_path: Path) -> None:
    (tmp_path / "a" / "sub").mkdir(parents=True)
    (tmp_path / "a" / "x.bvh").write_text("")
    (tmp_path / "a" / "sub" / "y.BVH").write_text("")
    (tmp_path / "a" / "notes.txt").write_text("")
    (tmp_path / "a" / ".hidden.bvh").write_text("")
    (tmp_path / "a" / "out").mkdir()
    (tmp_path / "a" / "out" / "z.bvh").write_text("")
    files = discover_inputs([tmp_path / "a"], exclude=[tmp_path / "a" / "out"])
    assert [f.relative for f in files] == ["sub/y.BVH", "x.bvh"]
    flat = discover_inputs([tmp_path / "a"], recursive=False, exclude=[tmp_path / "a" / "out"])
    assert [f.relative for f in flat] == ["x.bvh"]
    # the same file twice is taken once
    assert len(discover_inputs([tmp_path / "a" / "x.bvh", tmp_path / "a"], exclude=[])) == 3


def test_discover_inputs_errors(tmp_path: Path) -> None:
    with pytest.raises(MocapError, match="input not found"):
        discover_inputs([tmp_path / "missing.bvh"])
    (tmp_path / "t.txt").write_text("")
    with pytest.raises(MocapError, match="unknown file type"):
        discover_inputs([tmp_path / "t.txt"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(MocapError, match="no motion files"):
        discover_inputs([tmp_path / "empty"])
    for d in ("p", "q"):
        (tmp_path / d).mkdir()
        (tmp_path / d / "same.bvh").write_text("")
    with pytest.raises(ConfigError, match="would both be written"):
        discover_inputs([tmp_path / "p", tmp_path / "q"])
    with pytest.raises(ConfigError):
        discover_inputs([])


# --------------------------------------------------------------------------- 200 files
@pytest.mark.slow
def test_batch_of_200_with_broken_files_then_resume(tmp_path: Path, model_dir: Path) -> None:
    inp = tmp_path / "in"
    good = _copy_takes(inp, 196)
    broken = _break_files(inp)
    out = tmp_path / "out"
    result = clean_batch([inp], model_dir, out, workers=2, progress=False)

    m = result.manifest
    assert len(m) == 200
    failed = m[m["status"] == STATUS_FAILED]
    assert sorted(Path(f).name for f in failed["file"]) == sorted(broken)
    for err in failed["error"]:
        assert err and "\n" not in err and "internal error" not in err
    skel = failed[failed["file"].str.endswith("broken_skeleton.bvh")]["error"].iloc[0]
    assert "RenamedJoint" in skel
    assert (m[m["status"] != STATUS_FAILED]["status"] == STATUS_CLEANED).all()
    assert result.n_failed == 4 and result.exit_code == 1

    # nothing lost: every good file has an output whose untouched cells equal the input's
    frames = result.frames
    assert set(frames["file"]) == {str(p) for p in good}
    for p in good[::49]:
        assert (out / p.name).is_file()
        _untouched_cells_equal(p, out / p.name, frames[frames["file"] == str(p)])
    assert all((out / p.name).is_file() for p in good)
    umask = os.umask(0)
    os.umask(umask)
    assert (out / good[0].name).stat().st_mode & 0o777 == 0o666 & ~umask  # not private
    assert not any((out / name).exists() for name in broken)

    # the manifest records hashes, config and timings; reports are on disk
    row = m[m["file"] == str(good[0])].iloc[0]
    assert row["sha256"] == hashlib.sha256(good[0].read_bytes()).hexdigest()
    assert row["output"] == good[0].name and row["seconds"] > 0
    on_disk = pd.read_parquet(out / "manifest.parquet")
    assert list(on_disk["status"]) == list(m["status"])
    assert len(pd.read_parquet(out / "frames.parquet")) == len(frames)

    # a second run skips every good file and keeps their rows; the broken ones fail again
    mtime = (out / good[0].name).stat().st_mtime_ns
    again = clean_batch([inp], model_dir, out, workers=2, progress=False)
    st = again.manifest["status"]
    assert (st == STATUS_SKIPPED).sum() == 196 and (st == STATUS_FAILED).sum() == 4
    assert (out / good[0].name).stat().st_mtime_ns == mtime
    pd.testing.assert_frame_equal(
        again.frames.reset_index(drop=True), frames.reset_index(drop=True), check_dtype=False
    )


@pytest.mark.slow
def test_resume_reruns_after_config_change_and_force(tmp_path: Path, model_dir: Path) -> None:
    inp = tmp_path / "in"
    _copy_takes(inp, 3)
    out = tmp_path / "out"
    first = clean_batch([inp], model_dir, out, workers=1, progress=False)
    assert (first.manifest["status"] == STATUS_CLEANED).all()
    same = clean_batch([inp], model_dir, out, workers=1, progress=False)
    assert (same.manifest["status"] == STATUS_SKIPPED).all()
    # new halvings: a new config hash; replacing the earlier outputs needs overwrite, and then
    # every file is cleaned again
    with pytest.raises(MocapError, match="another model or settings"):
        clean_batch([inp], model_dir, out, workers=1, halvings=5, progress=False)
    other = clean_batch(
        [inp], model_dir, out, workers=1, halvings=5, overwrite=True, progress=False
    )
    assert (other.manifest["status"] == STATUS_CLEANED).all()
    assert sorted(other.replaced) == ["take_000.bvh", "take_001.bvh", "take_002.bvh"]
    assert set(other.manifest["config_hash"]) != set(first.manifest["config_hash"])
    # a changed input is cleaned again
    f = inp / "take_001.bvh"
    f.write_text(f.read_text() + "\n")
    changed = clean_batch([inp], model_dir, out, workers=1, halvings=5, progress=False)
    assert dict(zip(changed.manifest["output"], changed.manifest["status"], strict=True)) == {
        "take_000.bvh": STATUS_SKIPPED,
        "take_001.bvh": STATUS_CLEANED,
        "take_002.bvh": STATUS_SKIPPED,
    }
    forced = clean_batch(
        [inp], model_dir, out, halvings=5, force=True, dry_run=True, progress=False
    )
    assert (forced.manifest["status"] == STATUS_PLANNED).all()
    # an input that breaks fails (its earlier output is named), and cleans again once fixed
    good_text = f.read_text()
    f.write_text("broken")
    broke = clean_batch([inp], model_dir, out, workers=1, halvings=5, progress=False)
    row = broke.manifest[broke.manifest["file"] == str(f)].iloc[0]
    assert row["status"] == STATUS_FAILED and row["output"] == "take_001.bvh"
    f.write_text(good_text)
    fixed = clean_batch([inp], model_dir, out, workers=1, halvings=5, progress=False)
    assert list(fixed.manifest["status"]) == [STATUS_SKIPPED, STATUS_CLEANED, STATUS_SKIPPED]
    # novel="correct": a new configuration, every file cleaned again, its novel cells corrected
    assert fixed.novel == "report" and fixed.n_novel > 0 and fixed.n_novel_corrected == 0
    novel = clean_batch(
        [inp], model_dir, out, workers=1, halvings=5, novel="correct", overwrite=True,
        progress=False,
    )  # fmt: skip
    assert (novel.manifest["status"] == STATUS_CLEANED).all()
    assert novel.novel == "correct" and novel.to_dict()["novel"] == "correct"
    assert novel.n_novel == fixed.n_novel == novel.n_novel_corrected
    assert novel.n_corrected == fixed.n_corrected + novel.n_novel
    assert novel.n_glitches_corrected == fixed.n_glitches_corrected
    summary = pd.read_parquet(out / "summary.parquet")
    assert summary["novel_corrected"].sum() == novel.n_novel_corrected
    again = clean_batch(
        [inp], model_dir, out, workers=1, halvings=5, novel="correct", progress=False
    )
    assert (again.manifest["status"] == STATUS_SKIPPED).all()
    assert again.n_novel_corrected == novel.n_novel_corrected  # the earlier rows, kept


def test_config_hash_covers_model_options_and_readers() -> None:
    base = batch_mod.config_hash("m", halvings=20, joints=None)
    assert base == batch_mod.config_hash("m", halvings=20, joints=None, read_options={})
    assert base != batch_mod.config_hash("n", halvings=20, joints=None)
    assert base != batch_mod.config_hash("m", halvings=10, joints=None)
    assert base != batch_mod.config_hash("m", halvings=20, joints=["A"])
    assert batch_mod.config_hash("m", halvings=20, joints=["A", "B"]) == batch_mod.config_hash(
        "m", halvings=20, joints=["B", "A"]
    )
    assert base != batch_mod.config_hash(
        "m", halvings=20, joints=None, read_options={".c3d": {"kind": "angles"}}
    )
    assert base == batch_mod.config_hash("m", halvings=20, joints=None, novel="report")
    assert base != batch_mod.config_hash("m", halvings=20, joints=None, novel="correct")


@pytest.mark.slow
def test_dask_engine_runs_the_same_batch(tmp_path: Path, model_dir: Path) -> None:
    pytest.importorskip("distributed")
    from mocap_clean import ModelSet, clean, write_motion

    inp = tmp_path / "in"
    good = _copy_takes(inp, 18)
    broken = _break_files(inp)
    for name in list(broken)[2:]:
        (inp / name).unlink()
    out = tmp_path / "out"
    result = clean_batch([inp], model_dir, out, workers=2, engine="dask", progress=False)
    m = result.manifest
    assert len(m) == 20 and result.n_failed == 2
    assert sorted(Path(f).name for f in m[m["status"] == STATUS_FAILED]["file"]) == sorted(
        list(broken)[:2]
    )
    assert (m[m["status"] != STATUS_FAILED]["status"] == STATUS_CLEANED).all()
    # the same cells and the same bytes as cleaning in this process
    models = ModelSet.load(model_dir)
    for p in good[:3]:
        here = clean(read_motion(p), models, file=str(p))
        got = result.frames[result.frames["file"] == str(p)].reset_index(drop=True)
        pd.testing.assert_frame_equal(got, here.frames.reset_index(drop=True), check_dtype=False)
        write_motion(here.motion, tmp_path / "ref.bvh", overwrite=True)
        assert (out / p.name).read_bytes() == (tmp_path / "ref.bvh").read_bytes()
    # novel="correct" reaches the Dask workers too
    novel = tmp_path / "novel"
    fixed = clean_batch(
        good[:2], model_dir, novel, workers=2, engine="dask", novel="correct", progress=False
    )
    assert fixed.n_novel_corrected == fixed.n_novel > 0
    for p in good[:2]:
        here = clean(read_motion(p), models, file=str(p), novel="correct")
        got = fixed.frames[fixed.frames["file"] == str(p)].reset_index(drop=True)
        pd.testing.assert_frame_equal(got, here.frames.reset_index(drop=True), check_dtype=False)


def _crashing_task(task):  # runs in the worker process (imported there by reference)
    if "crash" in Path(task.input).name:
        os._exit(13)
    return batch_mod.clean_file_task(task)


@pytest.mark.slow
def test_worker_crash_is_a_failed_file(tmp_path: Path, model_dir: Path, monkeypatch) -> None:
    inp = tmp_path / "in"
    _copy_takes(inp, 6)
    shutil.copyfile(inp / "take_000.bvh", inp / "take_crash.bvh")
    monkeypatch.setattr(batch_mod, "_TASK", _crashing_task)
    result = clean_batch([inp], model_dir, tmp_path / "out", workers=2, progress=False)
    status = dict(zip(result.manifest["output"].fillna(""), result.manifest["status"], strict=True))
    failed = result.manifest[result.manifest["status"] == STATUS_FAILED]
    assert list(failed["file"].map(lambda f: Path(f).name)) == ["take_crash.bvh"]
    assert "worker process died" in failed["error"].iloc[0]
    assert sum(s == STATUS_CLEANED for s in status.values()) == 6


# ------------------------------------------------------------------------- one file here
def _without_seconds(manifest: pd.DataFrame, name: str) -> dict:
    row = manifest[manifest["file"].map(lambda f: Path(f).name) == name].iloc[0].to_dict()
    row.pop("seconds")
    # a column with no value at all holds None, one beside strings NaN: both are "none"
    return {k: None if v is None or (isinstance(v, float) and np.isnan(v)) else v
            for k, v in row.items()}  # fmt: skip


def test_one_file_is_cleaned_in_this_process(tmp_path: Path, model_dir: Path, monkeypatch):
    (take,) = _copy_takes(tmp_path / "in", 1)

    def no_pool(*args, **kwargs):
        raise AssertionError("a one-file batch started a worker pool")

    monkeypatch.setattr(batch_mod, "make_engine", no_pool)
    result = clean_batch([take], model_dir, tmp_path / "out", workers=2, progress=False)
    assert list(result.manifest["status"]) == [STATUS_CLEANED]
    assert (tmp_path / "out" / take.name).is_file() and len(result.frames)
    # a broken file fails here as in a worker: a manifest row, no exception
    (tmp_path / "bad").mkdir()
    bad = tmp_path / "bad" / "broken_empty.bvh"
    bad.write_text("")
    failed = clean_batch([bad], model_dir, tmp_path / "out_bad", progress=False)
    assert list(failed.manifest["status"]) == [STATUS_FAILED] and failed.all_bad_input


@pytest.mark.slow
def test_one_file_here_is_the_same_as_in_a_worker(tmp_path: Path, model_dir: Path) -> None:
    inp = tmp_path / "in"
    take = _copy_takes(inp, 2)[0]
    _break_files(inp)
    here = clean_batch([take], model_dir, tmp_path / "here", progress=False)
    pool = clean_batch([inp], model_dir, tmp_path / "pool", workers=2, progress=False)
    assert _without_seconds(here.manifest, take.name) == _without_seconds(pool.manifest, take.name)
    assert (tmp_path / "here" / take.name).read_bytes() == (
        tmp_path / "pool" / take.name
    ).read_bytes()
    pooled = pool.frames[pool.frames["file"] == here.frames["file"].iloc[0]]
    pd.testing.assert_frame_equal(here.frames.reset_index(drop=True), pooled.reset_index(drop=True))
    pd.testing.assert_frame_equal(
        here.summary.reset_index(drop=True),
        pool.summary[pool.summary["file"] == here.summary["file"].iloc[0]].reset_index(drop=True),
    )
    # every broken file: the same one-line error alone as among others
    for name in ("broken_truncated.bvh", "broken_garbage.bvh", "broken_skeleton.bvh"):
        alone = clean_batch([inp / name], model_dir, tmp_path / f"alone_{name}", progress=False)
        assert _without_seconds(alone.manifest, name) == _without_seconds(pool.manifest, name)
        assert alone.exit_code == 2


# ------------------------------------------------------------------------------ safety
def test_never_writes_over_an_input(tmp_path: Path, model_dir: Path) -> None:
    inp = tmp_path / "in"
    files = _copy_takes(inp, 2)
    before = {p: p.read_bytes() for p in files}
    with pytest.raises(MocapError, match="refusing to write over the input"):
        clean_batch([inp], model_dir, inp, workers=1, progress=False)
    # through a symlink: out/take_000.bvh is a link to the input
    out = tmp_path / "out"
    out.mkdir()
    (out / "take_000.bvh").symlink_to(files[0])
    with pytest.raises(MocapError, match="refusing to write over the input"):
        clean_batch([inp], model_dir, out, workers=1, overwrite=True, progress=False)
    # out_dir reached through a symlinked folder
    (tmp_path / "alias").symlink_to(inp)
    with pytest.raises(MocapError, match="refusing to write over the input"):
        clean_batch([inp], model_dir, tmp_path / "alias", workers=1, progress=False)
    assert {p: p.read_bytes() for p in files} == before


@pytest.mark.slow
def test_out_dir_inside_the_input_folder(tmp_path: Path, model_dir: Path) -> None:
    inp = tmp_path / "in"
    _copy_takes(inp, 2)
    out = inp / "cleaned"
    first = clean_batch([inp], model_dir, out, workers=1, progress=False)
    assert len(first.manifest) == 2
    again = clean_batch([inp], model_dir, out, workers=1, progress=False)
    assert len(again.manifest) == 2 and (again.manifest["status"] == STATUS_SKIPPED).all()


@pytest.mark.slow
def test_existing_output_needs_overwrite(tmp_path: Path, model_dir: Path) -> None:
    inp = tmp_path / "in"
    _copy_takes(inp, 2)
    out = tmp_path / "out"
    out.mkdir()
    (out / "take_001.bvh").write_text("someone else's file")
    with pytest.raises(MocapError, match="output exists"):
        clean_batch([inp], model_dir, out, workers=1, progress=False)
    assert (out / "take_001.bvh").read_text() == "someone else's file"
    assert not (out / "manifest.parquet").exists()
    done = clean_batch([inp], model_dir, out, workers=1, overwrite=True, progress=False)
    assert (done.manifest["status"] == STATUS_CLEANED).all()
    assert read_motion(out / "take_001.bvh").n_frames > 0


@pytest.mark.slow
def test_dry_run_writes_nothing(tmp_path: Path, model_dir: Path) -> None:
    inp = tmp_path / "in"
    _copy_takes(inp, 3)
    out = tmp_path / "out"
    result = clean_batch([inp], model_dir, out, dry_run=True, progress=False)
    assert not out.exists()
    assert (result.manifest["status"] == STATUS_PLANNED).all() and result.exit_code == 0
    clean_batch([inp], model_dir, out, workers=1, progress=False)
    listing = sorted(p.name for p in out.iterdir())
    planned = clean_batch([inp], model_dir, out, dry_run=True, force=True, progress=False)
    assert (planned.manifest["status"] == STATUS_PLANNED).all()
    assert sorted(p.name for p in out.iterdir()) == listing


def test_bad_options_fail_before_any_work(tmp_path: Path, model_dir: Path) -> None:
    inp = tmp_path / "in"
    _copy_takes(inp, 1)
    out = tmp_path / "out"
    with pytest.raises(ConfigError, match="unknown engine"):
        clean_batch([inp], model_dir, out, engine="spark", progress=False)
    with pytest.raises(ConfigError, match="dask"):
        clean_batch([inp], model_dir, out, scheduler="tcp://x:1", progress=False)
    with pytest.raises(ConfigError, match="not in the model"):
        clean_batch([inp], model_dir, out, joints=["NoSuchJoint"], progress=False)
    with pytest.raises(ConfigError, match="novel must be one of report, correct, got 'fix'"):
        clean_batch([inp], model_dir, out, novel="fix", progress=False)
    with pytest.raises(MocapError, match="model folder not found"):
        clean_batch([inp], tmp_path / "nomodel", out, progress=False)
    assert not out.exists()


# ------------------------------------------------------------------------------ warnings
def _short_parameter_c3d(path: Path) -> Path:
    """The C3D fixture with its header declaring one parameter block fewer than its records use:
    read with a MocapWarning (and otherwise as the fixture)."""
    data = bytearray((FIXTURES / "c3d" / "rotations.c3d").read_bytes())
    at = (data[0] - 1) * 512 + 2
    data[at] -= 1
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(bytes(data))
    return path


@pytest.mark.slow
def test_reader_warnings_reach_the_caller_from_here_and_from_workers(tmp_path: Path) -> None:
    """A tolerated defect is one MocapWarning naming the file, whether the file was cleaned in
    this process (one file) or in a worker process (a batch)."""
    c3d = FIXTURES / "c3d" / "rotations.c3d"
    model = tmp_path / "model"
    train_model([c3d], model, map_params=SMALL_MAP, max_patterns=300, progress=False)
    inp = tmp_path / "in"
    bad = [_short_parameter_c3d(inp / f"short_{i}.c3d") for i in range(2)]
    shutil.copy(c3d, inp / "fine.c3d")
    for files, workers, out in (([bad[0]], 1, "here"), ([inp], 2, "pool")):
        with pytest.warns(MocapWarning) as seen:
            result = clean_batch(files, model, tmp_path / out, workers=workers, progress=False)
        assert set(result.manifest["status"]) == {STATUS_CLEANED}
        texts = [str(w.message) for w in seen if issubclass(w.category, MocapWarning)]
        named = sorted(p.name for p in (bad if workers > 1 else bad[:1]))
        assert sorted(Path(t.split(":")[0]).name for t in texts) == named, texts
        assert all("parameter blocks" in t and "\n" not in t for t in texts)


def test_a_clean_imports_no_scipy_spatial(tmp_path: Path, model_dir: Path) -> None:
    """Cleaning a BVH take with a local-method model, in a fresh process, never imports
    scipy.spatial (about 0.4 s and 37 MB of a cold clean): the map's trees are compiled and the
    cKDTree is built only by training and by searches that need it."""
    import subprocess
    import sys

    (take,) = _copy_takes(tmp_path / "in", 1)
    code = (
        "import sys; from mocap_clean.batch import clean_batch; "
        f"r = clean_batch([{str(take)!r}], {str(model_dir)!r}, {str(tmp_path / 'out')!r}, "
        "progress=False); "
        "print(r.exit_code, 'scipy.spatial' in sys.modules)"
    )
    root = str(Path(__file__).resolve().parents[2])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([root, os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env
    )
    assert out.stdout.split()[-2:] == ["0", "False"], out.stdout + out.stderr
