"""rigidmap.quaternion against scipy's Rotation, analytic cases and hypothesis properties."""

from __future__ import annotations

import itertools
import re
import warnings
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from rigidmap import quaternion as Q

TAIT_BRYAN = ["".join(p) for p in itertools.permutations("XYZ")]
PROPER = [a + b + a for a in "XYZ" for b in "XYZ" if a != b]
ORDERS = TAIT_BRYAN + PROPER


def same_rotation(p, q, atol=1e-12):
    """q and -q are both right."""
    d = np.abs(np.sum(np.asarray(p) * np.asarray(q), axis=-1))
    return np.all(np.abs(d - 1.0) < atol)


def rot(q):
    return Rotation.from_quat(q, scalar_first=True)


unit_quats = (
    arrays(
        np.float64,
        (4,),
        elements=st.floats(-1, 1, allow_nan=False, allow_infinity=False),
    )
    .filter(lambda a: np.linalg.norm(a) > 1e-3)
    .map(lambda a: a / np.linalg.norm(a))
)


@pytest.fixture
def qs():
    return Q.random(500, seed=3)


# --------------------------------------------------------------------------- vs scipy
def test_multiply_matches_scipy_composition(qs):
    ps = Q.random(500, seed=4)
    expected = (rot(ps) * rot(qs)).as_quat(scalar_first=True)
    assert same_rotation(Q.multiply(ps, qs), expected)


def test_rotate_matches_scipy(qs):
    v = np.random.default_rng(0).standard_normal((500, 3))
    np.testing.assert_allclose(Q.rotate(qs, v), rot(qs).apply(v), atol=1e-12)


def test_inverse_and_conjugate(qs):
    np.testing.assert_allclose(Q.multiply(qs, Q.conjugate(qs)), Q.identity(500), atol=1e-12)
    scaled = qs * 3.0
    np.testing.assert_allclose(Q.multiply(scaled, Q.inverse(scaled)), Q.identity(500), atol=1e-12)


def test_angle_matches_scipy_magnitude(qs):
    ps = Q.random(500, seed=5)
    expected = (rot(ps).inv() * rot(qs)).magnitude()
    np.testing.assert_allclose(Q.angle(ps, qs), expected, atol=1e-12)


def test_angle_accurate_for_tiny_rotations():
    base = Q.random(10, seed=1)
    tiny = Q.multiply(base, Q.exp_map(np.tile([1e-10, 0, 0], (10, 1))))
    np.testing.assert_allclose(Q.angle(base, tiny), 1e-10, rtol=1e-6)


def test_log_exp_match_scipy_rotvec(qs):
    np.testing.assert_allclose(Q.log_map(qs), rot(qs).as_rotvec(), atol=1e-12)
    assert same_rotation(Q.exp_map(rot(qs).as_rotvec()), qs)


def test_log_map_at_base_is_relative_rotation(qs):
    base = Q.random(500, seed=9)
    v = Q.log_map(qs, base)
    np.testing.assert_allclose(np.linalg.norm(v, axis=-1), Q.angle(base, qs), atol=1e-12)
    assert same_rotation(Q.exp_map(v, base), qs)


@pytest.mark.parametrize("degrees", [False, True])
@pytest.mark.parametrize("seq", ORDERS)
def test_euler_conversions_match_scipy(seq, degrees):
    half_turn = 180.0 if degrees else np.pi
    rng = np.random.default_rng(zlib.crc32(f"{seq}{degrees}".encode()))
    angles = rng.uniform(-2.2 * half_turn, 2.2 * half_turn, (300, 3))  # past ±360°
    expected = Rotation.from_euler(seq, angles, degrees=degrees)
    q = Q.from_euler(seq, angles, degrees=degrees)
    assert q.shape == (300, 4)
    assert same_rotation(q, expected.as_quat(scalar_first=True))
    e = Q.as_euler(q, seq, degrees=degrees)
    np.testing.assert_allclose(e, rot(q).as_euler(seq, degrees=degrees), rtol=0, atol=1e-12)
    assert same_rotation(Q.from_euler(seq, e, degrees=degrees), q)
    # leading axes are kept
    assert Q.from_euler(seq, angles.reshape(3, 100, 3), degrees=degrees).shape == (3, 100, 4)
    assert Q.as_euler(q.reshape(3, 100, 4), seq, degrees=degrees).shape == (3, 100, 3)


@pytest.mark.parametrize("degrees", [False, True])
@pytest.mark.parametrize("seq", ORDERS)
def test_as_euler_is_scipys_floats_exactly(seq, degrees):
    rng = np.random.default_rng(zlib.crc32(f"exact{seq}{degrees}".encode()))
    # any rotations, unnormalised and of either sign, plus the singular middle angles
    # (0 and ±90° for Tait–Bryan, 0 and 180° for proper orders) and quarter turns
    middles = [0.0, 90.0, -90.0, 180.0, 45.0, 1e-6]
    angles = np.column_stack(
        [rng.uniform(-180, 180, 3000), rng.choice(middles, 3000), rng.uniform(-180, 180, 3000)]
    )
    q = np.concatenate(
        [
            rng.normal(size=(20_000, 4)) * rng.uniform(0.1, 10.0, (20_000, 1)),
            Q.from_euler(seq, angles, degrees=True),
            Q.from_euler(seq, np.round(angles / 90.0) * 90.0, degrees=True),
        ]
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # scipy's gimbal-lock warning
        # normalised first, as the conversion does before it hands rows to scipy's arithmetic
        expected = rot(Q.normalize(q)).as_euler(seq, degrees=degrees)
    got = Q.as_euler(q, seq, degrees=degrees)
    assert np.array_equal(got, expected)


@settings(max_examples=200, deadline=None)
@given(q=unit_quats, seq=st.sampled_from(ORDERS), scale=st.floats(0.01, 100.0))
def test_as_euler_property_same_as_scipy_and_round_trips(q, seq, scale):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        expected = rot(Q.normalize(q * scale)).as_euler(seq, degrees=True)
    e = Q.as_euler(q * scale, seq, degrees=True)
    assert np.array_equal(e, expected)
    assert np.all(np.abs(e) <= 180.0)
    assert same_rotation(Q.from_euler(seq, e, degrees=True), q, atol=1e-9)


def test_as_euler_needs_no_scipy():
    import subprocess
    import sys

    code = (
        "import sys; import numpy as np; from rigidmap import quaternion as Q; "
        "Q.as_euler(Q.random(10, seed=0), 'ZXY', degrees=True); "
        "print(any(m.startswith('scipy') for m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_euler_angles_are_radians_unless_degrees():
    quarter_z = [np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]  # 90° about z
    np.testing.assert_allclose(Q.from_euler("ZXY", [np.pi / 2, 0.0, 0.0]), quarter_z, atol=1e-15)
    np.testing.assert_allclose(
        Q.from_euler("ZXY", [90.0, 0.0, 0.0], degrees=True), quarter_z, atol=1e-15
    )
    np.testing.assert_allclose(Q.as_euler(quarter_z, "ZXY"), [np.pi / 2, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(
        Q.as_euler(quarter_z, "ZXY", degrees=True), [90.0, 0.0, 0.0], atol=1e-13
    )


def test_as_euler_at_gimbal_lock_is_exact_and_silent():
    angles = np.array([[30.0, 90.0, 20.0], [-40.0, -90.0, 10.0]])  # Tait–Bryan middle at ±90°
    q = Q.from_euler("ZXY", angles, degrees=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        e = Q.as_euler(q, "ZXY", degrees=True)
    assert same_rotation(Q.from_euler("ZXY", e, degrees=True), q)


@pytest.mark.parametrize("degrees", [False, True])
@pytest.mark.parametrize("seq", ORDERS)
def test_euler_nearest_reproduces_unwrapped_reference(seq, degrees):
    rng = np.random.default_rng(7)
    angles = rng.uniform(-500, 500, (300, 3))
    if seq[0] == seq[2]:
        angles[:, 1] = rng.uniform(5, 175, 300)  # away from the proper-Euler singularity
    else:
        angles[:, 1] = rng.uniform(-85, 85, 300)  # away from gimbal lock
    moved = angles + rng.normal(0, 3, angles.shape)
    if not degrees:
        angles, moved = np.radians(angles), np.radians(moved)
    q = Q.from_euler(seq, moved, degrees=degrees)
    got = Q.euler_nearest(q, seq, angles, degrees=degrees)
    np.testing.assert_allclose(got, moved, atol=1e-8 if degrees else 1e-10)


def test_euler_sequence_and_shape_validation():
    assert [Q.check_seq(seq) for seq in ORDERS] == ORDERS
    for bad in ("xyz", "XXY", "XY", "XYZX", "XYW"):
        with pytest.raises(ValueError, match=f"intrinsic Euler order .*got '{bad}'"):
            Q.from_euler(bad, np.zeros(3))
        with pytest.raises(ValueError, match="intrinsic Euler order"):
            Q.as_euler(Q.identity(), bad)
    with pytest.raises(ValueError, match=r"`angles` to have shape \(\.\.\., 3\), got \(2, 4\)"):
        Q.from_euler("ZXY", np.zeros((2, 4)))


def test_rotation_roundtrip(qs):
    assert same_rotation(Q.from_rotation(Q.as_rotation(qs)), qs)


# --------------------------------------------------------------------------- analytic
def test_slerp_analytic_quarter_turn():
    p = Q.identity()
    q = np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])  # 90° about z
    mid = Q.slerp(p, q, 0.5)
    np.testing.assert_allclose(mid, [np.cos(np.pi / 8), 0, 0, np.sin(np.pi / 8)], atol=1e-15)


def test_slerp_takes_shortest_arc():
    p = Q.identity()
    q = -np.array([np.cos(0.1), np.sin(0.1), 0, 0])
    out = Q.slerp(p, q, np.linspace(0, 1, 11))
    np.testing.assert_allclose(
        Q.angle(p, out), np.linspace(0, 0.2, 11), atol=1e-12
    )  # 0.2 rad turn about x


def test_slerp_broadcasts_t(qs):
    t = np.linspace(0, 1, 7)[:, None]
    out = Q.slerp(qs[None, :10], qs[None, 10:20], t)
    assert out.shape == (7, 10, 4)


def test_align_hemisphere_and_mean():
    rng = np.random.default_rng(0)
    center = Q.normalize([0.9, 0.1, -0.3, 0.2])
    small = Q.exp_map(rng.normal(0, 0.05, (200, 3)))
    samples = Q.multiply(center, small) * rng.choice([-1.0, 1.0], (200, 1))
    aligned = Q.align_hemisphere(samples, center)
    assert np.all(aligned @ center >= 0)
    m = Q.mean(samples)
    assert Q.angle(m, center) < 0.02
    assert same_rotation(Q.mean(aligned), m)


def test_make_continuous_removes_sign_flips_and_skips_gaps():
    t = np.linspace(0, 2 * np.pi, 200)
    track = np.stack([np.cos(t), np.sin(t), np.zeros_like(t), np.zeros_like(t)], axis=-1)
    flipped = track * np.where(np.random.default_rng(1).random(200) < 0.5, -1, 1)[:, None]
    flipped[50:55] = np.nan
    out = Q.make_continuous(flipped)
    d = np.sum(out[1:] * out[:-1], axis=-1)
    assert np.all(d[np.isfinite(d)] > 0)
    assert np.sum(out[56] * out[49]) > 0  # across the gap
    assert np.isnan(out[50:55]).all()
    # per joint along axis 0 of a (frames, joints, 4) array
    two = np.stack([flipped, -flipped], axis=1)
    out2 = Q.make_continuous(two)
    assert np.all(np.nansum(out2[1:] * out2[:-1], axis=-1)[np.isfinite(out2[1:, :, 0])] >= 0)


# --------------------------------------------------------------------------- errors
def test_normalize_errors_name_count_and_first_index():
    q = Q.random(10, seed=0)
    q[3] = 0.0
    q[7] = 0.0
    with pytest.raises(
        ValueError, match=r"2 of 10 quaternions with zero norm \(first at index \(3\)\)"
    ):
        Q.normalize(q)
    q = Q.random((4, 5), seed=0)
    q[2, 1, 0] = np.nan
    with pytest.raises(ValueError, match=r"1 of 20 .*NaN.*index \(2, 1\)"):
        Q.normalize(q)


def test_as_unit_rows_checks_and_normalises():
    q = 3.0 * Q.random(6, seed=1)
    out = Q.as_unit_rows(q.tolist(), "x")
    np.testing.assert_allclose(out, q / 3.0, rtol=0, atol=1e-15)
    assert Q.as_unit_rows(np.zeros((0, 4))).shape == (0, 4)
    for bad in (np.ones(4), np.ones((2, 4, 1)), np.ones((5, 3))):
        with pytest.raises(
            ValueError, match=r"`x` to have shape \(n, 4\), got " + re.escape(str(bad.shape))
        ):
            Q.as_unit_rows(bad, "x")
    q[2, 0] = np.inf
    with pytest.raises(ValueError, match=r"`x` has 1 of 6 .*infinite.*index \(2\)"):
        Q.as_unit_rows(q, "x")


def test_shape_errors():
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 4\), got \(10, 3\)"):
        Q.normalize(np.ones((10, 3)))
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 3\)"):
        Q.rotate(Q.identity(), np.ones(4))
    with pytest.raises(ValueError, match="n ≥ 1"):
        Q.mean(np.zeros((0, 4)))


# --------------------------------------------------------------------------- properties
@settings(max_examples=200, deadline=None)
@given(unit_quats, unit_quats, st.floats(0, 1))
def test_slerp_endpoints_and_constant_speed(p, q, t):
    assert same_rotation(Q.slerp(p, q, 0.0), p, 1e-12)
    assert same_rotation(Q.slerp(p, q, 1.0), q, 1e-12)
    total = Q.angle(p, q)
    np.testing.assert_allclose(Q.angle(p, Q.slerp(p, q, t)), t * total, atol=1e-9)
    np.testing.assert_allclose(Q.angle(Q.slerp(p, q, t), q), (1 - t) * total, atol=1e-9)


@settings(max_examples=200, deadline=None)
@given(
    arrays(np.float64, (3, 4), elements=st.floats(-1e3, 1e3)).filter(
        lambda a: np.all(np.linalg.norm(a, axis=-1) > 1e-6)
    )
)
def test_normalize_idempotent(a):
    once = Q.normalize(a)
    np.testing.assert_allclose(np.linalg.norm(once, axis=-1), 1.0, atol=1e-15)
    np.testing.assert_allclose(Q.normalize(once), once, atol=1e-15)


@settings(max_examples=200, deadline=None)
@given(unit_quats, unit_quats)
def test_distances_symmetric_and_antipodal_invariant(p, q):
    for dist in (Q.angle, Q.chord):
        d = dist(p, q)
        assert d >= 0
        np.testing.assert_allclose(d, dist(q, p), atol=1e-12)
        np.testing.assert_allclose(d, dist(-p, q), atol=1e-12)
        np.testing.assert_allclose(d, dist(p, -q), atol=1e-12)
    assert Q.angle(p, q) <= np.pi + 1e-12
    assert Q.chord(p, q) <= np.sqrt(2) + 1e-12


@settings(max_examples=100, deadline=None)
@given(unit_quats, unit_quats, unit_quats)
def test_angle_triangle_inequality_and_invariance(p, q, r):
    assert Q.angle(p, r) <= Q.angle(p, q) + Q.angle(q, r) + 1e-9
    # left-multiplication is an isometry
    np.testing.assert_allclose(
        Q.angle(Q.multiply(r, p), Q.multiply(r, q)), Q.angle(p, q), atol=1e-9
    )
