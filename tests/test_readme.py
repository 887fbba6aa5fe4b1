"""The README's examples run: the Python snippet, the commands of "Using it" on the fixtures, and
the lab bench's ``python -m lab.*`` commands from the root of the checkout.

The first two set-up commands are run by tests/test_cli.py (``test_readme_first_command``) and by
``.ci/run`` itself; the Theia pipeline by tests/test_pipeline.py; the quick experiment here; the
quick demo by tests/test_demo.py.
"""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from mocap_clean import cli

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", README, flags=re.S)


def _usage_commands() -> list[list[str]]:
    block = next(b for b in _blocks("bash") if "mocap-clean inspect" in b)
    commands = []
    for line in block.splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            words = shlex.split(line)
            assert words[0] == "mocap-clean"
            commands.append(words[1:])
    return commands


@pytest.mark.slow
def test_python_example_runs():
    code = next(b for b in _blocks("python") if "RigidMap" in b)
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    result = namespace["result"]
    test = namespace["test"]
    # both methods on arrays: the paper's, and the tool's default with its local boundary
    assert namespace["paper"].boundary_ is None
    assert namespace["local"].boundary_ is not None
    assert result.quaternions.shape == (10_000, 4)
    # valid rows the map accepts come back bitwise unchanged
    keep = result.valid
    assert np.array_equal(result.quaternions[keep], test.quaternions[keep])


@pytest.mark.slow
def test_usage_commands_run_on_the_fixtures(tmp_path, monkeypatch):
    commands = _usage_commands()
    assert [c[0] for c in commands] == [
        "inspect", "train", "clean", "clean", "report", "run", "experiment"
    ]  # fmt: skip
    for kind in ("train", "takes"):
        shutil.copytree(ROOT / "fixtures" / kind, tmp_path / "fixtures" / kind)
    monkeypatch.chdir(tmp_path)
    runner = CliRunner()
    for args in commands:
        if args[0] == "run":
            continue  # needs ../shared/data beside the project: tests/test_pipeline.py runs it
        result = runner.invoke(cli.app, args)
        # exit 1 is the documented "some frames unresolved" outcome of clean/report
        assert result.exit_code in (0, 1), (args, result.output)
    assert (tmp_path / "out" / "model" / "manifest.json").is_file()
    for name in ("frames", "summary", "manifest"):
        assert (tmp_path / "out" / "cleaned" / f"{name}.parquet").is_file()
    assert (tmp_path / "out" / "cleaned" / "take_01.bvh").is_file()
    assert (tmp_path / "out" / "cleaned" / "report.html").is_file()
    assert (tmp_path / "out" / "self" / "model" / "manifest.json").is_file()  # self-trained
    assert any((tmp_path / "out" / "experiments").glob("*.parquet"))


@pytest.mark.parametrize("pipeline", ["default.toml", "theia_c3d.toml"])
def test_readme_names_existing_pipelines(pipeline):
    assert f"pipelines/{pipeline}" in README
    assert (ROOT / "pipelines" / pipeline).is_file()


@pytest.mark.slow
def test_lab_commands_run_from_the_checkout():
    modules = sorted(set(re.findall(r"python -m (lab\.\w+)", README)))
    assert modules == [
        "lab.demo", "lab.evaluation", "lab.generalisation", "lab.lodo", "lab.selftrain"
    ]  # fmt: skip
    for module in modules:
        done = subprocess.run(
            [sys.executable, "-m", module, "--help"], cwd=ROOT, capture_output=True, text=True
        )
        assert done.returncode == 0, (module, done.stderr)
        assert f"usage: python -m {module}" in done.stdout
