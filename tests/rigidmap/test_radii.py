"""Tests of the compiled interior radii against Qhull (scipy's ConvexHull), the reference."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull, QhullError

from rigidmap import limits
from rigidmap import quaternion as quat
from rigidmap.boundary import _radii, calibration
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
