"""Tests of rigidmap.limits: swing–twist, cones, unions, the sampler and the cone fit."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from rigidmap import limits
from rigidmap import quaternion as Q

# ---------------------------------------------------------------------------------------------
# helpers and strategies
# ---------------------------------------------------------------------------------------------

finite = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
quats = st.tuples(finite, finite, finite, finite).filter(lambda v: np.linalg.norm(v) > 0.1)
axes = st.tuples(finite, finite, finite).filter(lambda v: np.linalg.norm(v) > 0.1)


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def about(axis, angle) -> np.ndarray:
    """Quaternion of a rotation by ``angle`` (radians) about ``axis``."""
    axis = unit(axis)
    angle = np.asarray(angle, dtype=float)[..., None]
    return np.concatenate([np.cos(angle / 2), np.sin(angle / 2) * axis], axis=-1)


def perpendicular(a) -> np.ndarray:
    a = unit(a)
    h = np.eye(3)[int(np.argmin(np.abs(a)))]
    return unit(np.cross(a, h))


def same_rotation(p, q, atol=1e-12) -> bool:
    return bool(np.all(Q.angle(p, q) <= atol))


AXIS = unit([0.2, -0.4, 0.9])
CENTRE = unit([0.9, 0.2, -0.3, 0.25])


# ---------------------------------------------------------------------------------------------
# swing–twist decomposition
# ---------------------------------------------------------------------------------------------


@settings(max_examples=300, deadline=None)
@given(quats, axes)
def test_swing_twist_reconstructs_and_has_the_right_axes(qv, av):
    q = unit(qv)
    a = unit(av)
    swing, twist = limits.swing_twist(q, a)
    np.testing.assert_allclose(Q.multiply(swing, twist), q, atol=1e-12)  # q itself, not only ±q
    assert abs(swing[1:] @ a) < 1e-12  # swing axis ⟂ bone axis
    assert np.linalg.norm(np.cross(twist[1:], a)) < 1e-12  # twist about the bone axis
    assert swing[0] >= 0.0
    np.testing.assert_allclose(np.linalg.norm(swing), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(twist), 1.0, atol=1e-12)
    # swing angle = angle between the axis and the bone direction, = rotation angle of the swing
    bone = Q.rotate(q, a)
    phi = limits.swing_angle(q, a)
    assert abs(phi - np.arccos(np.clip(bone @ a, -1, 1))) < 1e-7
    assert abs(phi - Q.angle(swing, Q.identity(()))) < 1e-12
    np.testing.assert_allclose(Q.rotate(swing, a), bone, atol=1e-12)
    # signed twist angle = the twist's rotation about +a, shortest form
    tau = limits.twist_angle(q, a)
    assert -np.pi <= tau <= np.pi
    assert same_rotation(about(a, tau), twist)
    # the sign of q does not matter
    assert limits.swing_angle(-q, a) == pytest.approx(phi, abs=1e-15)
    assert (
        limits.twist_angle(-q, a) == pytest.approx(tau, abs=1e-12) or abs(abs(tau) - np.pi) < 1e-9
    )


@pytest.mark.parametrize("alpha", [-2.5, -0.3, 0.0, 0.7, 3.0])
@pytest.mark.parametrize("beta", [0.0, 0.4, 1.5, 3.0])
def test_swing_twist_recovers_known_parts(alpha, beta):
    e = perpendicular(AXIS)
    e = Q.rotate(about(AXIS, 0.9), e)  # some swing axis ⟂ AXIS
    twist = about(AXIS, alpha)
    swing = about(e, beta)
    q = Q.multiply(swing, twist)
    s, t = limits.swing_twist(q, AXIS)
    np.testing.assert_allclose(s, swing, atol=1e-12)
    np.testing.assert_allclose(t, twist, atol=1e-12)
    assert limits.swing_angle(q, AXIS) == pytest.approx(beta, abs=1e-12)
    assert limits.twist_angle(q, AXIS) == pytest.approx(alpha, abs=1e-12)


def test_swing_twist_singular_case_is_deterministic():
    a = np.array([0.0, 0.0, 1.0])
    q = np.array([[0.0, 1.0, 0.0, 0.0], [0.0, -0.6, 0.8, 0.0], [-0.0, 0.0, -1.0, 0.0]])
    swing, twist = limits.swing_twist(q, a)
    np.testing.assert_array_equal(twist, np.tile([1.0, 0.0, 0.0, 0.0], (3, 1)))
    np.testing.assert_allclose(swing, q, atol=0)
    np.testing.assert_array_equal(limits.twist_angle(q, a), 0.0)
    np.testing.assert_allclose(limits.swing_angle(q, a), np.pi)
    s2, t2 = limits.swing_twist(q, a)
    np.testing.assert_array_equal(s2, swing)
    np.testing.assert_array_equal(t2, twist)


@pytest.mark.parametrize("eps", [1e-3, 1e-8, 1e-14, 1e-90, 1e-200, 0.0])
def test_swing_twist_near_the_singular_case(eps):
    # Bone pointing almost exactly backwards: (w, v·axis) ≈ 0. The decomposition stays exact.
    u = perpendicular(AXIS)
    q = np.array([eps, *(u + 0.7 * eps * AXIS)])
    q = q / np.linalg.norm(q)
    swing, twist = limits.swing_twist(q, AXIS)
    np.testing.assert_allclose(Q.multiply(swing, twist), q, atol=1e-12)
    assert abs(swing[1:] @ AXIS) < 1e-12
    assert np.linalg.norm(np.cross(twist[1:], AXIS)) < 1e-12
    assert limits.swing_angle(q, AXIS) == pytest.approx(np.pi, abs=3 * eps + 1e-15)
    cone = limits.SwingCone(AXIS, 60)
    p = cone.project(q)
    assert cone.is_valid(p)
    assert cone.distance(q) == pytest.approx(np.pi - cone.range, abs=3 * eps + 1e-12)


def test_swing_twist_vectorised_and_normalises():
    q = Q.random((5, 7), seed=3) * 3.0
    s, t = limits.swing_twist(q, AXIS)
    assert s.shape == t.shape == (5, 7, 4)
    assert limits.swing_angle(q, AXIS).shape == (5, 7)
    np.testing.assert_allclose(Q.multiply(s, t), Q.normalize(q), atol=1e-12)


def test_bad_inputs_raise_value_error():
    with pytest.raises(ValueError, match="shape"):
        limits.swing_twist(np.ones((3, 3)), AXIS)
    with pytest.raises(ValueError, match="axis"):
        limits.swing_angle(Q.random(2), (0, 0, 0))
    with pytest.raises(ValueError, match="NaN"):
        limits.SwingCone().is_valid([np.nan, 0, 0, 1])
    with pytest.raises(ValueError, match="range_deg"):
        limits.SwingCone(range_deg=0)
    with pytest.raises(ValueError, match="twist_deg"):
        limits.SwingCone(twist_deg=(30, -30))
    with pytest.raises(ValueError, match="parallel"):
        limits.EllipticalCone((0, 0, 1), (40, 20), reference=(0, 0, 2))
    with pytest.raises(ValueError, match="range_deg"):
        limits.EllipticalCone((0, 0, 1), (40, 200))
    with pytest.raises(ValueError, match="limits"):
        limits.UnionLimit([])


# ---------------------------------------------------------------------------------------------
# SwingCone: is_valid and project
# ---------------------------------------------------------------------------------------------

CONES = [
    limits.SwingCone(range_deg=90),
    limits.SwingCone(AXIS, 30),
    limits.SwingCone(AXIS, 120, centre=CENTRE),
    limits.SwingCone(AXIS, 60, twist_deg=45, centre=CENTRE),
    limits.SwingCone((1, 0, 0), 90, twist_deg=(-10, 70)),
]


@pytest.mark.parametrize("cone", CONES, ids=repr)
def test_is_valid_matches_swing_and_twist_angles(cone):
    q = Q.random(20000, seed=11)
    r = Q.multiply(Q.conjugate(cone.centre), q)
    phi = limits.swing_angle(r, cone.axis)
    tau = limits.twist_angle(r, cone.axis)
    expect = phi <= cone.range + 1e-9
    if cone.twist is not None:
        expect &= (tau >= cone.twist[0] - 1e-9) & (tau <= cone.twist[1] + 1e-9)
    np.testing.assert_array_equal(cone.is_valid(q), expect)
    np.testing.assert_array_equal(cone.is_valid(-q), expect)
    assert 0.05 < expect.mean() < 0.95


@pytest.mark.parametrize("cone", CONES, ids=repr)
def test_project_is_valid_idempotent_and_leaves_valid_inputs_unchanged(cone):
    q = Q.random(20000, seed=12)
    valid = cone.is_valid(q)
    p = cone.project(q)
    assert cone.is_valid(p).all()
    np.testing.assert_array_equal(p[valid], q[valid])  # bit for bit
    np.testing.assert_array_equal(cone.project(p), p)  # idempotent, exactly
    np.testing.assert_allclose(np.linalg.norm(p, axis=-1), 1.0, atol=1e-12)
    assert (np.sum(p * q, axis=-1) >= 0).all()  # sign-aligned with the input
    assert same_rotation(cone.project(-q), p)  # sign-agnostic
    # corrected rows sit on the boundary of the swing region (or at the twist bound only)
    phi, tau = cone.swing_twist_angles(p[~valid])
    phi0, tau0 = cone.swing_twist_angles(q[~valid])
    np.testing.assert_allclose(phi, np.minimum(phi0, cone.range), atol=1e-9)
    if cone.twist is None:
        expect_tau = tau0
    else:
        lo, hi = cone.twist
        gap = lambda x, b: np.abs((x - b + np.pi) % (2 * np.pi) - np.pi)  # noqa: E731
        nearer = np.where(gap(tau0, hi) < gap(tau0, lo), hi, lo)
        expect_tau = np.where((tau0 >= lo) & (tau0 <= hi), tau0, nearer)
    np.testing.assert_allclose(tau, expect_tau, atol=1e-9)


@pytest.mark.parametrize("cone", CONES[:3], ids=repr)
def test_project_keeps_swing_direction_and_twist(cone):
    q = Q.random(5000, seed=13)
    bad = ~cone.is_valid(q)
    q = q[bad]
    p = cone.project(q)
    r_q = Q.multiply(Q.conjugate(cone.centre), q)
    r_p = Q.multiply(Q.conjugate(cone.centre), p)
    s_q, t_q = limits.swing_twist(r_q, cone.axis)
    s_p, t_p = limits.swing_twist(r_p, cone.axis)
    assert same_rotation(t_q, t_p, atol=1e-9)
    u_q = s_q[:, 1:] / np.linalg.norm(s_q[:, 1:], axis=-1, keepdims=True)
    u_p = s_p[:, 1:] / np.linalg.norm(s_p[:, 1:], axis=-1, keepdims=True)
    np.testing.assert_allclose(u_p, u_q, atol=1e-9)


twist_bounds = st.one_of(
    st.none(),
    st.floats(0.0, 180.0),
    st.tuples(st.floats(-180.0, 180.0), st.floats(-180.0, 180.0)).map(lambda t: tuple(sorted(t))),
)


@st.composite
def random_limits(draw):
    axis = draw(axes)
    twist = draw(twist_bounds)
    centre = unit(draw(quats))
    if draw(st.booleans()):
        return limits.SwingCone(axis, draw(st.floats(1.0, 180.0)), twist, centre=centre)
    ref = draw(axes.filter(lambda r: np.linalg.norm(np.cross(unit(r), unit(axis))) > 0.05))
    ab = (draw(st.floats(1.0, 180.0)), draw(st.floats(1.0, 180.0)))
    return limits.EllipticalCone(axis, ab, twist, reference=ref, centre=centre)


@settings(max_examples=60, deadline=None)
@given(random_limits(), st.integers(0, 2**32 - 1))
def test_projection_properties_on_random_limits(limit, seed):
    q = Q.random(500, seed=seed)
    valid = limit.is_valid(q)
    p = limit.project(q)
    assert limit.is_valid(p).all()
    np.testing.assert_array_equal(p[valid], q[valid])
    np.testing.assert_array_equal(limit.project(p), p)
    assert (np.sum(p * q, axis=-1) >= 0).all()
    assert same_rotation(limit.project(-q), p, atol=1e-9)
    np.testing.assert_array_equal(limit.is_valid(-q), valid)


def test_bounded_twist_is_clamped_to_the_nearer_bound_on_the_circle():
    cone = limits.SwingCone((0, 0, 1), 90, twist_deg=(-30, 30))
    tau = np.radians([50.0, -100.0, 170.0, -170.0, 180.0])
    q = about((0, 0, 1), tau)
    got = np.degrees(limits.twist_angle(cone.project(q), (0, 0, 1)))
    # 170° is 140° from +30 but 160° from −30 (through ±180°); −170° the mirror image.
    np.testing.assert_allclose(got, [30.0, -30.0, 30.0, -30.0, -30.0], atol=1e-9)


def test_twist_bound_at_180_degrees_is_circular():
    # +180° and −180° are one twist: a rotation twisted by exactly ±180° is inside (0, 180).
    cone = limits.SwingCone((0, 0, 1), 1, twist_deg=(0, 180), centre=about((0, 0, 1), np.pi / 2))
    q = Q.multiply(cone.centre, about((0, 0, 1), np.array([np.pi, -np.pi, np.pi - 1e-12])))
    assert cone.is_valid(q).all()
    assert not cone.is_valid(Q.multiply(cone.centre, about((0, 0, 1), -0.1)))


def test_centre_moves_the_cone():
    base = limits.SwingCone(AXIS, 50, twist_deg=(-20, 60))
    moved = limits.SwingCone(AXIS, 50, twist_deg=(-20, 60), centre=CENTRE)
    q = Q.random(5000, seed=14)
    local = Q.multiply(Q.conjugate(CENTRE), q)
    np.testing.assert_array_equal(moved.is_valid(q), base.is_valid(local))
    assert same_rotation(moved.project(q), Q.multiply(CENTRE, base.project(local)), atol=1e-12)
    assert moved.is_valid(CENTRE) and moved.is_valid(-CENTRE)


# ---------------------------------------------------------------------------------------------
# With the twist free, project is the geodesically nearest valid rotation (brute force)
# ---------------------------------------------------------------------------------------------


def _local_refinement(centre_q, n, radius, seed):
    """``n`` rotations within ``radius`` radians of ``centre_q`` (uniform direction and radius)."""
    rng = np.random.default_rng(seed)
    v = rng.standard_normal((n, 3))
    v *= (radius * rng.random(n) / np.linalg.norm(v, axis=-1))[:, None]
    return Q.multiply(Q.exp_map(v), centre_q)


def _nearest_valid_by_brute_force(cone, q, pool, seed, candidate):
    """Smallest rotation angle from ``q`` to valid rotations: a dense pool plus local refinement
    around ``candidate`` and around the best pool point."""
    d_pool = Q.angle(q, pool)
    best = pool[np.argmin(d_pool)]
    d_best = d_pool.min()
    for k, radius in enumerate([np.radians(5.0), np.radians(0.5), np.radians(0.05), 1e-4]):
        for cand in (candidate, best):
            x = _local_refinement(cand, 20000, radius, seed + 10 * k)
            x = x[cone.is_valid(x)]
            if x.size:
                d = Q.angle(q, x)
                if d.min() < d_best:
                    d_best, best = d.min(), x[np.argmin(d)]
    return d_best


FREE_CONES = [
    limits.SwingCone(range_deg=90),
    limits.SwingCone(AXIS, 35, centre=CENTRE),
    limits.SwingCone((1, 0, 0), 140),
]


@pytest.mark.parametrize("cone", FREE_CONES, ids=repr)
def test_project_with_free_twist_is_the_nearest_valid_rotation(cone):
    pool = limits.sample_virtual_limb(200_000, cone, "valid", seed=21).quaternions
    bad = limits.sample_virtual_limb(6, cone, "invalid", seed=22).quaternions
    for i, q in enumerate(bad):
        p = cone.project(q)
        d_proj = float(Q.angle(q, p))
        # the closed form: geodesic distance to the cone = swing − range
        assert cone.distance(q) == pytest.approx(d_proj, abs=1e-12)
        assert d_proj == pytest.approx(
            limits.swing_angle(Q.multiply(Q.conjugate(cone.centre), q), cone.axis) - cone.range,
            abs=1e-12,
        )
        d_brute = _nearest_valid_by_brute_force(cone, q, pool, 100 + i, p)
        # nothing valid is nearer than the projection (tolerance: VALID_TOL of the test)
        assert d_brute >= d_proj - 2e-9
        # and the search is dense enough to get close to it, so the check has teeth
        assert d_brute <= d_proj + np.radians(0.01)


def test_brute_force_check_detects_a_wrong_correction():
    # Negative control: corrections that are valid but not the nearest (twist turned by 10°, or the
    # swing direction turned by 10° about the axis); the same search, refining around the wrong
    # candidate instead of the projection, must find something nearer.
    cone = FREE_CONES[0]
    pool = limits.sample_virtual_limb(200_000, cone, "valid", seed=21).quaternions
    q = limits.sample_virtual_limb(1, cone, "invalid", seed=23).quaternions[0]
    turn = about(cone.axis, np.radians(10.0))
    p = cone.project(q)
    for wrong in (Q.multiply(p, turn), Q.multiply(turn, Q.multiply(p, Q.conjugate(turn)))):
        assert cone.is_valid(wrong)
        d_wrong = float(Q.angle(q, wrong))
        assert d_wrong > float(Q.angle(q, p)) + np.radians(0.1)
        d_brute = _nearest_valid_by_brute_force(cone, q, pool, 7, wrong)
        assert d_brute < d_wrong - np.radians(0.05)


# ---------------------------------------------------------------------------------------------
# EllipticalCone
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("twist", [None, (-25.0, 40.0)])
def test_elliptical_cone_with_equal_axes_is_the_circular_cone(twist):
    circ = limits.SwingCone(AXIS, 70, twist, centre=CENTRE)
    ell = limits.EllipticalCone(AXIS, (70, 70), twist, reference=(1, 1, 0), centre=CENTRE)
    q = Q.random(20000, seed=31)
    np.testing.assert_array_equal(ell.is_valid(q), circ.is_valid(q))
    np.testing.assert_allclose(ell.project(q), circ.project(q), atol=1e-12)
    assert ell.volume_fraction() == pytest.approx(circ.volume_fraction(), rel=1e-12)


def test_elliptical_is_valid_matches_the_ellipse_in_the_swing_vector_plane():
    ell = limits.EllipticalCone(AXIS, (80, 25), reference=(1, 0, 0), centre=CENTRE)
    q = Q.random(20000, seed=32)
    swing, _ = limits.swing_twist(Q.multiply(Q.conjugate(CENTRE), q), AXIS)
    vec = Q.log_map(swing)
    e1 = unit(np.array([1.0, 0, 0]) - AXIS[0] * AXIS)
    e2 = np.cross(AXIS, e1)
    x, y = vec @ e1, vec @ e2
    np.testing.assert_allclose(vec @ AXIS, 0.0, atol=1e-12)
    inside = (x / np.radians(80)) ** 2 + (y / np.radians(25)) ** 2 <= 1 + 1e-9
    np.testing.assert_array_equal(ell.is_valid(q), inside)
    np.testing.assert_allclose(ell.swing_coordinates(q), np.stack([x, y], -1), atol=1e-12)
    assert 0.05 < inside.mean() < 0.5


def test_nearest_on_ellipse_against_dense_boundary_search():
    a, b = 1.3, 0.35
    rng = np.random.default_rng(33)
    pts = rng.uniform(-3, 3, (300, 2))
    pts = np.concatenate([pts, [[2.0, 0.0], [0.0, -1.0], [-0.0, 3.0], [1e-9, 2.0], [3.0, 1e-12]]])
    pts = pts[(pts[:, 0] / a) ** 2 + (pts[:, 1] / b) ** 2 > 1]
    x, y = limits.nearest_on_ellipse(pts[:, 0], pts[:, 1], a, b)
    np.testing.assert_allclose((x / a) ** 2 + (y / b) ** 2, 1.0, atol=1e-12)
    d = np.hypot(pts[:, 0] - x, pts[:, 1] - y)
    theta = np.linspace(0, 2 * np.pi, 200_001)
    bx, by = a * np.cos(theta), b * np.sin(theta)
    for (px, py), di in zip(pts, d, strict=True):
        d_brute = np.hypot(bx - px, by - py).min()
        assert di <= d_brute + 1e-12
        assert di >= d_brute - 1e-7  # the dense search is within its spacing of the optimum
    # inside points are returned unchanged
    xi, yi = limits.nearest_on_ellipse([0.1, -0.5], [0.1, 0.0], a, b)
    np.testing.assert_array_equal(xi, [0.1, -0.5])
    np.testing.assert_array_equal(yi, [0.1, 0.0])


@pytest.mark.parametrize("twist", [None, 30.0])
def test_elliptical_project(twist):
    ell = limits.EllipticalCone(AXIS, (90, 20), twist, reference=(0, 1, 0), centre=CENTRE)
    q = Q.random(20000, seed=34)
    valid = ell.is_valid(q)
    p = ell.project(q)
    assert ell.is_valid(p).all()
    np.testing.assert_array_equal(p[valid], q[valid])
    np.testing.assert_array_equal(ell.project(p), p)
    # swing lands on the ellipse at its chart-nearest point; twist kept when within bounds
    c0 = ell.swing_coordinates(q[~valid])
    c1 = ell.swing_coordinates(p[~valid])
    a, b = ell.semi_axes
    swing_bad = (c0[:, 0] / a) ** 2 + (c0[:, 1] / b) ** 2 > 1 + 1e-9
    xr, yr = limits.nearest_on_ellipse(c0[swing_bad, 0], c0[swing_bad, 1], a, b)
    np.testing.assert_allclose(c1[swing_bad], np.stack([xr, yr], -1), atol=1e-9)
    tau0 = ell.swing_twist_angles(q[~valid])[1]
    tau1 = ell.swing_twist_angles(p[~valid])[1]
    if twist is None:
        np.testing.assert_allclose(tau1, tau0, atol=1e-9)
    else:
        np.testing.assert_allclose(tau1, np.clip(tau0, -np.radians(30), np.radians(30)), atol=1e-9)


# ---------------------------------------------------------------------------------------------
# UnionLimit
# ---------------------------------------------------------------------------------------------


def _union():
    c1 = limits.SwingCone((0, 0, 1), 30, centre=about((1, 0, 0), 0.9))
    c2 = limits.EllipticalCone((0, 0, 1), (40, 15), twist_deg=50, centre=about((0, 1, 0), -1.1))
    return limits.UnionLimit([c1, c2]), c1, c2


def test_union_validity_and_projection():
    union, c1, c2 = _union()
    q = Q.random(20000, seed=41)
    v1, v2 = c1.is_valid(q), c2.is_valid(q)
    valid = union.is_valid(q)
    np.testing.assert_array_equal(valid, v1 | v2)
    assert v1.any() and v2.any()
    p = union.project(q)
    assert union.is_valid(p).all()
    np.testing.assert_array_equal(p[valid], q[valid])
    np.testing.assert_array_equal(union.project(p), p)
    d = Q.angle(q, p)
    d1, d2 = Q.angle(q, c1.project(q)), Q.angle(q, c2.project(q))
    np.testing.assert_allclose(d[~valid], np.minimum(d1, d2)[~valid], atol=1e-12)
    # both members are used as targets: the region really is non-convex
    assert c1.is_valid(p[~valid]).any() and c2.is_valid(p[~valid]).any()
    assert union.distance(q[valid]).max() == 0.0


def test_union_sampler_and_centre():
    union, _, _ = _union()
    assert union.centre[0] >= 0 and abs(np.linalg.norm(union.centre) - 1) < 1e-12
    s = limits.sample_virtual_limb(2000, union, "mixed", seed=42)
    np.testing.assert_array_equal(union.is_valid(s.quaternions), s.valid)
    assert (s.quaternions @ union.centre >= 0).all()


# ---------------------------------------------------------------------------------------------
# sampler
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["valid", "invalid", "mixed"])
def test_sampler_counts_truth_hemisphere_and_seeds(kind):
    cone = limits.SwingCone(AXIS, 90, twist_deg=(-60, 90), centre=CENTRE)
    s = limits.sample_virtual_limb(3001, cone, kind, seed=5, fraction_valid=0.3)
    assert s.quaternions.shape == (3001, 4) and s.valid.shape == (3001,)
    np.testing.assert_allclose(np.linalg.norm(s.quaternions, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_array_equal(cone.is_valid(s.quaternions), s.valid)
    assert (s.quaternions @ cone.centre >= 0).all()
    expected_valid = {"valid": 3001, "invalid": 0, "mixed": round(3001 * 0.3)}[kind]
    assert s.valid.sum() == expected_valid
    again = limits.sample_virtual_limb(3001, cone, kind, seed=5, fraction_valid=0.3)
    np.testing.assert_array_equal(again.quaternions, s.quaternions)
    np.testing.assert_array_equal(again.valid, s.valid)
    other = limits.sample_virtual_limb(3001, cone, kind, seed=6, fraction_valid=0.3)
    assert not np.array_equal(other.quaternions, s.quaternions)
    if kind == "mixed":
        # shuffled: valid rows are spread over the set, not in a block
        assert 0.2 < s.valid[:1500].mean() < 0.4


def test_sampler_hemisphere_false_keeps_both_signs_and_edge_cases():
    cone = limits.SwingCone(range_deg=90)
    s = limits.sample_virtual_limb(2000, cone, "valid", hemisphere=False, seed=1)
    w = s.quaternions[:, 0]
    assert (w > 0).any() and (w < 0).any()
    assert cone.is_valid(s.quaternions).all()
    empty = limits.sample_virtual_limb(0, cone, "mixed")
    assert empty.quaternions.shape == (0, 4) and empty.valid.shape == (0,)
    rng_a = limits.sample_virtual_limb(10, cone, seed=np.random.default_rng(3)).quaternions
    rng_b = limits.sample_virtual_limb(10, cone, seed=3).quaternions
    np.testing.assert_array_equal(rng_a, rng_b)


def test_sampler_is_bounded_and_checks_arguments():
    tiny = limits.SwingCone(range_deg=0.5, twist_deg=0.5)
    with pytest.raises(ValueError, match="too small"):
        limits.sample_virtual_limb(100, tiny, "valid", max_draws=200_000)
    whole = limits.SwingCone(range_deg=180)
    with pytest.raises(ValueError, match="too small"):
        limits.sample_virtual_limb(10, whole, "invalid", max_draws=100_000)
    with pytest.raises(ValueError, match="kind"):
        limits.sample_virtual_limb(10, whole, "odd")
    with pytest.raises(ValueError, match="fraction_valid"):
        limits.sample_virtual_limb(10, whole, "mixed", fraction_valid=1.5)


@pytest.mark.parametrize("range_deg", [30.0, 90.0, 150.0])
def test_valid_fraction_of_uniform_rotations_matches_the_cap_volume(range_deg):
    # Free twist: for q = (w, x, y, z) uniform on S³ and axis z, cos²(swing/2) = w² + z², which is
    # uniform on [0, 1] (ratio of two Exp(1) sums), so P(swing ≤ θ) = 1 − cos²(θ/2) = (1 − cos θ)/2.
    cone = limits.SwingCone(range_deg=range_deg)
    expect = (1 - np.cos(np.radians(range_deg))) / 2
    assert cone.volume_fraction() == pytest.approx(expect, rel=1e-14)
    n = 400_000
    frac = cone.is_valid(Q.random(n, seed=51)).mean()
    assert abs(frac - expect) < 5 * np.sqrt(expect * (1 - expect) / n)


@pytest.mark.parametrize(
    "limit",
    [
        limits.SwingCone(AXIS, 90, twist_deg=(-40, 80), centre=CENTRE),
        limits.EllipticalCone(AXIS, (70, 25), centre=CENTRE),
        limits.EllipticalCone((0, 1, 0), (120, 40), twist_deg=60),
    ],
    ids=repr,
)
def test_volume_fraction_against_monte_carlo(limit):
    n = 400_000
    expect = limit.volume_fraction()
    frac = limit.is_valid(Q.random(n, seed=52)).mean()
    assert abs(frac - expect) < 5 * np.sqrt(expect * (1 - expect) / n)


def test_sampled_distributions_match_the_analytic_ones():
    theta = np.radians(90.0)
    cone = limits.SwingCone(AXIS, 90, centre=CENTRE)
    valid = limits.sample_virtual_limb(20000, cone, "valid", seed=61).quaternions
    phi, tau = cone.swing_twist_angles(valid)
    # swing angle: density ∝ sin φ on [0, θ]; twist and swing direction uniform on the circle
    ks = stats.kstest(phi, lambda x: (1 - np.cos(x)) / (1 - np.cos(theta)))
    assert ks.pvalue > 1e-3
    assert stats.kstest(tau, stats.uniform(-np.pi, 2 * np.pi).cdf).pvalue > 1e-3
    swing, _ = limits.swing_twist(Q.multiply(Q.conjugate(CENTRE), valid), AXIS)
    e1 = perpendicular(AXIS)
    e2 = np.cross(AXIS, e1)
    psi = np.arctan2(swing[:, 1:] @ e2, swing[:, 1:] @ e1)
    assert stats.kstest(psi, stats.uniform(-np.pi, 2 * np.pi).cdf).pvalue > 1e-3
    # invalid rows: φ on [θ, π] with density ∝ sin φ
    invalid = limits.sample_virtual_limb(20000, cone, "invalid", seed=62).quaternions
    phi_i, _ = cone.swing_twist_angles(invalid)
    ks = stats.kstest(phi_i, lambda x: (np.cos(theta) - np.cos(x)) / (1 + np.cos(theta)))
    assert ks.pvalue > 1e-3
    # bounded twist: uniform within its bounds
    tb = limits.SwingCone(AXIS, 90, twist_deg=(-20, 50))
    _, tau_b = tb.swing_twist_angles(limits.sample_virtual_limb(20000, tb, seed=63).quaternions)
    lo, hi = np.radians([-20, 50])
    assert stats.kstest(tau_b, stats.uniform(lo, hi - lo).cdf).pvalue > 1e-3


# ---------------------------------------------------------------------------------------------
# fit_swing_cone
# ---------------------------------------------------------------------------------------------


def test_fit_swing_cone_recovers_a_known_cone():
    bone = np.array([0.0, 0.0, 1.0])
    direction = unit([0.3, 0.2, 0.9])
    centre = limits.fitting._minimal_rotation(bone, direction)
    truth = limits.SwingCone(bone, 40, twist_deg=(-30, 50), centre=centre)
    patterns = limits.sample_virtual_limb(5000, truth, seed=71).quaternions
    fit = limits.fit_swing_cone(patterns * np.where(np.arange(5000) % 2, 1, -1)[:, None])
    assert fit.is_valid(patterns).all()
    assert np.degrees(np.arccos(Q.rotate(fit.centre, bone) @ direction)) < 1.5
    assert fit.range_deg == pytest.approx(40, abs=2.0)
    np.testing.assert_allclose(np.degrees(fit.twist), [-30, 50], atol=2.0)
    # the range is the largest observed swing, the twist bounds the observed extremes
    phi, tau = fit.swing_twist_angles(patterns)
    assert np.degrees(phi.max()) == pytest.approx(fit.range_deg, abs=1e-9)
    np.testing.assert_allclose(fit.twist, [tau.min(), tau.max()], atol=1e-12)
    free = limits.fit_swing_cone(patterns, direction, bound_twist=False)
    assert free.twist is None
    assert np.degrees(np.arccos(Q.rotate(free.centre, bone) @ direction)) < 1e-9


def test_fit_swing_cone_handles_twist_across_180_degrees():
    bone = np.array([1.0, 0.0, 0.0])
    rng = np.random.default_rng(72)
    tau = np.radians(rng.uniform(150, 230, 500))  # straddles ±180°
    swing = about([0.0, 0.0, 1.0], np.radians(rng.uniform(-20, 20, 500)))
    patterns = Q.multiply(swing, about(bone, tau))
    fit = limits.fit_swing_cone(patterns, bone_axis=bone)
    assert fit.is_valid(patterns).all()
    width = np.degrees(fit.twist[1] - fit.twist[0])
    assert 75 < width < 81  # the observed arc, not nearly the whole circle
    assert fit.range_deg < 21


def test_fit_swing_cone_errors():
    with pytest.raises(ValueError, match="patterns"):
        limits.fit_swing_cone(np.empty((0, 4)))
    with pytest.raises(ValueError, match="cancel"):
        limits.fit_swing_cone([[1, 0, 0, 0], [0, 1, 0, 0]])
