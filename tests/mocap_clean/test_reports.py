"""Report tables: summary counts, parquet schema and metadata (pandas, pyarrow, duckdb), printing."""

from __future__ import annotations

import json
import re

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from rich.console import Console

from mocap_clean import MocapError, __version__
from mocap_clean.cleanup import FRAMES_DTYPES
from mocap_clean.reports import (
    FRAMES_COLUMNS,
    MANIFEST_COLUMNS,
    SUMMARY_COLUMNS,
    SUMMARY_COUNTS,
    count_rows,
    print_summary,
    read_reports,
    report_metadata,
    summarize,
    write_table_parquet,
)


def _frames(
    file: str,
    joint: str,
    n: int,
    *,
    gaps=(),
    invalid=(),
    unresolved=(),
    corr=None,
    novel=(),
    novel_left=(),
    one_sided=(),
):
    """A hand-made frames table for one (file, joint): ``invalid`` cells are corrected unless
    ``unresolved``; ``novel`` cells are invalid and corrected (novel="correct"),
    ``novel_left`` cells invalid and left as they are (novel="report")."""
    gap = np.zeros(n, bool)
    gap[list(gaps)] = True
    bad = np.zeros(n, bool)
    bad[list(invalid) + list(novel) + list(novel_left)] = True
    unres = np.zeros(n, bool)
    unres[list(unresolved)] = True
    new = np.zeros(n, bool)
    new[list(novel) + list(novel_left)] = True
    left = np.zeros(n, bool)
    left[list(novel_left)] = True
    one = np.zeros(n, bool)
    one[list(one_sided)] = True
    corrected = bad & ~unres & ~left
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
            "novel": new,
            "corrected": corrected,
            "unresolved": unres,
            "one_sided": one,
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
            "model": ["model"] * 3,
            "training": ["given"] * 3,
        }
    )


def test_column_lists_follow_the_design():
    assert FRAMES_COLUMNS == [
        "file", "frame", "joint", "gap", "distance", "threshold", "valid", "novel",
        "corrected", "unresolved", "one_sided", "correction_deg", "halvings",
    ]  # fmt: skip
    assert SUMMARY_COLUMNS == [
        "file", "joint", "frames", "tested", "gaps", "valid", "invalid", "corrected",
        "unresolved", "novel", "novel_corrected", "novel_left", "one_sided",
        "mean_correction_deg", "max_correction_deg", "node_coverage", "threshold",
        "poor_coverage",
    ]  # fmt: skip
    assert [c for c in SUMMARY_COLUMNS if c in SUMMARY_COUNTS] == list(SUMMARY_COUNTS)
    assert FRAMES_COLUMNS == list(FRAMES_DTYPES)  # the schema and clean()'s table agree
    assert MANIFEST_COLUMNS == [
        "file", "sha256", "status", "error", "output", "seconds", "config_hash", "tool_version",
        "model", "training",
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
    assert (knee.tested, knee.novel, knee.novel_corrected, knee.one_sided) == (9, 0, 0, 0)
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
    for c in ("frames", *SUMMARY_COUNTS):
        assert s[c].dtype == np.int64


def test_summarize_counts_novel_and_one_sided_cells_as_the_frames_flag_them():
    frames = pd.concat(
        [
            _frames(
                "a.bvh",
                "Knee",
                12,
                gaps=[0, 1],
                invalid=[2, 3],
                unresolved=[3],
                novel=[5, 6, 7],
                one_sided=[2, 3],
            ),
            _frames("a.bvh", "Hip", 12, novel_left=[4, 5, 6, 7]),
        ],
        ignore_index=True,
    )
    s = summarize(frames).set_index("joint")
    for c in SUMMARY_COUNTS:  # every count is the sum of the frames' flags
        flag = {
            "tested": ~frames.gap,
            "gaps": frames.gap,
            "invalid": ~frames.valid & ~frames.gap,
            "novel_corrected": frames.novel & frames.corrected,
            "novel_left": frames.novel & ~frames.corrected & ~frames.unresolved,
        }.get(c, frames.get(c))
        assert s[c].to_dict() == flag.groupby(frames.joint, sort=False).sum().to_dict(), c
    knee, hip = s.loc["Knee"], s.loc["Hip"]
    assert (knee.tested, knee.invalid, knee.corrected, knee.unresolved) == (10, 5, 4, 1)
    assert (knee.novel, knee.novel_corrected, knee.one_sided) == (3, 3, 2)
    assert (hip.invalid, hip.corrected, hip.novel, hip.novel_corrected) == (4, 0, 4, 0)
    # invalid = corrected + unresolved + the novel cells left as they are
    assert (s.invalid == s.corrected + s.unresolved + s.novel - s.novel_corrected).all()
    per_file = count_rows(s.reset_index(), "file")
    assert per_file.loc["a.bvh"].to_dict() == {
        "frames": 12, "joints": 2, "tested": 22, "gaps": 2, "valid": 13, "invalid": 9,
        "corrected": 4, "unresolved": 1, "novel": 7, "novel_corrected": 3, "novel_left": 4,
        "one_sided": 2, "poor_coverage": 2, "max_correction_deg": 0.0,
    }  # fmt: skip
    per_joint = count_rows(s.reset_index(), "joint")
    assert list(per_joint.index) == ["Knee", "Hip"] and "joints" not in per_joint
    with pytest.raises(ValueError, match="by"):
        count_rows(s.reset_index(), "frame")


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
    assert "Cleaned files (2, 1-2 modelled joints)" in text  # b.bvh has one joint
    # per-file row for a.bvh: frames 10, tested 19, gaps 1, valid 16, invalid 3, corrected 2,
    # unresolved 1, novel 0, one-sided 0, largest correction 30° (no novel cell corrected: no
    # "novel corr." column)
    assert re.search(r"\ba\.bvh +10 +19 +1 +16 +3 +2 +1 +0 +0 +30\.0\n", text), text
    assert "novel\ncorr." not in text and "corr." not in text
    assert "novel cell" not in text and "one-sided" not in text  # nothing novel or one-sided
    # tables the caller already read print the same
    again = Console(record=True, width=200)
    print_summary(tmp_path, again, reports=read_reports(tmp_path))
    assert again.export_text() == text


def test_print_summary_fits_80_columns_and_says_what_was_novel(tmp_path):
    names = ["RightHandIndex1", "LeftShoulderAngles", "Knee"]
    n = 120_000  # a long take: six-digit counts
    frames = pd.concat(
        [
            _frames(
                "/data/session_2024/very_long_take_name_of_a_capture_01.bvh",
                j,
                n,
                invalid=range(10 * k, 10 * k + 5),
                novel=range(1000, 1000 + 900 * (k + 1)),
                one_sided=range(10 * k, 10 * k + 2),
            )
            for k, j in enumerate(names)
        ]
        + [_frames("/data/session_2024/b.bvh", "Knee", 50, novel_left=[1, 2])],
        ignore_index=True,
    )
    write_table_parquet(summarize(frames), tmp_path / "summary.parquet", kind="summary")
    console = Console(record=True, width=80)
    print_summary(tmp_path, console)
    text = console.export_text()
    assert max(len(line) for line in text.splitlines()) <= 80, text
    for name in names:  # joint names are never cut
        assert re.search(rf"^{name} ", text, flags=re.M), text
    assert "in /data/session_2024" in text and "b.bvh" in text
    assert "novel\ncorr." not in text and "corr." in text  # a novel corrected column
    assert "…" not in text
    flat = " ".join(text.split())
    assert "5400 novel cells corrected" in flat and "--novel correct" in flat
    assert "2 novel cells left as they are" in flat
    assert "6 cells of corrected excursions rest on one-sided evidence" in flat
    # a summary written before the novel and one-sided counts still prints
    old = summarize(frames).drop(columns=["tested", "novel", "novel_corrected", "one_sided"])
    again = Console(record=True, width=80)
    print_summary(tmp_path, again, reports={"summary": old})
    text = again.export_text()  # (export_text empties the record: read it once)
    assert "RightHandIndex1" in text and "novel" not in text


def test_print_summary_from_frames_only(tmp_path, frames):
    write_table_parquet(frames, tmp_path / "frames.parquet", kind="frames")
    console = Console(record=True, width=200)
    print_summary(tmp_path, console)
    assert "Knee" in console.export_text()
