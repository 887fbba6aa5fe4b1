"""Pipeline files: validation with clear errors, relative paths, runs and re-runs, shipped pipelines."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest
from conftest import FIXTURES, ROOT, shared_file

from mocap_clean.errors import ConfigError, MocapError, ModelError
from mocap_clean.pipeline import load_pipeline, run_pipeline

PIPELINES = ROOT / "pipelines"


def _write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path


def _needs_fixtures() -> None:
    for kind in ("train", "takes"):
        if not any((FIXTURES / kind).glob("*.bvh")):
            pytest.skip(f"fixtures/{kind} has no BVH files (run fixtures/make_fixtures.py)")


# ----------------------------------------------------------------------------- validation
@pytest.mark.parametrize("name", ["default.toml", "theia_c3d.toml", "plugin_gait.toml"])
def test_shipped_pipelines_load(name: str) -> None:
    pipe = load_pipeline(PIPELINES / name)
    assert pipe.train is not None and pipe.clean is not None and pipe.report is not None
    # paths are relative to the pipeline file's folder
    assert all(
        not p.is_absolute() or str(p).startswith(str(ROOT.parent)) for p in pipe.train.inputs
    )
    assert pipe.clean.model == pipe.train.model
    assert pipe.train.model.resolve().parent.parent == (ROOT / "out").resolve()
    assert pipe.clean.novel == "report"


def test_paths_are_relative_to_the_pipeline_file(tmp_path: Path, monkeypatch) -> None:
    p = _write(
        tmp_path / "conf" / "p.toml",
        '[train]\ninputs = ["../data"]\nmodel = "m"\n[clean]\ninputs = ["../takes", "x.bvh"]\n'
        'out = "../out"\n[read]\nc3d = { tree = "tree.toml", kind = "rotations" }\n',
    )
    monkeypatch.chdir(tmp_path / "conf")
    pipe = load_pipeline(p)
    assert pipe.train.inputs == [tmp_path / "data"]
    assert pipe.train.model == tmp_path / "conf" / "m"
    assert pipe.clean.inputs == [tmp_path / "takes", tmp_path / "conf" / "x.bvh"]
    assert pipe.clean.out == tmp_path / "out"
    assert pipe.read_options == {
        ".c3d": {"tree": str(tmp_path / "conf" / "tree.toml"), "kind": "rotations"}
    }


BAD = {
    "unknown section": ("[trian]\ninputs = []\n", r"unknown section \[trian\]"),
    "no steps": ("[report]\nplots = true\n", r"\[train\] or a \[clean\]"),
    "unknown key": (
        '[clean]\ninputs = ["a"]\nout = "o"\nmodel = "m"\nwokers = 2\n',
        r"\[clean\] wokers: unknown key",
    ),
    "wrong type": (
        '[clean]\ninputs = ["a"]\nout = "o"\nmodel = "m"\nworkers = "two"\n',
        r"\[clean\] workers: expected an integer",
    ),
    "too small": (
        '[clean]\ninputs = ["a"]\nout = "o"\nmodel = "m"\nworkers = 0\n',
        r"\[clean\] workers: expected at least 1",
    ),
    "bad engine": (
        '[clean]\ninputs = ["a"]\nout = "o"\nmodel = "m"\nengine = "spark"\n',
        r"\[clean\] engine: expected one of process, dask",
    ),
    "scheduler without dask": (
        '[clean]\ninputs = ["a"]\nout = "o"\nmodel = "m"\nscheduler = "tcp://h:1"\n',
        r"\[clean\] scheduler",
    ),
    "bad novel": (
        '[clean]\ninputs = ["a"]\nout = "o"\nmodel = "m"\nnovel = "fix"\n',
        r"\[clean\] novel: expected one of report, correct, got 'fix'",
    ),
    "novel not a string": (
        '[clean]\ninputs = ["a"]\nout = "o"\nmodel = "m"\nnovel = true\n',
        r"\[clean\] novel: expected a string",
    ),
    "bad method": (
        '[train]\ninputs = ["a"]\nmodel = "m"\nmethod = "boundary"\n',
        r"\[train\] method: expected one of local, paper, got 'boundary'",
    ),
    "missing inputs": ("[train]\nseed = 1\n", r"\[train\] inputs: is required without a \[clean\]"),
    "model without inputs": ('[train]\nmodel = "m"\n', r"\[train\] model: is not used without"),
    "empty inputs": ('[train]\ninputs = []\nmodel = "m"\n', r"\[train\] inputs: lists no file"),
    "two models": (
        '[train]\ninputs = ["a"]\nmodel = "m"\n[clean]\ninputs = ["a"]\nout = "o"\nmodel = "n"\n',
        r"\[clean\] model: is set by \[train\]",
    ),
    "map parameter": (
        '[train]\ninputs = ["a"]\nmodel = "m"\n[train.map]\nnodes = 3\n',
        r"\[train.map\] nodes: unknown map parameter",
    ),
    "plots not bool": (
        '[clean]\ninputs = ["a"]\nout = "o"\nmodel = "m"\n[report]\nplots = "yes"\n',
        r"\[report\] plots: expected true or false",
    ),
    "html not bool": (
        '[clean]\ninputs = ["a"]\nout = "o"\nmodel = "m"\n[report]\nhtml = 1\n',
        r"\[report\] html: expected true or false",
    ),
    "reader type": (
        '[read]\nfbx = { a = 1 }\n[clean]\ninputs = ["a"]\nout = "o"\nmodel = "m"\n',
        r"\[read\] fbx: unknown file type",
    ),
    "toml syntax": ("[train\ninputs = 1\n", r"not valid TOML.*line 1"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_pipeline_files_name_the_file_and_key(tmp_path: Path, case: str) -> None:
    text, pattern = BAD[case]
    p = _write(tmp_path / "bad.toml", text)
    with pytest.raises(ConfigError, match=pattern) as info:
        load_pipeline(p)
    assert str(info.value).startswith(str(p))
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("written", "read"), [("local", "local"), ("paper", "paper"), ("default", "local")]
)
def test_train_method_and_its_old_name(tmp_path: Path, written: str, read: str) -> None:
    p = _write(tmp_path / "p.toml", f'[train]\ninputs = ["a"]\nmodel = "m"\nmethod = "{written}"\n')
    assert load_pipeline(p).train.method == read
    assert (
        load_pipeline(
            _write(tmp_path / "q.toml", '[train]\ninputs = ["a"]\nmodel = "m"\n')
        ).train.method
        == "local"
    )


def test_clean_novel_key_is_read_and_passed_to_the_batch(tmp_path: Path, monkeypatch) -> None:
    import pandas as pd

    from mocap_clean import pipeline as pipeline_mod
    from mocap_clean.batch import BatchResult

    text = '[clean]\ninputs = ["a"]\nout = "o"\nmodel = "m"\n'
    assert load_pipeline(_write(tmp_path / "d.toml", text)).clean.novel == "report"
    p = _write(tmp_path / "p.toml", text + 'novel = "correct"\n')
    assert load_pipeline(p).clean.novel == "correct"
    seen = {}

    def fake_batch(inputs, model, out, **kwargs):
        seen.update(kwargs)
        empty = pd.DataFrame({"status": pd.Series(dtype="object")})
        return BatchResult(out, empty, pd.DataFrame(), pd.DataFrame(), novel=kwargs["novel"])

    monkeypatch.setattr(pipeline_mod, "clean_batch", fake_batch)
    result = run_pipeline(p, progress=False)
    assert seen["novel"] == "correct" and result.clean.novel == "correct"


def test_missing_pipeline_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="pipeline file not found"):
        load_pipeline(tmp_path / "none.toml")


# -------------------------------------------------------------------------------- running
def _small_pipeline(tmp_path: Path, nodes: int = 150) -> Path:
    _needs_fixtures()
    shutil.copytree(FIXTURES / "train", tmp_path / "train")
    takes = tmp_path / "takes"
    takes.mkdir()
    files = sorted((FIXTURES / "takes").glob("*.bvh"))
    for i in range(3):
        shutil.copyfile(files[i % len(files)], takes / f"take_{i}.bvh")
    return _write(
        tmp_path / "p" / "pipe.toml",
        f"""
[train]
inputs = ["../train"]
model = "../out/model"
max_patterns = 300
jobs = 1
[train.map]
n_nodes = {nodes}
max_epochs = 5
[clean]
inputs = ["../takes"]
out = "../out/cleaned"
workers = 1
[report]
plots = false
""",
    )


@pytest.mark.slow
def test_run_train_clean_report_then_rerun(tmp_path: Path) -> None:
    pipe = _small_pipeline(tmp_path)
    lines: list[str] = []
    first = run_pipeline(pipe, progress=False, log=lines.append)
    assert first.train.status == "trained"
    assert first.clean.count("ok") == 3 and first.clean.n_failed == 0
    assert first.exit_code == (1 if first.clean.n_unresolved else 0)
    assert (tmp_path / "out" / "model" / "manifest.json").is_file()
    assert len(pd.read_parquet(tmp_path / "out" / "cleaned" / "manifest.parquet")) == 3
    assert any("trained" in ln for ln in lines)

    second = run_pipeline(pipe, progress=False)
    assert second.train.status == "up to date"
    assert second.clean.count("skipped") == 3

    # other settings: the model is not replaced silently
    pipe.write_text(pipe.read_text().replace("n_nodes = 150", "n_nodes = 120"))
    with pytest.raises(ModelError, match="trained on other files or settings"):
        run_pipeline(pipe, progress=False)
    third = run_pipeline(pipe, progress=False, overwrite=True)
    assert third.train.status == "trained"
    assert third.clean.count("ok") == 3  # new model, new config hash: cleaned again

    forced = run_pipeline(pipe, progress=False, force=True, dry_run=True)
    assert forced.train.status == "planned"
    assert forced.clean.count("planned") == 3


@pytest.mark.slow
def test_report_step_writes_plots_and_the_html_page(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    pipe = _small_pipeline(tmp_path)
    pipe.write_text(pipe.read_text().replace("plots = false", "plots = true\nhtml = true"))
    lines: list[str] = []
    result = run_pipeline(pipe, progress=False, log=lines.append)
    cleaned = tmp_path / "out" / "cleaned"
    assert result.html == cleaned / "report.html" and result.html.is_file()
    assert result.to_dict()["html"] == str(result.html)
    assert all(p.is_relative_to(cleaned / "plots") and p.suffix == ".png" for p in result.plots)
    assert f"report page: {result.html}" in lines
    assert any(ln.startswith("Not drawn in ") for ln in lines)  # the root, at least
    assert result.html.read_text().count('class="viewer-data"') == 3


def test_run_dry_run_writes_nothing(tmp_path: Path) -> None:
    pipe = _small_pipeline(tmp_path)
    result = run_pipeline(pipe, dry_run=True, progress=False)
    assert result.train.status == "planned"
    assert len(result.planned_files) == 3
    assert not (tmp_path / "out").exists()


def test_run_bad_input_fails_before_work(tmp_path: Path) -> None:
    pipe = _write(tmp_path / "p.toml", '[train]\ninputs = ["missing"]\nmodel = "m"\n')
    with pytest.raises(MocapError, match="missing: input not found"):
        run_pipeline(pipe, progress=False)
    assert not (tmp_path / "m").exists()


# ---------------------------------------------------------------------- real-data pipelines
def _copy_pipeline(name: str, tmp_path: Path, nodes: int = 150) -> Path:
    """The shipped pipeline with its paths made absolute, outputs in tmp_path and a smaller map."""
    text = (PIPELINES / name).read_text()
    text = text.replace('"../../shared/', f'"{(ROOT.parent / "shared").as_posix()}/')
    text = text.replace('"../out/', f'"{tmp_path.as_posix()}/out/')
    text = text.replace("n_nodes = 500", f"n_nodes = {nodes}")
    text = text.replace("max_epochs = 20", "max_epochs = 5")
    text = text.replace("seed = 0\n", "seed = 0\njobs = 1\n", 1)
    return _write(tmp_path / name, text)


# The method of each shipped C3D pipeline, set by measurement (docs/tuning.md, "Pipeline methods").
@pytest.mark.shared_data
@pytest.mark.parametrize(
    ("name", "data", "method"),
    [
        ("theia_c3d.toml", "theia_rotation_example.c3d", "local"),
        ("plugin_gait.toml", "pig_motion3_ff.c3d", "local"),
    ],
)
def test_real_c3d_pipelines_run(tmp_path: Path, name: str, data: str, method: str) -> None:
    shared_file("c3d", data)
    assert load_pipeline(PIPELINES / name).train.method == method
    pipe = _copy_pipeline(name, tmp_path)
    result = run_pipeline(pipe, progress=False)
    assert result.train.status == "trained"
    assert result.clean.n_failed == 0, result.clean.failures
    frames = result.clean.frames
    assert len(frames) > 0
    out = tmp_path / "out"
    assert any(out.glob("*/cleaned/*.c3d"))
    (manifest,) = out.glob("*/model/manifest.json")
    training = json.loads(manifest.read_text())["training"]
    assert training["method"] == method
    if method == "paper":  # paper-method maps clean without temporal evidence: nothing is novel
        assert not frames["novel"].any()
    if name == "theia_c3d.toml":
        # the example has NaN poses in frame 0 and frames 336-339: reported as gaps
        gaps = frames[frames["gap"]]
        assert {0, 336, 339} <= set(gaps["frame"])
