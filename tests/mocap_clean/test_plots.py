"""Plots of a report folder: one PNG per flagged take × joint, integer frame ticks, a reason for
every joint not drawn, and the swing–twist tracks they draw (analytic cases)."""

from __future__ import annotations

import io
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mocap_clean import MocapError, ModelSet, Motion
from mocap_clean.plots import plot_reports, take_figures
from mocap_clean.reports import read_reports
from mocap_clean.views import (
    Take,
    cell_flags,
    flag_spans,
    load_takes,
    runs,
    swing_twist_deg,
)
from rigidmap import quaternion as Q


def _flagged_joints(out) -> set[str]:
    f = pd.read_parquet(out / "frames.parquet")
    return set(f.loc[f["corrected"] | f["novel"] | f["unresolved"], "joint"])


@pytest.mark.slow
def test_one_png_per_flagged_joint_and_a_reason_for_every_other(report_folder, tmp_path):
    pytest.importorskip("matplotlib")
    out = report_folder.out
    result = plot_reports(out, tmp_path / "plots", models=report_folder.model)
    flagged = _flagged_joints(out)
    assert flagged, "the fixture take has glitches: something must be flagged"
    assert {p.stem for p in result.written} == flagged
    assert {p.parent.name for p in result.written} == {"take_01.bvh"}
    for p in result.written:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    (take,) = load_takes(out, read_reports(out))
    skipped = {n.joint for n in result.not_drawn}
    assert skipped == set(take.motion.joint_names) - flagged
    lines = result.lines()
    assert lines[0] == f"Not drawn in take_01.bvh ({len(skipped)} joints):"
    for joint in skipped:
        (line,) = [ln for ln in lines if ln.startswith(f"  {joint}: ")]
        assert len(line) <= 80
    assert len(lines) == 1 + len(skipped)
    # the root is not in the model: it says so
    assert "  Hips: not tested (no map for it in the model, e.g. the root)" in lines
    with pytest.raises(MocapError, match="overwrite"):
        plot_reports(out, tmp_path / "plots")


@pytest.mark.slow
def test_frame_ticks_are_integers_and_spans_shaded(report_folder):
    pytest.importorskip("matplotlib")
    (take,) = load_takes(report_folder.out, read_reports(report_folder.out))
    models = ModelSet.load(report_folder.model)
    figures, _ = take_figures(take, models=models)
    assert figures
    joint, fig = figures[0]
    fig.canvas.draw()
    swing_ax, twist_ax = fig.axes[0], fig.axes[1]
    for ax in (swing_ax, twist_ax):
        ticks = ax.get_xticks()
        assert len(ticks) >= 3
        np.testing.assert_array_equal(ticks, np.round(ticks))
        # the whole take is on the axis, not only the flagged frames
        assert ax.get_xlim() == (-0.5, take.motion.n_frames - 0.5)
    j = take.motion.joint_index(joint)
    spans = flag_spans(cell_flags(take), take.motion.joint_names, joint=j)
    assert len(swing_ax.patches) == len(spans)  # one shaded band per span
    assert [ln.get_label() for ln in swing_ax.get_lines()] == ["before (input)", "after (cleaned)"]


@pytest.mark.slow
def test_nothing_flagged_draws_nothing_and_says_why(report_folder):
    pytest.importorskip("matplotlib")
    (take,) = load_takes(report_folder.out, read_reports(report_folder.out))
    f = take.frames.copy()
    f[["corrected", "novel", "unresolved"]] = False
    f["valid"] = True
    take.frames = f
    figures, not_drawn = take_figures(take)
    assert figures == []
    assert [n.joint for n in not_drawn] == take.motion.joint_names
    assert all("inside the model" in n.reason or "not tested" in n.reason for n in not_drawn)


@pytest.mark.slow
def test_input_gone_draws_after_only_and_says_so(report_folder, tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "out"
    shutil.copytree(report_folder.out, out)
    manifest = pd.read_parquet(out / "manifest.parquet")
    manifest["file"] = str(tmp_path / "gone" / "take_01.bvh")
    manifest.to_parquet(out / "manifest.parquet")
    frames = pd.read_parquet(out / "frames.parquet")
    frames["file"] = manifest["file"].iloc[0]
    frames.to_parquet(out / "frames.parquet")
    result = plot_reports(out, tmp_path / "plots")
    assert {p.stem for p in result.written} == _flagged_joints(out)
    assert any("not found" in n and "before not shown" in n for n in result.notes)


@pytest.mark.slow
def test_plots_without_matplotlib(report_folder, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    monkeypatch.setitem(sys.modules, "matplotlib.backends.backend_agg", None)
    with pytest.raises(MocapError, match="plot extra"):
        plot_reports(report_folder.out, tmp_path / "plots")


# ------------------------------------------------------------------ what the panels draw
@pytest.mark.parametrize("axis", [(0, 1, 0), (0, 0, 1), (1, 2, -2)])
def test_swing_twist_of_a_pure_twist_and_a_pure_swing(axis):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    perp = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    perp /= np.linalg.norm(perp)
    angles = np.deg2rad(np.linspace(-170, 170, 35))
    twist = Q.exp_map(angles[:, None] * a)
    s, t = swing_twist_deg(twist, a)
    np.testing.assert_allclose(s, 0.0, atol=1e-9)
    np.testing.assert_allclose(t, np.rad2deg(angles), atol=1e-9)
    swing = Q.exp_map(np.abs(angles)[:, None] * perp)
    s, t = swing_twist_deg(swing, a)
    np.testing.assert_allclose(s, np.rad2deg(np.abs(angles)), atol=1e-9)
    np.testing.assert_allclose(t, 0.0, atol=1e-9)


def test_a_twist_glitch_shows_in_twist_not_in_swing():
    """A 170° turn about the bone leaves the bone direction (swing) where it was."""
    a = np.array([0.0, -1.0, 0.0])
    base = Q.exp_map(np.deg2rad(30) * np.array([[1.0, 0.0, 0.0]]).repeat(20, axis=0))
    glitch = base.copy()
    glitch[8:11] = Q.multiply(base[8:11], Q.exp_map(np.deg2rad(170) * a))
    s0, t0 = swing_twist_deg(base, a)
    s1, t1 = swing_twist_deg(glitch, a)
    np.testing.assert_allclose(s1, s0, atol=1e-9)
    np.testing.assert_allclose(np.abs(t1 - t0)[8:11], 170.0, atol=1e-6)
    np.testing.assert_allclose((t1 - t0)[:8], 0.0, atol=1e-9)


def test_twist_track_is_unwrapped_and_gaps_stay_nan():
    a = np.array([0.0, 0.0, 1.0])
    angles = np.deg2rad(np.linspace(0, 400, 41))  # one and a bit turns about the bone
    q = Q.exp_map(angles[:, None] * a)
    q[5] = np.nan
    s, t = swing_twist_deg(q, a)
    assert np.isnan(s[5]) and np.isnan(t[5])
    ok = ~np.isnan(t)
    np.testing.assert_allclose(t[ok], np.rad2deg(angles[ok]), atol=1e-9)


def test_runs_and_spans():
    assert runs(np.array([0, 1, 1, 0, 1, 0, 0, 1], bool)) == [(1, 3), (4, 5), (7, 8)]
    assert runs(np.zeros(4, bool)) == []
    flags = {k: np.zeros((6, 2), bool) for k in ("corrected", "novel", "unresolved")}
    flags["corrected"][1:3, 0] = True
    flags["novel"][2:5, 1] = True
    flags["corrected"][3, 1] = True  # a novel cell corrected counts as novel
    spans = flag_spans(flags, ["A", "B"])
    assert [(s.start, s.stop, s.kind, s.joints) for s in spans] == [
        (1, 3, "corrected", ("A",)),
        (2, 5, "novel", ("B",)),
    ]
    assert [s.kind for s in flag_spans(flags, ["A", "B"], joint=0)] == ["corrected"]


def _arm_take(n: int = 40) -> Take:
    """A three-joint take whose arm twists slowly; the input has a 180° twist flip of the arm
    in frames 10–14 (exactly ±180°: unwrapping cannot tell which way it went)."""
    t = np.linspace(0, 1, n)
    q = np.empty((n, 3, 4))
    q[:, 0] = Q.identity((n,))
    q[:, 1] = Q.multiply(
        Q.exp_map(np.deg2rad(40) * np.array([1.0, 0, 0]) * t[:, None]),
        Q.exp_map(np.deg2rad(170) * np.array([0, -1.0, 0]) * t[:, None]),
    )
    q[:, 2] = Q.identity((n,))
    offsets = np.array([[0, 0, 0], [0, -1.0, 0], [0, -1.0, 0]])
    after = Motion(["Root", "Arm", "Hand"], [-1, 0, 1], q, 1 / 30, offsets=offsets)
    bad = q.copy()
    bad[10:15, 1] = Q.multiply(q[10:15, 1], Q.exp_map([0, np.pi, 0]))
    before = Motion(["Root", "Arm", "Hand"], [-1, 0, 1], bad, 1 / 30, offsets=offsets)
    rows = pd.DataFrame({"frame": np.repeat(np.arange(n), 2), "joint": ["Arm", "Hand"] * n})
    rows["file"] = "arm.bvh"
    rows["gap"] = False
    rows["corrected"] = (rows.joint == "Arm") & rows.frame.between(10, 14)
    rows["valid"] = ~rows.corrected
    rows["novel"] = False
    rows["unresolved"] = False
    return Take("arm.bvh", "arm.bvh", Path("arm.bvh"), before, after, rows)


def test_twist_before_and_after_coincide_outside_a_180_degree_flip():
    pytest.importorskip("matplotlib")
    figures, not_drawn = take_figures(_arm_take())
    assert [j for j, _ in figures] == ["Arm"]
    assert {n.joint: n.reason for n in not_drawn} == {
        "Root": "not tested (no map for it in the model, e.g. the root)",
        "Hand": "all 40 tested frames inside the model",
    }
    twist_ax = figures[0][1].axes[1]
    before, after = (ln.get_ydata() for ln in twist_ax.get_lines())
    outside = np.r_[0:10, 15:40]
    np.testing.assert_allclose(before[outside], after[outside], atol=1e-9)
    np.testing.assert_allclose(np.abs(before[10:15] - after[10:15]), 180.0, atol=1e-6)
    np.testing.assert_allclose(after, np.linspace(0, 170, 40), atol=1e-6)


def test_palette_png_is_smaller_and_still_a_png():
    pytest.importorskip("matplotlib")
    from PIL import Image

    from mocap_clean.plots import figure_png

    ((_, fig),) = take_figures(_arm_take())[0]
    full = figure_png(fig, dpi=72)
    small = figure_png(fig, dpi=72, colours=128)
    assert small[:8] == full[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(small) < len(full)
    img = Image.open(io.BytesIO(small))
    assert img.mode == "P" and img.size == Image.open(io.BytesIO(full)).size
