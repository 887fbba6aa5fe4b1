"""Cleanup accuracy on real captures: the default cleanup against the paper's mode and a baseline.

Per pair (``lab/evaluation.py``, :data:`REAL_PAIRS`): train a local-method model set,
inject corruptions into ~2 % of the test take's cells (single-frame flips, runs of 5–40 frames rotated
by a constant offset, small 20–40° excursions), clean, and score — in the same run — the paper's mode
and the local method (each with and without temporal evidence) and the nearest-training-frame
baseline. The default cleanup (local method + temporal evidence) must reach recall ≥ 0.95 at ≤ 2 % of
clean cells flagged invalid (novel cells are not invalid), with ≥ 95 % of its corrected cells nearer
the original than the corruption, and beat the baseline, on every pair; and on the takes without
corruptions (the test take and the training takes) it must flag almost nothing. The table is printed (run with ``-s``);
``python -m lab.evaluation --real`` prints the same table.

Pairs: CMU, GAMES-105, and three C3D takes split into a training first half and a test second half
(Theia3D ROTATION poses; the two Vicon Plug-in-Gait samples, Euler joint angles). The C3D halves
are short (147–170 frames), so each joint gets 3 corrupted cells (runs cut to 3 frames, see
``corrupt``), 57, 36 and 30 corrupted cells per pair: one missed 2–3-frame excursion moves the
recall by 0.035–0.10.

Maps are small (``REAL_MAP``: 1000 nodes, 10 epochs, ≤ 4000 patterns) to keep the file fast.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from conftest import shared_file

from lab import evaluation as ev

pytestmark = [pytest.mark.shared_data, pytest.mark.slow]

MIN_RECALL = 0.95
MAX_CLEAN_FLAG_PCT = 2.0
MIN_CLOSER_PCT = 95.0
#: The same models on the takes without corruptions (test take, training takes and
#: ``EXTRA_CLEAN_TAKES``): every flagged cell is a false flag. Room for a slightly tighter region
#: test, not for a rule that flags clean motion (docs/tuning.md, "Real-capture accuracy bounds").
MAX_CLEAN_TAKE_FLAG_PCT = 0.2

#: Where the recall goal is not reached at corruption seed 0, what is (asserted, so a regression
#: fails); every pair reaches it (docs/tuning.md, "Real-capture accuracy bounds").
REACHED_RECALL: dict[str, float] = {}


@pytest.fixture(scope="module", params=[p[0] for p in ev.REAL_PAIRS])
def trained(request) -> dict:
    name = request.param
    (_, train_files, test_file, _) = next(p for p in ev.REAL_PAIRS if p[0] == name)
    for f in (*train_files, test_file):
        if f is not None:
            shared_file(*f.split("/"))  # skips when a file is missing
    root = Path(shared_file(*train_files[0].split("/"))).parents[1]
    return {"root": root, **ev.train_pair(name, root, seed=0)}


@pytest.fixture(scope="module")
def pair_rows(trained) -> dict[str, dict]:
    rows = ev.run_real_pair(trained["name"], trained["root"], trained=trained, corruption_seed=0)
    print()
    print(ev.REAL_HEADER)
    for row in rows:
        print(ev.format_real(row))
    return {row["method"]: row for row in rows}


def test_default_cleanup_reaches_the_goals(pair_rows) -> None:
    row = pair_rows["local+t"]
    assert row["corrupted"] >= 0.015 * row["cells"]  # about 2 % of the cells were corrupted
    goal = REACHED_RECALL.get(row["pair"], MIN_RECALL)
    if row["recall"] < MIN_RECALL:
        print(f"GAP: {row['pair']} recall {row['recall']:.3f} < goal {MIN_RECALL}")
    assert row["recall"] >= goal, row
    assert row["clean_flag"] <= MAX_CLEAN_FLAG_PCT, row
    assert row["closer"] >= MIN_CLOSER_PCT, row


def test_default_cleanup_beats_the_baseline(pair_rows) -> None:
    ours, base = pair_rows["local+t"], pair_rows["baseline"]
    # Better on both axes, or far fewer false flags at (almost) the same recall.
    assert ours["clean_flag"] <= base["clean_flag"], (ours, base)
    assert ours["recall"] >= base["recall"] - 0.01, (ours, base)


def test_temporal_evidence_turns_false_flags_into_novelty(pair_rows) -> None:
    for mode in ("paper", "local"):
        plain, temporal = pair_rows[mode], pair_rows[f"{mode}+t"]
        assert plain["novel"] == 0.0
        assert temporal["clean_flag"] <= plain["clean_flag"]
        # what is no longer flagged is reported as novel, not hidden
        assert temporal["clean_flag"] + temporal["novel"] == pytest.approx(
            plain["clean_flag"], abs=0.5
        )


def test_default_cleanup_leaves_the_clean_takes_alone(trained) -> None:
    extra = ev.EXTRA_CLEAN_TAKES.get(trained["name"], ())
    for f in extra:
        shared_file(*f.split("/"))
    rows = ev.clean_takes(trained, root=trained["root"])
    print()
    print(ev.CLEAN_HEADER)
    for row in rows:
        print(ev.format_clean(row))
    # the test take, every training take and the pair's other takes
    assert len(rows) == 1 + len(trained["train"]) + len(extra)
    for row in rows:
        assert row["cells"] > 0
        assert row["flagged"] <= MAX_CLEAN_TAKE_FLAG_PCT, row
        assert row["corrected"] <= MAX_CLEAN_TAKE_FLAG_PCT, row
