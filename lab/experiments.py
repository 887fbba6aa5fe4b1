"""The paper's experiments on a virtual limb, and one past them: ``mocap-clean experiment``.

Every experiment trains maps on valid orientations of a virtual limb drawn from a reference limit
(:mod:`rigidmap.limits`, which knows the exact answer), tests them on a fixed mixed set of valid and
invalid orientations, and scores each output against the ideal correction (``limit.project``).

Experiments (the paper's Figure 2 panels, then ours):

``range``
    (a) error against the cone's range (swing half-angle, free twist), Rigid Map and SOM (the
    paper compares with the SOM in this panel; here every panel has the SOM too).
``epochs``
    (b) error against the number of training epochs (``max_epochs``; training may converge first).
``nodes``
    (c) error against the number of output nodes: the polytopes (600-cell, 120-cell, their union
    of 720) and OSPHERE from 120 to 10,000 nodes as the paper, plus super-Fibonacci and the
    rectified 600-cell (ours); the 625-node SOM as a reference point.
``patterns``
    (d) error against the number of training patterns (500 to 6,000).
``irregular``
    Past the paper (its future work): an elliptical swing cone with bounded twist and a non-convex
    union of two cones (plus the 90° cone for reference); the Rigid Map and the SOM against a
    swing–twist cone fitted to the same training data (:func:`rigidmap.limits.fit_swing_cone`, what
    animation tools use), with map-quality metrics.

Each (setting × repeat × method) trains one map and scores it in three **correction modes**:
``raw`` (the response itself, as the paper's Figure 2), ``paper`` (global threshold + dichotomic
correction, the paper's proposal) and ``default`` (the project's default mode, see
:data:`DEFAULT_MODE`); the fitted cone has one mode, ``fit`` (its own test and projection). One row
per (setting, repeat, method, mode); the columns are listed in :data:`COLUMNS`.

Work is spread over processes (``spawn``, one thread each) as one task per (setting, repeat,
method). The test set depends on the limit and its size only (seeded), so every method, repeat and
swept value of an experiment sees the same test inputs; training patterns depend on the limit, their
number and the repeat, so the methods of one repeat train on the same patterns.

This module runs the tasks; :mod:`lab.experiment_plan` defines them, :mod:`lab.experiment_scoring`
scores one, :mod:`lab.experiment_tables` summarises and draws the results; every name in
``__all__`` is importable from here.
"""

from __future__ import annotations

import json
import math
import os
import time
import zlib
from collections.abc import Callable, Sequence
from concurrent.futures import as_completed
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from lab.experiment_plan import (
    COLUMNS,
    DEFAULT_MODE,
    DEFAULT_MODES,
    EXPERIMENTS,
    MODES,
    Task,
    plan,
)
from lab.experiment_plan import PANEL_LETTERS as PANEL_LETTERS
from lab.experiment_plan import X_LABELS as X_LABELS
from lab.experiment_scoring import _map_quality, _score
from lab.experiment_tables import (
    plot_experiment,
    summarise,
    to_markdown,
    wide_table,
    write_figures,
)
from mocap_clean.workers import process_pool, single_thread_env
from rigidmap import QuaternionSOM, RigidMap, limits, quaternion
from rigidmap.boundary import LocalBoundary

__all__ = [
    "COLUMNS",
    "DEFAULT_MODE",
    "DEFAULT_MODES",
    "EXPERIMENTS",
    "Task",
    "default_correction",
    "limit_for",
    "plan",
    "plot_experiment",
    "run_experiment",
    "summarise",
    "to_markdown",
    "wide_table",
    "write_figures",
]

Array = NDArray[np.float64]


# --------------------------------------------------------------------------------------------
# reference limits
# --------------------------------------------------------------------------------------------


def _about_x(deg: float) -> Array:
    half = math.radians(deg) / 2.0
    return np.array([math.cos(half), math.sin(half), 0.0, 0.0])


def limit_for(key: str) -> Any:
    """The reference limit of an experiment by key.

    Parameters
    ----------
    key : str
        ``"cone:R"``: :class:`~rigidmap.limits.SwingCone` of range ``R`` degrees about the bone axis
        ``(0, 0, 1)``, twist free. ``"ellipse"``: :class:`~rigidmap.limits.EllipticalCone` with
        semi-axes 80° × 35° and twist bounded to ±45°. ``"union"``: the union of two 40° free-twist
        cones whose centres are turned ±30° about x — a non-convex, peanut-shaped swing region.

    Returns
    -------
    rigidmap.limits.Limit
    """
    if key.startswith("cone:"):
        return limits.SwingCone((0.0, 0.0, 1.0), float(key.split(":", 1)[1]))
    if key == "ellipse":
        return limits.EllipticalCone((0.0, 0.0, 1.0), (80.0, 35.0), twist_deg=45.0)
    if key == "union":
        return limits.UnionLimit(
            [
                limits.SwingCone((0.0, 0.0, 1.0), 40.0, centre=_about_x(30.0)),
                limits.SwingCone((0.0, 0.0, 1.0), 40.0, centre=_about_x(-30.0)),
            ]
        )
    raise ValueError(f"Unknown limit {key!r}; expected 'cone:<degrees>', 'ellipse' or 'union'.")


# --------------------------------------------------------------------------------------------
# data: seeded test sets and training patterns
# --------------------------------------------------------------------------------------------


def _key(*parts: object) -> list[int]:
    return [zlib.crc32(str(p).encode()) for p in parts]


@lru_cache(maxsize=8)
def _test_set(limit: str, n_test: int, seed: int) -> tuple[Array, NDArray[np.bool_], Array]:
    """Fixed mixed test set of a limit (inputs, truth, ideal), the same for every method/repeat."""
    lim = limit_for(limit)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 1, *_key(limit, n_test)]))
    sample = limits.sample_virtual_limb(n_test, lim, "mixed", seed=rng)
    return sample.quaternions, sample.valid, lim.project(sample.quaternions)


def _training(limit: str, n_train: int, repeat: int, seed: int) -> Array:
    rng = np.random.default_rng(np.random.SeedSequence([seed, 2, *_key(limit, n_train), repeat]))
    return limits.sample_virtual_limb(n_train, limit_for(limit), "valid", seed=rng).quaternions


def _map_seed(seed: int, repeat: int) -> int:
    return int(np.random.SeedSequence([seed, 3, repeat]).generate_state(1)[0])


# --------------------------------------------------------------------------------------------
# correction modes
# --------------------------------------------------------------------------------------------


def default_correction(
    model: Any, patterns: Array, x: Array, *, mode: str = DEFAULT_MODE, seed: int = 0
) -> Any:
    """The project's default correction of ``x``, for the ``default`` column.

    Parameters
    ----------
    model : RigidMap or QuaternionSOM
        The trained map (paper mode).
    patterns : ndarray, shape (n, 4)
        The patterns it was trained on.
    x : ndarray, shape (m, 4)
        Test inputs.
    mode : {"local", "map"}
        ``"local"``: :class:`rigidmap.boundary.LocalBoundary` fitted on ``patterns``, the test and
        correction of the tool's default (``rigidmap.default_estimator()`` fits the same beside
        its map; it does not use the map's weights). ``"map"``: ``model.correct``.
    seed : int
        Seed of the local boundary's calibration.

    Returns
    -------
    rigidmap.correction.CorrectionResult

    Raises
    ------
    ValueError
        For a mode not in :data:`DEFAULT_MODES`.
    """
    if mode == "map":
        return model.correct(x)
    if mode == "local":
        return LocalBoundary(seed=seed).fit(patterns).correct(x)
    raise ValueError(
        f"Unknown default mode {mode!r}; expected one of {', '.join(map(repr, DEFAULT_MODES))}."
    )


# --------------------------------------------------------------------------------------------
# one task
# --------------------------------------------------------------------------------------------


def _train(task: Task, patterns: Array) -> Any:
    kw: dict[str, Any] = dict(task.params)
    if task.max_epochs is not None:
        kw["max_epochs"] = task.max_epochs
    kw["seed"] = _map_seed(task.seed, task.repeat)
    if task.method == "som":
        return QuaternionSOM(**kw).fit(patterns)
    kw["layout"] = task.layout
    if task.n_nodes is not None:
        kw["n_nodes"] = task.n_nodes
    return RigidMap(**kw).fit(patterns)


def _fitted_cone_row(
    common: dict[str, Any],
    patterns: Array,
    x: Array,
    truth: NDArray[np.bool_],
    ideal: Array,
    lim: Any,
) -> dict[str, Any]:
    """Fit a swing-twist cone to ``patterns`` and score its own test and projection (mode ``fit``)."""
    t0, c0 = time.perf_counter(), time.process_time()
    cone = limits.fit_swing_cone(patterns, bone_axis=(0.0, 0.0, 1.0), bound_twist=True)
    train_s, train_cpu_s = time.perf_counter() - t0, time.process_time() - c0
    t1 = time.perf_counter()
    pred = cone.is_valid(x)
    out = cone.project(x)
    row = {
        **common,
        "mode": "fit",
        "n_nodes": 0,
        "max_epochs": 0,
        **_score(x, truth, ideal, out, pred, cone.is_valid(out), lim),
        "threshold_deg": math.nan,
        "quantization_deg": math.nan,
        "topographic_error": math.nan,
        "node_coverage": math.nan,
        "epochs": 0,
        "converged": True,
        "train_s": train_s,
        "train_cpu_s": train_cpu_s,
        "correct_s": time.perf_counter() - t1,
        "params": json.dumps(
            {
                "range_deg": float(cone.range_deg),
                "twist_deg": None if cone.twist is None else np.degrees(cone.twist).tolist(),
            }
        ),
    }
    return {c: row[c] for c in COLUMNS}


def run_task(task: Task) -> list[dict[str, Any]]:
    """Train one map (or fit one cone) and score it in every correction mode.

    Parameters
    ----------
    task : Task

    Returns
    -------
    list of dict
        One row per mode, with the keys of :data:`COLUMNS`.
    """
    x, truth, ideal = _test_set(task.limit, task.n_test, task.seed)
    lim = limit_for(task.limit)
    patterns = _training(task.limit, task.n_train, task.repeat, task.seed)
    common: dict[str, Any] = {
        "experiment": task.experiment,
        "setting": task.setting,
        "x": task.x,
        "limit": task.limit,
        "method": task.method,
        "layout": task.layout,
        "repeat": task.repeat,
        "n_train": task.n_train,
        "n_test": task.n_test,
    }
    if task.method == "fitted_cone":
        return [_fitted_cone_row(common, patterns, x, truth, ideal, lim)]
    rows: list[dict[str, Any]] = []
    t0, c0 = time.perf_counter(), time.process_time()
    model = _train(task, patterns)
    train_s, train_cpu_s = time.perf_counter() - t0, time.process_time() - c0
    common.update(
        n_nodes=int(model.weights_.shape[0]),
        max_epochs=int(model.max_epochs),
        threshold_deg=math.degrees(model.threshold_),
        epochs=int(model.n_epochs_),
        converged=bool(model.converged_),
        train_s=train_s,
        train_cpu_s=train_cpu_s,
        params=json.dumps(
            {k: v for k, v in model.get_params().items() if k != "seed"}, sort_keys=True
        ),
        **_map_quality(task, model, patterns, x[truth]),
    )
    for mode in MODES:
        t1 = time.perf_counter()
        if mode == "raw":
            out = quaternion.align_hemisphere(model.respond(x), x)
            scored = _score(x, truth, ideal, out, None, None, lim)
        else:
            if mode == "paper":
                res = model.correct(x)
            else:
                res = default_correction(
                    model,
                    patterns,
                    x,
                    mode=task.default_mode,
                    seed=_map_seed(task.seed, task.repeat),
                )
            scored = _score(x, truth, ideal, res.quaternions, res.valid, res.resolved, lim)
        row = {**common, "mode": mode, **scored, "correct_s": time.perf_counter() - t1}
        rows.append({c: row[c] for c in COLUMNS})
    return rows


# --------------------------------------------------------------------------------------------
# running
# --------------------------------------------------------------------------------------------

Progress = Callable[[int, int, str], None]


def _run_tasks(tasks: Sequence[Task], workers: int, progress: Progress | None) -> pd.DataFrame:
    total = len(tasks)
    order = sorted(tasks, key=lambda t: -t.cost())
    rows: list[dict[str, Any]] = []
    done = 0

    def report(t: Task) -> None:
        if progress is not None:
            progress(done, total, f"{t.experiment} {t.setting} {t.method} #{t.repeat}")

    if workers <= 1:
        for t in order:
            rows.extend(run_task(t))
            done += 1
            report(t)
    else:
        # Spawned workers with one numba/BLAS thread each, as the tool's batch and training.
        with single_thread_env(), process_pool(workers) as pool:
            futures = {pool.submit(run_task, t): t for t in order}
            for fut in as_completed(futures):
                rows.extend(fut.result())
                done += 1
                report(futures[fut])
    df = pd.DataFrame(rows, columns=list(COLUMNS))
    return df.sort_values(["experiment", "method", "layout", "x", "setting", "mode", "repeat"])


def run_experiment(
    name: str,
    *,
    repeats: int | None = None,
    out: str | os.PathLike[str] | None = None,
    quick: bool = False,
    seed: int = 0,
    progress: Progress | None = None,
    workers: int = 2,
    default_mode: str = DEFAULT_MODE,
    figures: str | os.PathLike[str] | None = None,
) -> pd.DataFrame:
    """Run one experiment (or ``"all"``), write its table and figure(s), return the rows.

    Parameters
    ----------
    name : str
        One of :data:`EXPERIMENTS` or ``"all"``.
    repeats : int, optional
        Repeats per setting; default 10 (2 with ``quick``).
    out : path, optional
        Directory for ``<name>.parquet`` and ``<name>.png`` (plus ``figure2.png``, the four panels
        of the paper in a 2×2 layout, whenever the tables of all four are in ``out``). None: write
        nothing.
    quick : bool
        Reduced sizes (see :func:`plan`); every experiment in under two minutes on 2 cores.
    seed : int
        Base seed: the same seed gives the same tables (up to the timing columns).
    progress : callable, optional
        ``progress(done, total, label)`` after each finished task.
    workers : int
        Processes (spawned, one thread each); 1 runs in this process.
    default_mode : str
        What the ``default`` column evaluates (:func:`default_correction`).
    figures : path, optional
        Directory for the PNGs; default ``out``.

    Returns
    -------
    pandas.DataFrame
        One row per (setting, repeat, method, mode), columns :data:`COLUMNS`.
    """
    names = EXPERIMENTS if name == "all" else (name,)
    if name != "all" and name not in EXPERIMENTS:
        raise ValueError(
            f"Unknown experiment {name!r}; expected one of {', '.join(EXPERIMENTS)} or 'all'."
        )
    if repeats is None:
        repeats = 2 if quick else 10
    tasks = [
        t
        for n in names
        for t in plan(n, repeats=repeats, quick=quick, seed=seed, default_mode=default_mode)
    ]
    df = _run_tasks(tasks, max(1, int(workers)), progress)
    if out is not None:
        out_dir = Path(out)
        out_dir.mkdir(parents=True, exist_ok=True)
        for n in names:
            part = df[df["experiment"] == n].reset_index(drop=True)
            part.to_parquet(out_dir / f"{n}.parquet", index=False)
        write_figures(out_dir, names, figures=figures)
    return df.reset_index(drop=True)
