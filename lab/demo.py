"""Demo: the paper's method on a virtual limb with a 90° cone and free twist.

Run from the root of a source checkout::

    python -m lab.demo            # 2,000 training patterns, 10,000 mixed test inputs (50/50)
    python -m lab.demo --quick    # 500 patterns, 2,000 test inputs, 500 nodes (a smoke test)

For each map — Rigid Maps on hemisphere and whole-sphere layouts (the default superfib layout and
the paper's union720) and the 25×25 quaternion SOM — it prints, for the raw response (every input
replaced by ``respond``) and for the threshold + dichotomic correction (``correct``): the MSE
against the ideal correction (4-D chord², sign-aligned), the mean and 95th-percentile angular
error on truly valid and truly invalid inputs, the validity accuracy and the fraction of valid
inputs left unchanged. The ideal is :meth:`rigidmap.limits.SwingCone.project` (with the twist free,
the nearest valid rotation). At the end it checks that the dichotomic correction beats the raw
response and leaves at least 98 % of the valid inputs unchanged, and compares the hemisphere
layout with the whole sphere.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from rigidmap import QuaternionSOM, RigidMap, limits, metrics
from rigidmap.som.base import QuaternionMap


@dataclass
class Row:
    name: str
    nodes: int
    epochs: int
    fit_s: float
    threshold_deg: float
    accuracy: float
    raw: dict[str, float]
    dich: dict[str, float]
    raw_unchanged: float
    dich_unchanged: float


def evaluate(
    name: str, make: Callable[[], QuaternionMap], train: np.ndarray, test: limits.Sample, cone
) -> Row:
    """Fit one map and score its raw response and its dichotomic correction on ``test``."""
    t0 = time.perf_counter()
    m = make().fit(train)
    fit_s = time.perf_counter() - t0
    x, truth = test.quaternions, test.valid
    ideal = cone.project(x)
    raw = m.respond(x)
    res = m.correct(x)
    same = np.all(res.quaternions == x, axis=1)
    return Row(
        name=name,
        nodes=m.n_nodes_,
        epochs=m.n_epochs_,
        fit_s=fit_s,
        threshold_deg=float(np.degrees(m.threshold_)),
        accuracy=metrics.classification_accuracy(res.valid, truth),
        raw=metrics.error_summary(raw, ideal, truth),
        dich=metrics.error_summary(res.quaternions, ideal, truth),
        raw_unchanged=float(np.mean(np.all(raw[truth] == x[truth], axis=1))),
        dich_unchanged=float(np.mean(same[truth])),
    )


def _print(rows: list[Row]) -> None:
    head = (
        f"{'map':<38} {'N':>5} {'ep':>3} {'fit s':>6} {'τ °':>6} {'acc':>6}  {'mode':<5} "
        f"{'MSE':>8} {'valid °':>8} {'p95':>6} {'invalid °':>9} {'p95':>6} {'unchanged':>9}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        for mode, s, unchanged in (
            ("raw", r.raw, r.raw_unchanged),
            ("dich", r.dich, r.dich_unchanged),
        ):
            lead = (
                f"{r.name:<38} {r.nodes:>5} {r.epochs:>3} {r.fit_s:>6.1f} {r.threshold_deg:>6.1f} "
                f"{r.accuracy:>6.1%}"
                if mode == "raw"
                else " " * 71
            )
            print(
                f"{lead}  {mode:<5} {s['mse']:>8.4f} {s['valid_mean_deg']:>8.2f} "
                f"{s['valid_p95_deg']:>6.1f} {s['invalid_mean_deg']:>9.2f} "
                f"{s['invalid_p95_deg']:>6.1f} {unchanged:>9.1%}"
            )


def main(argv: list[str] | None = None) -> list[Row]:
    ap = argparse.ArgumentParser(prog="python -m lab.demo", description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small sizes (a smoke test)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the maps (data seeds are fixed)")
    args = ap.parse_args(argv)
    n_train, n_test, epochs = (500, 2000, 30) if args.quick else (2000, 10_000, 30)
    nodes = 500 if args.quick else 2000
    cone = limits.SwingCone((0.0, 0.0, 1.0), 90.0)  # twist free
    train = limits.sample_virtual_limb(n_train, cone, "valid", seed=1).quaternions
    test = limits.sample_virtual_limb(n_test, cone, "mixed", fraction_valid=0.5, seed=2)
    print(
        f"90° swing cone, free twist: {n_train} training patterns, {n_test} test inputs "
        f"({test.valid.mean():.0%} valid); paper mode (global threshold + dichotomic, 20 halvings)\n"
    )
    s = args.seed
    makers: list[tuple[str, Callable[[], QuaternionMap]]] = [
        (
            f"RigidMap superfib {nodes}, hemisphere",
            lambda: RigidMap(n_nodes=nodes, max_epochs=epochs, seed=s),
        ),
        (
            f"RigidMap superfib {nodes}, whole sphere",
            lambda: RigidMap(n_nodes=nodes, hemisphere=False, max_epochs=epochs, seed=s),
        ),
        (
            "RigidMap union720, whole sphere",
            lambda: RigidMap(layout="union720", hemisphere=False, max_epochs=epochs, seed=s),
        ),
        (
            "RigidMap union720, hemisphere",
            lambda: RigidMap(layout="union720", max_epochs=epochs, seed=s),
        ),
        ("QuaternionSOM 25×25", lambda: QuaternionSOM(max_epochs=epochs, seed=s)),
    ]
    rows = [evaluate(name, make, train, test, cone) for name, make in makers]
    _print(rows)

    print("\nChecks:")
    for r in rows:
        better = r.dich["mse"] < r.raw["mse"]
        kept = r.dich_unchanged >= 0.98
        print(
            f"  {r.name:<38} dichotomic MSE {r.dich['mse']:.4f} vs raw {r.raw['mse']:.4f}: "
            f"{'beats raw' if better else 'does NOT beat raw'}; valid unchanged "
            f"{r.dich_unchanged:.1%} ({'≥' if kept else '<'} 98 %)"
        )
    hemi, whole = rows[0], rows[1]
    print(
        f"  hemisphere vs whole sphere ({hemi.nodes} vs {whole.nodes} nodes, same test set): "
        f"accuracy {hemi.accuracy:.1%} vs {whole.accuracy:.1%}, dichotomic MSE "
        f"{hemi.dich['mse']:.4f} vs {whole.dich['mse']:.4f}, invalid mean error "
        f"{hemi.dich['invalid_mean_deg']:.1f}° vs {whole.dich['invalid_mean_deg']:.1f}°"
    )
    return rows


if __name__ == "__main__":
    main()
