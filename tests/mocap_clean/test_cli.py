"""The command line through typer's CliRunner: every command, every exit code, every error line."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from conftest import FIXTURES, ROOT, shared_file
from typer.testing import CliRunner

from mocap_clean import cli, cli_output

#: The README's first command (after `python -m pip install -e .`); a test runs exactly this.
README_COMMAND = "mocap-clean run pipelines/default.toml"

SMALL = ["--nodes", "150", "--epochs", "5", "--max-patterns", "300", "--jobs", "1"]

runner = CliRunner()


def invoke(*args: str | Path):
    return runner.invoke(cli.app, [str(a) for a in args])


def _error_line(result) -> str:
    """The single ``error: …`` line of a usage failure (and no traceback)."""
    assert result.exit_code == 2, (result.exit_code, result.output)
    lines = [ln for ln in result.stderr.splitlines() if ln.startswith("error: ")]
    assert len(lines) == 1, result.stderr
    assert "Traceback" not in result.output
    assert result.stdout == ""
    return lines[0]


def _fixture_files(kind: str) -> list[Path]:
    files = sorted((FIXTURES / kind).glob("*.bvh"))
    if not files:
        pytest.skip(f"fixtures/{kind} has no BVH files (run fixtures/make_fixtures.py)")
    return files


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    _fixture_files("train")
    target = tmp_path_factory.mktemp("cli") / "model"
    # joints trained in parallel worker processes (the default), the other tests train serially
    result = invoke("train", FIXTURES / "train", "--out", target, *SMALL[:-2], "--jobs", "2")
    assert result.exit_code == 0, result.output
    return target


@pytest.fixture
def takes(tmp_path: Path) -> Path:
    folder = tmp_path / "takes"
    folder.mkdir()
    files = _fixture_files("takes")
    for i in range(3):  # three takes, whatever the number of fixtures
        shutil.copyfile(files[i % len(files)], folder / f"take_{i}.bvh")
    return folder


# -------------------------------------------------------------------------------- general
def test_help_lists_the_commands() -> None:
    result = invoke("--help")
    assert result.exit_code == 0
    for name in ("inspect", "train", "clean", "report", "run"):
        assert name in result.stdout
    assert invoke("--version").stdout.startswith("mocap-clean ")


def test_unknown_command_and_missing_option_exit_2() -> None:
    assert invoke("nonsense").exit_code == 2
    assert invoke("clean", "x.bvh").exit_code == 2  # --model/--out missing (typer usage error)


@pytest.mark.slow
def test_python_dash_m_runs_the_same_app() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "mocap_clean", "--help"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=60,
    )
    assert proc.returncode == 0 and "inspect" in proc.stdout


def test_a_bug_still_shows_its_traceback(monkeypatch, tmp_path: Path) -> None:
    def boom(*args, **kwargs):
        raise RuntimeError("a bug")

    monkeypatch.setattr(cli, "read_motion", boom)
    f = tmp_path / "x.bvh"
    f.write_text("")
    result = invoke("inspect", f)
    assert isinstance(result.exception, RuntimeError)
    assert result.exit_code not in (0, 2)


# -------------------------------------------------------------------------------- inspect
def test_inspect_human_and_json() -> None:
    take = _fixture_files("takes")[0]
    human = invoke("inspect", take)
    assert human.exit_code == 0, human.output
    assert "frames" in human.stdout and "joints" in human.stdout
    data = json.loads(invoke("inspect", take, "--json").stdout)
    assert data["format"] == "bvh" and data["frames"] > 0
    assert len(data["joints"]) == data["n_joints"]
    assert data["joints"][0]["parent"] is None
    assert {"name", "parent", "rotation_order", "gaps"} <= set(data["joints"][0])


@pytest.mark.shared_data
def test_inspect_real_c3d_with_a_reader_option() -> None:
    path = shared_file("c3d", "pig_motion3_ff.c3d")
    result = invoke("inspect", path, "--json", "--read-option", "kind=angles")
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["format"] == "c3d"


def test_inspect_errors(tmp_path: Path) -> None:
    line = _error_line(invoke("inspect", tmp_path / "missing.bvh"))
    assert "missing.bvh" in line and "not found" in line
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n")
    line = _error_line(invoke("inspect", bad))
    assert "bad.bvh" in line
    other = tmp_path / "notes.txt"
    other.write_text("x")
    assert "unknown file type" in _error_line(invoke("inspect", other))
    bad_opt = invoke("inspect", bad, "--read-option", "novalue")
    assert "--read-option" in _error_line(bad_opt)
    take = _fixture_files("takes")[0]
    for option, words in (("bvh.foo=1", "'foo' for .bvh files (they take no options)"),
                          ("c3d.knd=angles", "'knd' for .c3d files (they take kind, tree, orders, bad_poses)")):  # fmt: skip
        result = invoke("inspect", take, "--read-option", option)
        assert result.exit_code == 2, result.output
        assert words in _error_line(result)
        assert "Traceback" not in result.output


# ---------------------------------------------------------------------------------- train
@pytest.mark.slow
def test_train_json_and_overwrite(tmp_path: Path) -> None:
    target = tmp_path / "m"
    result = invoke("train", FIXTURES / "train", "--out", target, *SMALL, "--json")
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["status"] == "trained" and data["joints"]
    assert (target / "manifest.json").is_file()
    line = _error_line(invoke("train", FIXTURES / "train", "--out", target, *SMALL))
    assert "exists" in line and "--overwrite" in line
    again = invoke("train", FIXTURES / "train", "--out", target, *SMALL, "--overwrite")
    assert again.exit_code == 0, again.output


def test_train_joint_selection(tmp_path: Path) -> None:
    names = json.loads(invoke("inspect", _fixture_files("train")[0], "--json").stdout)["joints"]
    keep = [j["name"] for j in names[1:3]]
    result = invoke(
        "train", FIXTURES / "train", "--out", tmp_path / "m", *SMALL,
        "--joints", ",".join(keep), "--json",
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert list(json.loads(result.stdout)["joints"]) == keep
    excl = invoke(
        "train", FIXTURES / "train", "--out", tmp_path / "e", *SMALL,
        "--exclude", keep[0], "--json",
    )  # fmt: skip
    assert excl.exit_code == 0, excl.output
    assert keep[0] not in json.loads(excl.stdout)["joints"]
    line = _error_line(
        invoke("train", FIXTURES / "train", "--out", tmp_path / "x", "--joints", "NoSuchJoint")
    )
    assert "NoSuchJoint" in line


@pytest.mark.shared_data
def test_train_errors(tmp_path: Path) -> None:
    line = _error_line(invoke("train", tmp_path / "nothing", "--out", tmp_path / "m"))
    assert "not found" in line
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "x.bvh").write_text("garbage")
    assert "x.bvh" in _error_line(invoke("train", bad, "--out", tmp_path / "m"))
    line = _error_line(
        invoke("train", FIXTURES / "train", "--out", tmp_path / "m", "--layout", "cube")
    )
    assert "cube" in line
    # training files of two skeletons
    cmu = shared_file("bvh", "cmu_01_01.bvh")
    line = _error_line(invoke("train", FIXTURES / "train", cmu, "--out", tmp_path / "m"))
    assert "cmu_01_01.bvh" in line and "skeleton" in line
    assert not (tmp_path / "m").exists()


@pytest.mark.slow
def test_train_method_choices_and_the_old_name(tmp_path: Path) -> None:
    from mocap_clean.models import METHODS

    assert [m.value for m in cli.Method if m is not cli.Method.DEFAULT] == list(METHODS)
    trained = {}
    for method in ("paper", "default"):
        target = tmp_path / method
        result = invoke("train", FIXTURES / "train", "--out", target, *SMALL, "--method", method)
        assert result.exit_code == 0, result.output
        trained[method] = json.loads((target / "manifest.json").read_text())["training"]["method"]
    assert trained == {"paper": "paper", "default": "local"}  # the old name means local
    magic = invoke("train", FIXTURES / "train", "--out", tmp_path / "x", "--method", "magic")
    assert magic.exit_code == 2 and "--method" in magic.stderr


# ---------------------------------------------------------------------------------- clean
@pytest.mark.slow
def test_clean_exit_0_json_and_resume(tmp_path: Path, model: Path, takes: Path) -> None:
    out = tmp_path / "out"
    result = invoke("clean", takes, "--model", model, "--out", out, "--json", "--workers", "1")
    data = json.loads(result.stdout)  # stdout is JSON only
    assert data["files"] == 3 and data["failed"] == 0
    assert result.exit_code == (1 if data["unresolved_cells"] else 0)
    assert {"frames.parquet", "summary.parquet", "manifest.parquet"} <= {
        p.name for p in out.iterdir()
    }
    again = invoke("clean", takes, "--model", model, "--out", out, "--json", "--workers", "1")
    assert json.loads(again.stdout)["skipped"] == 3
    human = invoke("clean", takes, "--model", model, "--out", out, "--workers", "1")
    assert "3 up to date" in human.stdout


@pytest.mark.slow
def test_clean_failed_files_exit_1(tmp_path: Path, model: Path, takes: Path) -> None:
    (takes / "garbage.bvh").write_text("not a bvh at all")
    src = next(takes.glob("*.bvh")).read_text()
    (takes / "truncated.bvh").write_text(src[: len(src) // 2].rstrip()[:-2])
    out = tmp_path / "out"
    result = invoke("clean", takes, "--model", model, "--out", out, "--workers", "1")
    assert result.exit_code == 1, result.output
    failed = [ln for ln in result.stderr.splitlines() if ln.startswith("failed: ")]
    assert len(failed) == 2
    assert any("garbage.bvh" in ln for ln in failed) and any("truncated.bvh" in ln for ln in failed)
    assert "Traceback" not in result.output
    manifest = pd.read_parquet(out / "manifest.parquet")
    assert (manifest["status"] == "failed").sum() == 2


@pytest.mark.slow
@pytest.mark.shared_data
def test_clean_skeleton_mismatch_names_the_joints(tmp_path: Path, model: Path) -> None:
    cmu = shared_file("bvh", "cmu_12_01_walk.bvh")
    result = invoke("clean", cmu, "--model", model, "--out", tmp_path / "o", "--workers", "1")
    assert result.exit_code == 2  # the only file failed for its content: bad input
    (line,) = [ln for ln in result.stderr.splitlines() if ln.startswith("error: ")]
    assert "cmu_12_01_walk.bvh" in line and "another skeleton" in line and "joints differ" in line


def test_clean_usage_errors(tmp_path: Path, model: Path, takes: Path) -> None:
    out = tmp_path / "out"
    assert "not found" in _error_line(
        invoke("clean", tmp_path / "nope.bvh", "--model", model, "--out", out)
    )
    assert "model" in _error_line(invoke("clean", takes, "--model", tmp_path / "m", "--out", out))
    # a choice the option does not offer: a usage error of the option (exit 2, no traceback)
    spark = invoke("clean", takes, "--model", model, "--out", out, "--engine", "spark")
    assert spark.exit_code == 2 and "Traceback" not in spark.output
    assert "--engine" in spark.stderr and "spark" in spark.stderr and "dask" in spark.stderr
    fix = invoke("clean", takes, "--model", model, "--out", out, "--novel", "fix")
    assert fix.exit_code == 2 and "Traceback" not in fix.output and not out.exists()
    assert "--novel" in fix.stderr and "'fix'" in fix.stderr and "correct" in fix.stderr
    # output exists without --overwrite
    out.mkdir()
    name = next(takes.glob("*.bvh")).name
    (out / name).write_text("mine")
    line = _error_line(invoke("clean", takes, "--model", model, "--out", out))
    assert "output exists" in line and "--overwrite" in line and name in line
    # output == input, also through a symlink
    assert "refusing to write over the input" in _error_line(
        invoke("clean", takes, "--model", model, "--out", takes)
    )
    link = tmp_path / "link"
    link.mkdir()
    (link / name).symlink_to(takes / name)
    line = _error_line(invoke("clean", takes, "--model", model, "--out", link, "--overwrite"))
    assert "refusing to write over the input" in line
    assert (out / name).read_text() == "mine"


def test_novel_choices_are_the_cleanup_modes() -> None:
    from mocap_clean.cleanup import NOVEL_MODES

    assert tuple(m.value for m in cli.Novel) == NOVEL_MODES
    assert "--novel" in invoke("clean", "--help").stdout


def _result(glitches: int, files: int, novel: int, fixed: int) -> SimpleNamespace:
    return SimpleNamespace(
        n_glitches_corrected=glitches, n_glitch_files=files, n_novel=novel, n_novel_corrected=fixed
    )


def test_clean_closing_line_wording() -> None:
    line = cli_output.outcome_line
    assert line(_result(23, 2, 201, 0)) == (
        "23 glitch cells corrected in 2 files; 201 cells of new motion outside the model left "
        "as they are (see report)"
    )
    assert line(_result(23, 2, 201, 201)) == (
        "23 glitch cells corrected in 2 files; 201 cells of new motion outside the model "
        "corrected as asked (--novel correct)"
    )
    # nothing novel: not mentioned
    assert line(_result(1, 1, 0, 0)) == "1 glitch cell corrected in 1 file"
    assert line(_result(0, 0, 0, 0)) == "no glitch cells corrected"
    assert line(_result(0, 0, 1, 0)) == (
        "no glitch cells corrected; 1 cell of new motion outside the model left as it is "
        "(see report)"
    )
    # --novel correct with some novel corrections unresolved: those are left as they are
    assert line(_result(5, 1, 10, 8)).endswith(
        "; 8 cells of new motion outside the model corrected as asked (--novel correct); "
        "2 cells of new motion outside the model left as they are (see report)"
    )


_CLOSING = re.compile(
    r"^(?:(?P<glitches>\d+) glitch cells? corrected in (?P<files>\d+) files?|no glitch cells "
    r"corrected)(?:; (?P<novel>\d+) cells? of new motion outside the model "
    r"(?P<what>left as (?:they are|it is) \(see report\)|corrected as asked \(--novel "
    r"correct\)))?$"
)


def _closing(stdout: str) -> dict[str, int | str]:
    """The numbers of the clean command's closing line (its last line)."""
    last = stdout.rstrip("\n").splitlines()[-1]
    match = _CLOSING.match(last)
    assert match, last
    out = {k: int(v) if v and v.isdigit() else v for k, v in match.groupdict().items()}
    return {k: (0 if v is None and k != "what" else v) for k, v in out.items()}


def _counts_equal(out: Path, report_json: dict) -> pd.DataFrame:
    """summary.parquet and report --json count exactly what frames.parquet flags."""
    frames = pd.read_parquet(out / "frames.parquet")
    summary = pd.read_parquet(out / "summary.parquet")
    flags = {
        "frames": pd.Series(True, index=frames.index),
        "tested": ~frames["gap"],
        "gaps": frames["gap"],
        "valid": frames["valid"],
        "invalid": ~frames["valid"] & ~frames["gap"],
        "corrected": frames["corrected"],
        "unresolved": frames["unresolved"],
        "novel": frames["novel"],
        "novel_corrected": frames["novel"] & frames["corrected"],
        "novel_left": frames["novel"] & ~frames["corrected"] & ~frames["unresolved"],
        "one_sided": frames["one_sided"],
    }
    keys = [frames["file"], frames["joint"]]
    by_cell = summary.set_index(["file", "joint"])
    for name, flag in flags.items():
        expected = flag.groupby(keys, sort=False).sum()
        assert by_cell[name].to_dict() == expected.to_dict(), name
    per_file = {r["file"]: r for r in report_json["files"]}
    per_joint = {r["joint"]: r for r in report_json["joints"]}
    assert set(per_file) == set(frames["file"]) and set(per_joint) == set(frames["joint"])
    for name, flag in flags.items():
        if name == "frames":
            continue
        assert {f: r[name] for f, r in per_file.items()} == flag.groupby(
            frames["file"]
        ).sum().to_dict(), name
        assert {j: r[name] for j, r in per_joint.items()} == flag.groupby(
            frames["joint"]
        ).sum().to_dict(), name
    counts = [*flags]
    assert [{k: r[k] for k in counts} for r in report_json["summary"]] == summary[counts].to_dict(
        orient="records"
    )
    return frames


@pytest.mark.slow
def test_clean_novel_report_and_correct(tmp_path: Path, model: Path, takes: Path) -> None:
    out = tmp_path / "out"
    args = ("clean", takes, "--model", model, "--out", out, "--workers", "1")
    reported = invoke(*args)
    assert reported.exit_code in (0, 1), reported.output
    frames = _counts_equal(out, json.loads(invoke("report", out, "--json").stdout))
    glitch = frames["corrected"] & ~frames["novel"]
    assert frames["novel"].sum() > 0 and not (frames["novel"] & frames["corrected"]).any()
    assert _closing(reported.stdout) == {
        "glitches": int(glitch.sum()),
        "files": frames.loc[glitch, "file"].nunique(),
        "novel": int(frames["novel"].sum()),
        "what": "left as they are (see report)",
    }
    text = invoke("report", out).stdout
    assert f"{int(frames['novel'].sum())} novel cells left as they are" in " ".join(text.split())
    # --novel correct: a new configuration, so every file is cleaned again (with --overwrite)
    fixed = invoke(*args, "--novel", "correct", "--overwrite")
    assert fixed.exit_code in (0, 1), fixed.output
    assert "3 cleaned, 0 up to date" in fixed.stdout
    data = json.loads(invoke("report", out, "--json").stdout)
    after = _counts_equal(out, data)
    novel_fixed = after["novel"] & after["corrected"]
    np.testing.assert_array_equal(after["novel"], frames["novel"])
    assert novel_fixed.sum() == (after["novel"] & ~after["unresolved"]).sum() > 0
    assert _closing(fixed.stdout) == {
        "glitches": int(glitch.sum()),
        "files": frames.loc[glitch, "file"].nunique(),
        "novel": int(novel_fixed.sum()),
        "what": "corrected as asked (--novel correct)",
    }
    text = " ".join(invoke("report", out).stdout.split())
    assert f"{int(novel_fixed.sum())} novel cells corrected" in text
    # the same option again: up to date; the json says what was done
    again = json.loads(invoke(*args, "--novel", "correct", "--json").stdout)
    assert again["skipped"] == 3 and again["novel"] == "correct"
    assert again["novel_corrected_cells"] == int(novel_fixed.sum())
    assert again["glitch_corrected_cells"] == int(glitch.sum())
    assert again["one_sided_cells"] == int(after["one_sided"].sum())


def test_clean_dry_run(tmp_path: Path, model: Path, takes: Path) -> None:
    out = tmp_path / "out"
    result = invoke("clean", takes, "--model", model, "--out", out, "--dry-run", "--json")
    assert result.exit_code == 0
    assert json.loads(result.stdout)["planned"] == 3
    assert not out.exists()


# --------------------------------------------------------------------------------- report
@pytest.mark.slow
def test_report_exit_codes_json_and_plots(tmp_path: Path, model: Path, takes: Path) -> None:
    out = tmp_path / "out"
    invoke("clean", takes, "--model", model, "--out", out, "--workers", "1")
    result = invoke("report", out)
    manifest = pd.read_parquet(out / "manifest.parquet")
    frames = pd.read_parquet(out / "frames.parquet")
    assert result.exit_code == (1 if frames["unresolved"].any() else 0)
    assert result.stdout.strip()
    data = json.loads(invoke("report", out, "--json").stdout)
    assert len(data["manifest"]) == len(manifest) and data["failed"] == 0
    pytest.importorskip("matplotlib")
    plots = tmp_path / "plots"
    res = invoke("report", out, "--plots", plots, "--model", model, "--json")
    assert res.exit_code == result.exit_code, res.output
    pngs = [Path(p) for p in json.loads(res.stdout)["plots"]]
    assert all(p.suffix == ".png" and p.is_file() for p in pngs)
    # one figure per take and joint with corrected, unresolved or novel cells
    hit = frames[frames["corrected"] | frames["unresolved"] | frames["novel"]]
    assert {(p.parent.name, p.stem) for p in pngs} == {
        (Path(f).name, j) for f, j in zip(hit["file"], hit["joint"], strict=True)
    }
    not_drawn = json.loads(res.stdout)["not_drawn"]
    assert {"file", "joint", "reason"} == set(not_drawn[0])  # the root at least
    assert not {(Path(n["file"]).name, n["joint"]) for n in not_drawn} & {
        (p.parent.name, p.stem) for p in pngs
    }
    page = invoke("report", out, "--html", "--json")
    assert page.exit_code == result.exit_code, page.output
    assert Path(json.loads(page.stdout)["html"]) == out / "report.html"


@pytest.mark.slow
def test_report_failed_files_exit_1_and_errors(tmp_path: Path, model: Path, takes: Path) -> None:
    (takes / "garbage.bvh").write_text("garbage")
    out = tmp_path / "out"
    invoke("clean", takes, "--model", model, "--out", out, "--workers", "1")
    assert invoke("report", out).exit_code == 1
    assert "not found" in _error_line(invoke("report", tmp_path / "none"))
    (tmp_path / "empty").mkdir()
    assert "no reports" in _error_line(invoke("report", tmp_path / "empty"))


# ------------------------------------------------------------------------------------ run
def _project_copy(tmp_path: Path) -> Path:
    """The pipeline and the fixtures it names, in the same relative layout as the project."""
    root = tmp_path / "project"
    (root / "pipelines").mkdir(parents=True)
    shutil.copyfile(ROOT / "pipelines" / "default.toml", root / "pipelines" / "default.toml")
    for kind in ("train", "takes"):
        _fixture_files(kind)
        shutil.copytree(FIXTURES / kind, root / "fixtures" / kind)
    return root


@pytest.mark.slow
def test_readme_first_command(tmp_path: Path, monkeypatch) -> None:
    readme = ROOT / "README.md"
    if readme.is_file():
        assert README_COMMAND in readme.read_text()
    root = _project_copy(tmp_path)
    monkeypatch.chdir(root)
    program, *args = README_COMMAND.split()
    assert program == "mocap-clean"
    result = runner.invoke(cli.app, args)
    assert result.exit_code in (0, 1), result.output
    out = root / "out" / "default"
    cleaned = out / "cleaned"
    manifest = pd.read_parquet(cleaned / "manifest.parquet")
    assert (manifest["status"] == "ok").all()
    assert result.exit_code == (
        1 if pd.read_parquet(cleaned / "frames.parquet")["unresolved"].any() else 0
    )
    assert (out / "model" / "manifest.json").is_file()
    for f in (root / "fixtures" / "takes").glob("*.bvh"):
        assert (cleaned / f.name).is_file()
    # running it again is cheap: the model is kept, every file is up to date
    again = runner.invoke(cli.app, [*args, "--json"])
    data = json.loads(again.stdout)
    assert data["train"]["status"] == "up to date"
    assert data["clean"]["skipped"] == len(manifest)


def test_report_on_a_folder_holding_only_an_old_frames_table(tmp_path: Path) -> None:
    from mocap_clean.cleanup import FRAMES_DTYPES

    n = 6
    frames = pd.DataFrame(
        {
            "file": ["take.bvh"] * n, "frame": range(n), "joint": ["Knee"] * n,
            "gap": [True] + [False] * 5, "distance": [float("nan"), 1, 1, 9, 9, 1],
            "threshold": [5.0] * n, "valid": [False, True, True, False, False, True],
            "corrected": [False, False, False, True, True, False], "unresolved": [False] * n,
            "correction_deg": [float("nan"), 0, 0, 12.5, 30.0, 0], "halvings": [0] * n,
        }
    )  # fmt: skip
    assert set(frames.columns) == set(FRAMES_DTYPES) - {"novel", "one_sided"}  # before them
    old = tmp_path / "old"
    old.mkdir()
    frames.to_parquet(old / "frames.parquet")
    result = invoke("report", old, "--json")
    assert result.exit_code == 0, result.output
    (row,) = json.loads(result.stdout)["files"]
    assert (row["tested"], row["invalid"], row["corrected"], row["novel"]) == (5, 2, 2, 0)
    assert row["max_correction_deg"] == 30.0
    human = invoke("report", old)
    assert human.exit_code == 0 and "take.bvh" in human.stdout
    frames.drop(columns=["halvings"]).to_parquet(old / "frames.parquet")
    line = _error_line(invoke("report", old))
    assert "frames.parquet: not a frames table this version reads: no column halvings" in line


def test_run_errors_and_dry_run(tmp_path: Path) -> None:
    assert "not found" in _error_line(invoke("run", tmp_path / "none.toml"))
    bad = tmp_path / "bad.toml"
    bad.write_text('[clean]\ninputs = ["x"]\nout = "o"\nmodel = "m"\nwokers = 2\n')
    line = _error_line(invoke("run", bad))
    assert "bad.toml" in line and "wokers" in line
    bad.write_text("[train\ninputs = 1\n")
    assert "bad.toml" in _error_line(invoke("run", bad))
    bad.write_text('[clean]\ninputs = ["x"]\nout = "o"\nmodel = "m"\nnovel = "fix"\n')
    line = _error_line(invoke("run", bad))
    assert "bad.toml" in line and "[clean] novel" in line and "report, correct" in line
    root = _project_copy(tmp_path)
    dry = invoke("run", root / "pipelines" / "default.toml", "--dry-run")
    assert dry.exit_code == 0, dry.output
    assert not (root / "out").exists()
