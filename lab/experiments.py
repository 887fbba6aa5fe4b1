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
"""

from __future__ import annotations

import json
import math
import os
import time
import zlib
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import as_completed
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from mocap_clean.workers import process_pool, single_thread_env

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

#: Experiment names, in the order ``all`` runs them (the paper's panels a–d, then ours).
EXPERIMENTS = ("range", "epochs", "nodes", "patterns", "irregular")

#: What the ``default`` column evaluates: ``"local"``, the tool's local-boundary method fitted on the
#: same training patterns with the map's seed, or ``"map"``, the map's own correction (the
#: experiments train the paper's method, ``RigidMap()``). See :func:`default_correction`.
DEFAULT_MODE = "local"

#: The names :data:`DEFAULT_MODE` may take.
DEFAULT_MODES = ("local", "map")

#: The swept quantity of each experiment (the x axis of its panel).
X_LABELS = {
    "range": "cone range (swing half-angle, degrees)",
    "epochs": "training epochs (limit)",
    "nodes": "output nodes (on the data's hemisphere)",
    "patterns": "training patterns",
    "irregular": "limit",
}

PANEL_LETTERS = {"range": "a", "epochs": "b", "nodes": "c", "patterns": "d"}

#: Columns of every result table, in order.
COLUMNS = (
    "experiment",  # name
    "setting",  # label of the swept value
    "x",  # swept value (float; NaN for irregular)
    "limit",  # reference limit key (see limit_for)
    "method",  # rigidmap | som | fitted_cone
    "layout",  # node layout ("grid" for the SOM, "" for the fitted cone)
    "mode",  # raw | paper | default | fit
    "repeat",  # 0 … repeats−1
    "n_nodes",  # nodes of the trained map (0 for the fitted cone)
    "n_train",  # training patterns
    "n_test",  # test inputs (mixed, about half valid)
    "max_epochs",  # epoch limit
    "mse",  # MSE against the ideal, 4-D chord², sign-aligned (the paper's measure)
    "valid_mse",
    "invalid_mse",
    "mean_deg",  # mean rotation angle output → ideal, all inputs
    "valid_mean_deg",
    "valid_p95_deg",
    "invalid_mean_deg",
    "invalid_p95_deg",
    "accuracy",  # validity classification accuracy (NaN for raw: no test)
    "valid_changed",  # fraction of truly valid inputs whose output differs from the input
    "unresolved",  # fraction of inputs flagged invalid whose correction fails the test
    "invalid_residual_deg",  # mean over truly invalid inputs of the output's distance to the limit
    "invalid_excess_deg",  # mean over truly invalid inputs of angle(x, output) − angle(x, ideal)
    "threshold_deg",  # the map's global threshold (paper mode)
    "quantization_deg",  # mean angle training pattern → nearest weight
    "topographic_error",  # fraction of valid test inputs whose two nearest weights are not neighbours
    "node_coverage",  # fraction of nodes that are the nearest weight of some valid test input
    "epochs",  # epochs run (to convergence or the limit)
    "converged",  # training stopped because no usage winner changed
    "train_s",  # wall time of training (one thread), seconds
    "train_cpu_s",  # CPU time of training (this process), seconds: robust to a loaded machine
    "correct_s",  # wall time of this mode on the test set, seconds
    "params",  # JSON: the map's constructor parameters (seed excluded), or the fitted cone
)

MODES = ("raw", "paper", "default")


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
    from rigidmap import limits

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
# the plan: settings × repeats × methods
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Task:
    """One trained map (or fitted cone) of one setting and repeat, scored in every mode.

    Attributes
    ----------
    experiment, setting : str
        Experiment name and the label of the swept value.
    x : float
        Swept value (NaN for ``irregular``).
    limit : str
        Key of the reference limit (:func:`limit_for`).
    method : str
        ``"rigidmap"``, ``"som"`` or ``"fitted_cone"``.
    layout : str
        Rigid Map layout (``"grid"`` for the SOM, ``""`` for the cone).
    n_nodes : int or None
        Requested nodes for ``osphere``/``superfib`` (None: the map's default or the polytope's).
    n_train, n_test : int
        Training patterns and test inputs.
    max_epochs : int or None
        Epoch limit (None: the map's default).
    repeat, seed : int
        Repeat index and the run's base seed.
    default_mode : str
        What the ``default`` column evaluates (:data:`DEFAULT_MODE`).
    """

    experiment: str
    setting: str
    x: float
    limit: str
    method: str
    layout: str
    n_nodes: int | None
    n_train: int
    n_test: int
    max_epochs: int | None
    repeat: int
    seed: int
    default_mode: str = DEFAULT_MODE
    params: tuple[tuple[str, Any], ...] = field(default=())

    def cost(self) -> float:
        """Rough relative cost, to start the longest tasks first."""
        nodes = float(self.n_nodes or 2000)
        if self.method == "som":
            nodes = 625.0 * 4.0  # winner search by weight over every node, per update
        if self.method == "fitted_cone":
            nodes = 1.0
        return nodes * self.n_train * float(self.max_epochs or 30) + 2e6 * self.n_test / 1e4


def _sizes(quick: bool) -> dict[str, Any]:
    if quick:
        return {
            "n_train": 800,
            "n_test": 2000,
            "ranges": (30.0, 90.0, 150.0),
            "epochs": (1, 3, 8),
            "patterns": (300, 1000, 3000),
            "osphere": (120, 500, 2000),
            "superfib": (120, 500, 2000),
            "polytopes": ("600cell", "union720"),
            "irregular": ("ellipse", "union"),
            "max_epochs": 8,
        }
    return {
        "n_train": 2000,
        "n_test": 10_000,
        "ranges": (30.0, 45.0, 60.0, 90.0, 120.0, 150.0),
        "epochs": (1, 2, 3, 5, 10, 20, 30, 50),
        "patterns": (500, 1000, 2000, 4000, 6000),
        "osphere": (120, 250, 500, 1000, 2000, 5000, 10_000),
        "superfib": (120, 250, 500, 1000, 2000, 5000, 10_000),
        "polytopes": ("600cell", "120cell", "union720", "rectified600"),
        "irregular": ("cone:90", "ellipse", "union"),
        "max_epochs": None,
    }


def plan(
    name: str,
    *,
    repeats: int,
    quick: bool = False,
    seed: int = 0,
    default_mode: str = DEFAULT_MODE,
) -> list[Task]:
    """The tasks of one experiment (``name`` in :data:`EXPERIMENTS`).

    Parameters
    ----------
    name : str
        Experiment name.
    repeats : int
        Repeats per setting (≥ 1).
    quick : bool
        Reduced sizes (fewer settings, 1,000 training patterns, 2,000 test inputs, ≤ 10 epochs,
        ≤ 2,000 nodes).
    seed : int
        Base seed of the run.
    default_mode : str
        What the ``default`` column evaluates.

    Returns
    -------
    list of Task
    """
    if name not in EXPERIMENTS:
        raise ValueError(f"Unknown experiment {name!r}; expected one of {', '.join(EXPERIMENTS)}.")
    if int(repeats) != repeats or repeats < 1:
        raise ValueError(f"Expected `repeats` to be a positive integer, got {repeats!r}.")
    if default_mode not in DEFAULT_MODES:
        raise ValueError(
            f"Unknown default mode {default_mode!r}; expected one of "
            f"{', '.join(map(repr, DEFAULT_MODES))}."
        )
    s = _sizes(quick)
    base = {
        "experiment": name,
        "n_train": s["n_train"],
        "n_test": s["n_test"],
        "max_epochs": s["max_epochs"],
        "seed": int(seed),
        "default_mode": default_mode,
        "limit": "cone:90",
        "n_nodes": None,
    }
    rigid = {"method": "rigidmap", "layout": "superfib"}
    som = {"method": "som", "layout": "grid"}
    cone = {"method": "fitted_cone", "layout": ""}
    settings: list[dict[str, Any]] = []
    if name == "range":
        for r in s["ranges"]:
            for m in (rigid, som):
                settings.append({**m, "setting": f"{r:g}", "x": r, "limit": f"cone:{r:g}"})
    elif name == "epochs":
        for e in s["epochs"]:
            for m in (rigid, som):
                settings.append({**m, "setting": f"{e}", "x": float(e), "max_epochs": e})
    elif name == "nodes":
        from rigidmap import layouts

        for lay in s["polytopes"]:
            n = layouts.count(lay, hemisphere=True)
            settings.append({**rigid, "layout": lay, "setting": f"{lay}", "x": float(n)})
        for lay in ("osphere", "superfib"):
            for n in s[lay]:
                settings.append(
                    {**rigid, "layout": lay, "setting": f"{lay}:{n}", "x": float(n), "n_nodes": n}
                )
        settings.append({**som, "setting": "som", "x": 625.0})
    elif name == "patterns":
        for n in s["patterns"]:
            for m in (rigid, som):
                settings.append({**m, "setting": f"{n}", "x": float(n), "n_train": n})
    else:  # irregular
        for key in s["irregular"]:
            for m in (rigid, som, cone):
                settings.append({**m, "setting": key, "x": math.nan, "limit": key})
    return [Task(**{**base, **st, "repeat": rep}) for st in settings for rep in range(repeats)]


# --------------------------------------------------------------------------------------------
# data: seeded test sets and training patterns
# --------------------------------------------------------------------------------------------


def _key(*parts: object) -> list[int]:
    return [zlib.crc32(str(p).encode()) for p in parts]


@lru_cache(maxsize=8)
def _test_set(limit: str, n_test: int, seed: int) -> tuple[Array, NDArray[np.bool_], Array]:
    """Fixed mixed test set of a limit (inputs, truth, ideal), the same for every method/repeat."""
    from rigidmap import limits

    lim = limit_for(limit)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 1, *_key(limit, n_test)]))
    sample = limits.sample_virtual_limb(n_test, lim, "mixed", seed=rng)
    return sample.quaternions, sample.valid, lim.project(sample.quaternions)


def _training(limit: str, n_train: int, repeat: int, seed: int) -> Array:
    from rigidmap import limits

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
        from rigidmap.boundary import LocalBoundary

        return LocalBoundary(seed=seed).fit(patterns).correct(x)
    raise ValueError(
        f"Unknown default mode {mode!r}; expected one of {', '.join(map(repr, DEFAULT_MODES))}."
    )


# --------------------------------------------------------------------------------------------
# one task
# --------------------------------------------------------------------------------------------


def _train(task: Task, patterns: Array) -> Any:
    from rigidmap import QuaternionSOM, RigidMap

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


def _grid_neighbours(model: Any, a: NDArray[np.int64], b: NDArray[np.int64]) -> NDArray[np.bool_]:
    """Whether SOM nodes ``a`` and ``b`` are neighbours on the grid (8-neighbourhood)."""
    cols = int(model.cols)
    ra, ca = np.divmod(a, cols)
    rb, cb = np.divmod(b, cols)
    return (np.abs(ra - rb) <= 1) & (np.abs(ca - cb) <= 1)


def _map_quality(task: Task, model: Any, patterns: Array, x_valid: Array) -> dict[str, float]:
    from rigidmap import layouts, metrics, neighbours

    w = model.weights_
    out = {
        "quantization_deg": math.degrees(metrics.quantization_error(patterns, w)),
        "node_coverage": metrics.node_coverage(x_valid, w),
    }
    if task.method == "som":
        idx, _ = neighbours.nearest(x_valid, w, k=2)
        out["topographic_error"] = float(np.mean(~_grid_neighbours(model, idx[:, 0], idx[:, 1])))
    else:
        pos = model.positions_
        # Neighbours: closer than 1.5× the median nearest-neighbour spacing of the layout.
        spacing = float(np.median(layouts.nearest_neighbour_angles(pos)))
        out["topographic_error"] = metrics.topographic_error(x_valid, w, pos, 1.5 * spacing)
    return out


def _score(
    x: Array,
    truth: NDArray[np.bool_],
    ideal: Array,
    output: Array,
    predicted: NDArray[np.bool_] | None,
    resolved: NDArray[np.bool_] | None,
    limit: Any,
) -> dict[str, float]:
    from rigidmap import metrics, quaternion

    s = metrics.error_summary(output, ideal, truth)
    row = {
        k: s[k]
        for k in (
            "mse",
            "valid_mse",
            "invalid_mse",
            "mean_deg",
            "valid_mean_deg",
            "valid_p95_deg",
            "invalid_mean_deg",
            "invalid_p95_deg",
        )
    }
    row["valid_changed"] = metrics.fraction_changed(x, output, truth)
    bad = ~truth
    if bad.any():
        # How far the output still is from the valid region (0 when valid), and how far it moved
        # compared with the ideal (negative: less than the ideal moved).
        row["invalid_residual_deg"] = float(np.degrees(limit.distance(output[bad]).mean()))
        moved = quaternion.angle(x[bad], output[bad]) - quaternion.angle(x[bad], ideal[bad])
        row["invalid_excess_deg"] = float(np.degrees(moved.mean()))
    else:
        row["invalid_residual_deg"] = row["invalid_excess_deg"] = math.nan
    if predicted is None:
        row["accuracy"] = math.nan
        row["unresolved"] = math.nan
    else:
        row["accuracy"] = metrics.classification_accuracy(predicted, truth)
        flagged = ~predicted
        row["unresolved"] = (
            float(np.mean(~resolved[flagged])) if resolved is not None and flagged.any() else 0.0
        )
    return row


def _fitted_cone_row(
    common: dict[str, Any],
    patterns: Array,
    x: Array,
    truth: NDArray[np.bool_],
    ideal: Array,
    lim: Any,
) -> dict[str, Any]:
    """Fit a swing-twist cone to ``patterns`` and score its own test and projection (mode ``fit``)."""
    from rigidmap import limits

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
    from rigidmap import quaternion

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


# --------------------------------------------------------------------------------------------
# summaries and figures
# --------------------------------------------------------------------------------------------

_GROUP = ["experiment", "setting", "x", "limit", "method", "layout", "mode"]


def summarise(df: pd.DataFrame, columns: Iterable[str] = ("mse",)) -> pd.DataFrame:
    """Mean and standard deviation over repeats, per (experiment, setting, method, layout, mode).

    Parameters
    ----------
    df : pandas.DataFrame
        Rows of :func:`run_experiment`.
    columns : iterable of str
        Metrics to summarise.

    Returns
    -------
    pandas.DataFrame
        The group columns, ``repeats``, and ``<metric>_mean``, ``<metric>_std`` per metric.
    """
    cols = list(columns)
    g = df.groupby(_GROUP, dropna=False, sort=True)
    agg = g[cols].agg(["mean", "std"])
    agg.columns = [f"{c}_{s}" for c, s in agg.columns]
    agg.insert(0, "repeats", g.size())
    return agg.reset_index()


def wide_table(df: pd.DataFrame) -> pd.DataFrame:
    """One line per (experiment, setting, method, layout): the modes side by side, means over repeats.

    Parameters
    ----------
    df : pandas.DataFrame
        Rows of :func:`run_experiment`.

    Returns
    -------
    pandas.DataFrame
        Columns ``experiment, setting, method, layout, n_nodes, repeats``, then ``mse_<mode>`` (mean
        ± std as text) for every mode present, ``accuracy_<mode>`` and ``invalid_deg_<mode>`` for the
        tested modes, ``valid_changed_paper``, ``train_s`` and ``epochs`` (means).
    """
    keys = ["experiment", "setting", "x", "method", "layout"]
    rows = []
    for key, part in df.groupby(keys, dropna=False, sort=False):
        row: dict[str, Any] = dict(zip(keys, key, strict=True))
        row["n_nodes"] = int(part["n_nodes"].iloc[0])
        row["repeats"] = int(part["repeat"].nunique())
        for mode, m in part.groupby("mode", sort=False):
            row[f"mse_{mode}"] = f"{m['mse'].mean():.4f} ± {m['mse'].std(ddof=1):.4f}"
            if mode != "raw":
                row[f"accuracy_{mode}"] = f"{m['accuracy'].mean():.3f}"
            row[f"invalid_deg_{mode}"] = f"{m['invalid_mean_deg'].mean():.1f}"
            if mode in ("paper", "fit"):
                row["valid_changed"] = f"{m['valid_changed'].mean():.4f}"
        row["train_s"] = f"{part['train_s'].mean():.2f}"
        row["epochs"] = f"{part['epochs'].mean():.1f}"
        rows.append(row)
    out = pd.DataFrame(rows)
    order = {n: i for i, n in enumerate(EXPERIMENTS)}
    out = out.sort_values(
        ["experiment", "method", "layout", "x"],
        key=lambda c: c.map(order) if c.name == "experiment" else c,
    )
    first = ["experiment", "setting", "method", "layout", "n_nodes", "repeats"]
    by_mode = [
        f"{what}_{mode}"
        for what in ("mse", "accuracy", "invalid_deg")
        for mode in ("raw", "paper", "default", "fit")
        if f"{what}_{mode}" in out.columns
    ]
    rest = [c for c in ("valid_changed", "train_s", "epochs") if c in out.columns]
    return out[first + by_mode + rest].reset_index(drop=True).fillna("")


def to_markdown(table: pd.DataFrame) -> str:
    """A pipe table (GitHub markdown) of a small data frame, cells as text."""
    cols = [str(c) for c in table.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for row in table.itertuples(index=False):
        lines.append("| " + " | ".join(str(v) for v in row) + " |")
    return "\n".join(lines) + "\n"


_MODE_STYLE = {"raw": "-", "paper": "--", "default": ":", "fit": "-."}
_MODE_LABEL = {
    "raw": "raw response",
    "paper": "threshold + dichotomic",
    "default": f"default mode ({DEFAULT_MODE})",
    "fit": "fitted cone",
}


def _series(df: pd.DataFrame, name: str) -> list[tuple[str, str, pd.DataFrame]]:
    """(label, mode, rows) per line of a panel."""
    out = []
    keys = ["method", "layout"] if name == "nodes" else ["method"]
    for key, part in df.groupby(keys, sort=True):
        key = key if isinstance(key, tuple) else (key,)
        who = key[0] if name != "nodes" or key[0] == "som" else key[1]
        who = {"rigidmap": "Rigid Map", "som": "SOM 25×25"}.get(who, who)
        for mode, rows in part.groupby("mode", sort=False):
            out.append((who, str(mode), rows))
    return out


def plot_experiment(df: pd.DataFrame, name: str, ax: Any, metric: str = "mse") -> None:
    """Draw one panel: ``metric`` (mean ± std over repeats) against the swept value.

    Parameters
    ----------
    df : pandas.DataFrame
        Rows of one experiment.
    name : str
        The experiment (decides the x axis and the grouping of lines).
    ax : matplotlib.axes.Axes
    metric : str
        A column of :data:`COLUMNS`.
    """
    df = df[df["experiment"] == name]
    if name == "irregular":
        s = summarise(df, [metric])
        limits_ = list(dict.fromkeys(s["limit"]))
        width = 0.8 / max(1, len(limits_))
        combos = list(dict.fromkeys(zip(s["method"], s["mode"], strict=True)))
        for i, lim in enumerate(limits_):
            part = s[s["limit"] == lim].set_index(["method", "mode"]).reindex(combos)
            pos = np.arange(len(combos)) + (i - (len(limits_) - 1) / 2) * width
            ax.bar(
                pos,
                part[f"{metric}_mean"],
                width,
                yerr=part[f"{metric}_std"].fillna(0.0),
                label=lim,
                capsize=2,
            )
        ax.set_xticks(np.arange(len(combos)))
        ax.set_xticklabels([f"{m}\n{md}" for m, md in combos], fontsize=7)
        ax.set_yscale("log")
        ax.set_ylabel(f"{metric} against the ideal")
        ax.legend(fontsize=7)
        ax.set_title("irregular limits")
        return
    colours: dict[str, Any] = {}
    cycle = iter(__import__("matplotlib").rcParams["axes.prop_cycle"].by_key()["color"] * 3)
    series = _series(df, name)
    default = df[df["mode"] == "default"]
    # A default mode that ignores the map (the local boundary) gives one number per training set,
    # the same for every map: draw it once, in grey, rather than once per map.
    shared = (
        not default.empty
        and default.groupby(["limit", "n_train", "repeat"])[metric].nunique().max() == 1
    )
    if shared:
        series = [s for s in series if s[1] != "default"]
        series.append(("any map", "default", default))
        colours["any map"] = "0.45"
    for who, mode, rows in series:
        g = rows.groupby("x")[metric].agg(["mean", "std"]).sort_index()
        label = f"{who}, {_MODE_LABEL.get(mode, mode)}"
        if who not in colours:
            colours[who] = next(cycle)
        colour = colours[who]
        single = len(g) == 1
        ax.errorbar(
            g.index,
            g["mean"],
            yerr=g["std"].fillna(0.0),
            fmt="o" if single else ".",
            ls="none" if single else _MODE_STYLE.get(mode, "-"),
            color=colour,
            mfc="none" if mode == "paper" else None,
            capsize=2,
            lw=1.2,
            label=label,
        )
    if name in ("nodes", "patterns"):
        ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(X_LABELS[name])
    ax.set_ylabel(f"{metric} against the ideal (chord²)" if metric == "mse" else metric)
    ax.set_title(f"({PANEL_LETTERS.get(name, '')}) {name}")
    ax.grid(True, which="both", alpha=0.3)
    if name == "nodes":
        ax.legend(fontsize=6, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.14))
    else:
        ax.legend(fontsize=6)


def write_figures(
    out: str | os.PathLike[str],
    names: Iterable[str] = EXPERIMENTS,
    *,
    figures: str | os.PathLike[str] | None = None,
) -> list[Path]:
    """Write ``<name>.png`` for each experiment whose table is in ``out``, and ``figure2.png``.

    Parameters
    ----------
    out : path
        Directory holding ``<name>.parquet``.
    names : iterable of str
        Experiments to draw.
    figures : path, optional
        Where to write the PNGs (created if missing); default ``out``.

    Returns
    -------
    list of Path
        The files written. ``figure2.png`` (the paper's four panels, 2×2) is written when the
        tables of ``range``, ``epochs``, ``nodes`` and ``patterns`` are all present.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out)
    fig_dir = out_dir if figures is None else Path(figures)
    fig_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    tables: dict[str, pd.DataFrame] = {}
    for n in EXPERIMENTS:
        path = out_dir / f"{n}.parquet"
        if path.exists():
            tables[n] = pd.read_parquet(path)
    for n in names:
        if n not in tables:
            continue
        size = {"irregular": (7.0, 5.0), "nodes": (6.5, 6.0)}.get(n, (6.0, 4.5))
        fig, ax = plt.subplots(figsize=size)
        plot_experiment(tables[n], n, ax)
        fig.tight_layout()
        fig.savefig(fig_dir / f"{n}.png", dpi=110)
        plt.close(fig)
        written.append(fig_dir / f"{n}.png")
    panels = ("range", "epochs", "nodes", "patterns")
    if all(p in tables for p in panels):
        fig, axes = plt.subplots(2, 2, figsize=(12.0, 10.5))
        for p, ax in zip(panels, axes.ravel(), strict=True):
            plot_experiment(tables[p], p, ax)
        fig.tight_layout()
        fig.savefig(fig_dir / "figure2.png", dpi=110)
        plt.close(fig)
        written.append(fig_dir / "figure2.png")
    return written
