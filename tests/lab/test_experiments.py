"""Tests of the paper's experiments (``lab.experiments``): the quick run and its trends."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from lab import experiments as ex


def _mean(df: pd.DataFrame, **where: object) -> pd.Series:
    sel = np.ones(len(df), dtype=bool)
    for k, v in where.items():
        sel &= (df[k] == v).to_numpy()
    return df[sel].groupby("x")["mse"].mean().sort_index()


@pytest.fixture(scope="module")
def nodes_quick(tmp_path_factory: pytest.TempPathFactory) -> tuple[pd.DataFrame, object]:
    """The quick ``nodes`` experiment, run through the command line (2 processes)."""
    from typer.testing import CliRunner

    from mocap_clean.cli import app

    out = tmp_path_factory.mktemp("experiments")
    res = CliRunner().invoke(
        app, ["experiment", "nodes", "--quick", "--repeats", "1", "--out", str(out)]
    )
    assert res.exit_code == 0, res.output
    # Machine output (the table's path) on stdout, the progress bar on stderr.
    assert res.stdout.strip().splitlines() == [str(out / "nodes.parquet")]
    assert "experiment" in res.stderr
    return pd.read_parquet(out / "nodes.parquet"), out


@pytest.mark.slow
def test_quick_nodes_writes_table_and_figure(nodes_quick) -> None:
    df, out = nodes_quick
    assert list(df.columns) == list(ex.COLUMNS)
    assert (out / "nodes.png").stat().st_size > 10_000
    # One row per (setting, repeat, mode): three modes per trained map.
    counts = df.groupby(["setting", "repeat"])["mode"].nunique()
    assert (counts == 3).all()
    assert set(df["repeat"]) == {0}
    assert df["mse"].between(0.0, 2.0).all()
    assert df.loc[df["mode"] != "raw", "accuracy"].between(0.0, 1.0).all()
    assert df.loc[df["mode"] == "raw", "accuracy"].isna().all()


def test_error_falls_as_nodes_rise(nodes_quick) -> None:
    df, _ = nodes_quick
    for layout in ("osphere", "superfib"):
        raw = _mean(df, layout=layout, mode="raw")
        assert len(raw) >= 3
        # Monotone over the sweep of the quick run (120 → 500 → 2000 nodes).
        assert np.all(np.diff(raw.to_numpy()) < 0), (layout, raw.to_dict())
        assert raw.iloc[-1] < 0.6 * raw.iloc[0]


def test_dichotomic_beats_raw_and_keeps_valid_inputs(nodes_quick) -> None:
    df, _ = nodes_quick
    key = ["setting", "repeat"]
    raw = df[df["mode"] == "raw"].set_index(key)
    paper = df[df["mode"] == "paper"].set_index(key)
    assert (paper["mse"] < raw["mse"]).all()
    # The raw response moves nearly every valid input; the thresholded modes leave them alone.
    assert (raw["valid_changed"] > 0.9).all()
    for mode in ("paper", "default"):
        rows = df[df["mode"] == mode]
        assert (rows["valid_changed"] <= 0.02).all(), rows["valid_changed"].max()


def test_plan_sizes_and_errors() -> None:
    full = ex.plan("nodes", repeats=3)
    # 4 polytopes + 7 osphere + 7 superfib + the SOM reference, × 3 repeats.
    assert len(full) == 19 * 3
    assert {t.n_test for t in full} == {10_000}
    assert max(t.x for t in full if t.layout == "osphere") == 10_000
    assert sorted({t.x for t in ex.plan("patterns", repeats=1)}) == [500, 1000, 2000, 4000, 6000]
    irregular = ex.plan("irregular", repeats=1)
    assert {t.method for t in irregular} == {"rigidmap", "som", "fitted_cone"}
    with pytest.raises(ValueError, match="Unknown experiment 'sizes'"):
        ex.plan("sizes", repeats=1)
    with pytest.raises(ValueError, match="repeats"):
        ex.plan("range", repeats=0)
    with pytest.raises(ValueError, match="Unknown experiment"):
        ex.run_experiment("sizes")
    with pytest.raises(ValueError, match="Unknown limit"):
        ex.limit_for("square")
    with pytest.raises(
        ValueError, match="Unknown default mode 'boundary'; expected one of 'local'"
    ):
        ex.plan("nodes", repeats=1, default_mode="boundary")


def test_limits_are_what_they_say() -> None:
    from rigidmap import limits, quaternion

    union = ex.limit_for("union")
    # Two lobes: both cone centres are valid, a swing of 45° about y (52° from either centre's bone
    # direction) is not, although it lies between them on the sphere of bone directions.
    assert union.is_valid(ex._about_x(30.0)) and union.is_valid(ex._about_x(-30.0))
    about_y = np.array([math.cos(math.radians(22.5)), 0.0, math.sin(math.radians(22.5)), 0.0])
    assert not union.is_valid(about_y)
    ellipse = ex.limit_for("ellipse")
    sample = limits.sample_virtual_limb(2000, ellipse, "valid", seed=3).quaternions
    tw = np.degrees(limits.twist_angle(sample, (0.0, 0.0, 1.0)))
    assert np.abs(tw).max() <= 45.0 + 1e-6
    assert quaternion.angle(sample, ellipse.project(sample)).max() == 0.0


def _small(method: str, limit: str = "cone:90", **kw: object) -> ex.Task:
    base = {
        "experiment": "irregular",
        "setting": limit,
        "x": math.nan,
        "limit": limit,
        "method": method,
        "layout": {"rigidmap": "superfib", "som": "grid", "fitted_cone": ""}[method],
        "n_nodes": 300,
        "n_train": 400,
        "n_test": 600,
        "max_epochs": 4,
        "repeat": 0,
        "seed": 5,
    }
    return ex.Task(**{**base, **kw})


def test_fitted_cone_on_a_cone_is_nearly_exact() -> None:
    (row,) = ex.run_task(_small("fitted_cone"))
    assert row["mode"] == "fit"
    assert row["accuracy"] > 0.97
    assert row["valid_changed"] < 0.03
    assert row["invalid_mean_deg"] < 3.0


def test_run_task_is_repeatable_and_modes_differ() -> None:
    task = _small("rigidmap", limit="union", default_mode="map")
    a = pd.DataFrame(ex.run_task(task)).drop(columns=["train_s", "train_cpu_s", "correct_s"])
    b = pd.DataFrame(ex.run_task(task)).drop(columns=["train_s", "train_cpu_s", "correct_s"])
    pd.testing.assert_frame_equal(a, b)
    by_mode = a.set_index("mode")
    # "map" points the default column at the map's own correction: identical to the paper mode.
    assert by_mode.loc["default", "mse"] == by_mode.loc["paper", "mse"]
    assert by_mode.loc["paper", "mse"] < by_mode.loc["raw", "mse"]
    other = pd.DataFrame(ex.run_task(_small("rigidmap", limit="union", repeat=1)))
    assert other["mse"].iloc[0] != a["mse"].iloc[0]


def test_summarise_means_and_stds() -> None:
    df = pd.DataFrame(
        {
            **{c: ["e"] * 4 for c in ("experiment", "setting", "limit", "method", "layout")},
            "x": [1.0] * 4,
            "mode": ["raw", "raw", "paper", "paper"],
            "mse": [1.0, 3.0, 2.0, 2.0],
        }
    )
    s = ex.summarise(df).set_index("mode")
    assert s.loc["raw", "mse_mean"] == 2.0 and s.loc["raw", "repeats"] == 2
    assert s.loc["raw", "mse_std"] == pytest.approx(math.sqrt(2.0))
    assert s.loc["paper", "mse_std"] == 0.0


def test_cli_rejects_an_unknown_experiment(tmp_path) -> None:
    from typer.testing import CliRunner

    from mocap_clean.cli import app

    bad = CliRunner().invoke(app, ["experiment", "sizes", "--out", str(tmp_path / "b")])
    assert bad.exit_code == 2
    assert "Unknown experiment 'sizes'" in bad.stderr
    assert not (tmp_path / "b").exists()


def test_progress_and_single_process(tmp_path) -> None:
    calls: list[tuple[int, int, str]] = []
    tasks = [_small("fitted_cone", limit="ellipse", repeat=r) for r in range(3)]
    df = ex._run_tasks(tasks, 1, lambda *a: calls.append(a))
    assert [c[:2] for c in calls] == [(1, 3), (2, 3), (3, 3)]
    assert len(df) == 3 and set(df["mode"]) == {"fit"}


def test_cli_says_when_the_lab_bench_is_missing(tmp_path, monkeypatch) -> None:
    """Installed from a wheel there is no lab/ beside the package: one line and exit 2."""
    import sys

    from typer.testing import CliRunner

    from mocap_clean.cli import app

    monkeypatch.setitem(sys.modules, "lab.experiments", None)  # the import fails as without lab/
    res = CliRunner().invoke(app, ["experiment", "nodes", "--out", str(tmp_path / "x")])
    assert res.exit_code == 2
    assert res.stderr.strip().splitlines() == [
        "error: the experiment command runs from a source checkout of mocap-clean: lab/ not found"
    ]
    assert not (tmp_path / "x").exists()
