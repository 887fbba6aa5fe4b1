"""The local method's cleaned outputs do not depend on its map: two maps, the same cleans.

Trains the local method on ``../shared/data/bvh/cmu_01_01.bvh`` resampled to ``--frames`` frames
(as ``bench_training.py``/``bench_user.py`` make their training take) twice — with the map of
``--map-a`` (default: the paper's map, 2,000 nodes, 30 epochs, every pattern) and ``--map-b``
(default: the tool's default for the local method) — then cleans cmu_01_01 and cmu_12_01_walk as
they are, with every glitch kind of :data:`lab.glitches.KINDS` and with
:func:`lab.evaluation.corrupt`, each with the default options, ``novel="correct"`` and
``temporal=False``, and compares the cleaned rotations and every column of the frames table bit
for bit. Prints each comparison, the training CPU seconds and the node coverage of both maps on
the two takes. Run from the project root::

    python benchmarks/local_map_check.py
    python benchmarks/local_map_check.py --map-b '{"n_nodes": 500, "max_epochs": 5}'
    python benchmarks/local_map_check.py --coverage-only \
        --map-a '{"max_epochs": 30}' --map-b '{"max_epochs": 10}'   # coverage alone
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data" / "bvh"
PAPER_MAP = {"n_nodes": 2000, "max_epochs": 30, "map_patterns": None}
ALIASES = {"LeftHandIndex1": "LFingers", "RightHandIndex1": "RFingers"}


def main(argv: list[str] | None = None) -> int:
    sys.path.insert(0, str(ROOT))
    from benchmarks.bench_training import _motion
    from lab import evaluation, glitches
    from mocap_clean import ModelSet, clean, read_motion
    from mocap_clean.cleanup import node_coverage

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=5550)
    parser.add_argument("--map-a", default=json.dumps(PAPER_MAP))
    parser.add_argument("--map-b", default="{}")
    parser.add_argument("--coverage-only", action="store_true", help="no cleans, coverage only")
    args = parser.parse_args(argv)
    train = _motion(args.frames)
    sets = []
    for label, params in (("a", json.loads(args.map_a)), ("b", json.loads(args.map_b))):
        c0 = time.process_time()
        sets.append(ModelSet.train([train], seed=0, n_jobs=2, **params))
        print(f"map {label} {params}: trained in {time.process_time() - c0:.1f} CPU s")
    a, b = sets
    takes = []
    for name, aliases in (("cmu_01_01", None), ("cmu_12_01_walk", ALIASES)):
        m = read_motion(SHARED / f"{name}.bvh")
        takes.append((f"{name} as is", m, aliases))
        for kind in glitches.KINDS:
            takes.append((f"{name} {kind}", glitches.corrupt(m, kind, seed=1).motion, aliases))
        cols = a.joint_indices(m, a.check(m, aliases=aliases), aliases=aliases)
        f, j, q = evaluation.corrupt(m, cols, seed=2)
        takes.append((f"{name} evaluation.corrupt", m.replace_rotations(f, j, q), aliases))
    same = 0
    cases = 0
    for label, m, aliases in [] if args.coverage_only else takes:
        for options in ({}, {"novel": "correct"}, {"temporal": False}):
            ra, rb = (
                clean(m, a, aliases=aliases, **options),
                clean(m, b, aliases=aliases, **options),
            )
            quats = np.array_equal(ra.motion.quaternions, rb.motion.quaternions, equal_nan=True)
            moved = [c for c in ra.frames.columns if not ra.frames[c].equals(rb.frames[c])]
            fr = ra.frames
            print(
                f"{label:32s} {json.dumps(options):22s} rotations "
                f"{'same' if quats else 'DIFFER'}, columns differing {moved or 'none'} "
                f"(invalid {int((~fr['valid'] & ~fr['gap']).sum())}, "
                f"corrected {int(fr['corrected'].sum())})"
            )
            cases += 1
            same += quats and not moved
    if cases:
        print(f"{same} of {cases} cleans bitwise the same")
    for name, aliases in (("cmu_01_01", None), ("cmu_12_01_walk", ALIASES)):
        m = read_motion(SHARED / f"{name}.bvh")
        ca, cb = node_coverage(m, a, aliases=aliases), node_coverage(m, b, aliases=aliases)
        moving = [j for j in ca if not a[j].summary["constant"]]
        print(
            f"node coverage of {name}, median of {len(moving)} moving joints: "
            f"map a {statistics.median(ca[j] for j in moving):.3f}, "
            f"map b {statistics.median(cb[j] for j in moving):.3f}"
        )
        print("  " + ", ".join(f"{j} {ca[j]:.2f}/{cb[j]:.2f}" for j in moving))
    return 0 if same == cases else 1


if __name__ == "__main__":
    raise SystemExit(main())
