"""Cleaned outputs pinned bitwise to digests recorded before the search structures became lazy.

The digests were made by :func:`digest` below on the tree before that change (run it with
``PYTHONPATH`` at another checkout to record new ones): a model trained on the fixtures (and on a
real take), a take cleaned with it, and the sha256 of the cleaned rotations, of the report's
validity, correction and distance columns, and of the maps' validity and correction of
take-like queries.

Re-recorded when far inputs began to be landed toward their nearest boundary-shell exemplars
(:func:`rigidmap.boundary.landing.far_landing`): the cleaned takes are unchanged bit for bit; the
maps' corrections of the take-like queries moved (3,240 of 7,699 rows, median 1.4°).

Re-recorded (``fixtures`` only) when the local method's map began to learn its weights from at
most 1,000 of a joint's patterns (``map_patterns``; the fixtures give 1,200): the cleaned
rotations, the report's columns and the local maps' test, distance and correction are unchanged
bit for bit; the paper's test of the local maps (``without_boundary().is_valid``, the last
update) moved on 162 of 12,000 rows, as the weights it tests against are those of another
training. With ``map_patterns=None`` the old digest is reproduced. ``cmu`` (688 patterns a joint)
is unchanged.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import shared_file

ROOT = Path(__file__).resolve().parents[2]

PINNED = {
    "fixtures": "0150d32b633036e0e7381b6e7f2cd697195332b10e685714961a665043046325",
    "cmu": "fe309b76ecf4fd7a42b06aab2a1085359fbea2f82e1f11ffdec1eb1737e027d8",
}


def digest(
    train: list[Path],
    takes: list[Path],
    rate: float | None = None,
    aliases: dict[str, str] | None = None,
) -> str:
    """sha256 of everything a model of ``train`` does to ``takes`` (see the module docstring)."""
    from lab.glitches import resample
    from mocap_clean import ModelSet, clean, read_motion
    from rigidmap import quaternion as Q

    def read(path: Path):
        m = read_motion(path)
        return m if rate is None else resample(m, rate)

    models = ModelSet.train([read(p) for p in train], seed=0, n_nodes=300, max_epochs=10)
    h = hashlib.sha256()
    rng = np.random.default_rng(0)
    for path in takes:
        motion = read(path)
        result = clean(motion, models, aliases=aliases)
        h.update(np.ascontiguousarray(result.motion.quaternions).tobytes())
        for col in ("distance", "valid", "novel", "corrected", "unresolved", "correction_deg"):
            h.update(np.ascontiguousarray(np.asarray(result.frames[col])).tobytes())
        names = models.check(motion, aliases=aliases)
        columns = models.joint_indices(motion, names, aliases=aliases)
        for name, j in zip(names, columns, strict=True):
            jm = models[name]
            q = motion.quaternions[:, j][motion.valid[:, j]]
            turn = Q.exp_map(np.radians(20.0) * rng.normal(size=(len(q), 3)))
            q = jm.align(np.concatenate([q, Q.multiply(turn, q)]))
            h.update(jm.map.is_valid(q).tobytes())
            h.update(jm.map.distance(q).tobytes())
            res = jm.map.correct(q[~jm.map.is_valid(q)])
            h.update(np.ascontiguousarray(res.quaternions).tobytes())
            h.update(jm.map.without_boundary().is_valid(q).tobytes())
    return h.hexdigest()


def fixtures_digest() -> str:
    train = sorted((ROOT / "fixtures" / "train").glob("*.bvh"))
    return digest(train, sorted((ROOT / "fixtures" / "takes").glob("*.bvh")))


def cmu_digest(train: Path, take: Path) -> str:
    # The CMU conversion of 12_01 names the finger joints differently.
    aliases = {"LeftHandIndex1": "LFingers", "RightHandIndex1": "RFingers"}
    return digest([train], [take], rate=30.0, aliases=aliases)


@pytest.mark.slow
def test_fixture_outputs_are_pinned():
    assert fixtures_digest() == PINNED["fixtures"]


@pytest.mark.slow
@pytest.mark.shared_data
def test_real_take_outputs_are_pinned():
    train = shared_file("bvh", "cmu_01_01.bvh")
    take = shared_file("bvh", "cmu_12_01_walk.bvh")
    assert cmu_digest(train, take) == PINNED["cmu"]
