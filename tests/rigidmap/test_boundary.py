"""Tests of rigidmap.boundary: the local-hull validity test and correction (the local method)."""

from __future__ import annotations

import dataclasses
import io
import json

import numpy as np
import pytest
from scipy.optimize import nnls

from rigidmap import limits
from rigidmap import quaternion as quat
from rigidmap.boundary import BoundaryTuning, LocalBoundary, landing, min_norm_point, pools, search
from rigidmap.boundary import surface as surface_mod
from rigidmap.exceptions import NotFittedError

AXIS = (0.0, 0.0, 1.0)


def _swing_deg(q: np.ndarray) -> np.ndarray:
    """Swing angle about z computed inline (independent of rigidmap.limits)."""
    w, x, y, z = np.moveaxis(np.asarray(q), -1, 0)
    return np.degrees(2.0 * np.arctan2(np.hypot(x, y), np.hypot(w, z)))


@pytest.fixture(scope="module")
def cone():
    lim = limits.SwingCone(AXIS, 60.0)
    train = limits.sample_virtual_limb(3000, lim, "valid", seed=1).quaternions
    test = limits.sample_virtual_limb(2000, lim, "mixed", seed=2)
    lb = LocalBoundary(seed=0).fit(train)
    return lim, train, test, lb


@pytest.fixture(scope="module")
def corrected(cone):
    _, _, test, lb = cone
    return lb.correct(test.quaternions)


# ------------------------------------------------------------------------------------ the QP


def _reference_min_norm(p: np.ndarray) -> np.ndarray:
    """min ‖λᵀP‖ over the simplex via NNLS with a heavily weighted Σλ = 1 row."""
    big = 1e4
    a = np.vstack([p.T, big * np.ones(p.shape[0])])
    lam, _ = nnls(a, np.r_[0.0, 0.0, 0.0, big], maxiter=10_000)
    return (lam / lam.sum()) @ p


@pytest.mark.parametrize("seed", range(6))
def test_min_norm_point_matches_scipy(seed):
    rng = np.random.default_rng(seed)
    for _ in range(40):
        k = int(rng.integers(1, 30))
        p = rng.normal(size=(k, 3)) + rng.normal(size=3) * rng.uniform(0.0, 3.0)
        x, norm = min_norm_point(p)
        ref = _reference_min_norm(p)
        assert norm == pytest.approx(np.linalg.norm(x), abs=1e-12)
        assert norm == pytest.approx(np.linalg.norm(ref), abs=1e-6)
        assert np.linalg.norm(x - ref) < 1e-4 or norm < 1e-6


def test_min_norm_point_degenerate_sets():
    # a point, a segment seen from its side, duplicates, coplanar points, origin inside
    x, n = min_norm_point(np.array([[1.0, 2.0, 2.0]]))
    assert n == pytest.approx(3.0)
    x, n = min_norm_point(np.array([[1.0, -1.0, 1.0], [1.0, 1.0, 1.0]]))
    np.testing.assert_allclose(x, [1.0, 0.0, 1.0], atol=1e-12)
    p = np.array([[1.0, 0, 0], [1.0, 0, 0], [1.0, 1.0, 0], [1.0, -1.0, 0], [1.0, 0, 1.0]])
    x, n = min_norm_point(p)
    np.testing.assert_allclose(x, [1.0, 0.0, 0.0], atol=1e-12)
    cube = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
    _, n = min_norm_point(cube + 0.3)
    assert n == pytest.approx(0.0, abs=1e-12)
    x, n = min_norm_point(np.stack([cube + 3.0, cube - 0.5]))
    np.testing.assert_allclose(x[0], [2.0, 2.0, 2.0], atol=1e-12)
    assert n[1] == pytest.approx(0.0, abs=1e-12)


def test_min_norm_point_rejects_bad_input():
    with pytest.raises(ValueError, match="shape"):
        min_norm_point(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="NaN"):
        min_norm_point(np.full((2, 3), np.nan))


# ------------------------------------------------------------------------------------ the test


def test_small_cone_classification(cone):
    _, _, test, lb = cone
    valid = lb.is_valid(test.quaternions)
    assert np.mean(valid == test.valid) >= 0.97
    # The truth of the inline swing formula agrees with the reference limit.
    np.testing.assert_array_equal(_swing_deg(test.quaternions) <= 60.0 + 1e-7, test.valid)


def test_exemplars_and_deep_inside_are_valid(cone):
    _, train, _, lb = cone
    assert lb.is_valid(train).all()
    assert lb.is_valid(-train).all()  # antipodal-aware
    deep = limits.sample_virtual_limb(500, limits.SwingCone(AXIS, 30.0), seed=5).quaternions
    assert lb.is_valid(deep).all()


def test_far_outside_is_invalid(cone):
    _, _, _, lb = cone
    far = limits.sample_virtual_limb(
        2000, limits.SwingCone(AXIS, 90.0), "invalid", seed=6
    ).quaternions
    assert not lb.is_valid(far).any()


def test_sign_does_not_matter(cone):
    _, _, test, lb = cone
    v1, d1 = lb.test(test.quaternions)
    v2, d2 = lb.test(-test.quaternions)
    np.testing.assert_array_equal(v1, v2)
    np.testing.assert_allclose(d1, d2, atol=1e-12)


def test_fast_path_agrees_with_hull_test(cone):
    _, _, test, lb = cone
    x = test.quaternions
    region = lb._region()
    i, d1 = region.exemplars.index.query(x, k=1)
    fast = d1 <= lb.radius_[i]
    assert fast.sum() > 200
    d_hull = region.hull(x[fast])[0]
    assert np.mean(d_hull <= lb.epsilon_) >= 0.995


def test_calibration_record(cone):
    _, train, _, lb = cone
    cal = lb.calibration_
    assert cal["k"] == lb.k and cal["epsilon"] == lb.epsilon_
    assert cal["leave_out"] == "pattern" and cal["n_exemplars"] == train.shape[0]
    assert 0.0 < lb.epsilon_ < np.radians(10.0)
    assert 0.0 < cal["extreme_fraction"] < 0.2
    assert lb.threshold_ == lb.epsilon_


# ------------------------------------------------------------------------------------ correction


def test_valid_inputs_bitwise_unchanged(cone, corrected):
    _, _, test, _ = cone
    x = test.quaternions
    res = corrected
    np.testing.assert_array_equal(res.quaternions[res.valid], x[res.valid])
    assert np.all(res.correction[res.valid] == 0.0)
    assert np.all(res.halvings[res.valid] == 0)
    same = np.all(res.quaternions == x, axis=1)
    assert same[test.valid].mean() >= 0.98


def test_corrections_pass_and_lie_near_the_ideal(cone, corrected):
    lim, _, test, lb = cone
    x = test.quaternions
    res = corrected
    bad = ~res.valid
    assert bad.sum() > 500
    assert res.resolved.all()
    assert lb.is_valid(res.quaternions[bad]).all()
    # On the boundary: just inside the test, and a small step outward fails it.
    out = res.quaternions[bad]
    past = quat.slerp(x[bad], out, 1.0 - 1e-3 / np.maximum(quat.angle(x[bad], out), 1e-9))
    assert np.mean(~lb.is_valid(past)) > 0.95
    err = np.degrees(quat.angle(out, lim.project(x[bad])))
    gap = np.degrees(lim.distance(x[bad]))
    near = (gap > 0.0) & (gap < 30.0)
    assert near.sum() > 100
    assert err[near].mean() < 3.0
    assert np.median(err[gap > 0.0]) < 4.0
    assert np.all(_swing_deg(out) < 60.0 + 6.0)
    # corrected rows keep the sign of their input
    assert np.all(np.sum(out * x[bad], axis=1) > 0.0)
    np.testing.assert_allclose(res.correction[bad], quat.angle(x[bad], out), atol=np.radians(1e-9))


def test_zero_halvings_returns_a_passing_target(cone):
    _, _, test, lb = cone
    x = test.quaternions[:300]
    res = lb.correct(x, halvings=0)
    assert res.resolved.all()
    assert np.all(res.halvings == 0)


def test_refinement_does_not_hurt(cone):
    lim, _, test, lb = cone
    x = test.quaternions[~test.valid][:400]
    ideal = lim.project(x)
    plain = lb.correct(x, refine=0).quaternions
    refined = lb.correct(x).quaternions
    e0 = np.degrees(quat.angle(plain, ideal)).mean()
    e1 = np.degrees(quat.angle(refined, ideal)).mean()
    assert e1 <= e0 + 0.05


# ------------------------------------------------------------------------------------ calibration


def test_calibration_is_deterministic():
    lim = limits.SwingCone(AXIS, 45.0)
    train = limits.sample_virtual_limb(800, lim, seed=3).quaternions
    a = LocalBoundary(n_calibration=300, seed=4).fit(train)
    b = LocalBoundary(n_calibration=300, seed=4).fit(train)
    assert a.epsilon_ == b.epsilon_
    np.testing.assert_array_equal(a.radius_, b.radius_)
    assert a.calibration_ == b.calibration_


def _take(n_frames: int, rate: float, seed: int) -> np.ndarray:
    """A smooth random trajectory (a 'capture') sampled at ``rate`` Hz."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) / rate
    freqs = rng.uniform(0.2, 1.0, size=(3, 3))
    phases = rng.uniform(0, 2 * np.pi, size=(3, 3))
    v = 0.6 * np.sin(2 * np.pi * freqs[None] * t[:, None, None] + phases[None]).sum(axis=2) / 3
    return quat.exp_map(v)


def test_block_leave_out_widens_epsilon():
    q = _take(2400, 120.0, seed=7)
    times = np.arange(q.shape[0]) / 120.0
    single = LocalBoundary(n_calibration=400).fit(q)
    block = LocalBoundary(n_calibration=400, leave_out_s=0.5).fit(q, times=times)
    # Leaving out one frame calibrates to the frame spacing (near-duplicates); a ±0.5 s block
    # calibrates to how far the motion strays from the rest of the take.
    assert block.epsilon_ > 3.0 * single.epsilon_
    assert block.calibration_["leave_out"] == "±0.5 s within group"
    assert 100 <= block.calibration_["leave_out_block_max"] <= 121
    # groups: the same frames split into two takes; blocks never cross a take boundary
    groups = np.repeat([0, 1], q.shape[0] // 2)
    two = LocalBoundary(n_calibration=400).fit(q, groups=groups, times=times)
    assert two.calibration_["leave_out_block_max"] <= 121
    whole = LocalBoundary(n_calibration=400).fit(q, groups=groups)
    assert whole.calibration_["leave_out"] == "group"
    assert whole.calibration_["leave_out_block_max"] == q.shape[0] // 2


def test_flat_region_one_degree_of_freedom():
    # a hinge: rotations about x only, −10°..120° (qhull finds no 3-D interior)
    ang = np.radians(np.linspace(-10.0, 120.0, 1500))
    hinge = np.stack([np.cos(ang / 2), np.sin(ang / 2), 0 * ang, 0 * ang], axis=1)
    lb = LocalBoundary().fit(hinge)
    assert np.all(lb.radius_ == 0.0)
    inside = np.radians(np.array([0.0, 45.0, 100.0]))
    q_in = np.stack([np.cos(inside / 2), np.sin(inside / 2), 0 * inside, 0 * inside], axis=1)
    assert lb.is_valid(q_in).all()
    off = quat.multiply(q_in, quat.from_euler("XYZ", [[0, 25, 0]] * 3, degrees=True))
    res = lb.correct(off)
    assert not res.valid.any() and res.resolved.all()
    # corrected back near the hinge's axis: little y/z rotation left
    err = np.degrees(quat.angle(res.quaternions, q_in))
    assert err.max() < 3.0


# ------------------------------------------------------------------------------------ saving


def test_arrays_round_trip(cone):
    _, _, test, lb = cone
    arrays = lb.to_arrays()
    buf = io.BytesIO()
    np.savez(buf, **{f"boundary_{k}": v for k, v in arrays.items()})
    buf.seek(0)
    with np.load(buf, allow_pickle=False) as npz:
        loaded = {k.removeprefix("boundary_"): npz[k] for k in npz.files}
    back = LocalBoundary.from_arrays(loaded)
    assert back.calibration_ == lb.calibration_
    assert back.epsilon_ == lb.epsilon_ and back.cover_ == lb.cover_
    x = test.quaternions[:500]
    v1, d1 = lb.test(x)
    v2, d2 = back.test(x)
    np.testing.assert_array_equal(v1, v2)
    np.testing.assert_array_equal(d1, d2)
    np.testing.assert_array_equal(lb.correct(x).quaternions, back.correct(x).quaternions)


def test_arrays_other_version_or_missing_key(cone):
    lb = cone[3]
    arrays = lb.to_arrays()
    arrays["format_version"] = np.array(99)
    with pytest.raises(ValueError, match="format version 99"):
        LocalBoundary.from_arrays(arrays)
    del arrays["radius"]
    with pytest.raises(ValueError, match="lack"):
        LocalBoundary.from_arrays(arrays)


# ------------------------------------------------------------------------------------ errors


def test_errors(cone):
    lb = cone[3]
    with pytest.raises(ValueError, match=r"shape \(n, 4\), got \(10, 3\)"):
        lb.is_valid(np.zeros((10, 3)))
    with pytest.raises(ValueError):
        lb.is_valid(np.full((2, 4), np.nan))
    with pytest.raises(NotFittedError, match="not fitted"):
        LocalBoundary().is_valid(np.array([[1.0, 0, 0, 0]]))
    with pytest.raises(NotFittedError, match="This LocalBoundary is not fitted"):
        LocalBoundary().to_arrays()
    with pytest.raises(ValueError, match="at least 2"):
        LocalBoundary().fit(np.array([[1.0, 0, 0, 0]]))
    with pytest.raises(ValueError, match="`k`"):
        LocalBoundary(k=0)
    with pytest.raises(ValueError, match="`quantile`"):
        LocalBoundary(quantile=1.5)
    with pytest.raises(ValueError, match="halvings"):
        lb.correct(np.array([[1.0, 0, 0, 0]]), halvings=-1)
    with pytest.raises(ValueError, match="groups"):
        LocalBoundary().fit(np.tile([1.0, 0, 0, 0], (5, 1)), groups=[0, 1])


def test_epsilon_floor_for_a_joint_that_barely_moves():
    rng = np.random.default_rng(8)
    still = quat.exp_map(rng.normal(scale=np.radians(0.02), size=(600, 3)))
    lb = LocalBoundary(n_calibration=300).fit(still)
    assert lb.epsilon_ == pytest.approx(np.radians(0.25))
    assert lb.calibration_["epsilon_quantile_deg"] < 0.25
    noisy = quat.exp_map(rng.normal(scale=np.radians(0.05), size=(200, 3)))
    assert lb.is_valid(noisy).mean() > 0.99
    moved = quat.exp_map(np.tile([np.radians(5.0), 0.0, 0.0], (5, 1)))
    assert not lb.is_valid(moved).any()
    assert lb.cover_ >= lb.epsilon_


def test_grid_and_pool_paths_match_the_tree(cone):
    _, _, test, lb = cone
    x = np.concatenate([test.quaternions, -test.quaternions[:500]])
    region = lb._region()
    i1, a1 = region.exemplars.nearest1(x)
    i2, a2 = region.exemplars.index.query(x, k=1)
    np.testing.assert_array_equal(i1, i2)
    np.testing.assert_allclose(a1, a2, atol=1e-12)
    # The hull distances themselves, without the surface test.
    _, d = dataclasses.replace(region, surface_epsilon=None).test(x)
    hull_rows = (a2 > lb.radius_[i2] + 1e-12) & (a2 <= lb.cover_) & (a2 > lb.epsilon_)
    assert hull_rows.sum() > 100
    d_tree = region.hull(x[hull_rows])[0]
    np.testing.assert_array_equal(d[hull_rows], d_tree)
    # Within ε of the nearest exemplar: reported as that angle, an upper bound of the hull distance.
    close = (a2 > lb.radius_[i2] + 1e-12) & (a2 <= lb.epsilon_)
    assert close.sum() > 20
    np.testing.assert_allclose(d[close], a2[close], atol=1e-12)
    assert np.all(region.hull(x[close])[0] <= d[close] + 1e-12)


# ------------------------------------------------------------------------------------ surface test


@pytest.fixture(scope="module")
def cone90():
    """The issue's reference: 90° free-twist cone, 6,000 valid patterns, 4,000 mixed inputs."""
    lim = limits.SwingCone(AXIS, 90.0)
    train = limits.sample_virtual_limb(6000, lim, "valid", seed=11).quaternions
    test = limits.sample_virtual_limb(4000, lim, "mixed", seed=12)
    return lim, train, test, LocalBoundary(seed=0).fit(train)


def test_surface_test_is_calibrated_and_recorded(cone90):
    lb = cone90[3]
    cal = lb.calibration_
    assert cal["surface"] is True and lb.surface_epsilon_ is not None
    assert cal["surface_epsilon_deg"] == pytest.approx(np.degrees(lb.surface_epsilon_))
    # Only patterns outside their leave-out hull take the surface path (a few %).
    assert 0.005 < cal["surface_share"] < 0.1
    assert cal["inside_share"] + cal["surface_share"] <= 1.0
    assert lb.gate_ >= lb.epsilon_
    assert 0.5 <= cal["surface_quantile"] < 1.0


def test_surface_test_beats_the_hull_test_on_the_saddle_boundary(cone90):
    # The 90° cone's boundary (w² + z² = ½, a Clifford torus) curves both ways: a convex hull of
    # neighbours bulges out of the region along one direction, a fitted quadric does not.
    lim, train, test, lb = cone90
    hull = LocalBoundary(seed=0, surface=False).fit(train)
    assert hull.surface_epsilon_ is None and hull.calibration_["surface"] is False
    truth = test.valid
    ok_s, ok_h = lb.is_valid(test.quaternions), hull.is_valid(test.quaternions)
    acc_s, acc_h = np.mean(ok_s == truth), np.mean(ok_h == truth)
    assert acc_s >= acc_h + 0.002, (acc_s, acc_h)
    assert acc_s >= 0.99
    assert np.mean(ok_s[truth]) >= 0.99  # valid inputs still pass
    # What the surface test still accepts outside the region lies close to it.
    out = np.degrees(lim.distance(test.quaternions[ok_s & ~truth]))
    assert out.size == 0 or out.max() < 2.0


def test_surface_distance_is_on_the_threshold_scale(cone90):
    _, _, test, lb = cone90
    valid, dist = lb.test(test.quaternions)
    np.testing.assert_array_equal(valid, dist <= lb.threshold_)
    assert np.all(dist >= 0.0)


def test_surface_corrections_pass_and_land_on_the_boundary(cone90):
    lim, _, test, lb = cone90
    x = test.quaternions[~test.valid][:600]
    res = lb.correct(x)
    assert res.resolved.all()
    assert lb.is_valid(res.quaternions).all()
    err = np.degrees(quat.angle(res.quaternions, lim.project(x)))
    assert err.mean() < 3.0
    # On the boundary, not deep inside: stepping 0.5° further toward the input fails the test.
    moved = quat.angle(res.quaternions, x)
    far = moved > np.radians(1.0)
    assert far.mean() > 0.5
    back = quat.slerp(res.quaternions[far], x[far], np.radians(0.5) / moved[far])
    assert np.mean(~lb.is_valid(back)) > 0.9


def test_surface_path_off_for_a_thin_slab():
    # A noisy hinge: shell exemplars lie on both sides of the mid-surface, so no side is
    # "inside" and the hull test decides.
    rng = np.random.default_rng(5)
    ang = np.radians(rng.uniform(-10.0, 120.0, 3000))
    hinge = np.stack([np.cos(ang / 2), np.sin(ang / 2), 0 * ang, 0 * ang], axis=1)
    noisy = quat.multiply(hinge, quat.exp_map(rng.normal(scale=np.radians(1.0), size=(3000, 3))))
    lb = LocalBoundary().fit(noisy)
    probe = quat.multiply(hinge[:500], quat.from_euler("XYZ", [[0, 6, 0]] * 500, degrees=True))
    region = lb._region()
    s = surface_mod.signed_distances(region.exemplars, probe, region.k)
    assert np.mean(np.isnan(s)) > 0.9
    assert not lb.is_valid(probe).any()


def test_set_epsilon_moves_both_tolerances(cone90):
    lb = LocalBoundary.from_arrays(cone90[3].to_arrays())
    eps, eps_s, cover = lb.epsilon_, lb.surface_epsilon_, lb.cover_
    lb.set_epsilon(eps + 0.01)
    assert lb.epsilon_ == eps + 0.01
    assert lb.surface_epsilon_ == pytest.approx(eps_s + 0.01)
    assert lb.cover_ == pytest.approx(cover + 0.01)
    assert lb.calibration_["epsilon_deg"] == pytest.approx(np.degrees(eps + 0.01))


def test_version_1_arrays_load_as_the_hull_test(cone90):
    lb = cone90[3]
    arrays = lb.to_arrays()
    del arrays["surface"]
    arrays["format_version"] = np.array(1)
    old = LocalBoundary.from_arrays(arrays)
    assert old.surface_epsilon_ is None
    x = cone90[2].quaternions[:800]
    hull = LocalBoundary(seed=0, surface=False).fit(cone90[1])
    np.testing.assert_array_equal(old.is_valid(x), hull.is_valid(x))


def test_pooled_surface_neighbours_match_the_tree(cone90):
    _, _, test, lb = cone90
    x = np.concatenate([test.quaternions, -test.quaternions[:300]])
    region = lb._region()
    i, _ = region.exemplars.nearest1(x)
    np.testing.assert_array_equal(
        surface_mod.signed_distances(region.exemplars, x, region.k, i),
        surface_mod.signed_distances(region.exemplars, x, region.k),
    )


def test_leave_out_block_is_capped_for_a_short_take():
    # 1.5 s at 100 Hz: a ±0.5 s block would hold two thirds of the take.
    max_share = BoundaryTuning().leave_out_max_share
    q = _take(150, 100.0, seed=3)
    times = np.arange(150) / 100.0
    lb = LocalBoundary(n_calibration=150, leave_out_s=0.5).fit(q, times=times)
    half = lb.calibration_["leave_out_s_min"]
    assert half == pytest.approx(0.5 * max_share * times[-1])
    assert lb.calibration_["leave_out_block_max"] <= round(2 * half * 100) + 1
    # A long take keeps the full ±0.5 s.
    q2 = _take(2400, 120.0, seed=7)
    long = LocalBoundary(n_calibration=300).fit(q2, times=np.arange(2400) / 120.0)
    assert long.calibration_["leave_out_s_min"] == pytest.approx(0.5)


# ------------------------------------------------------------------------- pooled = tree (pinned)


def _tree_path(lb: LocalBoundary, surface: bool = True) -> LocalBoundary:
    """A copy of ``lb`` whose neighbour sets come (nearly) all from the KD-tree: pools of exactly
    k, so a query is certified only when its own k nearest are its exemplar's."""
    ref = LocalBoundary.from_arrays(lb.to_arrays())
    if not surface:
        ref.surface_epsilon_ = None
    return ref.set_params(tuning=dataclasses.replace(ref.tuning, neighbour_pool=ref.k))


def _straightforward(patch: pytest.MonkeyPatch) -> None:
    """Every shell patch of the correction from the KD-tree, every search margin recomputed."""
    plane, margin = surface_mod.plane_target, search.margin_search

    def plane_from_tree(region, x, b, offset=None, pool=None, rows=None):
        return plane(region, x, b, offset)

    def margin_recomputed(region, x, target, max_steps, d_x=None, d_target=None):
        return margin(region, x, target, max_steps)

    patch.setattr(landing, "plane_target", plane_from_tree)
    patch.setattr(landing, "margin_search", margin_recomputed)


def _assert_same_correction(a, b):
    np.testing.assert_array_equal(a.quaternions, b.quaternions)
    np.testing.assert_array_equal(a.valid, b.valid)
    np.testing.assert_array_equal(a.resolved, b.resolved)
    np.testing.assert_array_equal(a.halvings, b.halvings)
    np.testing.assert_array_equal(a.distance, b.distance)


@pytest.mark.parametrize("surface", [True, False])
def test_pooled_correction_equals_the_tree_path(cone90, surface, monkeypatch):
    # The speed-ups (pooled shell patches re-centred on a miss, wide int32 neighbour pools, the
    # margin search reusing known distances) must not move a single bit of the correction: the
    # regula falsi searches amplify even rounding-level changes of their targets to the search
    # tolerance (~1e-6 rad) and change their step counts.
    _, _, test, lb = cone90
    fast = LocalBoundary.from_arrays(lb.to_arrays())
    if not surface:
        fast.surface_epsilon_ = None
    x = np.concatenate([test.quaternions[~test.valid][:500], test.quaternions[test.valid][:100]])
    got = fast.correct(x)
    with monkeypatch.context() as patch:
        _straightforward(patch)
        ref = _tree_path(lb, surface).correct(x)
    assert (~got.valid).sum() > 400 and got.halvings.sum() > 0
    _assert_same_correction(got, ref)
    assert fast._region().exemplars.neighbour_pools(fast.k).members.dtype == np.int32


def test_shell_pool_patches_equal_the_tree(cone90):
    _, _, test, lb = cone90
    x = test.quaternions[~test.valid][:400]
    region = lb._region()
    ex = region.exemplars
    b = np.ascontiguousarray(landing.hull_target(region, x))
    tree = ex.shell_patches(b)
    # Pools centred away from b: some rows are certified from the pool, the rest go to the tree.
    far = quat.slerp(b, x, 0.5)
    pool = ex.shell_pool(far)
    rows = np.arange(b.shape[0])
    got, ok = pools.pooled_knn(b, rows, pool, ex.shell().points, ex.patch_size())
    assert 0 < ok.sum() < b.shape[0]
    np.testing.assert_array_equal(got[ok], tree[ok])
    np.testing.assert_array_equal(ex.shell_patches(b, pool, rows), tree)
    # The pooled plane target is the straightforward one, bitwise.
    for off in (None, 0.5 * lb.epsilon_):
        np.testing.assert_array_equal(
            surface_mod.plane_target(region, x, b, off, pool=ex.shell_pool(far), rows=rows),
            surface_mod.plane_target(region, x, b, off),  # patches from the tree
        )


# ------------------------------------------------------------------------- parameters and tuning


def test_params_round_trip_and_validate():
    lb = LocalBoundary(k=16, refine=2, seed=3)
    params = lb.get_params()
    assert params["k"] == 16 and params["tuning"] == BoundaryTuning()
    clone = LocalBoundary(**params)
    assert clone.get_params() == params
    assert lb.set_params(quantile=0.99) is lb and lb.quantile == 0.99
    with pytest.raises(ValueError, match="`k`"):
        lb.set_params(k=0)
    assert lb.k == 16  # a rejected value leaves the estimator as it was
    with pytest.raises(ValueError, match="Invalid parameters"):
        lb.set_params(depth=3)
    with pytest.raises(ValueError, match="BoundaryTuning"):
        LocalBoundary(tuning={"pool": 64})


def test_tuning_is_recorded_and_saved(cone):
    _, train, test, lb = cone
    assert lb.calibration_["tuning"] == dataclasses.asdict(BoundaryTuning())
    tuning = dataclasses.replace(BoundaryTuning(), cover_factor=2.0, pool=64)
    wide = LocalBoundary(seed=0, n_calibration=500, tuning=tuning).fit(train)
    assert wide.calibration_["tuning"]["cover_factor"] == 2.0
    back = LocalBoundary.from_arrays(wide.to_arrays())
    assert back.tuning == tuning
    x = test.quaternions[:300]
    np.testing.assert_array_equal(back.correct(x).quaternions, wide.correct(x).quaternions)
    # Arrays written before the tuning was recorded read as the defaults.
    arrays = lb.to_arrays()
    record = json.loads(str(arrays["calibration"]))
    del record["tuning"]
    arrays["calibration"] = np.array(json.dumps(record))
    assert LocalBoundary.from_arrays(arrays).tuning == BoundaryTuning()


@pytest.mark.parametrize("clamp", [0.02, 0.05])
def test_illinois_finds_the_sign_change(clamp):
    # Margins > 0 (failing) below each row's root, ≤ 0 (passing) from it on.
    root = np.array([0.05, 0.3, 0.5, 0.97])

    def margins(rows, t):
        return np.tanh(4.0 * (root[rows] - t)), None

    hi, steps, failed = search.illinois(
        margins,
        np.tanh(4.0 * root),
        np.tanh(4.0 * (root - 1.0)),
        np.ones(4),
        max_steps=40,
        tolerance=1e-9,
        clamp=clamp,
        floor=0.0,
    )
    assert not failed.any()
    assert np.all(hi >= root) and np.all(hi - root < 1e-9)
    assert steps.max() < 20


def test_illinois_flags_rows_it_cannot_evaluate():
    def margins(rows, t):
        return 0.5 - t, rows != 1

    hi, steps, failed = search.illinois(
        margins, np.full(3, 0.5), np.full(3, -0.5), np.ones(3),
        max_steps=30, tolerance=1e-9, clamp=0.05, floor=0.0,
    )  # fmt: skip
    np.testing.assert_array_equal(failed, [False, True, False])
    assert steps[1] == 1 and hi[1] == 1.0


def test_pools_built_on_demand_equal_pools_built_at_once(cone):
    # A pool is built when a query first reaches its exemplar; in whatever order the rows come,
    # each equals the one a single query of every centre gives, bitwise.
    _, _, test, lb = cone
    ex = LocalBoundary.from_arrays(lb.to_arrays())._region().exemplars
    size = max(ex.tuning.neighbour_pool, lb.k)
    whole = pools.build_pool(ex.index, ex.points, size)
    lazy = pools.LazyPools(ex.index, ex.points, size)
    rng = np.random.default_rng(3)
    first = rng.choice(len(ex), size=50, replace=False)
    part = lazy.get(first)
    assert lazy.built.sum() == 50
    np.testing.assert_array_equal(part.members[first], whole.members[first])
    np.testing.assert_array_equal(part.reach[first], whole.reach[first])
    full = lazy.get()
    assert lazy.built.all()
    np.testing.assert_array_equal(full.members, whole.members)
    np.testing.assert_array_equal(full.reach, whole.reach)
    # The test reaches only the pools of the exemplars its slow-path queries are nearest to.
    fresh = LocalBoundary.from_arrays(lb.to_arrays())
    valid, dist = fresh.test(test.quaternions)
    built = fresh._region().exemplars._neighbour_pools[size].built
    assert 0 < built.sum() < len(ex)
    ref_valid, ref_dist = lb.test(test.quaternions)
    np.testing.assert_array_equal(valid, ref_valid)
    np.testing.assert_array_equal(dist, ref_dist)


@pytest.fixture(scope="module")
def cone30():
    """A small cone: most invalid inputs lie far from it (mean ~85°)."""
    lim = limits.SwingCone(AXIS, 30.0)
    train = limits.sample_virtual_limb(6000, lim, "valid", seed=21).quaternions
    test = limits.sample_virtual_limb(3000, lim, "mixed", seed=22)
    return lim, test, LocalBoundary(seed=0).fit(train)


def test_far_inputs_land_near_the_ideal_on_a_small_cone(cone30):
    # Far from a small region a normal fitted on one boundary patch, carried to the input, moves
    # the landing by distance × its tilt; the far landing picks the boundary by distances.
    lim, test, lb = cone30
    x = test.quaternions[~test.valid]
    region = lb._region()
    first = landing.hull_target(region, x)
    far = landing.far_rows(region, x, first)
    assert far.size > 0.3 * x.shape[0]
    res = lb.correct(x)
    assert res.resolved.all() and lb.is_valid(res.quaternions).all()
    err = np.degrees(quat.angle(res.quaternions, lim.project(x)))
    dist = np.degrees(lim.distance(x))
    assert err.mean() < 3.0
    assert err[dist > 80.0].mean() < 4.0  # was 8.8° with the normals alone


def test_soft_nearest_shell_is_a_unit_rotation_near_the_nearest_shell_exemplar(cone30):
    _, test, lb = cone30
    region = lb._region()
    x = test.quaternions[~test.valid][:200]
    t = landing.soft_nearest_shell(region, x)
    np.testing.assert_allclose(np.linalg.norm(t, axis=1), 1.0, atol=1e-12)
    shell = region.exemplars.shell()
    _, d1 = shell.index.query(x, k=1)
    # The weights fall off with the distance past the nearest: the mean is no farther from the
    # input than the nearest shell exemplar plus a few ε, and passes the test (inside the shell).
    assert np.all(quat.angle(x, t) <= np.asarray(d1).ravel() + 4.0 * lb.epsilon_)
    assert np.mean(lb.is_valid(t)) > 0.95


# ------------------------------------------------------------------ compiled search vs cKDTree


def _with_reference_search(lb: LocalBoundary) -> LocalBoundary:
    """A copy of ``lb`` whose test and correction search with scipy's cKDTree throughout."""
    ref = LocalBoundary.from_arrays(lb.to_arrays())
    ref._exemplars = pools.Exemplars(ref.exemplars_, ref.radius_, ref.tuning, reference=True)
    return ref


def _assert_search_changes_nothing(lb: LocalBoundary, x: np.ndarray, n_correct: int) -> None:
    """The compiled search and the cKDTree give the same test and correction, bit for bit."""
    fast = LocalBoundary.from_arrays(lb.to_arrays())
    ref = _with_reference_search(lb)
    assert isinstance(ref._region().exemplars.search, type(ref._region().exemplars.index))
    v1, d1 = fast.test(x)
    v0, d0 = ref.test(x)
    np.testing.assert_array_equal(v1, v0)
    np.testing.assert_array_equal(d1, d0)
    bad = x[~v0][:n_correct]
    assert len(bad) > 10
    _assert_same_correction(fast.correct(bad), ref.correct(bad))


@pytest.mark.parametrize("which", ["cone", "cone90"])
def test_compiled_search_equals_the_cktree_on_synthetic_limbs(which, request):
    _, _, test, lb = request.getfixturevalue(which)
    x = np.concatenate([test.quaternions, -test.quaternions[:300]])
    _assert_search_changes_nothing(lb, x, 300)


def test_compiled_search_equals_the_cktree_with_held_frames():
    """Held frames (exact duplicates, interchangeable) and copies one rounding apart (equal
    distances between different exemplars, answered by the cKDTree)."""
    take = _take(1500, 60.0, seed=4)
    held = np.repeat(take[::50], 20, axis=0)
    nudged = take[::30] * (1.0 + 2.0**-52)
    lb = LocalBoundary(seed=0).fit(np.concatenate([take, held, nudged]))
    rng = np.random.default_rng(1)
    turn = quat.exp_map(np.radians(15.0) * rng.normal(size=(len(take), 3)))
    x = np.concatenate([take[5::7], quat.multiply(turn, take)[::3], held[::7]])
    _assert_search_changes_nothing(lb, x, 200)


@pytest.mark.shared_data
def test_compiled_search_equals_the_cktree_on_a_real_take():
    """Joints of a real capture: a boundary fitted on every other frame, tested on the rest and
    on the same turned away (a take's frames, and glitches)."""
    from mocap_clean import read_motion
    from tests.conftest import shared_file

    motion = read_motion(shared_file("bvh", "cmu_01_01.bvh"))
    rng = np.random.default_rng(0)
    for name in ("LeftUpLeg", "LeftFoot", "LFingers"):
        j = motion.joint_index(name)
        q = motion.quaternions[:, j][motion.valid[:, j]]
        lb = LocalBoundary(seed=0, n_calibration=2000).fit(q[::2])
        turn = quat.exp_map(np.radians(10.0) * rng.normal(size=(len(q), 3)))
        x = np.concatenate([q[1::2], quat.multiply(turn, q)[::4]])
        _assert_search_changes_nothing(lb, x, 150)
