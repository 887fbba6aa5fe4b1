"""Self-trained cleaning graded on real captures: folders with glitches in their own takes.

Every skeleton of ``../shared/data`` with several takes (or one take split in parts, or one take
alone) makes a folder (:data:`FOLDERS`). Per seed, every take of the folder but one (folders of
three or more takes keep their last take as it is) is corrupted with one kind of the glitch
catalogue (:func:`lab.glitches.corrupt`, about 2 % of the cells; the kind rotates over the takes
and the seeds), the folder trains on itself (:func:`mocap_clean.selftrain.self_train`) and each
take is cleaned by the fold models that did not see it. Beside it, ``clean``: the same folds
trained on the untouched takes (the model a user with curated takes would have). Scores per
folder × seed × method: ``recall`` (corrupted cells flagged invalid, not left as novel),
``clean_flag`` (% of the other cells flagged), ``closer`` (% of the corrected corrupted cells
that moved closer to the original), ``changed`` (cells changed in the take left as it is).

    python -m lab.selftrain --seeds 10 --json out/selftrain.json
    python -m lab.selftrain --first-seed 10 --seeds 5 --json out/more.json   # more seeds later
    python -m lab.selftrain --summarise out/selftrain.json out/more.json

``--leave-out`` and ``--block-s`` grade other self-training settings
(:class:`mocap_clean.selftrain.SelfTraining`).
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import itertools
import json
import time
from concurrent.futures import as_completed
from pathlib import Path
from typing import Any

import numpy as np

from lab import glitches
from lab.evaluation import REAL_MAP
from mocap_clean import ModelSet, read_motion
from mocap_clean.cleanup import clean_stretches
from mocap_clean.selftrain import (
    LEAVE_OUT,
    SelfTraining,
    fold_stretches,
    fold_training_takes,
    self_train,
)
from mocap_clean.workers import process_pool
from rigidmap import quaternion as quat

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"


@dc.dataclass(frozen=True)
class Folder:
    """The takes of one skeleton; ``parts`` > 1 splits the one take into that many."""

    files: tuple[str, ...]
    parts: int = 1
    options: tuple[tuple[str, Any], ...] = ()


_XIA = ("angry_13_000", "depressed_13_000", "depressed_18_000", "neutral_01_000", "neutral_16_000",
        "old_13_000", "sexy_01_000", "sexy_01_001", "strutting_01_000")  # fmt: skip
_ROOTS = (("exclude_root", False),)  # Plug-in-Gait angle points are each their own root
FOLDERS = {
    "cmu": Folder((*(f"bvh/xia/{n}.bvh" for n in _XIA), "bvh/cmu_12_01_walk.bvh")),
    "games105": Folder(
        ("bvh/games105_walk_and_turn_left.bvh", "bvh/games105_idle.bvh", "bvh/games105_walk60.bvh")
    ),
    "cmu01_parts": Folder(("bvh/cmu_01_01.bvh",), parts=4),
    "theia_alone": Folder(("c3d/theia_rotation_example.c3d",)),
    "pig_motion3_halves": Folder(("c3d/pig_motion3_ff.c3d",), parts=2, options=_ROOTS),
    "pig_sample09_halves": Folder(("c3d/pig_plugin_sample09.c3d",), parts=2, options=_ROOTS),
    "opensim_halves": Folder(("tables/opensim_subject02_running_ik.mot",), parts=2),
}
KINDS = tuple(glitches.KINDS)
#: Glitches of the captures themselves, per folder: joint → (first, last) frame runs of the take
#: (docs/accuracy.md, "Glitches in the captures themselves"); neither clean cells nor corrupted.
#: Each is a run whose jump back undoes its jump out (the motion under one constant offset):
#: l_larm 215–310 jumps out 53° and back 58° in one frame, the two offsets 6.4° apart (the
#: upper arm's roll turning 38° and 47° in a frame), and every model marks it, one trained on
#: the whole untouched take too.
CAPTURE_GLITCHES = {
    "theia_alone": {"l_larm": ((110, 121), (215, 310)), "l_uarm": ((200, 214),)},
}


def takes(name: str, root: Path = SHARED) -> list[Any]:
    """The folder's takes (a take split in ``parts`` consecutive parts)."""
    spec = FOLDERS[name]
    out = [read_motion(root / f) for f in spec.files]
    if spec.parts > 1:
        m = out[0]
        edges = np.linspace(0, m.n_frames, spec.parts + 1).round().astype(int)
        out = [m.select_frames(slice(a, b)) for a, b in itertools.pairwise(edges)]
    return out


def _corrupt(motion: Any, kind: str, seed: int, roots: bool) -> Any:
    """About 2 % of the cells of ``kind`` (a pop where the kind has no eligible joints: swaps
    without mirror pairs); ``roots``: the roots are modelled, so corrupted too."""
    cols = None
    if roots:  # every moving joint (Plug-in-Gait: every angle point is a root)
        cols = [int(j) for j in np.flatnonzero(glitches._moving(motion))]
    try:
        return glitches.corrupt(motion, kind, seed=seed, columns=cols)
    except ValueError:
        return glitches.corrupt(motion, "pop", seed=seed, columns=cols)


def _grade(clean_takes, bad, results, left_alone, known=None) -> dict[str, Any]:
    """Pooled scores of one folder's cleaning (lists per take; ``bad[i]`` None: left as is;
    ``known``: the capture's own glitches, of the first take, left out of every score)."""
    hit_all, flag_hit, flag_clean, closer, changed = [], [], [], [], 0
    for i, (m, res) in enumerate(zip(clean_takes, results, strict=True)):
        cols = [m.joint_index(j) for j in dict.fromkeys(res.frames["joint"])]
        shape = (m.n_frames, len(cols))
        table = res.frames
        flagged = ~table["valid"].to_numpy().reshape(shape) & ~table["novel"].to_numpy().reshape(
            shape
        )
        corrected = table["corrected"].to_numpy().reshape(shape)
        present = m.valid[:, cols].copy()
        if i == 0 and known:
            for k, name in enumerate(dict.fromkeys(res.frames["joint"])):
                for first, last in known.get(name, ()):
                    present[first : last + 1, k] = False
        hit = bad[i].mask[:, cols] & present if bad[i] is not None else np.zeros_like(present)
        src = bad[i].motion if bad[i] is not None else m
        flag_hit.append(flagged[hit])
        flag_clean.append(flagged[present & ~hit])
        hit_all.append(int(hit.sum()))
        done = corrected & hit
        if done.any():
            was = quat.angle(src.quaternions[:, cols], m.quaternions[:, cols])
            now = quat.angle(res.motion.quaternions[:, cols], m.quaternions[:, cols])
            closer.append(now[done] < was[done])
        if i in left_alone:
            same = res.motion.quaternions[:, cols] == m.quaternions[:, cols]
            changed += int((~same.all(axis=-1) & present).sum())
    fh = np.concatenate(flag_hit)
    cl = np.concatenate(closer) if closer else np.zeros(0, bool)
    return {
        "recall": float(fh.mean()) if fh.size else float("nan"),
        "clean_flag": 100.0 * float(np.concatenate(flag_clean).mean()),
        "closer": 100.0 * float(cl.mean()) if cl.size else float("nan"),
        "cells": int(sum(hit_all)),
        "changed": changed,
    }


def run_folder(
    name: str,
    seeds: int | range,
    settings: SelfTraining = SelfTraining(),
    root: Path = SHARED,
) -> list[dict[str, Any]]:
    """Grade one folder over ``seeds`` corruptions (a count, or the seeds): the self-trained
    cleaning and the same folds trained on the untouched takes. One row per seed × method."""
    spec = FOLDERS[name]
    options = {**REAL_MAP, "n_jobs": 1, "seed": 0, **dict(spec.options)}
    good = takes(name, root)
    stretches = fold_stretches(good, settings)
    n_folds = 1 + max(f for st in stretches for f, _, _ in st)
    none = [np.zeros(m.quaternions.shape[:2], dtype=bool) for m in good]
    t0 = time.perf_counter()
    curated = [
        ModelSet.train(fold_training_takes(good, none, stretches, f), **options)
        for f in range(n_folds)
    ]
    base = {
        "folder": name, "takes": len(good), "folds": n_folds,
        "leave_out": settings.leave_out, "block_s": settings.block_s,
    }  # fmt: skip
    curated_s = time.perf_counter() - t0
    left_alone = {len(good) - 1} if len(good) >= 3 else set()
    roots = not dict(spec.options).get("exclude_root", True)
    rows = []
    for seed in range(seeds) if isinstance(seeds, int) else seeds:
        bad = [
            None if i in left_alone else _corrupt(m, KINDS[(i + seed) % len(KINDS)], seed, roots)
            for i, m in enumerate(good)
        ]
        inputs = [m if b is None else b.motion for m, b in zip(good, bad, strict=True)]
        t0 = time.perf_counter()
        st = self_train(inputs, settings=settings, final=False, **options)
        self_s = time.perf_counter() - t0
        own = [st.clean(i, m) for i, m in enumerate(inputs)]
        given = [
            clean_stretches(m, [(curated[f], a, b) for f, a, b in stretches[i]])
            for i, m in enumerate(inputs)
        ]
        kinds = sorted({b.kind for b in bad if b is not None})
        for method, results, secs in (("self", own, self_s), ("clean", given, curated_s)):
            rows.append({
                **base, "seed": seed, "method": method, "kinds": ",".join(kinds),
                "rounds": st.rounds if method == "self" else 0, "fit_s": round(secs, 2),
                **_grade(good, bad, results, left_alone, CAPTURE_GLITCHES.get(name)),
            })  # fmt: skip
    return rows


def summarise(rows: list[dict[str, Any]]) -> list[str]:
    """Median and worst case per folder × method over the seeds."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["folder"], r["method"]), []).append(r)
    out = [
        f"{'folder':<20}{'method':<7}{'seeds':>6}{'recall med/min':>16}{'flag% med/max':>15}"
        f"{'closer% min':>12}{'changed':>8}{'rounds':>7}"
    ]
    for (folder, method), rs in sorted(groups.items()):
        rec = np.array([r["recall"] for r in rs])
        flag = np.array([r["clean_flag"] for r in rs])
        closer = np.array([r["closer"] for r in rs])
        rounds = sorted({r["rounds"] for r in rs})
        out.append(
            f"{folder:<20}{method:<7}{len(rs):>6}{np.median(rec):>9.3f}/{rec.min():.3f}"
            f"{np.median(flag):>8.2f}/{flag.max():<6.2f}"
            f"{np.nanmin(closer) if np.isfinite(closer).any() else float('nan'):>12.1f}"
            f"{max(r['changed'] for r in rs):>8}"
            f"{'-'.join(map(str, rounds)) if method == 'self' else '-':>7}"
        )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m lab.selftrain", description=__doc__.split("\n")[0])
    ap.add_argument("--folders", default=",".join(FOLDERS))
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument(
        "--first-seed", type=int, default=0,
        help="the first seed (a run of more seeds after an earlier one; merge with --summarise)",
    )  # fmt: skip
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--chunk", type=int, default=5, help="seeds per task (the pool's unit)")
    ap.add_argument("--data", type=Path, default=SHARED)
    ap.add_argument(
        "--leave-out", default=SelfTraining.leave_out, choices=LEAVE_OUT,
        help="what the tracks alone leave out of training (SelfTraining.leave_out)",
    )  # fmt: skip
    ap.add_argument(
        "--block-s", type=float, default=SelfTraining.block_s or 0.0,
        help="a lone take's interleaved fold blocks, seconds; 0: one stretch per fold",
    )  # fmt: skip
    ap.add_argument("--json", type=Path)
    ap.add_argument(
        "--summarise", type=Path, nargs="+", metavar="JSON",
        help="print the table of earlier --json runs (their rows pooled)",
    )  # fmt: skip
    args = ap.parse_args(argv)
    if args.summarise:
        print("\n".join(summarise([r for p in args.summarise for r in json.loads(p.read_text())])))
        return 0
    names = args.folders.split(",")
    # Tasks of ``chunk`` seeds, each folder's first chunk before any second one.
    last = args.first_seed + args.seeds
    chunks = [range(a, min(a + args.chunk, last)) for a in range(args.first_seed, last, args.chunk)]
    tasks = [(n, c) for c in chunks for n in names]
    settings = SelfTraining(leave_out=args.leave_out, block_s=args.block_s or None)
    rows: list[dict[str, Any]] = []
    with process_pool(args.workers) as pool:
        futures = {pool.submit(run_folder, n, c, settings, args.data): (n, c) for n, c in tasks}
        for fut in as_completed(futures):
            n, c = futures[fut]
            rows += fut.result()
            print(f"# {n} seeds {c.start}-{c.stop - 1} done", flush=True)
            if args.json:  # what is done so far survives a run cut short
                args.json.parent.mkdir(parents=True, exist_ok=True)
                args.json.write_text(json.dumps(rows, indent=1))
    print("\n".join(summarise(rows)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
