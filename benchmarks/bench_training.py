"""Training a model set: wall and CPU seconds, by worker pool, and one tree against another.

Trains ``ModelSet.train`` on ``../shared/data/bvh/cmu_01_01.bvh`` (2,752 frames, 31 joints; with
``--frames N`` resampled by slerp to N frames over the same duration, as ``bench_user.py`` makes
its training take) for the first ``--joints`` non-root joints (0: all), with each ``pool`` choice,
``--runs`` times, and prints the median wall and CPU seconds (CPU: every thread of the process)
and the ratio to serial. The models are identical for every pool (tested in
tests/mocap_clean/test_models.py); only the time differs. ``pool="auto"`` picks threads when
numba's threading layer allows concurrent kernels.

With ``--trees A,B`` every run is a fresh process with ``PYTHONPATH`` at that checkout, the trees'
runs interleaved (a busy machine slows both alike), after one untimed run per tree that loads (or
compiles) its kernels. Run from the project root::

    python benchmarks/bench_training.py                 # 8 joints, 3 runs, the paper's method
    python benchmarks/bench_training.py --joints 30 --runs 1 --method local
    python benchmarks/bench_training.py --nodes 1000 --epochs 10   # smaller maps
    python benchmarks/bench_training.py --trees /tmp/before,. --frames 5550 --joints 0 \\
        --method local --pools auto --runs 3
    PYTHONPATH=/tmp/before python benchmarks/bench_training.py --stages --frames 5550 \\
        --method local --stage-joints LeftArm,LeftLeg,Spine       # CPU per stage, that tree
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT.parent / "shared" / "data" / "bvh" / "cmu_01_01.bvh"


def _motion(frames: int | None):
    from mocap_clean import read_motion

    motion = read_motion(SOURCE)
    if frames is None:
        return motion
    from lab.glitches import resample

    duration = (motion.n_frames - 1) * motion.frame_time
    return resample(motion, (frames - 1) / duration)


def _train_once(motion, joints, method, pool, map_params) -> tuple[float, float]:
    from mocap_clean import ModelSet

    t0, c0 = time.perf_counter(), time.process_time()
    ModelSet.train([motion], joints=joints, method=method, pool=pool, n_jobs=2, **map_params)
    return time.perf_counter() - t0, time.process_time() - c0


def _joints(motion, n: int) -> list[str]:
    names = [j for j, p in zip(motion.joint_names, motion.parents, strict=True) if p >= 0]
    return names if n <= 0 else names[:n]


#: (module, attribute, label) of the stages ``--stages`` times; absent ones (older trees) skipped.
STAGES = (
    ("rigidmap.som.kernels", "rigid_epoch", "map epochs, block kernel"),
    ("rigidmap.som.kernels", "rigid_epoch_lists", "map epochs, node lists"),
    ("rigidmap.som.base", "QuaternionMap._usage", "usage winners"),
    ("rigidmap.boundary.estimator", "interior_radii", "interior radii"),
    ("rigidmap.boundary.estimator", "calibrate", "leave-out calibration"),
    ("rigidmap.som.rigid", "RigidMap.fit", "whole fit"),
)


def _stages(args: argparse.Namespace, map_params: dict) -> int:
    """CPU seconds per joint of each stage of :data:`STAGES`, one numba thread, serial."""
    import functools
    import importlib

    import numba

    numba.set_num_threads(1)
    spent: dict[str, float] = {}
    for module, attr, label in STAGES:
        owner: object = importlib.import_module(module)
        *path, name = attr.split(".")
        for part in path:
            owner = getattr(owner, part)
        if not hasattr(owner, name):
            continue
        func = getattr(owner, name)

        def timed(*a, _f=func, _label=label, **k):
            c0 = time.process_time()
            try:
                return _f(*a, **k)
            finally:
                spent[_label] = spent.get(_label, 0.0) + time.process_time() - c0

        setattr(owner, name, functools.wraps(func)(timed))
    motion = _motion(args.frames)
    joints = _joints(motion, args.joints)
    if args.stage_joints:
        joints = args.stage_joints.split(",")
    _train_once(motion, joints[:1], args.method, "serial", map_params)  # kernels loaded
    spent.clear()
    _train_once(motion, joints, args.method, "serial", map_params)
    print(f"CPU seconds per joint, mean of {', '.join(joints)} (one numba thread):")
    for _, _, label in STAGES:
        if label in spent:
            print(f"  {label:28s} {spent[label] / len(joints):6.2f}")
    return 0


def _child(args: argparse.Namespace, map_params: dict) -> int:
    """One timed training in this process (after an untimed one of one joint), as JSON."""
    motion = _motion(args.frames)
    joints = _joints(motion, args.joints)
    _train_once(motion, joints[:2], args.method, "serial", map_params)  # kernels loaded
    wall, cpu = _train_once(motion, joints, args.method, args.pools, map_params)
    print(json.dumps({"wall": wall, "cpu": cpu}))
    return 0


def _run_tree(tree: Path, argv: list[str]) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=str(tree))
    cmd = [sys.executable, str(Path(__file__).resolve()), *argv, "--child"]
    out = subprocess.run(cmd, env=env, cwd=tree, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _compare_trees(args: argparse.Namespace) -> int:
    trees = [Path(t).resolve() for t in args.trees.split(",")]
    argv = ["--joints", str(args.joints), "--method", args.method, "--pools", args.pools]
    if args.frames is not None:
        argv += ["--frames", str(args.frames)]
    if args.nodes is not None:
        argv += ["--nodes", str(args.nodes)]
    if args.epochs is not None:
        argv += ["--epochs", str(args.epochs)]
    print(
        f"{SOURCE.name} ({args.frames or 'original'} frames), joints {args.joints or 'all'}, "
        f"method={args.method}, pool={args.pools}, {args.runs} runs per tree"
    )
    for tree in trees:
        _run_tree(tree, [*argv, "--joints", "2"])  # compiles or loads the tree's kernels
    samples: dict[Path, list[dict[str, float]]] = {t: [] for t in trees}
    for _ in range(args.runs):
        for tree in trees:
            samples[tree].append(_run_tree(tree, argv))
    medians = {}
    for tree in trees:
        wall = statistics.median(s["wall"] for s in samples[tree])
        cpu = statistics.median(s["cpu"] for s in samples[tree])
        medians[tree] = (wall, cpu)
        runs = [(round(s["wall"], 1), round(s["cpu"], 1)) for s in samples[tree]]
        print(f"  {tree}: median wall {wall:7.2f} s, CPU {cpu:7.2f} s  (wall, CPU) {runs}")
    base = medians[trees[0]]
    for tree in trees[1:]:
        w, c = medians[tree]
        print(f"  {tree.name} / {trees[0].name}: wall {w / base[0]:.2f}, CPU {c / base[1]:.2f}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--joints", type=int, default=8, help="first N moving joints (0: all)")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--method", default="paper")
    parser.add_argument("--pools", default="thread,process,serial")
    parser.add_argument("--nodes", type=int, default=None, help="map nodes (tool default)")
    parser.add_argument("--epochs", type=int, default=None, help="most epochs (tool default)")
    parser.add_argument("--frames", type=int, default=None, help="resample the take to N frames")
    parser.add_argument("--trees", default=None, help="comma-separated checkouts to compare")
    parser.add_argument("--stages", action="store_true", help="CPU per stage (this tree)")
    parser.add_argument("--stage-joints", default=None, help="joints --stages trains")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    size = {"n_nodes": args.nodes, "max_epochs": args.epochs}
    map_params = {k: v for k, v in size.items() if v is not None}
    if not SOURCE.exists():
        print(f"{SOURCE} not found: the benchmark needs ../shared/data", file=sys.stderr)
        return 2
    if args.trees:
        return _compare_trees(args)
    if not os.environ.get("PYTHONPATH"):
        sys.path.insert(0, str(ROOT))  # else the checkout PYTHONPATH names
    if args.child:
        return _child(args, map_params)
    if args.stages:
        return _stages(args, map_params)
    motion = _motion(args.frames)
    joints = _joints(motion, args.joints)
    print(
        f"{SOURCE.name}: {motion.n_frames} frames, {len(joints)} joints, method={args.method}, "
        f"maps {map_params or 'tool default'}"
    )
    medians: dict[str, tuple[float, float]] = {}
    for pool in args.pools.split(","):
        times = [
            _train_once(motion, joints, args.method, pool, map_params) for _ in range(args.runs)
        ]
        wall = statistics.median(t[0] for t in times)
        cpu = statistics.median(t[1] for t in times)
        medians[pool] = (wall, cpu)
        runs = [(round(w, 2), round(c, 2)) for w, c in times]
        print(f"  pool={pool:8s} median wall {wall:7.2f} s, CPU {cpu:7.2f} s  runs {runs}")
    if "serial" in medians:
        for pool, (wall, _) in medians.items():
            print(f"  {pool:8s} / serial = {wall / medians['serial'][0]:.2f} (wall)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
