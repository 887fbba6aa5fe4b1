"""Tests of the compiled interior radii against Qhull (scipy's ConvexHull), the reference."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull, QhullError

from rigidmap import limits
from rigidmap import quaternion as quat
from rigidmap.boundary import _leaveout, _radii, calibration
from rigidmap.boundary.hull import tangent_rows
from rigidmap.neighbours import NearestIndex

#: Agreement with Qhull, relative to the neighbourhood's size: both compute the facet planes of
#: the same hull from the same vertices, so they differ by rounding only.
TOL = 1e-12


def qhull_radius(P: np.ndarray) -> float:
    """The reference: the smallest facet offset of Qhull's hull, 0 outside or flat."""
    try:
        eq = ConvexHull(P).equations
    except QhullError:
        return 0.0
    return max(0.0, float((-eq[:, 3]).min()))


def qhull_radii(points: np.ndarray, index: NearestIndex, k: int) -> np.ndarray:
    """Interior radii as computed before the compiled hulls: one Qhull call per exemplar."""
    n = points.shape[0]
    idx, _ = index.query(points, k=k + 1)
    others = calibration._drop_self(idx.reshape(n, k + 1), k)
    P = np.empty((k, 3))
    out = np.zeros(n)
    for i in range(n):
        tangent_rows(points[i], points, others[i], P)
        out[i] = qhull_radius(P)
    return out


def compiled_radius(P: np.ndarray) -> float:
    k = P.shape[0]
    f = 4 + k * k
    return _radii.interior_radius(
        np.ascontiguousarray(P, dtype=np.float64),
        np.empty((f, 3), dtype=np.int64),
        np.empty((f, 4)),
        np.zeros(f, dtype=np.bool_),
        np.full((k, k), -1, dtype=np.int64),
        np.zeros(f, dtype=np.bool_),
    )


@pytest.mark.parametrize("seed", range(20))
def test_random_clouds_match_qhull(seed):
    rng = np.random.default_rng(seed)
    k = int(rng.integers(4, 48))
    P = rng.normal(size=(k, 3)) * rng.uniform(1e-4, 1.0, size=3) + rng.normal(scale=0.3, size=3)
    assert abs(compiled_radius(P) - qhull_radius(P)) <= TOL * np.abs(P).sum(axis=1).max()


def test_hulls_left_to_qhull_are_rare():
    rng = np.random.default_rng(7)
    clouds = [rng.normal(size=(32, 3)) * [1.0, 0.3, 10 ** rng.uniform(-5, 0)] for _ in range(500)]
    left = sum(np.isnan(compiled_radius(P)) for P in clouds)
    assert left <= 10


def test_known_radius_of_a_cube_and_an_octahedron():
    cube = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    assert compiled_radius(cube * 0.2) == pytest.approx(0.2, abs=1e-15)
    octa = np.concatenate([np.eye(3), -np.eye(3)])
    assert compiled_radius(octa) == pytest.approx(1.0 / np.sqrt(3.0), abs=1e-15)
    # Shifted so that the origin is outside: no interior ball.
    assert compiled_radius(octa + np.array([2.0, 0.0, 0.0])) == 0.0


def test_flat_and_duplicate_points():
    rng = np.random.default_rng(3)
    flat = np.zeros((20, 3))
    flat[:, :2] = rng.normal(size=(20, 2))
    assert compiled_radius(flat) == 0.0
    line = np.outer(rng.normal(size=12), [1.0, 2.0, -1.0])
    assert compiled_radius(line) == 0.0
    assert compiled_radius(np.ones((8, 3))) == 0.0
    cloud = rng.normal(size=(10, 3))
    dup = np.concatenate([cloud, cloud[:6], cloud[:3]])
    assert compiled_radius(dup) == pytest.approx(qhull_radius(cloud), abs=1e-14)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    k=st.integers(4, 40),
    thin=st.floats(1e-6, 1.0),
)
def test_thin_clouds_match_qhull(seed, k, thin):
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(k, 3)) * [1.0, 0.5, thin]
    r = compiled_radius(P)
    if not np.isnan(r):
        assert abs(r - qhull_radius(P)) <= TOL * np.abs(P).sum(axis=1).max()


@pytest.mark.parametrize("region", ["cone", "twist"])
def test_interior_radii_match_qhull_on_limb_samples(region):
    lim = (
        limits.SwingCone((0.0, 0.0, 1.0), 60.0)
        if region == "cone"
        else limits.EllipticalCone((0.0, 0.0, 1.0), (70.0, 30.0), twist_deg=(-30.0, 30.0))
    )
    pts = limits.sample_virtual_limb(1500, lim, "valid", seed=4).quaternions
    pts = quat.align_hemisphere(pts, quat.mean(pts))
    index = NearestIndex(pts)
    got = calibration.interior_radii(pts, index, 32)
    want = qhull_radii(pts, index, 32)
    assert np.isfinite(got).all()
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)


def test_one_dof_samples_have_no_interior():
    angles = np.radians(np.linspace(-40.0, 40.0, 400))
    pts = np.stack([np.cos(angles / 2), np.sin(angles / 2), 0 * angles, 0 * angles], axis=1)
    index = NearestIndex(pts)
    assert (calibration.interior_radii(pts, index, 16) == 0.0).all()


# ------------------------------------------------------------------ leave-out neighbours


def _tree_outside(index, ids, queries, rows, blocks, k, fetch):
    """The reference: ``fetch`` nearest by the tree, the block dropped, the first ``k`` kept."""
    idx, _ = index.query(queries, k=fetch)
    idx = idx.reshape(len(rows), fetch)
    keep = ~calibration._in_block(blocks, ids[idx], rows)
    return calibration._first_kept(idx, keep, k), keep.sum(axis=1)


@pytest.mark.parametrize(
    ("spread", "groups", "timed", "n"),
    [
        (30.0, None, False, 900),
        (30.0, 3, True, 900),
        (60.0, 2, False, 900),
        (170.0, 2, True, 900),
        # Few points spread wide: the farthest neighbours are a right angle away (the tree's rule)
        (170.0, None, False, 120),
        (170.0, 2, True, 120),
        (360.0, 2, False, 60),  # uniformly random rotations
    ],
)
def test_leave_out_neighbours_match_the_tree(spread, groups, timed, n):
    rng = np.random.default_rng(int(spread) + (groups or 0) + n)
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    half = np.radians(rng.uniform(0.0, spread, size=n))[:, None] / 2.0
    pts = np.concatenate([np.cos(half), np.sin(half) * axis], axis=1)
    if spread == 360.0:
        pts = quat.random(n, seed=rng)
    pts[n // 2 : n // 2 + 10] = pts[n // 2 - 10 : n // 2]  # duplicated frames
    pts = quat.align_hemisphere(pts, quat.mean(pts))
    codes = None if groups is None else rng.integers(0, groups, size=n)
    times = np.arange(n) / 120.0 if timed else None
    blocks = calibration.leave_out_blocks(n, codes, times, 0.5, 0.5)
    index = NearestIndex(pts)
    rows = np.sort(rng.choice(n, size=min(n, 300), replace=False))
    block_max = 60 if timed else int(np.bincount(blocks.codes).max())
    k = 24
    fetch = min(n, k + block_max)
    kept, enough = calibration._nearest_outside(
        index, np.arange(n), pts[rows], rows, blocks, k, fetch, 6
    )
    want, outside = _tree_outside(index, np.arange(n), pts[rows], rows, blocks, k, fetch)
    # Duplicated points tie; either copy gives the same hull, so compare the points.
    np.testing.assert_array_equal(index.points[kept], index.points[want])
    np.testing.assert_array_equal(enough, outside >= 6)
    # A subset of the points, as the boundary shell is.
    sub = np.flatnonzero(rng.random(n) < 0.4)
    sindex = NearestIndex(pts[sub])
    fetch = min(sub.size, k + block_max)
    kept, enough = calibration._nearest_outside(sindex, sub, pts[rows], rows, blocks, k, fetch, 6)
    want, outside = _tree_outside(sindex, sub, pts[rows], rows, blocks, k, fetch)
    np.testing.assert_array_equal(sindex.points[kept], sindex.points[want])
    np.testing.assert_array_equal(enough, outside >= 6)


def test_leave_out_rows_a_right_angle_away_use_the_tree():
    # Four mutually orthogonal quaternions: the farthest neighbour of each is at chord √2, where
    # the tree query switches to its own rule; the scan hands those rows back to it.
    rng = np.random.default_rng(11)
    pts = np.concatenate([np.eye(4), quat.normalize(np.eye(4)[0] + 0.1 * rng.normal(size=(6, 4)))])
    n = len(pts)
    blocks = calibration.leave_out_blocks(n, None, None, 0.5, 0.5)
    index = NearestIndex(pts)
    rows = np.arange(n)
    kept, _ = calibration._nearest_outside(index, rows, pts, rows, blocks, 3, n)
    want, _ = _tree_outside(index, rows, pts, rows, blocks, 3, n)
    np.testing.assert_array_equal(index.points[kept], index.points[want])
    _, _, near = _leaveout.leave_out_neighbours(
        index.points, pts, rows, rows, blocks.codes, blocks.times, blocks.half, False, 3
    )
    assert (near[:4] < n).all()
