"""Cleanup throughput of the local method against the paper's method, side by side.

For each real pair of ``lab/evaluation.py`` (``REAL_PAIRS``): train one local-method
model set (the paper's set is the same maps without their local boundary,
``evaluation.paper_models``), build a long test take by repeating the pair's BVH test take's
MOTION block ``--repeats`` times (in a temporary folder; the Theia C3D half is used as it is),
inject the evaluation's
corruptions (``evaluation.corrupt``, ~2 % of cells), then time :func:`mocap_clean.clean` on it
for each mode, alternating the modes within each run, as medians over ``--runs`` runs:

- ``paper+t`` / ``local+t``: with temporal evidence (the default cleanup);
- ``paper`` / ``local``: the map's test and correction alone (every failing cell corrected).

It prints cells per second and the ratio local / paper (time), and splits the local cleanup's
time into its validity test and the rest.

Usage::

    python benchmarks/bench_modes.py                      # all pairs; 20 repeats; 5 runs
    python benchmarks/bench_modes.py --pairs cmu --repeats 40 --runs 7 --json out/modes.json
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
sys.path.insert(0, str(ROOT))


def _load(name: str) -> Any:
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


ev = importlib.import_module("lab.evaluation")
bp = _load("bench_pipeline")

MODES = ("paper+t", "local+t", "paper", "local")


def run_pair(
    name: str, repeats: int, runs: int, modes: tuple[str, ...] = MODES, seed: int = 0
) -> dict[str, Any]:
    from mocap_clean import ModelSet, clean, read_motion

    _, train_files, test_file, aliases = next(p for p in ev.REAL_PAIRS if p[0] == name)
    repeat = test_file is not None and test_file.endswith(".bvh")
    if repeat:
        train = [read_motion(DATA / f) for f in train_files]
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "long.bvh"
            n_frames = bp.long_bvh(DATA / test_file, repeats, path)
            test = read_motion(path)
    else:  # Theia: the second half of the take as it is (a C3D take is not repeated)
        train, test, aliases = ev.load_pair(name, DATA)
        n_frames = test.n_frames
    models = {"local": ModelSet.train(train, method="local", n_jobs=2, seed=seed, **ev.REAL_MAP)}
    models["paper"] = ev.paper_models(models["local"])
    names = models["local"].check(test, aliases=aliases)
    cols = models["local"].joint_indices(test, names, aliases=aliases)
    fr, jo, cq = ev.corrupt(test, cols, seed)
    bad = test.replace_rotations(fr, jo, cq)
    cells = int(test.valid[:, cols].sum())

    def once(mode: str) -> float:
        base = mode.split("+")[0]
        t0 = time.perf_counter()
        clean(bad, models[base], aliases=aliases, temporal=mode.endswith("+t"))
        return time.perf_counter() - t0

    for mode in modes:  # warm-up: compiled kernels, lazily built pools and grids
        once(mode)
    times: dict[str, list[float]] = {m: [] for m in modes}
    for r in range(runs):
        order = modes if r % 2 == 0 else modes[::-1]  # alternate, so drift hits both modes
        for mode in order:
            times[mode].append(once(mode))
    med = {m: statistics.median(v) for m, v in times.items()}
    # The local cleanup's validity test alone (every modelled joint, aligned as clean does it).
    test_s = []
    for _ in range(runs):
        t0 = time.perf_counter()
        for nm, c in zip(names, cols, strict=True):
            x = bad.quaternions[:, c][bad.valid[:, c]]
            models["local"].models[nm].map.boundary_.test(x)
        test_s.append(time.perf_counter() - t0)
    return {
        "pair": name,
        "frames": n_frames,
        "cells": cells,
        "seconds": med,
        "cells_per_s": {m: cells / s for m, s in med.items()},
        "ratio_t": med["local+t"] / med["paper+t"],
        "ratio": med["local"] / med["paper"] if "paper" in med and "local" in med else None,
        "local_test_s": statistics.median(test_s),
        "runs": runs,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", default="cmu,games105,theia")
    ap.add_argument("--repeats", type=int, default=20, help="copies of the test take's frames")
    ap.add_argument("--runs", type=int, default=5, help="runs per mode (median)")
    ap.add_argument("--modes", default=",".join(MODES), help="which of paper+t,local+t,paper,local")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    rows = []
    for pair in args.pairs.split(","):
        modes = tuple(args.modes.split(","))
        if not {"paper+t", "local+t"} <= set(modes):
            ap.error("--modes must include paper+t and local+t")
        row = run_pair(pair, args.repeats, args.runs, modes)
        rows.append(row)
        s = row["seconds"]
        print(
            f"{pair:9s} {row['frames']:>7,} frames {row['cells']:>9,} cells | "
            + " ".join(f"{m} {s[m]:.3f}s" for m in s)
            + f" | local/paper: +t {row['ratio_t']:.2f}x"
            + (f", alone {row['ratio']:.2f}x" if row["ratio"] is not None else "")
            + f" | local test {row['local_test_s']:.3f}s",
            flush=True,
        )
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(rows, indent=1))
    return 0 if np.isfinite([r["ratio_t"] for r in rows]).all() else 1


if __name__ == "__main__":
    raise SystemExit(main())
