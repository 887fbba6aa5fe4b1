"""Report tables: summary counts, parquet schema and metadata (pandas, pyarrow, duckdb), printing, plots."""

from __future__ import annotations

import json
import re
import sys

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from rich.console import Console

from mocap_clean import MocapError, Motion, __version__
from mocap_clean.reports import (
    FRAMES_COLUMNS,
    MANIFEST_COLUMNS,
    SUMMARY_COLUMNS,
    plot_reports,
    print_summary,
    read_reports,
    report_metadata,
    summarize,
    write_table_parquet,
)
from rigidmap import quaternion as Q


def _frames(file: str, joint: str, n: int, *, gaps=(), invalid=(), unresolved=(), corr=None):
    """A hand-made frames table for one (file, joint)."""
    gap = np.zeros(n, bool)
    gap[list(gaps)] = True
    bad = np.zeros(n, bool)
    bad[list(invalid)] = True
    unres = np.zeros(n, bool)
    unres[list(unresolved)] = True
    corrected = bad & ~unres
    c = np.zeros(n)
    if corr is not None:
        c[corrected] = corr
    c[gap] = np.nan
    return pd.DataFrame(
        {
            "file": pd.Series([file] * n, dtype="str"),
            "frame": np.arange(n, dtype=np.int64),
            "joint": pd.Series([joint] * n, dtype="str"),
            "gap": gap,
            "distance": np.where(gap, np.nan, np.where(bad, 20.0, 1.0)),
            "threshold": np.full(n, 5.0),
            "valid": ~gap & ~bad,
            "novel": np.zeros(n, bool),
            "corrected": corrected,
            "unresolved": unres,
            "correction_deg": c,
            "halvings": np.where(bad, 20, 0).astype(np.int32),
        }
    )


@pytest.fixture
def frames() -> pd.DataFrame:
    return pd.concat(
        [
            _frames(
                "a.bvh", "Knee", 10, gaps=[0], invalid=[3, 4, 5], unresolved=[5], corr=[10.0, 30.0]
            ),
            _frames("a.bvh", "Hip", 10),
            _frames("b.bvh", "Knee", 6, gaps=[4, 5], invalid=[1], corr=[7.0]),
        ],
        ignore_index=True,
    )


def _manifest() -> pd.DataFrame:
    return pd.DataFrame(
        {
            "file": ["a.bvh", "b.bvh", "broken.bvh"],
            "sha256": ["0" * 64, "1" * 64, None],
            "status": ["ok", "ok", "failed"],
            "error": [None, None, "broken.bvh:12: expected 96 values, got 3"],
            "output": ["out/a.bvh", "out/b.bvh", None],
            "seconds": [0.5, 0.25, 0.01],
            "config_hash": ["abc"] * 3,
            "tool_version": [__version__] * 3,
        }
    )


def test_column_lists_follow_the_design():
    assert FRAMES_COLUMNS == [
        "file", "frame", "joint", "gap", "distance", "threshold", "valid", "novel",
        "corrected", "unresolved", "correction_deg", "halvings",
    ]  # fmt: skip
    assert SUMMARY_COLUMNS == [
        "file", "joint", "frames", "gaps", "invalid", "corrected", "unresolved",
        "mean_correction_deg", "max_correction_deg", "node_coverage", "threshold",
    ]  # fmt: skip
    assert MANIFEST_COLUMNS == [
        "file", "sha256", "status", "error", "output", "seconds", "config_hash", "tool_version",
    ]  # fmt: skip


def test_summarize_counts(frames):
    s = summarize(frames, {"a.bvh": {"Knee": 0.25}})
    assert list(s.columns) == SUMMARY_COLUMNS
    assert list(zip(s.file, s.joint, strict=True)) == [
        ("a.bvh", "Knee"),
        ("a.bvh", "Hip"),
        ("b.bvh", "Knee"),
    ]
    knee = s.iloc[0]
    assert (knee.frames, knee.gaps, knee.invalid, knee.corrected, knee.unresolved) == (
        10,
        1,
        3,
        2,
        1,
    )
    assert knee.mean_correction_deg == pytest.approx(20.0)
    assert knee.max_correction_deg == pytest.approx(30.0)
    assert knee.node_coverage == 0.25
    assert knee.threshold == 5.0
    hip = s.iloc[1]
    assert (hip.invalid, hip.corrected, hip.mean_correction_deg, hip.max_correction_deg) == (
        0,
        0,
        0,
        0,
    )
    assert np.isnan(hip.node_coverage)
    b = s.iloc[2]
    assert (b.frames, b.gaps, b.invalid, b.corrected) == (6, 2, 1, 1)
    assert b.max_correction_deg == 7.0
    for c in ("frames", "gaps", "invalid", "corrected", "unresolved"):
        assert s[c].dtype == np.int64


def test_summarize_takes_coverage_per_file_and_joint(frames):
    s = summarize(frames, {"b.bvh": {"Knee": 0.5}, "c.bvh": {"Knee": 0.9}})
    assert s.node_coverage.iloc[2] == 0.5
    assert s.node_coverage.iloc[:2].isna().all()
    assert summarize(frames).node_coverage.isna().all()


def test_summarize_rejects_missing_columns(frames):
    with pytest.raises(ValueError, match="halvings"):
        summarize(frames.drop(columns=["halvings"]))


def test_parquet_readable_by_pandas_pyarrow_duckdb(tmp_path, frames):
    duckdb = pytest.importorskip("duckdb")
    summary = summarize(frames)
    paths = {
        "frames": write_table_parquet(frames, tmp_path / "frames.parquet", kind="frames"),
        "summary": write_table_parquet(summary, tmp_path / "summary.parquet", kind="summary"),
        "manifest": write_table_parquet(
            _manifest(), tmp_path / "manifest.parquet", kind="manifest"
        ),
    }
    for kind, path in paths.items():
        meta = report_metadata(path)
        assert meta["kind"] == kind
        assert meta["tool_version"] == __version__
        assert meta["quaternion_convention"] == "wxyz, scalar first"
        assert meta["angle_units"] == "degrees"
        raw = pq.read_schema(path).metadata
        assert raw[b"mocap_clean.quaternion_convention"] == b"wxyz, scalar first"
    # pandas
    back = pd.read_parquet(paths["frames"])
    assert list(back.columns) == FRAMES_COLUMNS
    pd.testing.assert_frame_equal(back, frames, check_dtype=False)
    assert back["halvings"].dtype == np.int32
    # pyarrow
    table = pq.read_table(paths["summary"])
    assert table.schema.names == SUMMARY_COLUMNS
    assert table.column("invalid").to_pylist() == [3, 0, 1]
    # duckdb
    con = duckdb.connect()
    n_corr = con.execute(
        f"select sum(corrected::int) from read_parquet('{paths['frames']}')"
    ).fetchone()[0]
    assert n_corr == int(frames.corrected.sum())
    failed = con.execute(
        f"select file, error from read_parquet('{paths['manifest']}') where status = 'failed'"
    ).fetchall()
    assert failed == [("broken.bvh", "broken.bvh:12: expected 96 values, got 3")]
    kv = con.execute(
        f"select value from parquet_kv_metadata('{paths['summary']}') where key = 'mocap_clean'"
    ).fetchone()[0]
    assert json.loads(kv)["tool_version"] == __version__
    # read_reports gives all three
    reports = read_reports(tmp_path)
    assert set(reports) == {"frames", "summary", "manifest"}
    assert reports["manifest"].status.tolist() == ["ok", "ok", "failed"]


def test_parquet_write_is_atomic_and_refuses_to_overwrite(tmp_path, frames):
    p = write_table_parquet(frames, tmp_path / "frames.parquet", kind="frames")
    before = p.read_bytes()
    with pytest.raises(MocapError, match="overwrite"):
        write_table_parquet(frames.iloc[:3], p, kind="frames")
    assert p.read_bytes() == before
    with pytest.raises(ValueError, match="lacks columns"):
        write_table_parquet(frames.drop(columns="gap"), p, kind="frames", overwrite=True)
    assert p.read_bytes() == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["frames.parquet"]  # no temporary left
    write_table_parquet(frames.iloc[:3], p, kind="frames", overwrite=True)
    assert len(pd.read_parquet(p)) == 3
    with pytest.raises(ValueError, match="kind"):
        write_table_parquet(frames, tmp_path / "x.parquet", kind="nope")


def test_read_reports_errors(tmp_path):
    with pytest.raises(MocapError, match="not found"):
        read_reports(tmp_path / "missing")
    with pytest.raises(MocapError, match="no reports"):
        read_reports(tmp_path)
    (tmp_path / "summary.parquet").write_bytes(b"not parquet")
    with pytest.raises(MocapError, match=r"summary\.parquet"):
        read_reports(tmp_path)


def test_print_summary(tmp_path, frames):
    write_table_parquet(summarize(frames), tmp_path / "summary.parquet", kind="summary")
    write_table_parquet(_manifest(), tmp_path / "manifest.parquet", kind="manifest")
    console = Console(record=True, width=200)
    print_summary(tmp_path, console)
    text = console.export_text()
    assert "a.bvh" in text and "b.bvh" in text
    assert "Knee" in text  # top offender
    assert "broken.bvh:12: expected 96 values" in text
    assert "2 ok, 1 failed, 0 skipped" in text
    # per-file row for a.bvh: frames 10, joints 2, invalid 3, corrected 2, unresolved 1, gaps 1
    assert re.search(r"a\.bvh\s*│\s*10\s*│\s*2\s*│\s*3\s*│\s*2\s*│\s*1\s*│\s*1\s*│", text), text
    # tables the caller already read print the same
    again = Console(record=True, width=200)
    print_summary(tmp_path, again, reports=read_reports(tmp_path))
    assert again.export_text() == text


def test_print_summary_from_frames_only(tmp_path, frames):
    write_table_parquet(frames, tmp_path / "frames.parquet", kind="frames")
    console = Console(record=True, width=200)
    print_summary(tmp_path, console)
    assert "Knee" in console.export_text()


# ---------------------------------------------------------------------------------- plots
def _swing_motion(n: int, seed: int, path) -> Motion:
    rng = np.random.default_rng(seed)
    names = ["Root", "Knee", "Foot"]
    q = np.empty((n, 3, 4))
    q[:, 0] = Q.random(n, seed=seed)
    q[:, 1] = Q.exp_map(np.deg2rad(40.0) * rng.uniform(-1, 1, (n, 3)))
    q[:, 2] = Q.exp_map(np.deg2rad(10.0) * rng.uniform(-1, 1, (n, 3)))
    offsets = np.array([[0, 0, 0], [0, 0, 0], [0, -4.0, 0]])
    return Motion(
        names,
        [-1, 0, 1],
        q,
        1 / 60,
        offsets=offsets,
        end_sites={2: np.array([0, 0, 2.0])},
        path=path,
    )


def test_plot_reports_writes_pngs(tmp_path):
    pytest.importorskip("matplotlib")
    from mocap_clean import ModelSet, clean

    train = _swing_motion(400, 0, tmp_path / "train.bvh")
    models = ModelSet.train([train], n_jobs=1, n_nodes=200, max_epochs=5, method="paper")
    test = _swing_motion(200, 1, tmp_path / "test.bvh")
    q = test.quaternions.copy()
    q[50:60, 1] = Q.multiply(Q.exp_map([np.pi * 0.8, 0, 0]), q[50:60, 1])
    test = Motion(
        test.joint_names, test.parents, q, test.frame_time, offsets=test.offsets, path=test.path
    )
    table = clean(test, models).frames
    assert table.corrected.any()
    out = tmp_path / "out"
    out.mkdir()
    write_table_parquet(table, out / "frames.parquet", kind="frames")
    pngs = plot_reports(out, tmp_path / "plots", models=models, motions=[test])
    names = {p.name for p in pngs}
    assert "Knee.png" in names
    for p in pngs:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # without a model: the time panel only
    pngs2 = plot_reports(out, tmp_path / "plots2")
    assert {p.name for p in pngs2} == names
    # tables the caller already read plot the same
    pngs3 = plot_reports(out, tmp_path / "plots3", reports=read_reports(out))
    assert {p.name for p in pngs3} == names
    with pytest.raises(MocapError, match="overwrite"):
        plot_reports(out, tmp_path / "plots2")


def test_plot_reports_without_matplotlib(tmp_path, frames, monkeypatch):
    write_table_parquet(frames, tmp_path / "frames.parquet", kind="frames")
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.setitem(sys.modules, "matplotlib.figure", None)
    monkeypatch.setitem(sys.modules, "matplotlib.backends.backend_agg", None)
    with pytest.raises(MocapError, match="plot extra"):
        plot_reports(tmp_path, tmp_path / "plots")
