"""Leave one dataset out: the temporal rule's values chosen on the other datasets, reported on
the held-out one.

For every dataset of :data:`lab.generalisation.DATASETS` at every rate, one model set is trained
(as :mod:`lab.generalisation` trains it); its test take is corrupted with every glitch kind
(``--seeds`` seeds) and cleaned by the local method under each rule of a grid of
:class:`rigidmap.temporal.TemporalRule` values; the takes with nothing to find are cleaned too.
Then, for each held-out dataset, the rule with the best :func:`objective` on the *other*
datasets is chosen and scored on the held-out one, next to the default rule.

    python -m lab.lodo --seeds 5 --json out/lodo.json
    python -m lab.lodo --summarise out/lodo.json
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import itertools
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lab import generalisation as gen
from lab import glitches
from mocap_clean import clean
from mocap_clean.workers import process_pool
from rigidmap.temporal import TemporalRule

#: The values searched: each one the rule's default and a value on either side of it.
GRID: dict[str, tuple[float, ...]] = {
    "jump_factor": (3.0, 4.0, 5.5),
    "strong_factor": (7.0, 10.0, 14.0),
}
#: A clean-cell flag share above the goal (%) costs this much recall per percentage point.
FLAG_COST = 0.1
FLAG_GOAL = 0.5


def grid_rules(grid: dict[str, Sequence[float]]) -> list[dict[str, float]]:
    """Every combination of the grid's values, as TemporalRule keyword arguments."""
    names = list(grid)
    return [dict(zip(names, values, strict=True)) for values in itertools.product(*grid.values())]


def run_case(
    name: str,
    rate: float,
    kinds: tuple[str, ...],
    seeds: int,
    rules: list[dict[str, float]],
    root: Path = gen.SHARED,
) -> list[dict[str, Any]]:
    """Train once on a dataset at a rate; score every rule on every kind × seed and on the takes
    with nothing to find. One row per (rule, take)."""
    train, test, aliases = gen.load(name, root, rate)
    local = gen._models(name, train)["local"]
    names = local.check(test, aliases=aliases)
    cols = local.joint_indices(test, names, aliases=aliases)
    present = test.valid[:, cols]
    takes: list[tuple[str, int, Any, np.ndarray | None]] = []
    for kind in kinds:
        for seed in range(seeds):
            bad = glitches.corrupt(test, kind, seed=seed, columns=cols)
            hit = bad.mask[:, cols] & present
            if hit.any():
                takes.append((kind, seed, bad.motion, hit))
    takes += [(label, 0, motion, None) for label, motion in gen._leave_alone(test)]
    rows: list[dict[str, Any]] = []
    for r, values in enumerate(rules):
        rule = TemporalRule(**values)
        for kind, seed, motion, hit in takes:
            result = clean(motion, local, aliases=aliases, temporal=True, rule=rule)
            shape = (motion.n_frames, len(cols))
            flagged, _ = gen._flags(result, shape)
            here = motion.valid[:, cols]
            row = {"dataset": name, "rate": rate, "kind": kind, "seed": seed, "rule": r}
            if hit is not None:
                row["recall"] = float(flagged[hit].mean())
                row["clean_flag"] = 100.0 * float(flagged[here & ~hit].mean())
            else:
                same = result.motion.quaternions[:, cols] == motion.quaternions[:, cols]
                row["recall"] = float("nan")
                row["clean_flag"] = 100.0 * float(flagged[here].mean())
                row["changed"] = int((~same.all(axis=-1) & here).sum())
            rows.append(row)
    return rows


def objective(rows: list[dict[str, Any]]) -> float:
    """Mean over the cases (dataset × rate × kind) of the worst recall over seeds, less
    :data:`FLAG_COST` per percentage point by which the case's worst clean-cell flag share
    exceeds :data:`FLAG_GOAL` (takes with nothing to find count by their flags only)."""
    cases: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        cases.setdefault((r["dataset"], r["rate"], r["kind"]), []).append(r)
    scores = []
    for rs in cases.values():
        rec = np.array([r["recall"] for r in rs])
        worst = float(rec.min()) if np.isfinite(rec).all() else 1.0
        excess = max(0.0, max(r["clean_flag"] for r in rs) - FLAG_GOAL)
        scores.append(worst - FLAG_COST * excess)
    return float(np.mean(scores)) if scores else float("nan")


def choose(rows: list[dict[str, Any]], rules: list[dict[str, float]]) -> dict[str, Any]:
    """For each held-out dataset: the rule with the best objective on the other datasets, and
    the held-out scores of that rule and of the default rule."""
    default = dc.asdict(TemporalRule())
    d_index = next(
        (i for i, v in enumerate(rules) if all(default[k] == x for k, x in v.items())), None
    )
    by_rule: dict[int, list[dict[str, Any]]] = {}
    for r in rows:
        by_rule.setdefault(r["rule"], []).append(r)
    out: dict[str, Any] = {}
    for held in sorted({r["dataset"] for r in rows}):
        train_score = {
            i: objective([r for r in rs if r["dataset"] != held]) for i, rs in by_rule.items()
        }
        best = max(train_score, key=lambda i: (train_score[i], i == d_index))
        out[held] = {
            "chosen": rules[best],
            "chosen_is_default": best == d_index,
            "train_objective": train_score[best],
            "held_out": _held_scores([r for r in by_rule[best] if r["dataset"] == held]),
            "held_out_default": (
                _held_scores([r for r in by_rule[d_index] if r["dataset"] == held])
                if d_index is not None
                else None
            ),
        }
    return out


def _held_scores(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Per kind (every rate): median and worst recall, worst clean-cell flag %, most changed."""
    kinds: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        kinds.setdefault(r["kind"], []).append(r)
    out: dict[str, Any] = {"objective": objective(rows)}
    for kind, rs in kinds.items():
        rec = np.array([r["recall"] for r in rs])
        out[kind] = {
            "recall_med": float(np.median(rec)) if np.isfinite(rec).all() else None,
            "recall_worst": float(rec.min()) if np.isfinite(rec).all() else None,
            "flag_max": max(r["clean_flag"] for r in rs),
            "changed_max": max((r.get("changed", 0) for r in rs), default=0),
        }
    return out


def table(chosen: dict[str, Any], kinds: Sequence[str]) -> str:
    """Markdown: per held-out dataset, the chosen values and the held-out worst recall per kind
    (chosen / default) and the objective."""
    names = list(GRID)
    head = ["held out", *names, "objective chosen / default", *kinds]
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for held, c in chosen.items():
        ch, de = c["held_out"], c["held_out_default"] or {}

        def cell(kind: str, ch=ch, de=de) -> str:
            a = ch.get(kind, {}).get("recall_worst")
            b = de.get(kind, {}).get("recall_worst")
            return "-" if a is None else f"{a:.2f} / {b:.2f}" if b is not None else f"{a:.2f}"

        out.append(
            "| "
            + " | ".join(
                [
                    held,
                    *(f"{c['chosen'][n]:g}" for n in names),
                    f"{ch['objective']:.3f} / {de.get('objective', float('nan')):.3f}",
                    *(cell(k) for k in kinds),
                ]
            )
            + " |"
        )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m lab.lodo", description=__doc__.split("\n")[0])
    ap.add_argument("--datasets", default=",".join(gen.DATASETS))
    ap.add_argument("--rates", default=",".join(f"{r:g}" for r in gen.RATES))
    ap.add_argument("--kinds", default=",".join(glitches.KINDS))
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--data", type=Path, default=gen.SHARED)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--summarise", type=Path, metavar="JSON", help="the tables of an earlier run")
    args = ap.parse_args(argv)
    kinds = tuple(args.kinds.split(","))
    rules = grid_rules(GRID)
    if args.summarise:
        saved = json.loads(args.summarise.read_text())
        rows, rules = saved["rows"], saved["rules"]
    else:
        cases = [(d, float(r)) for d in args.datasets.split(",") for r in args.rates.split(",")]
        rows = []
        with process_pool(args.workers) as pool:
            futures = [
                pool.submit(run_case, d, r, kinds, args.seeds, rules, args.data) for d, r in cases
            ]
            for (d, r), fut in zip(cases, futures, strict=True):
                rows += fut.result()
                print(f"# {d} at {r:g} Hz done", flush=True)
        if args.json:
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps({"rules": rules, "rows": rows}))
    chosen = choose(rows, rules)
    print(table(chosen, kinds))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
