"""The generalisation bench (``lab.generalisation``): one real case end to end, and its tables."""

from __future__ import annotations

import math

import pytest
from conftest import SHARED_DATA, shared_file

from lab import generalisation as gen

KINDS = ("pop", "offset", "twist", "hold", "euler")


@pytest.mark.slow
@pytest.mark.shared_data
def test_cmu_take_at_30_hz_meets_the_goals() -> None:
    shared_file("bvh", "cmu_01_01.bvh")
    rows = gen.run_case("cmu01", 30.0, KINDS, seeds=1, root=SHARED_DATA)
    local = {r["kind"]: r for r in rows if r["method"] == "local"}
    base = {r["kind"]: r for r in rows if r["method"] == "baseline"}
    for kind in KINDS:
        assert local[kind]["recall"] >= 0.95, local[kind]
        assert local[kind]["clean_flag"] <= base[kind]["clean_flag"], (local[kind], base[kind])
        assert local[kind]["clean_flag"] <= 0.5, local[kind]
        assert local[kind]["closer"] >= 95.0, local[kind]
    # Where the nearest training frame finds long glitches poorly, this finds them all.
    for kind in ("offset", "twist", "hold"):
        assert local[kind]["recall"] >= base[kind]["recall"], (local[kind], base[kind])
    # The take itself, nothing to find: not one cell changes.
    assert local["as is"]["changed"] == 0
    for label in ("0.8x speed", "1.25x speed"):
        assert local[label]["clean_flag"] <= 0.5, local[label]


@pytest.mark.shared_data
def test_two_offset_runs_on_a_short_take_are_both_corrected() -> None:
    # Plug-in-Gait at 24 Hz (35 training frames), offset seed 2: two runs of one ankle under
    # 65° and 57° offsets, four frames apart, the motion beneath partly outside the region.
    shared_file("c3d", "pig_motion3_ff.c3d")
    rows = gen.run_case("pig_motion3", 24.0, ("offset",), seeds=3, root=SHARED_DATA)
    local = [r for r in rows if r["method"] == "local" and r["kind"] == "offset"]
    assert [r["seed"] for r in local] == [0, 1, 2]
    assert all(r["recall"] == 1.0 for r in local), local
    assert all(r["clean_flag"] == 0.0 for r in local), local


def test_worst_cases_name_the_worst_dataset() -> None:
    rows = [
        {"dataset": d, "rate": 30.0, "kind": "pop", "seed": s, "method": "local",
         "recall": rec, "clean_flag": fl, "closer": 100.0}
        for d, s, rec, fl in (("a", 0, 1.0, 0.0), ("b", 0, 0.5, 0.3), ("b", 1, 0.9, 0.1))
    ] + [
        {"dataset": "a", "rate": 30.0, "kind": "as is", "seed": 0, "method": "local",
         "recall": math.nan, "clean_flag": 0.2, "closer": math.nan, "changed": 4}
    ]  # fmt: skip
    lines = gen.worst_cases(rows)
    pop = next(line for line in lines if line.startswith("pop"))
    assert "0.900" in pop and "0.500" in pop and "b/0" in pop and "0.30" in pop
    alone = next(line for line in lines if line.startswith("as is"))
    assert alone.rstrip().endswith("4")
    assert len(gen.summarise(rows)) == 1 + 3  # header, a/pop, b/pop, a/as is
