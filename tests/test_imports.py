"""The import contracts of pyproject.toml ([tool.importlinter]) hold: mocap_clean's layers import
downward only, rigidmap's too, and rigidmap imports neither mocap_clean nor lab."""

from __future__ import annotations

import pkgutil
import subprocess
import sys
import tomllib

import pytest
from conftest import ROOT

import mocap_clean
import rigidmap


def _contracts() -> list[dict]:
    with open(ROOT / "pyproject.toml", "rb") as fh:
        return tomllib.load(fh)["tool"]["importlinter"]["contracts"]


def test_import_contracts_hold() -> None:
    pytest.importorskip("importlinter")
    run = subprocess.run(
        [sys.executable, "-c", "from importlinter.cli import lint_imports_command as m; m()"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    assert "0 broken" in run.stdout


@pytest.mark.parametrize("package", [mocap_clean, rigidmap], ids=lambda p: p.__name__)
def test_every_module_is_in_a_layer(package) -> None:
    (layers,) = [
        c["layers"]
        for c in _contracts()
        if c["type"] == "layers" and c["containers"] == [package.__name__]
    ]
    listed = {name.strip() for layer in layers for name in layer.split("|")}
    modules = {m.name for m in pkgutil.iter_modules(package.__path__)}
    assert modules - listed == set(), "add the new module to a layer in pyproject.toml"
    assert listed - modules == set()
