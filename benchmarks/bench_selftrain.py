"""Speed of cleaning a folder self-trained against training once and cleaning with the model.

Builds a folder of ``--takes`` takes of ``--frames`` frames each (in a temporary folder) from
``../shared/data/bvh/cmu_01_01.bvh`` (31 joints, 120 Hz): take *i* is the capture played
``0.85 + 0.03·i`` times as fast (:func:`lab.glitches.retime`), tiled or cut to ``--frames``.
Then times, in one process, as medians over ``--runs`` runs:

- ``given``: :func:`mocap_clean.pipeline.train_model` on the folder, then
  :func:`mocap_clean.batch.clean_batch` of the folder with that model (what a user with curated
  takes does, training included);
- ``self``: :func:`mocap_clean.selftrain.self_clean` of the folder (fold models, rounds, the
  model of every take, the cleaning).

Target: ``self / given`` ≤ 3. Both use the same map parameters (``--nodes``, ``--epochs``,
``--patterns``; the defaults of ``mocap-clean train``: ``--nodes 0`` keeps the map's default).

Run from the project root::

    python benchmarks/bench_selftrain.py                      # 10 takes x 3,000 frames, 1 run
    python benchmarks/bench_selftrain.py --takes 4 --frames 1000 --runs 3 --json out/b.json
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT.parent / "shared" / "data" / "bvh" / "cmu_01_01.bvh"

sys.path.insert(0, str(ROOT))


def make_folder(folder: Path, takes: int, frames: int) -> None:
    """Write the benchmark's takes into ``folder``."""
    import numpy as np

    from lab import glitches
    from mocap_clean import read_motion, write_motion

    source = read_motion(SOURCE)
    for i in range(takes):
        m = glitches.retime(source, 0.85 + 0.03 * i)
        idx = np.arange(frames) % m.n_frames  # tiled: one take may be longer than the capture
        write_motion(m.select_frames(idx), folder / f"take_{i:02d}.bvh")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="bench_selftrain", description=__doc__.split("\n")[0])
    ap.add_argument("--takes", type=int, default=10)
    ap.add_argument("--frames", type=int, default=3000)
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--nodes", type=int, default=0, help="map nodes (0: the map's default)")
    ap.add_argument("--epochs", type=int, default=0, help="most epochs (0: the map's default)")
    ap.add_argument("--patterns", type=int, default=20_000, help="most patterns per joint")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    if not SOURCE.is_file():
        print(f"skipped: {SOURCE} not found (../shared/data is absent)")
        return 0

    from mocap_clean.batch import clean_batch
    from mocap_clean.pipeline import train_model
    from mocap_clean.selftrain import self_clean

    params: dict[str, Any] = {}
    if args.nodes:
        params["n_nodes"] = args.nodes
    if args.epochs:
        params["max_epochs"] = args.epochs
    times: dict[str, list[float]] = {"given": [], "self": []}
    info: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="bench_selftrain.") as tmp:
        folder = Path(tmp) / "takes"
        folder.mkdir()
        make_folder(folder, args.takes, args.frames)
        for run in range(args.runs):
            t0 = time.perf_counter()
            train_model([folder], Path(tmp) / f"model_{run}", max_patterns=args.patterns,
                        map_params=params, progress=False)  # fmt: skip
            clean_batch([folder], Path(tmp) / f"model_{run}", Path(tmp) / f"given_{run}",
                        workers=args.workers, progress=False)  # fmt: skip
            times["given"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            done = self_clean(
                [folder], Path(tmp) / f"self_{run}", workers=args.workers, progress=False,
                train_options={"max_patterns": args.patterns, **params},
            )  # fmt: skip
            times["self"].append(time.perf_counter() - t0)
            info = done.trained["model"]
            print(f"run {run + 1}: given {times['given'][-1]:.1f} s, self {times['self'][-1]:.1f} s "
                  f"({info['folds']} folds, rounds: {info['rounds']})", flush=True)  # fmt: skip
    given, own = statistics.median(times["given"]), statistics.median(times["self"])
    print(f"{args.takes} takes x {args.frames} frames, 31 joints, median of {args.runs} run(s):")
    print(f"  train once + clean with the model  {given:8.1f} s")
    print(f"  self-trained clean                 {own:8.1f} s")
    print(f"  ratio self / given                 {own / given:8.2f}  (target <= 3)")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"args": vars(args) | {"json": str(args.json)},
                                         "seconds": times, "ratio": own / given, "self_training": info}, indent=1))  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
