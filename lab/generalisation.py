"""Generalisation: the cleanup on skeletons, frame rates and glitch kinds it was not tuned on.

Every dataset of :data:`DATASETS` (each skeleton of ``../shared/data`` that has enough frames to
train on) is resampled to each rate of :data:`RATES`; a model set is trained on its training
takes (seed 0), then its test take is corrupted with each glitch kind of
:data:`lab.glitches.KINDS` (``--seeds`` corruption seeds, about 2 % of the cells) and cleaned by
each method side by side: ``local`` (the tool's default, with the temporal rule), ``paper`` (the
published method, as a ``method = "paper"`` pipeline runs it) and ``baseline`` (the nearest
training frame, 25°). Scores per case: ``recall`` (corrupted cells flagged invalid, not left as
novel), ``clean_flag`` (% of the other cells flagged), ``closer`` (% of the corrected corrupted
cells that moved closer to the original). The same models then clean takes with nothing to find
(the test take as it is, played 0.8× and 1.25× as fast, with 1° jitter): ``changed`` counts the
cells whose rotation changed, ``flag`` the % flagged invalid.

    python -m lab.generalisation --seeds 10 --json out/generalisation.json
    python -m lab.generalisation --datasets cmu01 --rates 30 --kinds offset,hold --seeds 2
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import json
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from lab import glitches
from lab.evaluation import REAL_MAP, _baseline_models, paper_models, split_take
from mocap_clean import ModelSet, clean, read_motion
from mocap_clean.workers import process_pool
from rigidmap import quaternion as quat

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"


@dc.dataclass(frozen=True)
class Dataset:
    """Training takes and a test take of one skeleton (``test=None``: halves of the one take)."""

    train: tuple[str, ...]
    test: str | None = None
    #: ModelSet.train options (Plug-in-Gait angle points are each their own root).
    options: tuple[tuple[str, Any], ...] = ()
    aliases: tuple[tuple[str, str], ...] = ()


_XIA = ("angry_13_000", "depressed_13_000", "depressed_18_000", "neutral_01_000", "neutral_16_000",
        "old_13_000", "sexy_01_000", "sexy_01_001", "strutting_01_000")  # fmt: skip
DATASETS = {
    # A new subject and new moves: nine style clips of the CMU skeleton, then a CMU walk.
    "cmu": Dataset(tuple(f"bvh/xia/{n}.bvh" for n in _XIA), "bvh/cmu_12_01_walk.bvh"),
    "cmu01": Dataset(("bvh/cmu_01_01.bvh",)),
    "games105": Dataset(
        ("bvh/games105_walk_and_turn_left.bvh", "bvh/games105_idle.bvh"), "bvh/games105_walk60.bvh"
    ),
    "theia": Dataset(("c3d/theia_rotation_example.c3d",)),
    "pig_motion3": Dataset(("c3d/pig_motion3_ff.c3d",), options=(("exclude_root", False),)),
    "opensim": Dataset(("tables/opensim_subject02_running_ik.mot",)),
}
RATES = (24.0, 30.0, 60.0, 120.0)
METHODS = ("local", "paper", "baseline")
#: Takes with nothing to find: (label, how the test take is changed).
LEAVE_ALONE = ("as is", "0.8x speed", "1.25x speed", "jitter 1deg")


def load(name: str, root: Path, rate: float) -> tuple[list[Any], Any, dict[str, str] | None]:
    """Training motions and test motion of a dataset, resampled to ``rate`` Hz."""
    ds = DATASETS[name]
    train = [read_motion(root / f) for f in ds.train]
    if ds.test is None:
        first, second = split_take(train[0])
        train, test = [first], second
    else:
        test = read_motion(root / ds.test)
    train = [glitches.resample(m, rate) for m in train]
    return train, glitches.resample(test, rate), dict(ds.aliases) or None


def _models(name: str, train: list[Any]) -> dict[str, Any]:
    local = ModelSet.train(
        train, method="local", n_jobs=1, seed=0, **REAL_MAP, **dict(DATASETS[name].options)
    )
    paper = paper_models(local)
    return {"local": local, "paper": paper, "baseline": _baseline_models(paper, train)}


def _clean(motion: Any, sets: dict[str, Any], method: str, aliases: Any) -> Any:
    return clean(
        motion, sets[method], aliases=aliases, temporal=method == "local",
        coverage=method != "baseline",
    )  # fmt: skip


def _flags(result: Any, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    table = result.frames
    valid = table["valid"].to_numpy().reshape(shape)
    novel = table["novel"].to_numpy().reshape(shape)
    return ~valid & ~novel, table["corrected"].to_numpy().reshape(shape)


def run_case(
    name: str, rate: float, kinds: tuple[str, ...], seeds: int, root: Path = SHARED
) -> list[dict[str, Any]]:
    """Train on one dataset at one rate; score every kind × seed × method and the takes with
    nothing to find. One row per score (``kind`` is the glitch kind or a :data:`LEAVE_ALONE`
    label)."""
    t0 = time.perf_counter()
    train, test, aliases = load(name, root, rate)
    sets = _models(name, train)
    names = sets["local"].check(test, aliases=aliases)
    cols = sets["local"].joint_indices(test, names, aliases=aliases)
    shape = (test.n_frames, len(cols))
    present = test.valid[:, cols]
    base = {"dataset": name, "rate": rate, "fit_s": time.perf_counter() - t0}
    rows: list[dict[str, Any]] = []
    for kind in kinds:
        for seed in range(seeds):
            bad = glitches.corrupt(test, kind, seed=seed, columns=cols)
            hit = bad.mask[:, cols] & present
            if not hit.any():
                continue
            for method in METHODS:
                result = _clean(bad.motion, sets, method, aliases)
                flagged, corrected = _flags(result, shape)
                was = quat.angle(bad.motion.quaternions[:, cols], test.quaternions[:, cols])
                now = quat.angle(result.motion.quaternions[:, cols], test.quaternions[:, cols])
                done = corrected & hit
                rows.append({
                    **base, "kind": kind, "seed": seed, "method": method,
                    "recall": float(flagged[hit].mean()),
                    "clean_flag": 100.0 * float(flagged[present & ~hit].mean()),
                    "closer": 100.0 * float(np.mean(now[done] < was[done])) if done.any() else float("nan"),
                    "cells": int(hit.sum()),
                })  # fmt: skip
    for label, motion in _leave_alone(test):
        here = motion.valid[:, cols]
        for method in METHODS:
            result = _clean(motion, sets, method, aliases)
            flagged, _ = _flags(result, (motion.n_frames, len(cols)))
            same = result.motion.quaternions[:, cols] == motion.quaternions[:, cols]
            rows.append({
                **base, "kind": label, "seed": 0, "method": method, "recall": float("nan"),
                "clean_flag": 100.0 * float(flagged[here].mean()), "closer": float("nan"),
                "cells": int(here.sum()), "changed": int((~same.all(axis=-1) & here).sum()),
            })  # fmt: skip
    return rows


def _leave_alone(test: Any) -> Iterable[tuple[str, Any]]:
    yield "as is", test
    yield "0.8x speed", glitches.retime(test, 0.8)
    yield "1.25x speed", glitches.retime(test, 1.25)
    yield "jitter 1deg", glitches.jitter(test, 1.0, seed=0)


def summarise(rows: list[dict[str, Any]]) -> list[str]:
    """Median and worst case per dataset × rate × kind × method."""
    key = ("dataset", "rate", "kind", "method")
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in key), []).append(r)
    out = [
        f"{'dataset':<12}{'Hz':>5} {'kind':<12}{'method':<9}{'recall med/min':>15}"
        f"{'flag% med/max':>15}{'closer% min':>12}{'changed':>8}"
    ]
    for (ds, rate, kind, method), rs in sorted(
        groups.items(), key=lambda kv: tuple(map(str, kv[0]))
    ):
        rec = np.array([r["recall"] for r in rs])
        flag = np.array([r["clean_flag"] for r in rs])
        closer = np.array([r["closer"] for r in rs])
        ch = max((r.get("changed", 0) for r in rs), default=0)
        rec_s = f"{np.median(rec):.3f}/{rec.min():.3f}" if np.isfinite(rec).all() else "-"
        cl = f"{np.nanmin(closer):.1f}" if np.isfinite(closer).any() else "-"
        out.append(
            f"{ds:<12}{rate:>5.0f} {kind:<12}{method:<9}{rec_s:>15}"
            f"{np.median(flag):>7.2f}/{flag.max():<7.2f}{cl:>12}{ch:>8}"
        )
    return out


def worst_cases(rows: list[dict[str, Any]]) -> list[str]:
    """Per kind × rate × method over every dataset and seed: median and worst recall (with the
    dataset of the worst), worst clean-cell flag %, worst closer %, most cells changed."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["kind"], r["rate"], r["method"]), []).append(r)
    out = [
        f"{'kind':<12}{'Hz':>5} {'method':<9}{'recall med':>10}{'worst':>7} {'where':<12}"
        f"{'flag% max':>9}{'closer% min':>12}{'changed':>8}"
    ]
    for (kind, rate, method), rs in sorted(groups.items(), key=lambda kv: tuple(map(str, kv[0]))):
        rec = np.array([r["recall"] for r in rs])
        scored = np.isfinite(rec)
        worst = (
            min(rs, key=lambda r: r["recall"])
            if scored.all()
            else max(rs, key=lambda r: r["clean_flag"])
        )
        closer = np.array([r["closer"] for r in rs])
        out.append(
            f"{kind:<12}{rate:>5.0f} {method:<9}"
            + (
                f"{np.median(rec):>10.3f}{rec.min():>7.3f}"
                if scored.all()
                else f"{'-':>10}{'-':>7}"
            )
            + f" {worst['dataset'] + '/' + str(worst['seed']):<12}"
            f"{max(r['clean_flag'] for r in rs):>9.2f}"
            + (f"{np.nanmin(closer):>12.1f}" if np.isfinite(closer).any() else f"{'-':>12}")
            + f"{max(r.get('changed', 0) for r in rs):>8}"
        )
    return out


def markdown(rows: list[dict[str, Any]]) -> str:
    """The two tables of docs/accuracy.md: glitch kinds (recall of each method, the local method's
    worst clean-cell flags and closer share) and takes with nothing to find, per kind × rate."""
    by: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        by.setdefault((r["kind"], r["rate"], r["method"]), []).append(r)
    order = list(glitches.KINDS)
    kinds = sorted({k for k, _, _ in by if k in glitches.KINDS}, key=order.index)
    rates = sorted({r for _, r, _ in by})

    def rec(k: str, rate: float, m: str) -> str:
        rs = by.get((k, rate, m), [])
        v = np.array([r["recall"] for r in rs])
        if not rs:
            return "-"
        worst = min(rs, key=lambda r: r["recall"])
        return (
            f"{np.median(v):.3f} / {v.min():.3f} ({worst['dataset']})"
            if m == "local"
            else f"{v.min():.3f}"
        )

    out = [
        "| kind | Hz | local recall med / worst (where) | paper worst | baseline worst "
        "| local flag % max | local closer % min |",
        "|---|---|---|---|---|---|---|",
    ]
    for k in kinds:
        for rate in rates:
            rs = by.get((k, rate, "local"), [])
            if not rs:
                continue
            closer = np.array([r["closer"] for r in rs])
            out.append(
                f"| {k} | {rate:g} | {rec(k, rate, 'local')} | {rec(k, rate, 'paper')} "
                f"| {rec(k, rate, 'baseline')} | {max(r['clean_flag'] for r in rs):.2f} "
                f"| {np.nanmin(closer) if np.isfinite(closer).any() else float('nan'):.1f} |"
            )
    out += [
        "",
        "| take | Hz | local flag % max (where) | local cells changed max | paper flag % max "
        "| baseline flag % max |",
        "|---|---|---|---|---|---|",
    ]
    for k in LEAVE_ALONE:
        for rate in rates:
            rs = by.get((k, rate, "local"), [])
            if not rs:
                continue
            worst = max(rs, key=lambda r: r["clean_flag"])
            other = {m: max((r["clean_flag"] for r in by.get((k, rate, m), [])), default=float("nan"))
                     for m in ("paper", "baseline")}  # fmt: skip
            out.append(
                f"| {k} | {rate:g} | {worst['clean_flag']:.2f} ({worst['dataset']}) "
                f"| {max(r.get('changed', 0) for r in rs)} | {other['paper']:.2f} | {other['baseline']:.2f} |"
            )
    return "\n".join(out)


def _tables(rows: list[dict[str, Any]], by: str) -> str:
    if by == "markdown":
        return markdown(rows)
    return "\n".join(summarise(rows) if by == "case" else worst_cases(rows))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m lab.generalisation", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--datasets", default=",".join(DATASETS))
    ap.add_argument("--rates", default=",".join(f"{r:g}" for r in RATES))
    ap.add_argument("--kinds", default=",".join(glitches.KINDS))
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--data", type=Path, default=SHARED)
    ap.add_argument("--json", type=Path)
    ap.add_argument(
        "--by",
        choices=("kind", "case", "markdown"),
        default="kind",
        help="one row per kind x rate x method (worst over datasets), per dataset too, or the markdown tables of docs/accuracy.md",
    )
    ap.add_argument(
        "--summarise", type=Path, metavar="JSON", help="print the tables of an earlier --json run"
    )
    args = ap.parse_args(argv)
    if args.summarise:
        rows = json.loads(args.summarise.read_text())
        print(_tables(rows, args.by))
        return 0
    kinds = tuple(args.kinds.split(","))
    cases = [(d, float(r)) for d in args.datasets.split(",") for r in args.rates.split(",")]
    rows: list[dict[str, Any]] = []
    with process_pool(args.workers) as pool:
        futures = [pool.submit(run_case, d, r, kinds, args.seeds, args.data) for d, r in cases]
        for (d, r), fut in zip(cases, futures, strict=True):
            rows += fut.result()
            print(f"# {d} at {r:g} Hz done", flush=True)
    print(_tables(rows, args.by))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
