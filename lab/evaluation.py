"""Cleanup accuracy: the local method against the paper's method and the nearest-frame baseline.

Synthetic part (``--synthetic``): reference regions with exact answers (:mod:`rigidmap.limits`,
listed by :func:`regions`): swing cones of 20–150° (``cone20`` … ``cone150``, free twist;
``cone20t`` … ``cone150t``, twist ±45°), elliptical cones (``ellipse`` 80° × 40° twist ±60°,
``ellipse_narrow``, ``ellipse_wide``), non-convex unions of two cones (``union``: 50° cones 80°
apart, ``union45``: 45° cones 70° apart) and a hinge (``hinge``: twist −10…140°, swing ≤ 5°).
``--regions`` takes their names (default ``cone90,ellipse,union``; ``all``: every one), each
optionally with a training set other than uniform: ``@centre`` (ten times denser at the
region's centre than at its edge) or ``@walk`` (smooth random walks, 2-s takes at 120 Hz, 180°/s;
the local method calibrates with ±0.5-s leave-out blocks), see :func:`train_sample`.

For each region and training size, in the same run: train on ``n`` valid patterns, then correct a
mixed test set (10,000 inputs, half valid, uniform, independent draw) and score against the truth:

* ``acc`` — validity classification accuracy (%);
* ``untouched`` — share of truly valid inputs returned bitwise unchanged (%);
* ``err_inv`` / ``p95_inv`` — mean / 95th percentile angle between the output and the ideal
  correction, the nearest valid rotation (:func:`ideal_correction`: ``limit.project`` for the
  free-twist cones and their unions, where it is exact; a numeric search in the swing–twist chart
  for bounded twist, ellipses and the hinge — ``project`` clamps swing and twist separately there,
  which is not the nearest rotation), on the truly invalid inputs (degrees);
* ``excess_inv`` — mean of angle(input, output) − angle(input, ideal) on the invalid inputs
  (degrees; negative: a smaller correction than the ideal's);
* ``outside_inv`` — mean distance of the outputs to the true region (degrees; 0 when inside);
* ``fit_s`` and ``correct_s`` — wall times (seconds).
* ``err_{lo}_{hi}`` — ``err_inv`` of the invalid inputs ``lo``–``hi``° from the region (bins 0, 5,
  15, 40, 80, 180; ``--by-distance`` prints them under each row).

Each figure is the median over ``--seeds`` seeds (training and test sets redrawn per seed); the
``min`` / ``max`` columns beside ``acc``, ``untouched`` and ``err_inv`` are the worst seed's.

Methods: ``local`` = :class:`rigidmap.boundary.LocalBoundary` (what the tool's default,
``rigidmap.default_estimator()``, fits beside its map; ``--methods default`` is read as ``local``),
``paper`` = ``RigidMap()``, ``baseline`` = :class:`rigidmap.baseline.NearestFrameBaseline` (25°).

``--speed`` measures ``is_valid`` and ``correct`` throughput on take-like queries (95 % valid).
``--sweep`` scans the local method's ``k`` and ``quantile`` on ``cone90`` (how the defaults were set).

``--real`` (real captures; ``tests/test_real_accuracy.py`` asserts on the same code): per
pair, train a model set, inject corruptions (:func:`corrupt` — single-frame flips, runs of 5–40
frames rotated by a constant 45–180° offset, small 20–40° excursions of 5–20 frames, ~2 % of cells)
and clean; per method: ``recall`` (corrupted cells flagged invalid: ``valid`` and ``novel`` both
False), ``clean_flag`` (% of clean cells flagged invalid), ``novel`` (% of clean cells reported
novel), ``closer`` (% of corrected corrupted cells nearer the original than the corruption),
``seconds`` (cleanup wall time). Methods: ``paper`` / ``local`` = the map's test and correction
alone (``temporal=False``), ``paper+t`` / ``local+t`` = with temporal evidence (``local+t`` is the
default cleanup), ``baseline`` = nearest training frame, 25°. ``--real-seeds N`` repeats the corruption
with seeds 0..N-1 (the models are trained once, seed 0) and prints the median and the worst case
per pair × method. Then the same models clean the takes **without** corruptions — the test take,
each training take and :data:`EXTRA_CLEAN_TAKES` — and the share of their cells flagged invalid is
printed (all false flags: nothing there was corrupted).

Usage, from the root of a source checkout::

    python -m lab.evaluation --synthetic            # full table (a few minutes)
    python -m lab.evaluation --synthetic --quick    # one seed, 2,000 and 6,000 only
    python -m lab.evaluation --synthetic --regions all,cone90@centre,hinge@walk --sizes 6000,20000
    python -m lab.evaluation --speed
    python -m lab.evaluation --sweep
    python -m lab.evaluation --synthetic --local '{"surface": false}'  # hull test alone
    python -m lab.evaluation --real
    python -m lab.evaluation --real --real-seeds 3   # corruption seeds 0, 1, 2
    python -m lab.evaluation --real --pairs theia,pig_motion3,pig_sample09 --real-seeds 3
    python -m lab.evaluation --real --pairs theia --real-seeds 3 --whole-runs

Pairs (:data:`REAL_PAIRS`): ``cmu``, ``games105``, and three C3D takes cleaned as halves of one
take (:func:`split_take`): ``theia``, ``pig_motion3`` and ``pig_sample09`` (Vicon Plug-in-Gait).
On the C3D halves each joint gets 3 corrupted cells and runs are cut to 3 frames (:func:`corrupt`);
``--whole-runs`` keeps the drawn run lengths, a stress test beside the 2 % protocol.
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import json
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from lab.regions import (
    DEFAULT_REGIONS,
    N_TEST,
    ideal_correction,
    limit_sample,
    region_names,
    regions,
    train_sample,
)
from rigidmap import RigidMap, limits
from rigidmap import quaternion as quat
from rigidmap.baseline import NearestFrameBaseline
from rigidmap.boundary import LocalBoundary
from rigidmap.temporal import TemporalRule


def make_methods(names: list[str], **local_kw: Any) -> dict[str, Callable[..., Any]]:
    """Factories ``fit(patterns, groups=None, times=None) -> fitted model`` for the requested
    methods.

    ``local_kw`` are :class:`~rigidmap.boundary.LocalBoundary` arguments of the local method;
    ``"default"`` is the local method's former name. The local method gets the trajectories'
    ``groups`` and ``times`` (block leave-out); the paper's map and the baseline ignore them.
    """
    out: dict[str, Callable[..., Any]] = {}
    for name in names:
        if name in ("local", "default"):
            out["local"] = lambda p, groups=None, times=None, kw=local_kw: LocalBoundary(**kw).fit(
                p, groups=groups, times=times
            )
        elif name == "paper":
            out[name] = lambda p, groups=None, times=None: RigidMap().fit(p)
        elif name == "baseline":
            out[name] = lambda p, groups=None, times=None: NearestFrameBaseline(25.0).fit(p)
        else:
            raise SystemExit(f"unknown method {name!r}")
    return out


def score(
    limit: limits.Limit, model: Any, test: limits.Sample, ideal: np.ndarray | None = None
) -> dict[str, float]:
    """Correct ``test`` with ``model`` and score it against ``limit`` (``ideal``: the ideal
    corrections of ``test``, :func:`ideal_correction`, when already computed)."""
    x, truth = test.quaternions, test.valid
    t0 = time.perf_counter()
    res = model.correct(x)
    t1 = time.perf_counter()
    if ideal is None:
        ideal = ideal_correction(limit, x)
    err = np.degrees(quat.angle(res.quaternions, ideal))
    same = np.all(res.quaternions == x, axis=1)
    inv = ~truth
    # Rotation the output moved beyond what the ideal moved (negative: a smaller correction than
    # the ideal's), and how far the output stays outside the true region.
    out = res.quaternions[inv]
    excess = np.degrees(quat.angle(x[inv], out) - quat.angle(x[inv], ideal[inv]))
    outside = np.degrees(quat.angle(out, ideal_correction(limit, out)))
    # The mean error by the input's distance to the region: far inputs are landed differently.
    far = np.degrees(quat.angle(x[inv], ideal[inv]))
    by_distance = {
        f"err_{lo:g}_{hi:g}": float(err[inv][(far >= lo) & (far < hi)].mean())
        if np.any((far >= lo) & (far < hi))
        else float("nan")
        for lo, hi in DISTANCE_BINS
    }
    return {
        "acc": 100.0 * float(np.mean(np.asarray(res.valid) == truth)),
        "untouched": 100.0 * float(np.mean(same[truth])),
        "err_inv": float(err[~truth].mean()),
        "p95_inv": float(np.percentile(err[~truth], 95)),
        "excess_inv": float(excess.mean()),
        "outside_inv": float(outside.mean()),
        "resolved": 100.0 * float(np.mean(res.resolved)),
        "correct_s": t1 - t0,
        **by_distance,
    }


#: Bins of the invalid inputs' distance to the region (degrees) for ``err_{lo}_{hi}``.
DISTANCE_BINS = ((0, 5), (5, 15), (15, 40), (40, 80), (80, 180))

#: Worst case over the seeds, beside the median: the smallest (acc, untouched), the largest
#: (err_inv).
WORST = {"acc_min": ("acc", min), "untouched_min": ("untouched", min), "err_max": ("err_inv", max)}


def run_synthetic(
    sizes: list[int],
    seeds: int,
    methods: list[str],
    region_names: list[str],
    *,
    by_distance: bool = False,
    **kw: Any,
) -> list[dict[str, Any]]:
    """Train, correct and score every region × size × seed × method (see the module docstring).

    ``region_names``: keys of :func:`regions`, each optionally ``@centre`` / ``@walk`` (the
    training set, :func:`train_sample`; default uniform). Training seeds ``1000 + s``, test seeds
    ``2000 + s`` for ``s < seeds``. One row per region × size × method: the median over the
    seeds of every score and, as ``acc_min``, ``untouched_min``, ``err_max``, the worst seed's.
    ``by_distance``: also print the median ``err_{lo}_{hi}`` (:data:`DISTANCE_BINS`) per row.
    """
    rows: list[dict[str, Any]] = []
    factories = make_methods(methods, **kw)
    known = regions()
    for rname in region_names:
        base, _, kind = rname.partition("@")
        limit = known[base]
        tests = [limit_sample(N_TEST, limit, "mixed", seed=2000 + s) for s in range(seeds)]
        ideals = [ideal_correction(limit, t.quaternions) for t in tests]
        for n in sizes:
            per: dict[str, list[dict[str, float]]] = {m: [] for m in factories}
            for s in range(seeds):
                train = train_sample(n, limit, kind or "uniform", seed=1000 + s)
                test, ideal = tests[s], ideals[s]
                for mname, fit in factories.items():
                    t0 = time.perf_counter()
                    model = fit(train.patterns, groups=train.groups, times=train.times)
                    fit_s = time.perf_counter() - t0
                    r = score(limit, model, test, ideal)
                    r["fit_s"] = fit_s
                    per[mname].append(r)
            for mname, results in per.items():
                med = {key: float(np.median([r[key] for r in results])) for key in results[0]}
                worst = {
                    name: float(f(r[key] for r in results)) for name, (key, f) in WORST.items()
                }
                row = {"region": rname, "n": n, "method": mname, "seeds": seeds, **med, **worst}
                rows.append(row)
                print(_fmt(row), flush=True)
                if by_distance:
                    bins = "  ".join(
                        f"{lo:g}-{hi:g}: {row[f'err_{lo:g}_{hi:g}']:.2f}"
                        for lo, hi in DISTANCE_BINS
                    )
                    print(f"  err_inv ° by distance to the region (°): {bins}", flush=True)
    return rows


def _table(*columns: tuple[str, str, str]) -> tuple[str, Callable[[dict[str, Any]], str]]:
    """A fixed-width text table: its header line and its row formatter.

    Parameters
    ----------
    *columns : (title, key, spec)
        ``spec`` formats ``row[key]`` (``"8"``, ``">6"``, ``"7.2f"``, ``"28.28s"`` to cut text);
        the title gets the same width, right-aligned over numbers and ``>`` columns.
    """
    titles = []
    for title, _, spec in columns:
        width = re.match(r"[<>^]?(\d+)", spec)
        assert width is not None, spec
        right = spec.startswith(">") or spec[-1] in "dfeg%"
        titles.append(f"{title:{'>' if right else '<'}{width.group(1)}}")

    def line(row: dict[str, Any]) -> str:
        return " ".join(f"{row[key]:{spec}}" for _, key, spec in columns)

    return " ".join(titles), line


HEADER, _fmt = _table(
    ("region", "region", "16"), ("n", "n", ">6"), ("method", "method", "9"),
    ("acc %", "acc", "7.2f"), ("min", "acc_min", "6.2f"),
    ("untouched %", "untouched", "11.2f"), ("min", "untouched_min", "6.2f"),
    ("err_inv °", "err_inv", "9.2f"), ("max", "err_max", "6.2f"), ("p95_inv °", "p95_inv", "9.2f"),
    ("excess °", "excess_inv", "8.2f"), ("outside °", "outside_inv", "9.2f"),
    ("fit s", "fit_s", "7.2f"), ("correct s", "correct_s", "9.2f"),
)  # fmt: skip


def run_sweep(n: int, seeds: int, **local_kw: Any) -> None:
    """``k`` × ``quantile`` of the local method on cone90 (other LocalBoundary arguments:
    ``local_kw``, e.g. ``surface=False`` for the hull test alone)."""
    limit = regions()["cone90"]
    print(f"# sweep on cone90, n={n}, median of {seeds} seeds, {local_kw or 'defaults'}")
    print("k  quantile  eps°   acc %  untouched %  err_inv °")
    for k in (24, 32, 40):
        for q in (0.995, 0.997, 0.998, 0.999):
            res = []
            for s in range(seeds):
                train = limit_sample(n, limit, "valid", seed=1000 + s)
                test = limit_sample(N_TEST, limit, "mixed", seed=2000 + s)
                lb = LocalBoundary(**{**local_kw, "k": k, "quantile": q}).fit(train)
                r = score(limit, lb, test)
                r["eps"] = np.degrees(lb.epsilon_)
                res.append(r)
            med = {key: float(np.median([r[key] for r in res])) for key in res[0]}
            print(
                f"{k:<3} {q:<8} {med['eps']:5.2f} {med['acc']:7.2f} {med['untouched']:11.2f} "
                f"{med['err_inv']:9.2f}",
                flush=True,
            )


def run_speed(n: int, repeats: int) -> None:
    """Throughput of is_valid and correct on take-like queries (95 % valid), one thread."""
    limit = regions()["cone90"]
    train = limit_sample(n, limit, "valid", seed=1000)
    q = limit_sample(200_000, limit, "mixed", seed=3000)
    x = q.quaternions
    # take-like: 95 % valid
    keep = np.concatenate([np.flatnonzero(q.valid)[:95_000], np.flatnonzero(~q.valid)[:5_000]])
    x = x[np.random.default_rng(0).permutation(keep)]
    models = {m: f(train) for m, f in make_methods(["local", "paper", "baseline"]).items()}
    print(
        f"# speed: {n} training patterns, {x.shape[0]} queries (95 % valid), median of {repeats}; "
        "per second of CPU time (process_time, robust on a shared machine) and of wall time"
    )
    for name, model in models.items():
        model.is_valid(x[:1000])
        model.correct(x[:1000])
        tv, tc, wv, wc = [], [], [], []
        for _ in range(repeats):
            c0, w0 = time.process_time(), time.perf_counter()
            model.is_valid(x)
            c1, w1 = time.process_time(), time.perf_counter()
            model.correct(x)
            c2, w2 = time.process_time(), time.perf_counter()
            tv.append(c1 - c0)
            tc.append(c2 - c1)
            wv.append(w1 - w0)
            wc.append(w2 - w1)
        m = x.shape[0]
        print(
            f"{name:9} is_valid {m / np.median(tv):>11,.0f}/s cpu {m / np.median(wv):>11,.0f}/s wall"
            f"   correct {m / np.median(tc):>10,.0f}/s cpu {m / np.median(wc):>10,.0f}/s wall"
        )


# ------------------------------------------------------------------------------------ real data

#: (name, training files, test file, aliases). A pair without a test file trains on the first
#: half of its one take and cleans the second half (:func:`split_take`): ``theia`` (Theia3D
#: ROTATION poses, 340 frames at 85 Hz) and the two Vicon Plug-in-Gait samples, whose joints are
#: Euler angles stored as POINT data (:mod:`mocap_clean.io.c3d`, ``kind="angles"``):
#: ``pig_motion3`` (12 angle points, 293 frames at 100 Hz, no gaps: 146 training frames, about
#: one gait cycle) and ``pig_sample09`` (10 angle points, 281 frames at 60 Hz, 39 % of the cells
#: NaN: present only in frames 17–217, knee/ankle/left foot only in 41–187).
REAL_PAIRS = (
    ("cmu", ("bvh/cmu_01_01.bvh",), "bvh/cmu_12_01_walk.bvh",
     {"LeftHandIndex1": "LFingers", "RightHandIndex1": "RFingers"}),
    ("games105", ("bvh/games105_walk_and_turn_left.bvh", "bvh/games105_idle.bvh"),
     "bvh/games105_walk60.bvh", None),
    ("theia", ("c3d/theia_rotation_example.c3d",), None, None),
    ("pig_motion3", ("c3d/pig_motion3_ff.c3d",), None, None),
    ("pig_sample09", ("c3d/pig_plugin_sample09.c3d",), None, None),
)  # fmt: skip
#: Every map parameter the local method defaults differently is given (``map_patterns``: the
#: weights learn from every pattern), so that :func:`paper_models` holds the paper's maps.
REAL_MAP = {"n_nodes": 1000, "max_epochs": 10, "map_patterns": None, "max_patterns": 4000}
#: ``ModelSet.train`` options of a pair beside :data:`REAL_MAP`. Every Plug-in-Gait angle point
#: is its own root (parent -1), so the roots are modelled there (as ``pipelines/plugin_gait.toml``
#: does); the pelvis angles, the pelvis's orientation in the lab (3–6° of motion in these takes),
#: and the one-axis ``*AbsAnkleAngle`` points of pig_motion3 are kept: they are the joints of
#: the pipeline, and the measurement shows how the modes handle nearly still and 1-D tracks.
REAL_TRAIN = {"pig_motion3": {"exclude_root": False}, "pig_sample09": {"exclude_root": False}}
#: More takes of a pair's skeleton that :func:`clean_takes` cleans without corruptions (never
#: trained on): GAMES-105 run_forward is 20 Hz motion upsampled to 60 Hz (speed changes every
#: third frame), a case temporal rules can mistake for jumps.
EXTRA_CLEAN_TAKES = {"games105": ("bvh/games105_run_forward.bvh",)}
REAL_METHODS = ("paper", "paper+t", "local", "local+t", "baseline")
#: Methods of the clean-take check in ``--real`` (``paper`` is what a ``method = "paper"``
#: pipeline runs: paper-mode maps get no temporal evidence unless asked).
CLEAN_METHODS = ("paper", "paper+t", "local+t", "baseline")
#: Glitches in the source captures themselves (not injected), by pair and take (``test``, the
#: second half, or ``train``): ``{joint: (first, last)}`` frames of that take. Their cells are left
#: out of the clean-cell counts. The Theia example holds two arm runs whose jumps out, 23° and
#: 39° in one frame (2,000 and 3,300 °/s at 85 Hz), the jumps back undo to within 2.2° and 3.7°:
#: the neighbouring motion under one constant offset (``python -m lab.evaluation --real --pairs
#: theia`` shows them as the only corrections of the clean halves).
REAL_GLITCHES: dict[tuple[str, str], dict[str, tuple[int, int]]] = {
    ("theia", "train"): {"l_larm": (110, 121)},
    ("theia", "test"): {"l_uarm": (30, 44)},
}


def real_glitch_rows(pair: str, take: str, table: Any) -> np.ndarray:
    """Rows of a frames table that lie in :data:`REAL_GLITCHES` of ``pair``'s ``take``."""
    out = np.zeros(len(table), dtype=bool)
    joint, frame = table["joint"].to_numpy(), table["frame"].to_numpy()
    for name, (first, last) in REAL_GLITCHES.get((pair, take), {}).items():
        out |= (joint == name) & (frame >= first) & (frame <= last)
    return out


def corrupt(
    motion: Any, columns: list[int], seed: int, share: float = 0.02, *, whole_runs: bool = False
) -> tuple:
    """Inject corruptions into about ``share`` of the present cells of ``columns``.

    Per joint, events are drawn until ``share`` of its frames are hit (no overlaps, one free frame
    around each): 40 % single-frame flips (90–180° about a random axis), 45 % runs of 5–40 frames
    rotated by one constant 45–180° offset, 15 % small excursions (runs of 5–20 frames, 20–40°).
    Rotations are applied in the joint's local frame (``q·r``).

    A run is cut to what is left of the joint's share (``round(share · n_frames)`` cells), so on
    short takes runs are short: 3 cells per joint on the C3D halves (theia 170 frames, the
    Plug-in-Gait halves 147 and 164), so no run there is longer than 3 frames. ``whole_runs=True``
    keeps every drawn length (the last event may take a joint past its share; on the C3D halves
    about 5–25 % of a joint's cells): a stress test of long runs (``--whole-runs``), not the 2 %
    protocol the goals are stated on.

    Returns
    -------
    frames, joints : ndarray of int, shape (n,)
    quaternions : ndarray, shape (n, 4)
        The corrupted rotations.
    """
    rng = np.random.default_rng(seed)
    out_f, out_j, out_q = [], [], []
    n = motion.n_frames
    for j in columns:
        used = ~motion.valid[:, j]
        goal = max(1, round(share * n))
        hit = 0
        tries = 0
        while hit < goal and tries < 200:
            tries += 1
            kind = rng.choice(3, p=[0.4, 0.45, 0.15])
            length = 1 if kind == 0 else int(rng.integers(5, 41 if kind == 1 else 21))
            if not whole_runs:
                length = min(length, goal - hit) if kind else 1
            lo, hi = (90.0, 180.0) if kind == 0 else ((45.0, 180.0) if kind == 1 else (20.0, 40.0))
            start = int(rng.integers(1, max(2, n - length - 1)))
            if used[max(0, start - 1) : start + length + 1].any():
                continue
            used[start : start + length] = True
            axis = rng.normal(size=3)
            rot = quat.exp_map(np.deg2rad(rng.uniform(lo, hi)) * axis / np.linalg.norm(axis))
            fr = np.arange(start, start + length)
            out_f.append(fr)
            out_j.append(np.full(length, j))
            out_q.append(quat.multiply(motion.quaternions[fr, j], rot))
            hit += length
    return np.concatenate(out_f), np.concatenate(out_j), np.concatenate(out_q)


def paper_models(models: Any) -> Any:
    """The paper's method of a local-method model set: the same maps without their local boundary.

    The Rigid Map is trained identically in both modes for the same parameters
    (``tests/rigidmap/test_maps.py``), so this is what ``ModelSet.train(method="paper")`` with the
    same map parameters gives, without training twice. That holds when the local model was
    trained with the map parameters given (the lab's :data:`REAL_MAP`): the local method's own
    map defaults (:data:`mocap_clean.training.LOCAL_MAP_DEFAULTS`) are not the paper's.

    Raises
    ------
    ValueError
        For a model set trained with the local method's map defaults (train the paper's models
        with ``ModelSet.train(method="paper", ...)`` instead).
    """
    from mocap_clean import ModelSet
    from mocap_clean.training import LOCAL_MAP_DEFAULTS

    training = models.manifest.get("training", {})
    defaulted = [k for k in LOCAL_MAP_DEFAULTS if k not in training.get("map_params", {})]
    if training.get("method") == "local" and defaulted:
        raise ValueError(
            f"the maps were trained with the local method's defaults of {', '.join(defaulted)}, "
            "not the paper's: train the paper's models with ModelSet.train(method='paper')"
        )

    out = {
        name: dc.replace(jm, map=jm.map.without_boundary()) for name, jm in models.models.items()
    }
    return ModelSet(models.skeleton, out, models.manifest)


def _baseline_models(models: Any, train: list[Any], aliases: Any = None) -> Any:
    """The model set with every joint's map replaced by the nearest-training-frame baseline."""
    from mocap_clean import ModelSet

    out = {}
    for name, jm in models.models.items():
        frames = [
            m.quaternions[m.valid[:, m.joint_index(name)], m.joint_index(name)] for m in train
        ]
        q = jm.align(quat.normalize(np.concatenate(frames)))
        out[name] = dc.replace(jm, map=NearestFrameBaseline(25.0).fit(q))
    return ModelSet(models.skeleton, out, models.manifest)


def load_pair(name: str, root: Path) -> tuple[list[Any], Any, Any]:
    """Training motions, test motion and aliases of a pair in :data:`REAL_PAIRS`."""
    from mocap_clean import read_motion

    _, train_files, test_file, aliases = next(p for p in REAL_PAIRS if p[0] == name)
    train = [read_motion(root / f) for f in train_files]
    if test_file is None:  # first half / second half of one take
        first, second = split_take(train[0])
        return [first], second, None
    return train, read_motion(root / test_file), aliases


def split_take(motion: Any) -> tuple[Any, Any]:
    """The first and second half of a take, split in the middle of its recorded span.

    The span runs from the first to the last frame where any joint is present, so leading and
    trailing frames that are gaps in every joint do not shift the split (pig_sample09 has no
    data before frame 17 or after frame 217: split at 117, not 140). For a take present in its
    first and last frames this is ``n_frames // 2`` (theia, whose ``worldbody`` is never a gap,
    and pig_motion3).

    Returns
    -------
    first, second : Motion
        Frames ``[0, split)`` and ``[split, n_frames)``.
    """
    present = np.flatnonzero(motion.valid.any(axis=1))
    if present.size < 2:
        raise ValueError(f"{motion.name}: fewer than two frames with data, cannot split it")
    split = int(present[0] + present[-1] + 1) // 2
    return motion.select_frames(slice(0, split)), motion.select_frames(slice(split, None))


def train_pair(name: str, root: Path, *, seed: int = 0, n_jobs: int = 2) -> dict[str, Any]:
    """Train the model sets of one pair: the local method, its paper twin and the baseline.

    Returns
    -------
    dict
        ``name``, ``sets`` (method mode → ModelSet), ``fit_s`` (mode → seconds), ``train``
        (training motions), ``test`` (test motion), ``aliases``, ``seed``.
    """
    from mocap_clean import ModelSet

    train, test, aliases = load_pair(name, root)
    sets: dict[str, Any] = {}
    fit_s: dict[str, float] = {}
    t0 = time.perf_counter()
    sets["local"] = ModelSet.train(
        train, method="local", n_jobs=n_jobs, seed=seed, **REAL_MAP, **REAL_TRAIN.get(name, {})
    )
    fit_s["local"] = fit_s["paper"] = time.perf_counter() - t0
    sets["paper"] = paper_models(sets["local"])
    t0 = time.perf_counter()
    sets["baseline"] = _baseline_models(sets["paper"], train)
    fit_s["baseline"] = time.perf_counter() - t0
    return {"name": name, "sets": sets, "fit_s": fit_s, "train": train, "test": test,
            "aliases": aliases, "seed": seed}  # fmt: skip


def run_real_pair(
    name: str, root: Path, *, seed: int = 0, methods: tuple[str, ...] = REAL_METHODS,
    n_jobs: int = 2, trained: dict[str, Any] | None = None, corruption_seed: int | None = None,
    whole_runs: bool = False, temporal_rule: dict[str, Any] | None = None,
) -> list[dict[str, Any]]:  # fmt: skip
    """Train, corrupt, clean and score one pair; one row per method (see the module docstring).

    ``seed`` seeds the training and, unless ``corruption_seed`` is given, the corruptions;
    ``trained`` (from :func:`train_pair`) skips the training; ``whole_runs`` is passed to
    :func:`corrupt`; ``temporal_rule``: :class:`rigidmap.temporal.TemporalRule` fields that
    differ from the defaults.
    """
    from mocap_clean import clean

    if trained is None:
        trained = train_pair(name, root, seed=seed, n_jobs=n_jobs)
    cseed = seed if corruption_seed is None else corruption_seed
    sets, fit_s, test, aliases = (trained[k] for k in ("sets", "fit_s", "test", "aliases"))
    some = next(iter(sets.values()))
    names = some.check(test, aliases=aliases)
    cols = some.joint_indices(test, names, aliases=aliases)
    fr, jo, cq = corrupt(test, cols, cseed, whole_runs=whole_runs)
    bad = test.replace_rotations(fr, jo, cq)
    truth = np.zeros((test.n_frames, test.n_joints), dtype=bool)
    truth[fr, jo] = True
    present = test.valid[:, cols]
    hit = truth[:, cols]
    rows = []
    for method in methods:
        mode = method.split("+")[0]
        t0 = time.perf_counter()
        result = clean(
            bad, sets[mode], aliases=aliases, temporal=method.endswith("+t"),
            coverage=mode != "baseline", rule=TemporalRule(**(temporal_rule or {})),
        )  # fmt: skip
        cleaned, table = result.motion, result.frames
        seconds = time.perf_counter() - t0
        shape = (test.n_frames, len(names))
        valid = table["valid"].to_numpy().reshape(shape)
        novel = table["novel"].to_numpy().reshape(shape)
        corrected = table["corrected"].to_numpy().reshape(shape)
        flagged = ~valid & ~novel & present
        clean_cells = present & ~hit & ~real_glitch_rows(name, "test", table).reshape(shape)
        jj = np.array([cols.index(c) for c in jo])
        was = quat.angle(cq, test.quaternions[fr, jo])
        now = quat.angle(cleaned.quaternions[fr, jo], test.quaternions[fr, jo])
        done = corrected[fr, jj]
        rows.append(
            {
                "pair": name,
                "method": method,
                "seed": cseed,
                "train_seed": trained["seed"],
                "recall": float(flagged[fr, jj].mean()),
                "clean_flag": 100.0 * float(flagged[clean_cells].mean()),
                "novel": 100.0 * float(novel[clean_cells].mean()),
                "closer": 100.0 * float(np.mean(now[done] < was[done]))
                if done.any()
                else float("nan"),
                "err_deg": float(np.degrees(np.mean(now[done]))) if done.any() else float("nan"),
                "corrupted": int(fr.size),
                "cells": int(present.sum()),
                "seconds": seconds,
                "fit_s": fit_s[mode],
            }
        )
    return rows


def clean_takes(
    trained: dict[str, Any], methods: tuple[str, ...] = ("local+t",), root: Path | None = None,
    temporal_rule: dict[str, Any] | None = None,
) -> list[dict]:  # fmt: skip
    """Clean the pair's takes **without** corruptions: the test take and every training take
    (and, given ``root``, the pair's :data:`EXTRA_CLEAN_TAKES`).

    Every cell of these is clean, so every cell flagged invalid (``valid`` and ``novel`` both
    False) is a false flag. One row per take × method: ``flagged`` / ``novel`` / ``corrected``
    (% of the present cells) and ``cells``.
    """
    from mocap_clean import clean

    name, sets, aliases = trained["name"], trained["sets"], trained["aliases"]
    takes = [("test", trained["test"], aliases)]
    takes += [(f"train:{Path(str(m.name)).name}", m, None) for m in trained["train"]]
    if next(p for p in REAL_PAIRS if p[0] == name)[2] is None:  # two halves of one take
        takes = [
            ("test (2nd half)", trained["test"], None),
            ("train (1st half)", trained["train"][0], None),
        ]
    if root is not None:
        from mocap_clean import read_motion

        for f in EXTRA_CLEAN_TAKES.get(name, ()):
            takes.append((f"other:{Path(f).name}", read_motion(root / f), None))
    rows = []
    for label, motion, al in takes:
        for method in methods:
            mode = method.split("+")[0]
            table = clean(motion, sets[mode], aliases=al, temporal=method.endswith("+t"),
                          coverage=False, rule=TemporalRule(**(temporal_rule or {}))).frames  # fmt: skip
            present = ~table["gap"].to_numpy() & ~real_glitch_rows(
                name, label.split(" ")[0].split(":")[0], table
            )
            flagged = ~table["valid"].to_numpy() & ~table["novel"].to_numpy() & present
            rows.append(
                {
                    "pair": name,
                    "take": label,
                    "method": method,
                    "flagged": 100.0 * float(flagged.sum() / max(present.sum(), 1)),
                    "novel": 100.0
                    * float((table["novel"].to_numpy() & present).sum() / max(present.sum(), 1)),
                    "corrected": 100.0
                    * float(
                        (table["corrected"].to_numpy() & present).sum() / max(present.sum(), 1)
                    ),
                    "cells": int(present.sum()),
                }
            )
    return rows


#: The table of :func:`run_real_pair` rows: its header, and the line of one row.
REAL_HEADER, format_real = _table(
    ("pair", "pair", "12s"), ("method", "method", "10s"), ("seed", "seed", "4d"),
    ("recall", "recall", "7.3f"), ("clean_flag%", "clean_flag", "11.2f"),
    ("novel%", "novel", "7.2f"), ("closer%", "closer", "8.1f"), ("err°", "err_deg", "6.1f"),
    ("clean_s", "seconds", "8.2f"), ("fit_s", "fit_s", "6.1f"),
)  # fmt: skip


SUMMARY_HEADER = (
    f"{'pair':12s} {'method':10s} {'seeds':>5s} {'recall med':>10s} {'min':>6s} "
    f"{'clean_flag% med':>15s} {'max':>6s} {'closer% med':>11s} {'min':>6s} {'clean_s med':>11s} "
    f"{'missed':>6s} {'flagged':>7s}"
)


def summarize_real(rows: list[dict[str, Any]]) -> list[str]:
    """Median and worst case over the seeds, per pair × method (lines of text).

    ``missed`` / ``flagged`` are totals over the seeds: corrupted cells not flagged, and clean
    cells flagged. On the small C3D pairs (30–60 corrupted cells per seed) one missed cell moves
    the recall by 0.02–0.03, so these counts say more than the median.
    """
    out = []
    keys = list(dict.fromkeys((r["pair"], r["method"]) for r in rows))
    for pair, method in keys:
        sel = [r for r in rows if r["pair"] == pair and r["method"] == method]

        def col(key: str, sel: list[dict[str, Any]] = sel) -> np.ndarray:
            return np.array([r[key] for r in sel], dtype=float)

        out.append(
            f"{pair:12s} {method:10s} {len(sel):5d} {np.median(col('recall')):10.3f} "
            f"{col('recall').min():6.3f} {np.median(col('clean_flag')):15.2f} "
            f"{col('clean_flag').max():6.2f} {np.nanmedian(col('closer')):11.1f} "
            f"{np.nanmin(col('closer')):6.1f} {np.median(col('seconds')):11.2f} "
            f"{round(float(np.sum((1.0 - col('recall')) * col('corrupted')))):6d} "
            f"{round(float(np.sum(col('clean_flag') / 100.0 * (col('cells') - col('corrupted'))))):7d}"
        )
    return out


#: The table of :func:`clean_takes` rows: its header, and the line of one row.
CLEAN_HEADER, format_clean = _table(
    ("pair", "pair", "12s"), ("take", "take", "28.28s"), ("method", "method", "10s"),
    ("flagged%", "flagged", "9.3f"), ("novel%", "novel", "7.2f"),
    ("corrected%", "corrected", "10.3f"), ("cells", "cells", "7d"),
)  # fmt: skip


def _main_real(args: argparse.Namespace) -> None:
    """``--real``: train, corrupt and clean every pair; print the tables (and write the JSON)."""
    n_seeds = args.real_seeds
    print(
        f"# real captures: ~2 % of cells corrupted, maps {REAL_MAP}, trained with seed 0, "
        f"corruption seeds 0..{n_seeds - 1}" + (", whole runs" if args.whole_runs else "")
    )
    print(REAL_HEADER)
    real_rows, clean_rows = [], []
    for pair in args.pairs.split(","):
        trained = train_pair(pair, args.data, seed=0)
        for cseed in range(n_seeds):
            for row in run_real_pair(
                pair, args.data, trained=trained, corruption_seed=cseed,
                whole_runs=args.whole_runs, temporal_rule=args.temporal,
            ):  # fmt: skip
                print(format_real(row), flush=True)
                real_rows.append(row)
        clean_rows += clean_takes(
            trained, methods=CLEAN_METHODS, root=args.data, temporal_rule=args.temporal
        )
    if n_seeds > 1:
        print(f"# median and worst case over corruption seeds 0..{n_seeds - 1}")
        print(SUMMARY_HEADER)
        print("\n".join(summarize_real(real_rows)))
    print("# the same models on the takes without corruptions (every flagged cell is a false flag)")
    print(CLEAN_HEADER)
    print("\n".join(format_clean(r) for r in clean_rows))
    if args.json:
        args.json.with_suffix(".real.json").write_text(
            json.dumps({"corrupted": real_rows, "clean_takes": clean_rows}, indent=1)
        )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m lab.evaluation",
        description=__doc__,
        formatter_class=argparse.RawTextHelpFormatter,
    )
    ap.add_argument("--synthetic", action="store_true", help="the synthetic accuracy table")
    ap.add_argument("--quick", action="store_true", help="one seed, sizes 2000 and 6000")
    ap.add_argument("--speed", action="store_true", help="is_valid / correct throughput")
    ap.add_argument("--sweep", action="store_true", help="k × quantile sweep of the local method")
    ap.add_argument("--sizes", default="2000,6000,20000,60000")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--methods", default="local,paper,baseline")
    ap.add_argument(
        "--regions",
        default=DEFAULT_REGIONS,
        help="--synthetic: regions (keys of regions(), each optionally @centre or @walk), or all",
    )
    ap.add_argument("--json", type=Path, help="also write the rows as JSON here")
    ap.add_argument(
        "--by-distance", action="store_true",
        help="--synthetic: also print err_inv by the input's distance to the region (0-5-15-40-80-180°)",
    )  # fmt: skip
    ap.add_argument(
        "--local", "--default", dest="local", type=json.loads, default={}, metavar="JSON",
        help='--synthetic/--sweep: LocalBoundary arguments of the local method, e.g. \'{"surface": false}\'',
    )  # fmt: skip
    ap.add_argument("--real", action="store_true", help="real captures: paper/local/baseline")
    ap.add_argument(
        "--data", type=Path, default=Path(__file__).resolve().parents[2] / "shared" / "data"
    )
    ap.add_argument("--pairs", default=",".join(p[0] for p in REAL_PAIRS))
    ap.add_argument(
        "--real-seeds", type=int, default=1, metavar="N",
        help="--real: corruption seeds 0..N-1 (models trained once, seed 0); median and min printed",
    )  # fmt: skip
    ap.add_argument(
        "--temporal", type=json.loads, default={}, metavar="JSON",
        help='--real: TemporalRule fields of the cleanup that differ from the defaults, e.g. \'{"strong_factor": 6}\'',
    )  # fmt: skip
    ap.add_argument(
        "--whole-runs", action="store_true",
        help="--real: runs keep their drawn 5-40 frames (see corrupt); a stress test, not the 2 %% protocol",
    )  # fmt: skip
    args = ap.parse_args(argv)
    if not (args.synthetic or args.speed or args.sweep or args.real):
        ap.error("choose at least one of --synthetic, --speed, --sweep, --real")
    sizes = [int(s) for s in args.sizes.split(",")]
    seeds = args.seeds
    if args.quick:
        sizes, seeds = [s for s in sizes if s <= 6000] or [2000], 1
    if args.synthetic:
        print(f"# synthetic: {N_TEST} mixed test inputs (half valid), median of {seeds} seed(s)")
        print(HEADER)
        rows = run_synthetic(
            sizes,
            seeds,
            args.methods.split(","),
            region_names(args.regions),
            by_distance=args.by_distance,
            **args.local,
        )
        if args.json:
            args.json.write_text(json.dumps(rows, indent=1))
    if args.real:
        _main_real(args)
    if args.sweep:
        run_sweep(6000, seeds, **args.local)
    if args.speed:
        run_speed(6000, 3 if not args.quick else 1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
