"""What a user waits for: the real CLI commands, cold (fresh processes) and hot (one process).

Inputs, made in a temporary folder from ``../shared/data/bvh/cmu_01_01.bvh`` (31 joints, 120 Hz,
2,752 frames; nothing is written to the project):

- the **take**: cmu_01_01 resampled to 30 Hz (every 4th frame, 688 frames) and played forward,
  backward, forward, ... up to ``--frames`` (default 3,066) frames, so that it has no seam jumps;
- the **training take**: cmu_01_01 resampled (slerp) to ``--train-frames`` (default 5,550) frames of
  the same 23 s, every frame distinct.

Measured, as medians over ``--runs`` runs (wall seconds; peak RSS of the largest process of the
command's tree, from ``os.wait4``):

- cold: ``python -m mocap_clean clean TAKE``, ``inspect TAKE``, ``train TRAIN``, and ``clean`` of
  ten copies of the take with two workers, each in a fresh process (numba's on-disk cache is
  warm after the first run; the first run's time is printed too);
- hot, in this process: ``ModelSet.load``, the first ``clean()`` after the load, the same
  ``clean()`` again, ``ModelSet.train``;
- the default method's ``is_valid`` on take-like queries (the take's rotations of every modelled
  joint, 10 % of them turned 5–40° away about a random axis), one numba thread, CPU seconds,
  against the paper's mode on the same maps and against the same maps searching with scipy's
  cKDTree (the reference of the compiled search, same answers); and its correction of the rows
  that fail, in cells per second;
- ``benchmarks/bench_pipeline.py --runs RUNS`` (99,072 frames × 31 joints) in a fresh process.

``--tree DIR`` runs the code of another checkout (its ``rigidmap``/``mocap_clean``/``lab``), so
that one script measures two trees on the same inputs, e.g. ``--tree /tmp/mc_before``.
``--against DIR`` measures the cold commands of that checkout too, each run of it right after
the same run of ``--tree`` (on a shared machine the load drifts; runs taken in turn see the
same drift), and prints its medians beside.

Run from the project root::

    python benchmarks/bench_user.py                       # 3 runs, everything
    python benchmarks/bench_user.py --runs 5 --skip pipeline,batch --json out/bench_user.json
    python benchmarks/bench_user.py --runs 3 --skip hot,queries,pipeline,batch,clean,inspect \
        --train-joints 0,21 --against /tmp/before     # cold train only: all joints, the first 21

``--train-joints`` times the cold ``train`` of the first N modelled joints of the training take
(``--joints``; 0: all of them, the plain command) for each N given.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT.parent / "shared" / "data" / "bvh" / "cmu_01_01.bvh"
#: ``clean``, ``inspect`` and ``train`` are the cold commands (``train`` also the hot training).
PARTS = ("cold", "batch", "hot", "train", "queries", "pipeline", "clean", "inspect")


def _ping_pong(source: Path, n_frames: int, target: Path) -> int:
    """Write ``source`` with its frames played forward, backward, forward, ... to ``n_frames``."""
    head, motion = source.read_text().split("MOTION", 1)
    lines = motion.strip("\n").splitlines()
    frames = [ln for ln in lines[2:] if ln.strip()]
    order: list[str] = []
    forward = True
    while len(order) < n_frames:
        # the turning frame is not repeated: back and forth without a held frame
        seq = frames if forward else frames[::-1]
        order.extend(seq if not order else seq[1:])
        forward = not forward
    order = order[:n_frames]
    with open(target, "w") as fh:
        fh.write(head)
        fh.write(f"MOTION\nFrames: {len(order)}\n{lines[1].strip()}\n")
        fh.write("\n".join(order) + "\n")
    return len(order)


def make_inputs(folder: Path, take_frames: int, train_frames: int) -> tuple[Path, Path]:
    from lab.glitches import resample
    from mocap_clean import read_motion, write_motion

    src = read_motion(SOURCE)
    at30 = folder / "cmu_01_01_30hz.bvh"
    write_motion(resample(src, 30.0), at30)
    take = folder / "take.bvh"
    _ping_pong(at30, take_frames, take)
    duration = (src.n_frames - 1) * src.frame_time
    train = folder / "train.bvh"
    write_motion(resample(src, (train_frames - 1) / duration), train)
    return take, train


# Linux keeps a process's peak RSS across exec, and a child starts from its parent's: a command
# started from this script (100+ MB of imports) would never show a peak below this script's.
# A small launcher process starts it instead and reports what os.wait4 says of it.
_LAUNCHER = """
import json, os, sys, time
t0 = time.perf_counter()
pid = os.posix_spawnp(sys.argv[2], sys.argv[2:], os.environ)
_, status, ru = os.wait4(pid, 0)
wall = time.perf_counter() - t0
with open(sys.argv[1], "w") as fh:
    json.dump([wall, ru.ru_maxrss / 1024.0, ru.ru_utime + ru.ru_stime,
               os.waitstatus_to_exitcode(status)], fh)
"""


def run_cold(cmd: list[str], env: dict[str, str]) -> tuple[float, float, float]:
    """Wall seconds, peak RSS (MB) and CPU seconds (user + system, its waited-for children
    included) of one command in a fresh process."""
    # Run from the tree named by PYTHONPATH: ``python -m`` puts the working folder first on
    # sys.path, so run from this project's root it would run this tree's code whatever --tree says.
    cwd = env.get("PYTHONPATH") or None
    with tempfile.NamedTemporaryFile(suffix=".json") as out:
        launch = [sys.executable, "-S", "-c", _LAUNCHER, out.name, *cmd]
        proc = subprocess.run(
            launch, env=env, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
        )
        wall, peak, cpu, code = json.loads(Path(out.name).read_text())
    if code not in (0, 1):
        err = proc.stderr.decode(errors="replace")
        raise RuntimeError(f"{' '.join(cmd)} exited {code}:\n{err}")
    return wall, peak, cpu


def median_of(samples: list[tuple[float, float, float]]) -> dict[str, Any]:
    walls = [s[0] for s in samples]
    return {
        "wall_s": statistics.median(walls),
        "first_s": walls[0],
        "peak_mb": statistics.median(s[1] for s in samples),
        "cpu_s": statistics.median(s[2] for s in samples),
        "runs": walls,
    }


def _first_joints(train: Path, n: int) -> list[str]:
    """The first ``n`` joints ``train`` models by default (no roots; all of them for 0)."""
    from mocap_clean import read_motion

    m = read_motion(train)
    names = [j for j, p in zip(m.joint_names, m.parents, strict=True) if p >= 0]
    return names if n <= 0 else names[:n]


def cold_part(
    tmp: Path,
    take: Path,
    train: Path | None,
    model: Path,
    envs: list[dict[str, str]],
    runs: int,
    skip: set[str] = frozenset(),
    train_joints: tuple[int, ...] = (0,),
) -> list[dict[str, Any]]:
    """The cold commands in each environment of ``envs`` (one per tree), run ``r`` of every tree
    taken in turn; one result per environment."""
    py = [sys.executable, "-m", "mocap_clean"]
    commands: dict[str, Any] = {
        "clean": lambda r, t: [
            *py, "clean", str(take), "--model", str(model), "--out", str(tmp / f"clean_{t}_{r}")
        ],
        "inspect": lambda r, t: [*py, "inspect", str(take)],
    }  # fmt: skip
    commands = {k: v for k, v in commands.items() if k not in skip}
    for n in train_joints if train is not None else ():
        joints = [] if n <= 0 else ["--joints", ",".join(_first_joints(train, n))]
        commands["train" if n <= 0 else f"train_{n}"] = lambda r, t, n=n, joints=joints: [
            *py, "train", str(train), "--out", str(tmp / f"model_{n}_{t}_{r}"), *joints
        ]  # fmt: skip
    out: list[dict[str, Any]] = [{} for _ in envs]
    for key, make in commands.items():
        samples: list[list[tuple[float, float, float]]] = [[] for _ in envs]
        for r in range(runs):
            for t, env in enumerate(envs):
                samples[t].append(run_cold(make(r, t), env))
        for t in range(len(envs)):
            out[t][key] = median_of(samples[t])
    return out


def batch_part(tmp: Path, take: Path, model: Path, env: dict[str, str], runs: int):
    folder = tmp / "ten"
    folder.mkdir(exist_ok=True)
    for i in range(10):
        shutil.copyfile(take, folder / f"take_{i:02d}.bvh")
    py = [sys.executable, "-m", "mocap_clean"]
    samples = []
    for r in range(runs):
        dest = tmp / f"batch_{r}"
        cmd = [
            *py,
            "clean",
            str(folder),
            "--model",
            str(model),
            "--out",
            str(dest),
            "--workers",
            "2",
        ]
        samples.append(run_cold(cmd, env))
    return {"clean_10_files_2_workers": median_of(samples)}


def _timed(func):
    t0 = time.perf_counter()
    value = func()
    return time.perf_counter() - t0, value


def _cpu_timed(func):
    """CPU seconds of this process (all its threads) spent in ``func``, and its value."""
    t0 = time.process_time()
    value = func()
    return time.process_time() - t0, value


def hot_part(take: Path, train: Path | None, model: Path, runs: int):
    from mocap_clean import ModelSet, clean, read_motion

    motion = read_motion(take)
    loads, firsts, agains, trains = [], [], [], []
    for _ in range(runs):
        t_load, models = _cpu_timed(lambda: ModelSet.load(model))
        t_first, _ = _cpu_timed(lambda ms=models: clean(motion, ms))
        t_again, _ = _cpu_timed(lambda ms=models: clean(motion, ms))
        loads.append(t_load)
        firsts.append(t_first)
        agains.append(t_again)
    training = None if train is None else read_motion(train)
    for _ in range(runs if training is not None else 0):
        trains.append(_cpu_timed(lambda: ModelSet.train([training], seed=0))[0])
    med = statistics.median
    return {
        "load_s": med(loads),
        "first_clean_s": med(firsts),
        "clean_again_s": med(agains),
        "train_s": med(trains) if trains else float("nan"),
        "frames": motion.n_frames,
        "modelled_joints": len(models),
    }


def take_like_queries(motion, models, seed: int = 0):
    """Per modelled joint: the take's aligned rotations, 10 % turned 5–40° away."""
    import numpy as np

    from rigidmap import quaternion as Q

    rng = np.random.default_rng(seed)
    out = {}
    for name in models.joint_names:
        jm = models[name]
        j = motion.joint_index(name)
        q = motion.quaternions[:, j][motion.valid[:, j]]
        q = np.tile(q, (max(1, 30_000 // len(q)), 1))
        far = rng.random(len(q)) < 0.10
        axis = rng.normal(size=(int(far.sum()), 3))
        axis /= np.linalg.norm(axis, axis=1, keepdims=True)
        half = np.radians(rng.uniform(5.0, 40.0, size=len(axis))) / 2.0
        turn = np.column_stack([np.cos(half), axis * np.sin(half)[:, None]])
        q = q.copy()
        q[far] = Q.multiply(turn, q[far])
        out[name] = np.ascontiguousarray(jm.align(q))
    return out


def _reference_search(local_map):
    """A copy of a fitted default-mode map whose test and correction search with scipy's cKDTree
    (the reference of the compiled search; the answers are the same, bit for bit), or None when
    this tree has no such switch (an older checkout under ``--tree``)."""
    import copy

    from rigidmap.boundary import LocalBoundary, pools

    if "reference" not in pools.Exemplars.__init__.__code__.co_varnames:
        return None
    lb = LocalBoundary.from_arrays(local_map.boundary_.to_arrays())
    lb._exemplars = pools.Exemplars(lb.exemplars_, lb.radius_, lb.tuning, reference=True)
    out = copy.copy(local_map)  # shares the trained arrays, never modified in place
    out.boundary_ = lb
    return out


def queries_part(take: Path, model: Path, runs: int):
    """``is_valid`` and ``correct`` of the default mode, one numba thread, CPU seconds: the maps
    as loaded, the same maps searching with scipy's cKDTree (``reference``), and the paper's mode;
    each timed ``runs`` times interleaved, medians. The lazily built pools and the first call's
    compilation are paid before the timing (a warm-up over every query)."""
    import numba
    import numpy as np

    from mocap_clean import ModelSet, read_motion

    numba.set_num_threads(1)
    models = ModelSet.load(model)
    motion = read_motion(take)
    queries = take_like_queries(motion, models)
    maps = {n: models[n].map for n in queries}
    paper = {n: m.without_boundary() for n, m in maps.items()}
    ref = {n: _reference_search(m) for n, m in maps.items()}
    ref = ref if all(m is not None for m in ref.values()) else {}
    n_total = sum(len(q) for q in queries.values())
    for ms in (maps, paper, ref):  # build what is built lazily, compile what is compiled lazily
        for n, q in queries.items():
            if n in ms:
                ms[n].is_valid(q)

    def test_all(ms):
        return sum(int(ms[n].is_valid(q).sum()) for n, q in queries.items())

    t_default, inside, t_paper, t_ref = [], 0, [], []
    for _ in range(runs):
        t, inside = _cpu_timed(lambda: test_all(maps))
        t_default.append(t)
        t_paper.append(_cpu_timed(lambda: test_all(paper))[0])
        if ref:
            t_ref.append(_cpu_timed(lambda: test_all(ref))[0])
    outside = {n: q[~maps[n].is_valid(q)] for n, q in queries.items()}
    n_out = sum(len(q) for q in outside.values())

    def correct_all(ms):
        return [ms[n].correct(q) for n, q in outside.items() if len(q)]

    correct_all(maps)
    if ref:
        correct_all(ref)
    t_corr, t_corr_ref = [], []
    for _ in range(runs):
        t_corr.append(_cpu_timed(lambda: correct_all(maps))[0])
        if ref:
            t_corr_ref.append(_cpu_timed(lambda: correct_all(ref))[0])
    med = statistics.median
    out = {
        "queries": n_total,
        "inside_share": inside / n_total,
        "default_is_valid_per_s": n_total / med(t_default),  # per CPU second
        "paper_is_valid_per_s": n_total / med(t_paper),
        "correction_cells": n_out,
        "correction_cells_per_s": n_out / med(t_corr),
        "numpy_version": np.__version__,
    }
    if ref:
        out["reference_is_valid_per_s"] = n_total / med(t_ref)
        out["reference_correction_cells_per_s"] = n_out / med(t_corr_ref)
    return out


def pipeline_part(tree: Path, env: dict[str, str], runs: int, tmp: Path):
    dest = tmp / "bench_pipeline.json"
    cmd = [sys.executable, str(tree / "benchmarks" / "bench_pipeline.py"), "--runs", str(runs)]
    subprocess.run([*cmd, "--json", str(dest)], env=env, check=True, stdout=subprocess.DEVNULL)
    res = json.loads(dest.read_text())
    keep = ("frames", "joints", "detection_joint_frames_per_second", "whole_over_read_write")
    return {k: res[k] for k in keep} | {"read_write_s": res["read_write_seconds"]}


def cold_lines(cold: dict[str, Any]) -> list[str]:
    lines = []
    for key, c in cold.items():
        lines.append(
            f"  cold {key:<8} {c['wall_s']:6.2f} s wall (first {c['first_s']:5.2f} s), "
            f"{c['cpu_s']:6.2f} s CPU, peak {c['peak_mb']:5.0f} MB"
        )
    return lines


def report(res: dict[str, Any]) -> list[str]:
    lines = [f"bench_user ({res['tree']}): medians of {res['runs']} runs, {os.cpu_count()} CPUs"]
    lines += cold_lines(res.get("cold", {}))
    if "against" in res:
        lines.append(f"  against {res['against']['tree']}, runs taken in turn:")
        lines += cold_lines(res["against"]["cold"])
    if "batch" in res:
        c = res["batch"]["clean_10_files_2_workers"]
        lines.append(
            f"  cold clean, 10 files, 2 workers {c['wall_s']:6.2f} s wall, "
            f"{c['cpu_s']:6.2f} s CPU, peak {c['peak_mb']:5.0f} MB"
        )
    if "hot" in res:
        h = res["hot"]
        lines.append(
            f"  hot (CPU s) load {h['load_s']:.3f}, first clean {h['first_clean_s']:.3f}, "
            f"again {h['clean_again_s']:.3f}, train {h['train_s']:.2f}"
        )
    if "queries" in res:
        q = res["queries"]
        lines.append(
            f"  is_valid, one thread: default {q['default_is_valid_per_s'] / 1e6:.2f} M/s, "
            f"paper {q['paper_is_valid_per_s'] / 1e6:.2f} M/s ({q['inside_share']:.1%} inside)"
        )
        lines.append(
            f"  correction (default): {q['correction_cells_per_s']:,.0f} cells/s "
            f"({q['correction_cells']} cells)"
        )
        if "reference_is_valid_per_s" in q:
            lines.append(
                f"  the same with scipy's cKDTree: is_valid "
                f"{q['reference_is_valid_per_s'] / 1e6:.2f} M/s (compiled "
                f"{q['default_is_valid_per_s'] / q['reference_is_valid_per_s']:.2f}×), "
                f"correction {q['reference_correction_cells_per_s']:,.0f} cells/s (compiled "
                f"{q['correction_cells_per_s'] / q['reference_correction_cells_per_s']:.2f}×)"
            )
    if "pipeline" in res:
        p = res["pipeline"]
        lines.append(
            f"  bench_pipeline {p['frames']} × {p['joints']}: detection "
            f"{p['detection_joint_frames_per_second'] / 1e6:.2f} M joint-frames/s, whole "
            f"{p['whole_over_read_write']:.2f}× read + write"
        )
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--frames", type=int, default=3066, help="frames of the take")
    parser.add_argument("--train-frames", type=int, default=5550)
    parser.add_argument("--tree", type=Path, default=ROOT, help="checkout whose code runs")
    parser.add_argument(
        "--against", type=Path, default=None, help="another checkout, cold commands in turn"
    )
    parser.add_argument("--skip", default="", help=f"comma-separated parts to skip: {PARTS}")
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument(
        "--train-joints",
        default="0",
        help="cold train of the first N modelled joints, for each N (comma-separated; 0: all)",
    )
    parser.add_argument(
        "--model",
        type=Path,
        default=None,
        help="a model of the training take to use (else trained)",
    )
    args = parser.parse_args(argv)
    if not SOURCE.is_file():
        print(f"needs {SOURCE} (../shared/data beside the project)", file=sys.stderr)
        return 2
    tree = args.tree.resolve()
    sys.path.insert(0, str(tree))
    env = {**os.environ, "PYTHONPATH": str(tree)}
    skip = {s for s in args.skip.split(",") if s}
    res: dict[str, Any] = {"tree": str(tree), "runs": args.runs}
    with tempfile.TemporaryDirectory(prefix="bench_user.") as tmp_name:
        tmp = Path(tmp_name)
        take, train = make_inputs(tmp, args.frames, args.train_frames)
        model = tmp / "model" if args.model is None else args.model.resolve()
        cold_clean = "cold" not in skip and "clean" not in skip
        needs_model = cold_clean or not {"batch", "hot", "queries"} <= skip
        if args.model is None and needs_model:
            py = [sys.executable, "-m", "mocap_clean"]
            cmd = [*py, "train", str(train), "--out", str(model)]
            subprocess.run(cmd, env=env, cwd=tree, check=True, stdout=subprocess.DEVNULL)
        if "cold" not in skip:
            with_train = None if "train" in skip else train
            envs = [env]
            if args.against is not None:
                envs.append({**os.environ, "PYTHONPATH": str(args.against.resolve())})
            counts = tuple(int(n) for n in args.train_joints.split(","))
            colds = cold_part(tmp, take, with_train, model, envs, args.runs, skip, counts)
            res["cold"] = colds[0]
            if args.against is not None:
                res["against"] = {"tree": str(args.against.resolve()), "cold": colds[1]}
        if "batch" not in skip:
            res["batch"] = batch_part(tmp, take, model, env, args.runs)
        if "hot" not in skip:
            res["hot"] = hot_part(take, None if "train" in skip else train, model, args.runs)
        if "queries" not in skip:
            res["queries"] = queries_part(take, model, args.runs)
        if "pipeline" not in skip:
            res["pipeline"] = pipeline_part(tree, env, args.runs, tmp)
        if model.is_dir():
            res["model_bytes"] = sum(f.stat().st_size for f in model.iterdir())
    print("\n".join(report(res)))
    if "model_bytes" in res:
        print(f"  model folder {res['model_bytes'] / 1e6:.2f} MB")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
