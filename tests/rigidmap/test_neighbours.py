"""The nearest-neighbour index in rigidmap.neighbours: brute force, antipodal ties, validation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_metrics import brute_nearest, rotation_about_z

from rigidmap import layouts, neighbours, quaternion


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
    idx, chord = neighbours._brute_force(queries, points, 4)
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
