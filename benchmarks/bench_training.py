"""Wall time of training a model set, by worker pool: threads, spawned processes, serial.

Trains ``ModelSet.train`` on ``../shared/data/bvh/cmu_01_01.bvh`` (2,752 frames, 31 joints) for the
first ``--joints`` non-root joints with each ``pool`` choice, ``--runs`` times, and prints the
median wall seconds and the ratio to serial. The models are identical for every pool (tested in
tests/test_models.py); only the time differs. ``pool="auto"`` picks threads when numba's threading
layer allows concurrent kernels.

Run from the project root::

    python benchmarks/bench_training.py                 # 8 joints, 3 runs, the paper's method
    python benchmarks/bench_training.py --joints 30 --runs 1 --method local
    python benchmarks/bench_training.py --nodes 1000 --epochs 10   # smaller maps
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT.parent / "shared" / "data" / "bvh" / "cmu_01_01.bvh"
sys.path.insert(0, str(ROOT))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--joints", type=int, default=8)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--method", default="paper")
    parser.add_argument("--pools", default="thread,process,serial")
    parser.add_argument("--nodes", type=int, default=None, help="map nodes (tool default)")
    parser.add_argument("--epochs", type=int, default=None, help="most epochs (tool default)")
    args = parser.parse_args(argv)
    size = {"n_nodes": args.nodes, "max_epochs": args.epochs}
    map_params = {k: v for k, v in size.items() if v is not None}
    if not SOURCE.exists():
        print(f"{SOURCE} not found: the benchmark needs ../shared/data", file=sys.stderr)
        return 2

    from mocap_clean import ModelSet, read_motion

    motion = read_motion(SOURCE)
    joints = [n for n, p in zip(motion.joint_names, motion.parents, strict=True) if p >= 0]
    joints = joints[: args.joints]
    print(
        f"{SOURCE.name}: {motion.n_frames} frames, {len(joints)} joints, method={args.method}, "
        f"maps {map_params or 'tool default'}"
    )
    medians: dict[str, float] = {}
    for pool in args.pools.split(","):
        times = []
        for _ in range(args.runs):
            t0 = time.perf_counter()
            ModelSet.train(
                [motion], joints=joints, method=args.method, pool=pool, n_jobs=2, **map_params
            )
            times.append(time.perf_counter() - t0)
        medians[pool] = statistics.median(times)
        print(
            f"  pool={pool:8s} median {medians[pool]:7.2f} s  runs {[round(t, 2) for t in times]}"
        )
    if "serial" in medians:
        for pool, t in medians.items():
            print(f"  {pool:8s} / serial = {t / medians['serial']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
