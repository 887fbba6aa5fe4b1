"""End-to-end speed of the cleanup on a long real take.

Builds a ~100,000-frame, 31-joint BVH by repeating the MOTION block of
``../shared/data/bvh/cmu_01_01.bvh`` (in a temporary folder, nothing is written to the project),
trains a model on cmu_01_01 itself, then times, as medians over ``--runs`` runs:

- ``read + write``: read the long file and write it back (the floor any cleaner pays);
- ``detection``: the validity test of every (frame, joint) cell (``distance``/``is_valid`` over all
  modelled joints, hemisphere alignment included), in joint-frames per second;
- ``clean``: :func:`mocap_clean.clean` alone (test + correction + table);
- ``read + clean + write``: the whole job for one file, as ``mocap-clean clean`` does it per task.

Targets: detection ≥ 1,000,000 joint-frames/s; the whole clean within 3× of read + write.

Run from the project root::

    python benchmarks/bench_pipeline.py            # default: 36 repeats (99,072 frames), 3 runs
    python benchmarks/bench_pipeline.py --repeats 4 --runs 1 --json out/bench_pipeline.json
    python benchmarks/bench_pipeline.py --model out/bench_model   # train once, reuse after
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT.parent / "shared" / "data" / "bvh" / "cmu_01_01.bvh"

sys.path.insert(0, str(ROOT))


def long_bvh(source: Path, repeats: int, target: Path) -> int:
    """Write ``source`` with its MOTION frames repeated ``repeats`` times; returns the frame count."""
    text = source.read_text()
    head, motion = text.split("MOTION", 1)
    lines = motion.strip("\n").splitlines()
    # lines[0] "Frames: N", lines[1] "Frame Time: t", then one line per frame
    frame_lines = [ln for ln in lines[2:] if ln.strip()]
    n = len(frame_lines) * repeats
    body = "\n".join(frame_lines) + "\n"
    with open(target, "w") as fh:
        fh.write(head)
        fh.write(f"MOTION\nFrames: {n}\n{lines[1].strip()}\n")
        for _ in range(repeats):
            fh.write(body)
    return n


def median_time(func: Callable[[], Any], runs: int) -> tuple[float, Any]:
    times = []
    result = None
    for _ in range(runs):
        t0 = time.perf_counter()
        result = func()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--repeats", type=int, default=36, help="MOTION block repeats (36: 99,072 frames)"
    )
    parser.add_argument("--runs", type=int, default=3, help="runs per measurement (median)")
    parser.add_argument(
        "--nodes", type=int, default=None, help="map nodes per joint (tool default)"
    )
    parser.add_argument(
        "--epochs", type=int, default=None, help="most training epochs (tool default)"
    )
    parser.add_argument(
        "--model",
        type=Path,
        default=None,
        help="model folder: loaded when it exists, else trained on cmu_01_01 and saved there",
    )
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = parser.parse_args(argv)
    if not SOURCE.is_file():
        print(f"needs {SOURCE} (../shared/data beside the project)", file=sys.stderr)
        return 2

    import numpy as np

    from mocap_clean import ModelSet, clean, read_motion, write_motion

    params: dict[str, Any] = {}
    if args.nodes is not None:
        params["n_nodes"] = args.nodes
    if args.epochs is not None:
        params["max_epochs"] = args.epochs

    results: dict[str, Any] = {"source": str(SOURCE), "repeats": args.repeats, "runs": args.runs}
    with tempfile.TemporaryDirectory(prefix="bench_pipeline.") as tmp:
        tmp_path = Path(tmp)
        big = tmp_path / "cmu_01_01_long.bvh"
        n_frames = long_bvh(SOURCE, args.repeats, big)

        t0 = time.perf_counter()
        if args.model is not None and args.model.exists():
            models = ModelSet.load(args.model)
            results["train_seconds"] = float("nan")
        else:
            models = ModelSet.train([read_motion(SOURCE)], seed=0, **params)
            results["train_seconds"] = time.perf_counter() - t0
            if args.model is not None:
                models.save(args.model)
        results["model"] = None if args.model is None else str(args.model)
        results["map_params"] = models.manifest.get("training", {}).get("map_params", params)

        out = tmp_path / "out.bvh"

        def read_write() -> None:
            m = read_motion(big)
            write_motion(m, out, overwrite=True)

        t_rw, _ = median_time(read_write, args.runs)

        motion = read_motion(big)
        n_joints = motion.n_joints
        names = models.joint_names
        cells_modelled = n_frames * len(names)

        def detect() -> int:
            invalid = 0
            for name in names:
                jm = models[name]
                j = motion.joint_index(name)
                q = motion.quaternions[:, j]
                ok = motion.valid[:, j]
                invalid += int((~jm.map.is_valid(jm.align(q[ok]))).sum())
            return invalid

        t_detect, invalid = median_time(detect, args.runs)
        t_clean, result = median_time(lambda: clean(motion, models), args.runs)
        table = result.frames

        def whole() -> None:
            m = read_motion(big)
            write_motion(clean(m, models).motion, out, overwrite=True)

        t_whole, _ = median_time(whole, args.runs)

    results.update(
        {
            "frames": n_frames,
            "joints": n_joints,
            "modelled_joints": len(names),
            "read_write_seconds": t_rw,
            "detection_seconds": t_detect,
            "detection_joint_frames_per_second": cells_modelled / t_detect,
            "clean_seconds": t_clean,
            "read_clean_write_seconds": t_whole,
            "whole_over_read_write": t_whole / t_rw,
            "whole_joint_frames_per_second": n_frames * n_joints / t_whole,
            "invalid_cells": invalid,
            "corrected_cells": int(np.asarray(table["corrected"]).sum()),
            "unresolved_cells": int(np.asarray(table["unresolved"]).sum()),
            "cpu_count": os.cpu_count(),
        }
    )
    rows = [
        ("frames × joints (modelled)", f"{n_frames} × {n_joints} ({len(names)})"),
        ("train on cmu_01_01 (s)", f"{results['train_seconds']:.2f}"),
        ("read + write (s)", f"{t_rw:.3f}"),
        ("detection (s)", f"{t_detect:.3f}"),
        ("detection joint-frames/s", f"{results['detection_joint_frames_per_second']:,.0f}"),
        ("clean() alone (s)", f"{t_clean:.3f}"),
        ("read + clean + write (s)", f"{t_whole:.3f}"),
        ("whole / read+write", f"{results['whole_over_read_write']:.2f}×"),
        (
            "invalid / corrected / unresolved",
            f"{invalid} / {results['corrected_cells']} / {results['unresolved_cells']}",
        ),
    ]
    width = max(len(k) for k, _ in rows)
    print(f"bench_pipeline: medians of {args.runs} runs")
    for key, value in rows:
        print(f"  {key:<{width}}  {value}")
    ok_detect = results["detection_joint_frames_per_second"] >= 1_000_000
    ok_whole = results["whole_over_read_write"] <= 3.0
    print(f"  target detection ≥ 1,000,000 joint-frames/s: {'met' if ok_detect else 'NOT met'}")
    print(f"  target whole clean ≤ 3× read+write: {'met' if ok_whole else 'NOT met'}")
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
