"""The HTML report: it parses, holds no external URL, its embedded rotations are the cleaned ones,
long takes embed their flagged spans with context, and a headless chromium runs its viewer
without a script error (skipped with the reason where chromium is absent)."""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
from html.parser import HTMLParser

import numpy as np
import pandas as pd
import pytest
from conftest import FIXTURES

from mocap_clean import ModelSet, clean, read_motion, write_motion
from mocap_clean.html_report import ViewerLimits, build_html, viewer_data, write_html_report
from mocap_clean.reports import read_reports
from mocap_clean.views import (
    Take,
    display_offsets,
    forward_kinematics,
    load_takes,
    root_translation,
)
from rigidmap import quaternion as Q

pytestmark = pytest.mark.slow  # every test here builds or reads the cleaned report folder


class _Page(HTMLParser):
    """Tags with their attributes, and the text of the viewer-data scripts."""

    def __init__(self) -> None:
        super().__init__()
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.data: list[dict] = []
        self._in_data = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append((tag, a))
        self._in_data = tag == "script" and a.get("class") == "viewer-data"

    def handle_endtag(self, tag):
        self._in_data = False

    def handle_data(self, data):
        if self._in_data:
            self.data.append(json.loads(data))


def _parse(text: str) -> _Page:
    page = _Page()
    page.feed(text)
    page.close()
    return page


def _f32(s: str | None, width: int) -> np.ndarray | None:
    if s is None:
        return None
    return np.frombuffer(base64.b64decode(s), "<f4").astype(np.float64).reshape(-1, width)


def _embedded(data: dict) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
    """(frames embedded, before (N, J, 4) or None, after (N, J, 4)) decoded as the viewer does."""
    idx = np.concatenate([np.arange(a, b) for a, b in data["windows"]])
    n_j = len(data["joints"])
    before = _f32(data["before"], 4)
    if data["after_full"] is not None:
        after = _f32(data["after_full"], 4)
    else:
        after = before.copy()
        cells = np.frombuffer(base64.b64decode(data["after_cells"]), "<i4")
        after[cells] = _f32(data["after_quats"], 4)
    shape = (len(idx), n_j, 4)
    return idx, None if before is None else before.reshape(shape), after.reshape(shape)


def _close_up_to_sign(a: np.ndarray, b: np.ndarray, tol: float) -> None:
    ok = np.isfinite(b).all(axis=-1)
    assert np.array_equal(ok, np.isfinite(a).all(axis=-1))
    d = np.minimum(np.abs(a[ok] - b[ok]).max(axis=-1), np.abs(a[ok] + b[ok]).max(axis=-1))
    assert d.max(initial=0.0) < tol


@pytest.fixture(scope="module")
def page(report_folder) -> str:
    return write_html_report(report_folder.out, models=report_folder.model).read_text("utf-8")


def test_page_parses_and_holds_no_external_url(page, report_folder):
    parsed = _parse(page)
    assert "http://" not in page and "https://" not in page
    for tag, attrs in parsed.tags:
        for key in ("src", "href"):
            value = attrs.get(key)
            if value is not None:
                assert value.startswith("data:") or value.startswith("#"), (tag, key, value)
        assert tag != "link" and not (tag == "script" and "src" in attrs)
    imgs = [a for t, a in parsed.tags if t == "img"]
    frames = pd.read_parquet(report_folder.out / "frames.parquet")
    flagged = frames.loc[frames.corrected | frames.novel | frames.unresolved, "joint"]
    assert len(imgs) == flagged.nunique()  # one plot per flagged joint of the one take
    assert all(a["src"].startswith("data:image/png;base64,") for a in imgs)
    assert len(parsed.data) == 1  # one viewer per cleaned take
    assert "What the words mean" in page and "Warnings" in page and "Per file" in page


def test_embedded_rotations_are_the_cleaned_ones(page, report_folder):
    (data,) = _parse(page).data
    idx, before, after = _embedded(data)
    cleaned = read_motion(report_folder.out / "take_01.bvh")
    original = read_motion(report_folder.input)
    frames = pd.read_parquet(report_folder.out / "frames.parquet")
    flagged = np.unique(frames.loc[frames.corrected | frames.novel | frames.unresolved, "frame"])
    assert len(flagged) and np.isin(flagged, idx).all()  # every flagged frame is embedded
    rows = np.searchsorted(idx, flagged)
    _close_up_to_sign(after[rows], cleaned.quaternions[flagged], 1e-6)
    _close_up_to_sign(before[rows], original.quaternions[flagged], 1e-6)
    _close_up_to_sign(after, cleaned.quaternions[idx], 1e-6)  # and the context too
    # the corrected cells differ before and after; the cell codes say which they are
    codes = np.frombuffer(data["codes"].encode(), np.uint8).reshape(len(idx), -1) - ord("0")
    corrected = frames[frames.corrected]
    j = [cleaned.joint_index(n) for n in corrected.joint]
    r = np.searchsorted(idx, corrected.frame.to_numpy())
    assert set(codes[r, j].tolist()) <= {1, 3, 4} and (codes[r, j] > 0).all()
    assert (codes > 0).sum() == int((frames.corrected | frames.novel | frames.unresolved).sum())
    # the page carries the input and, beside it, exactly the corrected cells
    cells = np.frombuffer(base64.b64decode(data["after_cells"]), "<i4")
    assert len(cells) == int(frames.corrected.sum()) > 0
    np.testing.assert_array_equal(np.sort(cells), np.sort(r * len(data["joints"]) + np.asarray(j)))


def test_long_take_embeds_flagged_spans_with_context(report_folder):
    reports = read_reports(report_folder.out)
    (take,) = load_takes(report_folder.out, reports)
    limits = ViewerLimits(full_take_frames=100, context_s=0.25)
    data = viewer_data(take, limits=limits)
    idx, _, after = _embedded(data)
    n = take.motion.n_frames
    assert len(idx) < n and "of 300 frames" in data["embedded"]
    pad = round(0.25 * take.motion.frame_rate)
    f = take.frames
    flagged = np.unique(f.loc[f.corrected | f.novel | f.unresolved, "frame"])
    want = np.zeros(n, bool)
    for fr in flagged:
        want[max(0, fr - pad) : fr + pad + 1] = True
    np.testing.assert_array_equal(idx, np.flatnonzero(want))
    _close_up_to_sign(after, take.after.quaternions[idx], 1e-6)
    text = build_html(report_folder.out, reports=reports, limits=limits, plots=False)
    assert "frames between them are left out" in text


def test_input_gone_embeds_the_cleaned_take_in_full_and_warns(report_folder, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(report_folder.out, out, ignore=shutil.ignore_patterns("report.html"))
    gone = str(tmp_path / "gone" / "take_01.bvh")
    for kind in ("manifest", "frames", "summary"):
        t = pd.read_parquet(out / f"{kind}.parquet")
        t["file"] = gone
        t.to_parquet(out / f"{kind}.parquet")
    text = write_html_report(out, plots=False).read_text("utf-8")
    (data,) = _parse(text).data
    assert data["before"] is None and data["after_full"] is not None
    idx, _, after = _embedded(data)
    _close_up_to_sign(after, read_motion(out / "take_01.bvh").quaternions[idx], 1e-6)
    assert "not found: before not shown" in text


def test_c3d_segment_poses_are_drawn_z_up_from_their_mean_offsets(tmp_path):
    """A Theia-style C3D: glitch one segment, clean it, and check what the viewer gets."""
    src = FIXTURES / "c3d" / "rotations.c3d"
    if not src.is_file():
        pytest.skip("fixtures/c3d/rotations.c3d missing (run fixtures/make_fixtures.py)")
    motion = read_motion(src)
    models = ModelSet.train([motion], n_jobs=1, n_nodes=150, max_epochs=5, max_patterns=400)
    j = motion.joint_index("l_shank")
    frames = np.arange(30, 33)
    flip = Q.multiply(motion.quaternions[frames, j], Q.exp_map([0.0, 0.0, np.deg2rad(150)]))
    bad = motion.replace_rotations(frames, np.full(3, j), flip)
    write_motion(bad, tmp_path / "bad.c3d")
    before = read_motion(tmp_path / "bad.c3d")
    result = clean(before, models)
    take = Take("bad.c3d", "bad.c3d", tmp_path / "bad.c3d", before, result.motion, result.frames)
    data = viewer_data(take)
    assert data["up"] == 2 and "mean position of each segment origin" in data["draws"]
    assert [30, 33, "corrected", ["l_shank"]] in data["spans"]
    idx, b, a = _embedded(data)
    _close_up_to_sign(a, result.motion.quaternions[idx], 1e-6)
    _close_up_to_sign(b, before.quaternions[idx], 1e-6)
    root = root_translation(before)
    assert root is not None and root.shape == (before.n_frames, 3)


# ------------------------------------------------------------------------ headless browser
def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.skip("chromium not installed (Debian: apt-get install -y chromium)")
    return exe


def _run_chromium(exe: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [exe, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
         "--enable-logging=stderr", "--v=0", "--virtual-time-budget=5000", *args],
        capture_output=True, text=True, timeout=180,
    )  # fmt: skip


def test_headless_chromium_runs_the_viewer_without_a_script_error(page, report_folder, tmp_path):
    exe = _chromium()
    url = (report_folder.out / "report.html").resolve().as_uri()
    run = _run_chromium(exe, "--dump-dom", url)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "Uncaught" not in run.stderr, [ln for ln in run.stderr.splitlines() if "Uncaught" in ln]
    assert 'data-viewers="ok 1"' in run.stdout, re.findall(r'id="script-status"[^<]*', run.stdout)
    # the page's own forward kinematics of the first embedded frame match numpy's
    fk = json.loads(
        re.search(r"data-fk-first=\"([^\"]+)\"", run.stdout).group(1).replace("&quot;", '"')
    )
    (data,) = _parse(page).data
    idx, _, after = _embedded(data)
    cleaned = read_motion(report_folder.out / "take_01.bvh")
    offsets, _ = display_offsets(cleaned)
    root = root_translation(cleaned)
    pos = forward_kinematics(after[:1], cleaned.parents, offsets, root[idx[:1]])[0]
    got = np.asarray(fk, float).reshape(-1, 3)
    assert got.shape[0] == cleaned.n_joints + len(cleaned.end_sites)
    np.testing.assert_allclose(got[: cleaned.n_joints], pos, atol=1e-3 * np.abs(pos).max())
    shot = tmp_path / "shot.png"
    run = _run_chromium(exe, "--window-size=1100,1400", f"--screenshot={shot}", url)
    assert run.returncode == 0 and shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    mpl = pytest.importorskip("matplotlib.image")
    img = mpl.imread(shot)
    assert img.shape[:2] == (1400, 1100) and img[..., :3].std() > 0.05  # not a blank page


@pytest.mark.parametrize("case", ["input gone", "long take"])
def test_headless_chromium_runs_the_viewer_of_other_pages(report_folder, tmp_path, case):
    """The viewer with the cleaned take only (no input), and with windows of a long take."""
    exe = _chromium()
    out = tmp_path / "out"
    shutil.copytree(report_folder.out, out, ignore=shutil.ignore_patterns("report.html"))
    limits = None
    if case == "input gone":
        for kind in ("manifest", "frames", "summary"):
            t = pd.read_parquet(out / f"{kind}.parquet")
            t["file"] = str(tmp_path / "gone.bvh")
            t.to_parquet(out / f"{kind}.parquet")
    else:
        limits = ViewerLimits(full_take_frames=100, context_s=0.1)
    page = write_html_report(out, limits=limits, plots=False)
    (data,) = _parse(page.read_text("utf-8")).data
    assert (data["before"] is None) == (case == "input gone")
    assert (len(data["windows"]) > 1) == (case == "long take")
    run = _run_chromium(exe, "--dump-dom", page.resolve().as_uri())
    assert run.returncode == 0, run.stderr[-2000:]
    assert "Uncaught" not in run.stderr
    assert 'data-viewers="ok 1"' in run.stdout, re.findall(r'id="script-status"[^<]*', run.stdout)
