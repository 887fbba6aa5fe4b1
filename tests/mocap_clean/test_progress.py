"""Progress bars: drawn only on a terminal; within a file the cleaning bar moves by joints."""

from __future__ import annotations

import pytest

from mocap_clean import progress
from mocap_clean.progress import FileProgress, JointProgress


def test_no_bar_when_stderr_is_not_a_terminal(capsys) -> None:
    assert not progress.stderr_is_terminal()  # pytest captures stderr
    with FileProgress(True, 3, "cleaning") as bar:
        assert not bar.active
        bar.joint("a.bvh", 1, 2, "Knee")
        bar.advance("a.bvh")
    with JointProgress(True) as train:
        train.callback(1, 2, "Knee")
        assert train.bar is None
    assert capsys.readouterr().err == ""


def test_the_bar_advances_by_joints_within_a_file(monkeypatch) -> None:
    monkeypatch.setattr(progress, "stderr_is_terminal", lambda: True)
    bar = FileProgress(True, 2, "cleaning")
    assert bar.active  # not started: nothing drawn, the task's numbers are read below

    def completed() -> float:
        return bar.bar.tasks[0].completed

    bar.joint("long.bvh", 0, 0, "reading")
    assert completed() == 0 and bar.bar.tasks[0].fields["file"] == "long.bvh: reading"
    bar.joint("long.bvh", 3, 4, "Knee")
    assert completed() == pytest.approx(0.75)
    assert bar.bar.tasks[0].fields["file"] == "long.bvh: Knee (3/4 joints)"
    bar.joint("other.bvh", 1, 2, "Hip")
    assert completed() == pytest.approx(1.25)
    bar.advance("long.bvh")
    assert completed() == pytest.approx(1.5)
    bar.joint("long.bvh", 4, 4, "Foot")  # arrives after its file's result: ignored
    assert completed() == pytest.approx(1.5)
    bar.advance("other.bvh")
    assert completed() == 2
