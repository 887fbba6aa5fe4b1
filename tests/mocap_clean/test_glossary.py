"""The glossary: one definition per word, used by --help, the report legend and the parquet column
metadata; the counts of every summary satisfy its identities; poor-coverage warnings."""

from __future__ import annotations

import inspect
import json
import re
import sys
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest
from conftest import FIXTURES, shared_file
from rich.console import Console
from typer.testing import CliRunner

from mocap_clean import cli, glossary
from mocap_clean.reports import (
    SCHEMAS,
    SUMMARY_COUNTS,
    count_rows,
    coverage_messages,
    coverage_warnings,
    print_summary,
    summarize,
    write_table_parquet,
)
from mocap_clean.training import CONSTANT_MAX_NODES, LOCAL_MAP_DEFAULTS
from rigidmap import RigidMap

sys.path.insert(0, str(Path(__file__).parent))
from test_reports import _frames

runner = CliRunner()


def _flat(text: str) -> str:
    """Help text as one line of words: rich's box characters and line breaks gone."""
    return " ".join(re.sub(r"[│╭╮╰╯─]", " ", text).split())


def assert_counts_add_up(summary: pd.DataFrame) -> None:
    """Every row, every per-file and per-joint total and the grand total keep the identities."""
    for row in summary.to_dict(orient="records"):
        assert glossary.check_counts(row) == [], row
    for by in ("file", "joint"):
        for name, row in count_rows(summary, by).iterrows():
            assert glossary.check_counts(row.to_dict()) == [], name
    total = summary[list(SUMMARY_COUNTS)].sum().to_dict()
    total["cells"] = int(summary["frames"].sum())
    assert glossary.check_counts(total) == []


# ------------------------------------------------------------------------------ the words
def test_every_report_column_is_defined_and_described_in_the_parquet(tmp_path) -> None:
    frames = pd.concat(
        [
            _frames("a.bvh", "Knee", 12, gaps=[0], invalid=[2, 3], unresolved=[3], novel=[5]),
            _frames("a.bvh", "Hip", 12, novel_left=[4, 5, 6]),
        ],
        ignore_index=True,
    )
    manifest = pd.DataFrame(
        {
            "file": ["a.bvh"], "sha256": ["0" * 64], "status": ["ok"], "error": [None],
            "output": ["a.bvh"], "seconds": [0.5], "config_hash": ["abc"],
            "tool_version": ["0.1.0"], "model": ["m"], "training": ["given"],
        }
    )  # fmt: skip
    tables = {"frames": frames, "summary": summarize(frames), "manifest": manifest}
    for kind, _schema in SCHEMAS.items():
        path = write_table_parquet(tables[kind], tmp_path / f"{kind}.parquet", kind=kind)
        for field in pq.read_schema(path):
            text = (field.metadata or {}).get(b"description", b"").decode()
            assert glossary.define(field.name) in text, (kind, field.name)
    assert (
        "True for a cell counted as novel"
        in SCHEMAS["frames"].field("novel").metadata[b"description"].decode()
    )


def test_define_refuses_an_unknown_word() -> None:
    with pytest.raises(KeyError, match="does not define 'sparkle'"):
        glossary.define("sparkle")


def test_check_counts_names_what_does_not_add_up() -> None:
    good = {"frames": 10, "tested": 9, "gaps": 1, "valid": 6, "invalid": 3, "corrected": 1,
            "unresolved": 1, "novel": 1, "novel_corrected": 0, "novel_left": 1, "one_sided": 0}  # fmt: skip
    assert glossary.check_counts(good) == []
    assert glossary.check_counts({**good, "valid": 5}) == ["tested 9 != valid + invalid 8"]
    assert glossary.check_counts({**good, "joints": 2}) == ["cells 20 != tested + gaps 10"]
    assert glossary.check_counts({**good, "novel_left": 0}) == [
        "invalid 3 != corrected + unresolved + novel_left 2"
    ]
    assert glossary.check_counts({**good, "novel": 0}) == ["novel_left 1 > novel 0"]
    assert glossary.check_counts({"tested": 3}) == []  # counts it lacks are not checked


@pytest.mark.parametrize(
    ("command", "words"),
    [
        ("clean", ["tested", "invalid", "novel", "novel_left", "unresolved", "max_correction_deg",
                   "poor_coverage"]),
        ("report", ["tested", "valid", "corrected", "novel_corrected", "one_sided",
                    "node_coverage", "threshold"]),
        ("train", ["patterns", "converged", "epochs", "threshold"]),
    ],
)  # fmt: skip
def test_help_holds_the_glossary_definitions(command: str, words: list[str]) -> None:
    result = runner.invoke(cli.app, [command, "--help"], env={"COLUMNS": "100"})
    assert result.exit_code == 0, result.output
    text = _flat(result.stdout)
    for word in words:
        assert f"{word}: {glossary.define(word)}" in text, word
    if command != "train":
        assert "tested = valid + invalid" in text
        assert "invalid = corrected + unresolved + novel_left" in text


def test_train_help_states_the_map_defaults() -> None:
    text = _flat(runner.invoke(cli.app, ["train", "--help"], env={"COLUMNS": "100"}).stdout)
    params = inspect.signature(RigidMap).parameters
    local = LOCAL_MAP_DEFAULTS
    assert f"default {local['n_nodes']} with the local method, " in text
    assert f"{params['n_nodes'].default} with the paper's, " in text
    assert f"at most {CONSTANT_MAX_NODES} for a joint that barely moves" in text
    assert f"default {local['max_epochs']} with the local method, " in text
    assert f"{params['max_epochs'].default} with the paper's)" in text


# -------------------------------------------------------------------------- poor coverage
def _share_summary(invalid: list[int], tested: int = 100) -> pd.DataFrame:
    parts = [
        _frames("/takes/a.bvh", f"Joint{k}", tested, novel_left=range(n))
        for k, n in enumerate(invalid)
    ]
    return summarize(pd.concat(parts, ignore_index=True))


def test_poor_coverage_starts_above_the_share() -> None:
    at = int(glossary.POOR_COVERAGE_SHARE * 100)
    s = _share_summary([at, at + 1, 0, 100])
    assert s["poor_coverage"].tolist() == [False, True, False, True]
    warn = coverage_warnings(s)
    assert warn["joint"].tolist() == ["Joint1", "Joint3"]
    assert warn["invalid_share"].tolist() == [(at + 1) / 100, 1.0]
    (line,) = coverage_messages(s)
    assert line.startswith("a.bvh: the model covers 2 of 4 joints poorly")  # relative name
    assert "Joint3 100%, Joint1 21%" in line  # largest share first
    assert "train on takes that include such motion" in line
    assert count_rows(s, "file").loc["/takes/a.bvh", "poor_coverage"] == 2


def test_poor_coverage_in_the_printed_report(tmp_path) -> None:
    write_table_parquet(_share_summary([50, 0]), tmp_path / "summary.parquet", kind="summary")
    console = Console(record=True, width=80)
    print_summary(tmp_path, console)
    flat = " ".join(console.export_text().split())
    assert "Poor coverage: a.bvh: the model covers 1 of 2 joints poorly" in flat
    assert "Joint0 50%" in flat and "train on takes that include such motion" in flat


def test_the_report_names_ten_poorly_covered_files_and_counts_the_others(tmp_path) -> None:
    parts = [_frames(f"/takes/t{k:02d}.bvh", "Knee", 10, novel_left=range(5)) for k in range(12)]
    summary = summarize(pd.concat(parts, ignore_index=True))
    assert len(coverage_messages(summary)) == 12  # stderr gets every file
    write_table_parquet(summary, tmp_path / "summary.parquet", kind="summary")
    console = Console(record=True, width=80)
    print_summary(tmp_path, console)
    flat = " ".join(console.export_text().split())
    assert flat.count("Poor coverage: t") == 10
    assert "Poor coverage: 2 more files (poor_coverage in summary.parquet)." in flat


def _train_and_clean(tmp_path: Path, train: Path, takes: list[Path]) -> tuple[object, Path]:
    model = tmp_path / "model"
    result = runner.invoke(
        cli.app,
        ["train", str(train), "--out", str(model), "--nodes", "150", "--epochs", "5",
         "--jobs", "1"],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    folder = tmp_path / "takes"
    folder.mkdir()
    for t in takes:
        (folder / t.name).write_bytes(t.read_bytes())
    out = tmp_path / "out"
    return runner.invoke(
        cli.app, ["clean", str(folder), "--model", str(model), "--out", str(out), "--workers", "1"]
    ), out


@pytest.mark.shared_data
def test_a_model_of_one_move_warns_on_a_take_of_another(tmp_path) -> None:
    walk = shared_file("bvh", "games105_walk60.bvh")
    idle = shared_file("bvh", "games105_idle.bvh")
    result, out = _train_and_clean(tmp_path, walk, [walk, idle])
    assert result.exit_code in (0, 1), result.output
    warnings = [ln for ln in result.stderr.splitlines() if ln.startswith("warning: ")]
    # the idle take is outside a walking model; the walk it was trained on is not
    assert len(warnings) == 1, result.stderr
    assert warnings[0].startswith("warning: games105_idle.bvh: the model covers")
    assert "lWrist" in warnings[0] and "train on takes that include such motion" in warnings[0]
    summary = pd.read_parquet(out / "summary.parquet")
    poor = summary[summary["poor_coverage"]]
    assert set(poor["file"].map(lambda f: Path(f).name)) == {"games105_idle.bvh"}
    assert "lWrist" in set(poor["joint"])
    assert_counts_add_up(summary)
    report = runner.invoke(cli.app, ["report", str(out), "--json"])
    flagged = {
        (Path(r["file"]).name, r["joint"]) for r in json.loads(report.stdout)["poor_coverage"]
    }
    assert flagged == {("games105_idle.bvh", j) for j in poor["joint"]}


# ---------------------------------------------------------------------- counts add up
@pytest.mark.slow
def test_counts_add_up_on_the_fixture_pipeline(tmp_path) -> None:
    import shutil
    import subprocess

    root = tmp_path / "project"
    shutil.copytree(FIXTURES.parent / "pipelines", root / "pipelines")
    for kind in ("train", "takes"):
        if not any((FIXTURES / kind).glob("*.bvh")):
            pytest.skip(f"fixtures/{kind} has no BVH files (run fixtures/make_fixtures.py)")
        shutil.copytree(FIXTURES / kind, root / "fixtures" / kind)
    run = subprocess.run(
        [sys.executable, "-m", "mocap_clean", "run", "pipelines/default.toml", "--json"],
        cwd=root,
        capture_output=True,
        text=True,
        timeout=600,
        env={"PYTHONPATH": str(FIXTURES.parent), "PATH": "/usr/bin:/bin", "COLUMNS": "80"},
    )
    assert run.returncode in (0, 1), run.stderr
    assert "━" not in run.stderr  # no progress bar when stderr is not a terminal
    cleaned = root / "out" / "default" / "cleaned"
    summary = pd.read_parquet(cleaned / "summary.parquet")
    assert_counts_add_up(summary)
    assert (summary["valid"] + summary["invalid"] == summary["tested"]).all()
    assert summary["novel"].sum() > 0 and summary["corrected"].sum() > 0  # the cases occur
    info = json.loads(run.stdout)["clean"]
    for row in info["per_file"]:
        assert glossary.check_counts(row) == [], row
    assert info["largest_correction_deg"] == pytest.approx(summary["max_correction_deg"].max())
    # the printed report too: its total row adds up
    report = subprocess.run(
        [sys.executable, "-m", "mocap_clean", "report", str(cleaned)],
        capture_output=True,
        text=True,
        timeout=300,
        env={"PYTHONPATH": str(FIXTURES.parent), "PATH": "/usr/bin:/bin", "COLUMNS": "80"},
    )
    assert "tested = valid + invalid" in report.stdout
    assert max(len(line) for line in report.stdout.splitlines()) <= 80


@pytest.mark.shared_data
def test_counts_add_up_on_a_real_capture(tmp_path) -> None:
    take = shared_file("c3d", "theia_rotation_example.c3d")
    from mocap_clean.batch import clean_batch
    from mocap_clean.pipeline import train_model

    model = tmp_path / "model"
    options = {".c3d": {"kind": "rotations"}}
    train_model([take], model, exclude_root=True, map_params={"n_nodes": 150, "max_epochs": 5},
                jobs=1, progress=False, read_options=options)  # fmt: skip
    result = clean_batch([take], model, tmp_path / "out", workers=1, progress=False,
                         read_options=options)  # fmt: skip
    summary = pd.read_parquet(tmp_path / "out" / "summary.parquet")
    assert_counts_add_up(summary)
    assert summary["gaps"].sum() > 0  # the example has NaN poses: gaps are not tested
    assert (summary["frames"] == summary["tested"] + summary["gaps"]).all()
    assert result.to_dict()["per_joint"]


# --------------------------------------------------------------------------- the tables
CMU_NAMES = ["LeftHandIndex1", "RightHandIndex1", "RightFingerBase", "LeftShoulder", "LHipJoint",
             "RightToeBase", "LowerBack", "Spine1"]  # fmt: skip


@pytest.mark.parametrize("width", [60, 80])
def test_tables_hold_whole_joint_names_at_narrow_widths(tmp_path, width: int) -> None:
    parts = [
        _frames(
            "/very/long/absolute/folder/of/the/session/take_long_name_01.bvh",
            name,
            2000 + k,
            gaps=[0],
            invalid=range(1, 3 + k),
            novel=range(100, 110),
            novel_left=range(200, 200 + 30 * k),
            one_sided=[1],
        )
        for k, name in enumerate(CMU_NAMES)
    ]
    write_table_parquet(summarize(pd.concat(parts, ignore_index=True)),
                        tmp_path / "summary.parquet", kind="summary")  # fmt: skip
    console = Console(record=True, width=width)
    print_summary(tmp_path, console)
    text = console.export_text()
    lines = text.splitlines()
    assert max(len(line) for line in lines) <= width, text
    for name in CMU_NAMES:
        assert any(re.match(rf"{name} +\d", line) for line in lines), (name, text)
    assert "…" not in text
    # the file is named relative to its folder, which the title names once
    assert "in /very/long/absolute/folder/of/the/session" in " ".join(text.split())
    assert any(line.startswith("take_long_name_01.bvh") for line in lines), text
    if width == 60:
        assert "Not shown at this width:" in text
