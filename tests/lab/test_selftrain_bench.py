"""The self-trained cleaning graded on real captures (lab.selftrain)."""

from __future__ import annotations

import json

import pytest
from conftest import shared_file

from lab import selftrain as lab


def _row(folder: str, method: str, seed: int, recall: float, flag: float) -> dict:
    return {
        "folder": folder, "takes": 3, "folds": 2, "seed": seed, "method": method, "kinds": "pop",
        "rounds": 1 if method == "self" else 0, "fit_s": 1.0, "recall": recall,
        "clean_flag": flag, "closer": 100.0, "cells": 10, "changed": 0,
    }  # fmt: skip


def test_summarise_gives_median_and_worst_per_folder_and_method():
    rows = [
        _row("a", "self", s, r, f) for s, (r, f) in enumerate([(1.0, 0.0), (0.9, 0.2), (0.95, 0.1)])
    ]
    rows.append(_row("a", "clean", 0, 1.0, 0.0))
    lines = lab.summarise(json.loads(json.dumps(rows)))
    (self_line,) = [ln for ln in lines if ln.startswith("a") and " self " in ln]
    assert "0.950/0.900" in self_line  # median / worst recall
    assert "0.10/0.20" in self_line  # median / worst flagged %
    assert len(lines) == 3


def test_every_folder_names_takes_of_one_skeleton():
    for name, spec in lab.FOLDERS.items():
        assert spec.files, name
        assert len(spec.files) > 1 or spec.parts >= 1


@pytest.mark.slow
@pytest.mark.shared_data
def test_games105_folder_self_trained_meets_the_goals():
    shared_file("bvh", "games105_walk60.bvh")
    rows = lab.run_folder("games105", range(1))
    by = {r["method"]: r for r in rows}
    assert by["self"]["recall"] >= 0.9
    assert by["self"]["clean_flag"] <= 0.5
    assert by["self"]["recall"] >= by["clean"]["recall"] - 0.05
    assert by["self"]["changed"] == 0  # the take left as it is changes nowhere


def test_summarise_pools_several_runs(tmp_path, capsys):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps([_row("a", "self", 0, 1.0, 0.0), _row("a", "self", 1, 0.9, 0.2)]))
    b.write_text(json.dumps([_row("a", "self", 2, 0.95, 0.1)]))
    assert lab.main(["--summarise", str(a), str(b)]) == 0
    (line,) = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("a ")]
    assert "     3" in line and "0.950/0.900" in line


@pytest.mark.shared_data
def test_the_theia_capture_glitches_are_runs_that_jump_back():
    from mocap_clean import read_motion
    from mocap_clean.selftrain import temporal_glitches

    m = read_motion(shared_file("c3d", "theia_rotation_example.c3d"))
    back = temporal_glitches(m, which="back")
    # Marked by the tracks alone, whatever model judges them.
    (first, last) = lab.CAPTURE_GLITCHES["theia_alone"]["l_larm"][1]
    assert back[first : last + 1, m.joint_index("l_larm")].all()
    assert not back[first - 1, m.joint_index("l_larm")]
    assert not back[last + 1, m.joint_index("l_larm")]
