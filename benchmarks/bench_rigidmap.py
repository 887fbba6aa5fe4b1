"""Benchmark: Rigid Map training and usage throughput, side by side with MiniSom in one process.

Run::

    python benchmarks/bench_rigidmap.py            # full: 10,000 nodes, 6,000 patterns, 20 epochs
    python benchmarks/bench_rigidmap.py --quick    # smaller, for a smoke test

MiniSom is only a benchmark dependency (``pip install minisom``, extra ``bench``). It trains a
25×25 SOM on the same patterns as 4-D vectors for the same number of epochs (``use_epochs=True``,
random order). The targets: the 10,000-node Rigid Map trains in less wall time than
MiniSom's 625-node SOM, and ``is_valid`` answers ≥ 1,000,000 queries/s on one core (queries mostly
inside the learned region, like a real take).

Every figure is the median of ``--repeat`` runs (default 3) after one warm-up run (numba compiles
and caches its kernels on first use). The machine is shared, so quote medians.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable

import numba
import numpy as np

from rigidmap import RigidMap, limits


def _median_time(fn: Callable[[], object], repeat: int) -> tuple[float, object]:
    """Median wall seconds of ``repeat`` calls after one warm-up call (and the last result)."""
    wall, _, out = _median_times(fn, repeat)
    return wall, out


def _median_times(fn: Callable[[], object], repeat: int) -> tuple[float, float, object]:
    """Median wall and CPU seconds (all threads of this process) of ``repeat`` calls."""
    out = fn()  # warm-up (compilation, caches)
    walls, cpus = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    return statistics.median(walls), statistics.median(cpus), out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (smoke test)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--nodes", type=int, default=10_000)
    ap.add_argument("--patterns", type=int, default=6_000)
    ap.add_argument("--epochs", type=int, default=20)
    ap.add_argument("--queries", type=int, default=1_000_000)
    args = ap.parse_args(argv)
    if args.quick:
        args.nodes, args.patterns, args.epochs, args.queries = 2000, 1000, 5, 100_000

    cone = limits.SwingCone((0.0, 0.0, 1.0), 90.0)
    data = limits.sample_virtual_limb(args.patterns, cone, "valid", seed=1).quaternions
    epochs_x_patterns = args.epochs * args.patterns
    print(
        f"{args.patterns} patterns (90° cone, free twist), {args.epochs} epochs; "
        f"numba threads: {numba.get_num_threads()}; load average at start: "
        f"{', '.join(f'{v:.1f}' for v in os.getloadavg())} on {os.cpu_count()} CPUs"
    )

    rows = []
    try:
        from minisom import MiniSom

        def run_minisom() -> object:
            som = MiniSom(25, 25, 4, sigma=3.0, learning_rate=0.5, random_seed=0)
            som.train(data, args.epochs, random_order=True, use_epochs=True)
            return som

        t_ms, c_ms, _ = _median_times(run_minisom, args.repeat)
        rows.append(("MiniSom 25×25 (625 nodes)", t_ms, c_ms, epochs_x_patterns / t_ms, 1.0, 1.0))
    except ImportError:
        t_ms = c_ms = float("nan")
        print("minisom not installed: `pip install minisom` for the side-by-side figure")

    def run_rigid() -> RigidMap:
        return RigidMap(n_nodes=args.nodes, max_epochs=args.epochs, seed=0).fit(data)

    t_rm, c_rm, rm = _median_times(run_rigid, args.repeat)
    assert isinstance(rm, RigidMap)
    rows.append(
        (
            f"RigidMap superfib {rm.n_nodes_} nodes ({rm.n_epochs_} epochs)",
            t_rm,
            c_rm,
            rm.n_epochs_ * args.patterns / t_rm,
            t_rm / t_ms,
            c_rm / c_ms,
        )
    )

    print(f"\nmedian of {args.repeat} runs after a warm-up")
    print(
        f"{'method':<44} {'wall s':>8} {'CPU s':>8} {'pattern-updates/s':>18} "
        f"{'wall ratio':>11} {'CPU ratio':>10}"
    )
    for name, wall, cpu, rate, ratio, cratio in rows:
        print(f"{name:<44} {wall:8.2f} {cpu:8.2f} {rate:18,.0f} {ratio:11.2f} {cratio:10.2f}")
    tm = rm.timing_
    print(
        f"\nRigidMap breakdown (last run): setup {tm['setup']:.2f} s, kernel {tm['kernel']:.2f} s, "
        f"bookkeeping {tm['bookkeeping']:.2f} s; node updates {rm.n_updates_:,} "
        f"({rm.n_updates_ / tm['kernel'] / 1e6:.0f} M/s in the kernel, "
        f"{rm.n_updates_ / (rm.n_epochs_ * args.patterns * rm.n_nodes_):.0%} of all node×pattern "
        f"pairs after truncation)"
    )

    # Usage throughput on queries like a real take: mostly (90 %) inside the cone.
    queries = limits.sample_virtual_limb(
        args.queries, cone, "mixed", fraction_valid=0.9, seed=3
    ).quaternions
    small = RigidMap(seed=0).fit(
        limits.sample_virtual_limb(2000, cone, "valid", seed=1).quaternions
    )
    print(f"\n{'usage (one core, workers=1)':<44} {'inputs/s':>12}")
    nq = max(args.queries // 10, 1)
    for label, m in (
        (f"RigidMap() defaults, {small.n_nodes_} nodes", small),
        (f"{rm.n_nodes_} nodes", rm),
    ):
        t_valid, _ = _median_time(lambda m=m: m.is_valid(queries), args.repeat)
        print(f"{'is_valid, ' + label:<44} {args.queries / t_valid:12,.0f}")
        t_corr, _ = _median_time(lambda m=m: m.correct(queries[:nq]), args.repeat)
        print(f"{'correct (20 halvings), ' + label:<44} {nq / t_corr:12,.0f}")
    try:
        from scipy.spatial import cKDTree

        tree = cKDTree(np.concatenate([small.weights_, -small.weights_]))
        t_kd, _ = _median_time(lambda: tree.query(queries, k=1, workers=1), args.repeat)
        print(f"{'reference: bare cKDTree query (4-D, 2N pts)':<44} {args.queries / t_kd:12,.0f}")
    except ImportError:  # pragma: no cover - scipy is a dependency
        pass


if __name__ == "__main__":
    main()
