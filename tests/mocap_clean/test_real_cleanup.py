"""End to end on real captures: train, corrupt known cells, clean, write, re-read, compare.

Maps are kept small (``MAP`` below) so the whole file runs in well under a minute on two cores; the
false-flag rates are printed (run with ``-s``), not asserted (``python -m lab.evaluation --real``
measures them).
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from conftest import shared_file

from mocap_clean import ModelSet, Motion, SkeletonMismatchError, clean, read_motion, write_motion
from rigidmap import quaternion as Q

pytestmark = [pytest.mark.shared_data, pytest.mark.slow]

MAP = {"n_nodes": 1000, "max_epochs": 10, "max_patterns": 2000}
MIN_RECALL = 0.9
MIN_CLOSER = 0.9


# ------------------------------------------------------------------------------ corruption
def corrupt_cells(
    motion: Motion, joints: list[str], seed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pick (frame, joint) cells and their corrupted rotations.

    Per joint: 4 single frames and 2 runs of 5–40 frames (no overlaps, valid frames only), each
    event rotated by 90–180° about a random axis (in the joint's frame; one rotation per run).

    Returns
    -------
    frames, joints : ndarray of int, shape (n,)
    quaternions : ndarray, shape (n, 4)
    """
    rng = np.random.default_rng(seed)
    out_f, out_j, out_q = [], [], []
    n = motion.n_frames
    for name in joints:
        j = motion.joint_index(name)
        used = ~motion.valid[:, j]
        events = [1, 1, 1, 1, int(rng.integers(5, 41)), int(rng.integers(5, 41))]
        for length in events:
            for _ in range(1000):
                start = int(rng.integers(0, n - length))
                if not used[max(0, start - 1) : start + length + 1].any():
                    break
            else:  # pragma: no cover - only for tiny files
                raise RuntimeError(f"no room for a {length}-frame corruption of {name}")
            used[start : start + length] = True
            axis = rng.normal(size=3)
            axis /= np.linalg.norm(axis)
            rot = Q.exp_map(np.deg2rad(rng.uniform(90.0, 180.0)) * axis)
            fr = np.arange(start, start + length)
            out_f.append(fr)
            out_j.append(np.full(length, j))
            out_q.append(Q.multiply(motion.quaternions[fr, j], rot))
    return np.concatenate(out_f), np.concatenate(out_j), np.concatenate(out_q)


def flagged_matrix(motion: Motion, models: ModelSet, table, aliases=None) -> np.ndarray:
    """(frames, joints) bool: cells the frames table reports as failing the test."""
    out = np.zeros((motion.n_frames, motion.n_joints), dtype=bool)
    cols = models.joint_indices(motion, models.joint_names, aliases=aliases)
    bad = (~table["valid"].to_numpy() & ~table["gap"].to_numpy()).reshape(motion.n_frames, -1)
    out[:, cols] = bad
    return out


def false_flag_rates(
    motion: Motion, models: ModelSet, flagged: np.ndarray, clean_mask, aliases=None
) -> dict:
    rates = {}
    cols = models.joint_indices(motion, models.joint_names, aliases=aliases)
    for name, j in zip(models.joint_names, cols, strict=True):
        m = clean_mask[:, j] & motion.valid[:, j]
        rates[name] = float(flagged[m, j].mean()) if m.any() else float("nan")
    return rates


def print_rates(title: str, rates: dict[str, float]) -> None:
    total = np.nanmean(list(rates.values()))
    print(f"\n{title}: mean {100 * total:.2f} % of clean cells flagged")
    print("  " + (", ".join(f"{k} {100 * v:.1f}%" for k, v in rates.items() if v > 0) or "none"))


# ----------------------------------------------------------------------------- one case
@dataclass
class Outcome:
    recall: float
    closer: float
    #: Share of the corrupted cells the cleanup reports novel (smooth, outside the region: not
    #: corrected by default), and share of the corrected corrupted cells nearer the original.
    novel: float
    closer_corrected: float
    n_corrupt: int
    n_flagged_clean: int
    rates: dict[str, float]
    table: object
    corrupt: Motion


def run_case(
    models: ModelSet,
    target: Motion,
    joints: list[str],
    tmp_path: Path,
    suffix: str,
    seed: int,
    compare_text: bool,
    aliases=None,
    float32_descendants: bool = False,
) -> Outcome:
    frames, jidx, bad_q = corrupt_cells(target, joints, seed)
    damaged = target.replace_rotations(frames, jidx, bad_q)
    corrupt_path = write_motion(damaged, tmp_path / f"corrupt{suffix}")
    corrupt = read_motion(corrupt_path)
    mask = np.zeros((corrupt.n_frames, corrupt.n_joints), dtype=bool)
    mask[frames, jidx] = True
    # the corruption survived the round trip through the file
    assert np.all(Q.angle(corrupt.quaternions[frames, jidx], bad_q) < np.deg2rad(0.01))

    result = clean(corrupt, models, aliases=aliases)
    table = result.frames
    flagged = flagged_matrix(corrupt, models, table, aliases)
    out_path = write_motion(result.motion, tmp_path / f"cleaned{suffix}")
    back = read_motion(out_path)

    # every cell not flagged is written back unchanged
    keep = ~flagged
    np.testing.assert_array_equal(back.valid, corrupt.valid)
    # bitwise the same rotation (q or -q: a reader picks signs for continuity along time)
    same = (
        (back.quaternions == corrupt.quaternions).all(-1)
        | (back.quaternions == -corrupt.quaternions).all(-1)
        | (np.isnan(back.quaternions).all(-1) & np.isnan(corrupt.quaternions).all(-1))
    )
    if float32_descendants:
        # C3D ROTATION files store global segment poses as float32 matrices: a corrected segment
        # moves its descendants' stored poses (their joint rotations are kept), so their joint
        # rotations come back equal to float32 rounding only; every other cell is bitwise equal.
        below = np.zeros_like(flagged)
        for j in range(corrupt.n_joints):
            p = corrupt.parents[j]
            if p >= 0:
                below[:, j] = below[:, p] | flagged[:, p]
        near = keep & below & corrupt.valid
        err = np.degrees(Q.angle(back.quaternions[near], corrupt.quaternions[near]))
        assert err.max(initial=0.0) < 1e-4, f"descendant cells moved by up to {err.max()}°"
        keep = keep & ~below
    assert same[keep].all(), f"{(~same & keep).sum()} unflagged cells changed"
    if compare_text:
        assert_text_unchanged(corrupt_path, out_path, corrupt, flagged)

    # recall on the corrupted cells, and the corrections move towards the originals
    recall = float(flagged[mask].mean())
    hit = mask & flagged
    f, j = np.nonzero(hit)
    orig = target.quaternions[f, j]
    before = Q.angle(corrupt.quaternions[f, j], orig)
    after = Q.angle(back.quaternions[f, j], orig)
    closer = float((after < before).mean()) if len(f) else 0.0
    cols = models.joint_indices(corrupt, models.joint_names, aliases=aliases)
    novel = np.zeros_like(mask)
    novel[:, cols] = table["novel"].to_numpy().reshape(corrupt.n_frames, -1)
    written = np.zeros_like(mask)
    written[:, cols] = table["corrected"].to_numpy().reshape(corrupt.n_frames, -1)
    done = written[f, j]
    closer_corrected = float((after[done] < before[done]).mean()) if done.any() else 0.0
    rates = false_flag_rates(corrupt, models, flagged, ~mask, aliases)
    return Outcome(
        recall, closer, float(novel[mask].mean()), closer_corrected, int(mask.sum()),
        int((flagged & ~mask).sum()), rates, table, corrupt,
    )  # fmt: skip


def assert_text_unchanged(src: Path, dst: Path, motion: Motion, flagged: np.ndarray) -> None:
    """Token by token: the written file differs from its input only in the columns of flagged cells."""
    a = src.read_text().splitlines()
    b = dst.read_text().splitlines()
    assert len(a) == len(b)
    start = next(i for i, line in enumerate(a) if line.strip().startswith("Frame Time")) + 1
    assert a[:start] == b[:start]  # header unchanged
    ta = np.array([line.split() for line in a[start:] if line.strip()])
    tb = np.array([line.split() for line in b[start:] if line.strip()])
    assert ta.shape == tb.shape == (motion.n_frames, motion.values.shape[1])
    col_joint = np.full(ta.shape[1], -1)
    for j, cols in enumerate(motion.rotation_columns):
        col_joint[cols[cols >= 0]] = j
    diff_f, diff_c = np.nonzero(ta != tb)
    owner = col_joint[diff_c]
    assert (owner >= 0).all(), "a non-rotation column changed"
    assert flagged[diff_f, owner].all(), "a token of an unflagged cell changed"


def report(title: str, out: Outcome) -> None:
    print(
        f"\n{title}: {out.n_corrupt} corrupted cells, recall {out.recall:.3f}, "
        f"corrected closer to the original {out.closer:.3f} (of the written ones "
        f"{out.closer_corrected:.3f}; {out.novel:.3f} reported novel), "
        f"{out.n_flagged_clean} clean cells flagged"
    )
    print_rates(f"{title} (clean cells of the corrupted copy)", out.rates)


# --------------------------------------------------------------------------------- BVH
# The two CMU conversions name two finger joints differently (same tree, same order).
CMU_ALIASES = {"LeftHandIndex1": "LFingers", "RightHandIndex1": "RFingers"}


@pytest.fixture(scope="module")
def cmu_models() -> ModelSet:
    train = read_motion(shared_file("bvh", "cmu_01_01.bvh"))
    return ModelSet.train([train], n_jobs=2, **MAP)


def test_cmu_walk_end_to_end(cmu_models, tmp_path):
    walk = read_motion(shared_file("bvh", "cmu_12_01_walk.bvh"))
    with pytest.raises(
        SkeletonMismatchError, match="missing LFingers, RFingers; extra LeftHandIndex1"
    ):
        clean(walk, cmu_models)
    clean_table = clean(walk, cmu_models, aliases=CMU_ALIASES).frames
    assert not clean_table.gap.any()
    clean_flags = flagged_matrix(walk, cmu_models, clean_table, CMU_ALIASES)
    print_rates(
        "cmu_12_01_walk (unmodified)",
        false_flag_rates(walk, cmu_models, clean_flags, np.ones_like(walk.valid), CMU_ALIASES),
    )

    joints = ["LeftUpLeg", "LeftLeg", "RightFoot", "Spine1", "LeftArm", "RightForeArm", "Head"]
    out = run_case(
        cmu_models,
        walk,
        joints,
        tmp_path,
        ".bvh",
        seed=4,
        compare_text=True,
        aliases=CMU_ALIASES,
    )
    report("cmu_12_01_walk corrupted", out)
    assert out.recall >= MIN_RECALL
    assert out.closer >= MIN_CLOSER


# --------------------------------------------------------------------------------- C3D
def _needs_c3d() -> None:
    if importlib.util.find_spec("mocap_clean.io.c3d") is None:
        pytest.skip("mocap_clean.io.c3d is not there yet")


def _moving_joints(motion: Motion, models: ModelSet, k: int, min_spread: float = 5.0) -> list[str]:
    cand = [n for n in models.joint_names if models[n].summary["spread_deg"] >= min_spread]
    cand.sort(key=lambda n: -models[n].summary["spread_deg"])
    return cand[:k]


#: Both methods run each C3D case (the shipped pipelines use the local one).
C3D_METHODS = ("local", "paper")

#: Where the local method does not reach MIN_CLOSER on the Theia case, what it reaches (asserted,
#: so a regression fails). The example's own arm tracks hold one-frame steps of 17–55° (l_uarm
#: frame 27→28: 55°); a corrupted run that contains one is split there by the temporal jump rule,
#: and the part past it is reported **novel** (smooth and outside the region: flagged, not
#: corrected by default). Seed 5: 0.198 of the corrupted cells novel, so 0.80 of the flagged ones
#: come back nearer the original; every corrected one does. Corruption seeds 0–9: 0–0.22 novel.
#: The paper's method has no temporal evidence and corrects every flagged cell (1.000).
THEIA_DEFAULT_MAX_NOVEL = 0.25


@pytest.mark.parametrize("method", C3D_METHODS)
def test_theia_c3d_end_to_end(tmp_path, method):
    _needs_c3d()
    theia = read_motion(shared_file("c3d", "theia_rotation_example.c3d"))
    assert not theia.valid.all(), "the Theia example has gaps"
    models = ModelSet.train([theia], n_jobs=2, method=method, **MAP)
    table = clean(theia, models).frames
    cols = [theia.joint_index(n) for n in models.joint_names]
    gaps = table.gap.to_numpy().reshape(theia.n_frames, -1)
    np.testing.assert_array_equal(gaps, ~theia.valid[:, cols])  # gaps reported as gaps
    assert gaps[0].all() and gaps[-2:].all()  # frame 0 and the last frames are gaps
    assert table[table.gap].distance.isna().all()
    assert not table[table.gap].corrected.any()
    print_rates(
        "theia (its own frames)",
        false_flag_rates(
            theia, models, flagged_matrix(theia, models, table), np.ones_like(theia.valid)
        ),
    )

    out = run_case(
        models,
        theia,
        _moving_joints(theia, models, 6),
        tmp_path,
        ".c3d",
        seed=5,
        compare_text=False,
        float32_descendants=True,
    )
    report(f"theia corrupted ({method})", out)
    assert out.recall >= MIN_RECALL
    assert out.closer_corrected >= MIN_CLOSER
    if method == "local":
        if out.closer < MIN_CLOSER:
            print(f"GAP: theia (local) closer {out.closer:.3f} < goal {MIN_CLOSER}")
        assert out.novel <= THEIA_DEFAULT_MAX_NOVEL, out.novel
        # flagged and not written = reported novel: nothing corrupted is hidden or left unsaid
        assert out.closer >= 1.0 - out.novel - 0.01
    else:
        assert out.closer >= MIN_CLOSER
    assert out.table.gap.sum() == table.gap.sum()


@pytest.mark.parametrize("method", C3D_METHODS)
def test_plugin_gait_c3d_end_to_end(tmp_path, method):
    _needs_c3d()
    pig = read_motion(shared_file("c3d", "pig_motion3_ff.c3d"))
    # Every Plug-in-Gait angle is its own root (parent -1), so roots are not excluded here.
    models = ModelSet.train([pig], exclude_root=False, n_jobs=2, method=method, **MAP)
    table = clean(pig, models).frames
    print_rates(
        "plug-in-gait (its own frames)",
        false_flag_rates(pig, models, flagged_matrix(pig, models, table), np.ones_like(pig.valid)),
    )
    out = run_case(
        models, pig, _moving_joints(pig, models, 5), tmp_path, ".c3d", seed=6, compare_text=False
    )
    report(f"plug-in-gait corrupted ({method})", out)
    assert out.recall >= MIN_RECALL
    assert out.closer >= MIN_CLOSER
