"""lab.lodo: the leave-one-dataset-out choice of the temporal rule's values, on made-up scores."""

from __future__ import annotations

import pytest

from lab import lodo


def _rows(rule: int, dataset: str, recall: float, flag: float) -> list[dict]:
    return [
        {"dataset": dataset, "rate": 30.0, "kind": "offset", "seed": s, "rule": rule,
         "recall": recall - 0.1 * s, "clean_flag": flag}
        for s in range(3)
    ]  # fmt: skip


RULES = [
    {"jump_factor": 4.0, "strong_factor": 10.0},  # the default
    {"jump_factor": 3.0, "strong_factor": 10.0},
]


def test_the_objective_is_the_worst_recall_less_the_excess_flags():
    rows = _rows(0, "a", 1.0, 0.2) + _rows(0, "b", 0.9, 2.5)
    # a: worst 0.8, no excess; b: worst 0.7, 2.0 points over the goal cost 0.2.
    assert lodo.objective(rows) == pytest.approx((0.8 + 0.5) / 2)


def test_each_held_out_dataset_is_scored_with_the_rule_the_others_chose():
    rows = (
        _rows(0, "a", 1.0, 0.0) + _rows(0, "b", 0.8, 0.0) + _rows(0, "c", 0.8, 0.0)
        + _rows(1, "a", 0.5, 0.0) + _rows(1, "b", 1.0, 0.0) + _rows(1, "c", 1.0, 0.0)
    )  # fmt: skip
    chosen = lodo.choose(rows, RULES)
    # Held out a: b and c prefer rule 1, which does worse on a than the default.
    assert chosen["a"]["chosen"] == RULES[1] and not chosen["a"]["chosen_is_default"]
    assert chosen["a"]["held_out"]["offset"]["recall_worst"] == pytest.approx(0.3)
    assert chosen["a"]["held_out_default"]["offset"]["recall_worst"] == pytest.approx(0.8)
    # Held out b: a prefers the default (0.8 against 0.3) by more than c prefers rule 1 (0.8
    # against 0.6).
    assert chosen["b"]["chosen_is_default"]
    table = lodo.table(chosen, ["offset"])
    assert table.splitlines()[2].startswith("| a | 3 | 10 |")


def test_the_grid_holds_the_default_rule():
    assert RULES[0] in lodo.grid_rules(lodo.GRID)
