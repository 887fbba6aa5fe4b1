"""The nearest-neighbour index in rigidmap.neighbours: brute force, antipodal ties, validation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_metrics import brute_nearest, rotation_about_z

from rigidmap import layouts, neighbours, quaternion
from tests.conftest import shared_file


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_points=st.integers(1, 60),
    n_queries=st.integers(0, 40),
    k=st.integers(1, 5),
)
def test_nearest_matches_brute_force(seed, n_points, n_queries, k):
    rng = np.random.default_rng(seed)
    points = quaternion.random(n_points, seed=rng)
    queries = quaternion.random(n_queries, seed=rng)
    k = min(k, n_points)
    idx, ang = neighbours.nearest(queries, points, k)
    _, ref_ang = brute_nearest(queries, points, k)
    if k == 1:
        assert idx.shape == ang.shape == (n_queries,)
        idx, ang = idx[:, None], ang[:, None]
    else:
        assert idx.shape == ang.shape == (n_queries, k)
    np.testing.assert_allclose(ang, ref_ang, atol=1e-9)
    # Indices may differ only between equidistant points; their angles must agree.
    chosen = quaternion.angle(queries[:, None, :], points[idx])
    np.testing.assert_allclose(chosen, ref_ang, atol=1e-9)
    for row in idx:
        assert len(set(row.tolist())) == k


def test_nearest_is_antipodal_aware_and_exact_at_zero():
    points = layouts.get("600cell", hemisphere=True)
    idx, ang = neighbours.nearest(-points, points)
    np.testing.assert_array_equal(idx, np.arange(len(points)))
    np.testing.assert_array_equal(ang, 0.0)


def test_nearest_never_returns_both_signs_of_a_point():
    """At 180° (dot 0) p and −p are equally near in the ±tree; each point must appear once per row."""
    points = np.array([[1.0, 0, 0, 0], [0, 0, 0, 1.0]])
    queries = np.array([[0, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0.6, 0.8, 0]])  # 180° from both
    idx, ang = neighbours.nearest(queries, points, k=2)
    np.testing.assert_array_equal(np.sort(idx, axis=1), [[0, 1]] * 3)
    np.testing.assert_allclose(ang, np.pi, atol=1e-7)
    # The same with a point nearer, so only the second neighbour is a tie.
    idx, ang = neighbours.nearest(np.array([[0, 0, 0.6, 0.8]]), points, k=2)
    np.testing.assert_array_equal(idx, [[1, 0]])
    np.testing.assert_allclose(
        np.degrees(ang), [[2 * np.degrees(np.arccos(0.8)), 180.0]], atol=1e-6
    )
    # Every point orthogonal to the query, k = N: all ten ± entries tie at √2.
    ortho = quaternion.random(5, seed=0) * [0, 1, 1, 1]
    ortho /= np.linalg.norm(ortho, axis=1, keepdims=True)
    idx, ang = neighbours.nearest(np.array([[1.0, 0, 0, 0]]), ortho, k=5)
    np.testing.assert_array_equal(np.sort(idx[0]), np.arange(5))
    np.testing.assert_allclose(ang, np.pi, atol=1e-7)


def test_brute_force_fallback_matches_reference():
    points = quaternion.random(40, seed=11)
    queries = quaternion.random(30, seed=12)
    idx, chord = neighbours.brute_force(queries, points, 4)
    _, ref_ang = brute_nearest(queries, points, 4)
    np.testing.assert_allclose(4 * np.arcsin(chord / 2), ref_ang, atol=1e-6)
    np.testing.assert_allclose(quaternion.angle(queries[:, None], points[idx]), ref_ang, atol=1e-9)


def test_nearest_index_reuses_its_tree_and_validates():
    index = neighbours.NearestIndex(layouts.get("superfib", 500))
    assert len(index) == 500
    q = quaternion.random(50, seed=4)
    np.testing.assert_array_equal(index.query(q)[0], neighbours.nearest(q, index.points)[0])
    with pytest.raises(ValueError, match="between 1 and 500"):
        index.query(q, k=0)
    with pytest.raises(ValueError, match="between 1 and 500"):
        index.query(q, k=501)
    with pytest.raises(ValueError, match="at least one point"):
        neighbours.NearestIndex(np.zeros((0, 4)))
    with pytest.raises(ValueError, match=r"`queries` to have shape \(n, 4\), got \(3,\)"):
        index.query(np.ones(3))


def test_nearest_known_angle():
    points = rotation_about_z([0.0, 90.0, 180.0])
    idx, ang = neighbours.nearest(rotation_about_z([30.0, 100.0, 170.0, -175.0]), points)
    np.testing.assert_array_equal(idx, [0, 1, 2, 2])
    np.testing.assert_allclose(np.degrees(ang), [30.0, 10.0, 10.0, 5.0], atol=1e-9)


# ------------------------------------------------------------------ the compiled index


def _interchangeable(points, key, a, b):
    """Whether indices ``a`` and ``b`` name points equal in coordinates and key, elementwise."""
    same = np.all(points[a] == points[b], axis=-1)
    return same if key is None else same & (key[a] == key[b])


def _assert_same_answers(points, queries, k, key=None):
    """TreeIndex answers as NearestIndex does: angles bit for bit, indices up to points equal in
    coordinates and key."""
    ref = neighbours.NearestIndex(points)
    tree = neighbours.TreeIndex(points, key)
    i0, a0 = ref.query(queries, k)
    i1, a1 = tree.query(queries, k)
    assert i1.shape == i0.shape and i1.dtype == i0.dtype
    np.testing.assert_array_equal(a1, a0)
    kk = None if key is None else np.asarray(key)
    # Interchangeable: equal as given (two points one rounding apart may normalise alike).
    assert _interchangeable(np.asarray(points, dtype=float), kk, i0, i1).all()


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_points=st.integers(1, 300),
    n_queries=st.integers(0, 60),
    k=st.integers(1, 40),
    spread=st.sampled_from([1.0, 0.05, 1e-4]),
)
def test_tree_index_answers_as_the_cktree_does(seed, n_points, n_queries, k, spread):
    rng = np.random.default_rng(seed)
    # Bunched points (a joint that barely moves) as well as spread ones, and queries near them.
    centre = quaternion.random(1, seed=rng)
    points = quaternion.multiply(
        quaternion.exp_map(spread * rng.normal(size=(n_points, 3))), centre
    )
    queries = quaternion.multiply(
        quaternion.exp_map(spread * rng.normal(size=(n_queries, 3))), centre
    )
    _assert_same_answers(points, queries, min(k, n_points))


@pytest.mark.parametrize("k", [1, 4, 32])
def test_tree_index_with_duplicates_and_ties(k):
    """Held frames (exact duplicates), copies one rounding apart (equal distances between
    different points: the reference answers those rows), both signs, and 180° queries."""
    rng = np.random.default_rng(3)
    base = quaternion.random(40, seed=rng)
    held = np.repeat(base[:5], 30, axis=0)
    nudged = base[5:10] * (1.0 + 2.0**-52)  # the same rotations, one rounding apart
    points = np.concatenate([base, held, nudged, -base[10:15]])
    queries = np.concatenate(
        [points, quaternion.random(50, seed=rng), np.array([[0.0, 1.0, 0.0, 0.0]])]
    )
    _assert_same_answers(points, queries, k)
    # A key tells duplicates apart: then only equal keys are interchangeable.
    key = rng.integers(0, 2, size=len(points)).astype(float)
    _assert_same_answers(points, queries, k, key)


def test_tree_index_on_identical_points():
    points = np.tile([[0.5, 0.5, 0.5, 0.5]], (50, 1))
    queries = quaternion.random(20, seed=1)
    for k in (1, 7, 50):
        _assert_same_answers(points, queries, k)


def test_tree_index_validates_like_nearest_index():
    tree = neighbours.TreeIndex(quaternion.random(5, seed=0))
    with pytest.raises(ValueError, match="between 1 and 5"):
        tree.query(quaternion.random(2, seed=1), k=6)
    with pytest.raises(ValueError, match="at least one point"):
        neighbours.TreeIndex(np.zeros((0, 4)))
    idx, ang = tree.query(np.zeros((0, 4)), k=3)
    assert idx.shape == ang.shape == (0, 3)


@pytest.mark.shared_data
def test_tree_index_answers_as_the_cktree_does_on_a_real_take():
    """Every joint of a real capture: the take's rotations as points, the same turned a little
    as queries (the local boundary's exemplars and a take's frames)."""
    from mocap_clean import read_motion

    motion = read_motion(shared_file("bvh", "cmu_01_01.bvh"))
    rng = np.random.default_rng(0)
    for j in range(motion.quaternions.shape[1]):
        q = motion.quaternions[:, j][motion.valid[:, j]]
        points = quaternion.align_hemisphere(q[::2], quaternion.mean(q))
        turn = quaternion.exp_map(np.radians(2.0) * rng.normal(size=(len(q), 3)))
        queries = np.concatenate([q[1::2], quaternion.multiply(turn, q)[::7]])
        key = rng.random(len(points)).round(1)
        _assert_same_answers(points, queries, 1, key)
        _assert_same_answers(points, queries[::5], 32, key)


def test_tree_index_with_distinct_keys_returns_the_cktree_indices():
    """With no two points interchangeable (a distinct key each), the indices are cKDTree's too,
    duplicates included (their equal distances go to the cKDTree)."""
    rng = np.random.default_rng(5)
    base = quaternion.random(30, seed=rng)
    points = np.concatenate([base, base[:10], np.repeat(base[10:12], 5, axis=0)])
    queries = np.concatenate([points, quaternion.random(40, seed=rng)])
    ref = neighbours.NearestIndex(points)
    tree = neighbours.TreeIndex(points, key=np.arange(len(points)))
    for k in (1, 3, 20):
        i0, a0 = ref.query(queries, k)
        i1, a1 = tree.query(queries, k)
        np.testing.assert_array_equal(i1, i0)
        np.testing.assert_array_equal(a1, a0)
