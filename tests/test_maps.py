"""RigidMap: kernel maths against exact references, training, usage, correction, save/load, errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rigidmap import _kernels, limits
from rigidmap import quaternion as quat
from rigidmap.maps import FORMAT_VERSION, RigidMap, _cull_bounds, _spatial_blocks

CONE = limits.SwingCone((0.0, 0.0, 1.0), 60.0)


@pytest.fixture(scope="module")
def train() -> np.ndarray:
    return limits.sample_virtual_limb(400, CONE, "valid", seed=1).quaternions


@pytest.fixture(scope="module")
def fitted(train: np.ndarray) -> RigidMap:
    return RigidMap(n_nodes=300, max_epochs=12, seed=0, method="paper").fit(train)


# ---------------------------------------------------------------- kernel maths


def test_kernel_slerp_matches_exact() -> None:
    rng = np.random.default_rng(0)
    n = 20000
    w = quat.random(n, seed=1)
    x = quat.random(n, seed=2)
    # Tiny to large angles, both signs of the dot product.
    k = n // 2
    x[:k] = quat.normalize(w[:k] + rng.normal(size=(k, 4)) * 10.0 ** rng.uniform(-12, 0, (k, 1)))
    x[: k // 2] *= -1.0
    a = rng.random(n)
    a[:100], a[100:200] = 0.0, 1.0
    got = _kernels.slerp_rows(w, x, a)
    ref = quat.slerp(w, x, a)
    assert quat.angle(got, ref).max() < 1e-13
    assert np.abs(np.linalg.norm(got, axis=1) - 1.0).max() < 1e-14


def test_kernel_exp_and_atan_bounds() -> None:
    y = -np.linspace(0.0, 60.0, 100001)
    got = _kernels.exp_rows(y)
    assert np.max(np.abs(got - np.exp(y))) < 3e-14
    near = y >= -20.0  # every update kept at the default truncation
    assert np.max(np.abs(got[near] / np.exp(y[near]) - 1.0)) < 5e-14
    assert np.max(np.abs(got / np.exp(y) - 1.0)) < 2e-8
    t = np.linspace(0.0, 1.0, 100001)
    z = np.sqrt(t[1:])
    ref = np.concatenate([[1.0], np.arctan(z) / z])
    assert np.max(np.abs(_kernels.atan_ratio_rows(t) - ref)) < 3e-15


def _reference_epoch(w, p, x, winners, lam, sigma, phi, eps):
    """Slow, plain numpy epoch of the method (exact slerp, exact exp, per-node truncation)."""
    w = w.copy()
    for xi, c in zip(x, winners, strict=True):
        d2 = quat.chord(p[c], p) ** 2
        alpha = lam * np.exp(-d2 / (phi * sigma**2))
        keep = alpha >= eps
        w[keep] = quat.slerp(w[keep], xi, alpha[keep])
    return w


def _kernel_epoch(w, p, x, winners, lam, sigma, phi, eps, block):
    perm, bounds = _spatial_blocks(p, block)
    inv = np.argsort(perm)
    pb = p[perm]
    cull2 = np.ascontiguousarray(_cull_bounds(pb, bounds).T)
    w_t = np.ascontiguousarray(w[perm].T)
    n = _kernels.rigid_epoch(
        w_t,
        np.ascontiguousarray(pb.T),
        bounds,
        cull2,
        np.ascontiguousarray(x),
        inv[winners],
        lam,
        1.0 / (phi * sigma**2),
        eps,
    )
    return w_t.T[inv], n


@pytest.mark.parametrize("eps", [0.0, 1e-3])
def test_kernel_epoch_matches_numpy_reference(eps: float) -> None:
    p = quat.align_hemisphere(quat.random(40, seed=3), quat.identity())
    w = quat.random(40, seed=4)
    x = quat.random(25, seed=5)
    winners = np.argmin(quat.chord(x[:, None, :], p[None, :, :]), axis=1)
    for lam, sigma in ((0.9, 1.0), (0.3, 0.2)):
        ref = _reference_epoch(w, p, x, winners, lam, sigma, 2.0, eps)
        for block in (40, 8):  # one block (no culling) and culled blocks
            got, _ = _kernel_epoch(w, p, x, winners, lam, sigma, 2.0, eps, block)
            assert quat.angle(got, ref).max() < 1e-9
            np.testing.assert_allclose(got, ref, atol=1e-9)


def test_block_culling_is_exact() -> None:
    """Skipping whole blocks gives bitwise the result of testing every node."""
    p = quat.align_hemisphere(quat.random(500, seed=6), quat.identity())
    w = quat.random(500, seed=7)
    x = quat.random(60, seed=8)
    winners = np.argmin(quat.chord(x[:, None, :], p[None, :, :]), axis=1)
    one, n_one = _kernel_epoch(w, p, x, winners, 0.5, 0.1, 2.0, 1e-8, 500)
    many, n_many = _kernel_epoch(w, p, x, winners, 0.5, 0.1, 2.0, 1e-8, 16)
    np.testing.assert_array_equal(one, many)
    assert n_one == n_many < 500 * 60  # the truncation did skip updates


def test_truncation_error_within_documented_bound(train: np.ndarray) -> None:
    kw = {"n_nodes": 200, "max_epochs": 8, "seed": 2}
    exact = RigidMap(truncation=0.0, **kw).fit(train)
    cut = RigidMap(truncation=1e-4, **kw).fit(train)
    skipped = exact.n_updates_ - cut.n_updates_
    assert skipped > 0
    bound = 1e-4 * math.pi * skipped
    diff = quat.angle(exact.weights_, cut.weights_).max()
    assert diff <= bound
    # The default truncation (1e-8) is far below anything the method resolves.
    default = RigidMap(**kw).fit(train)
    assert quat.angle(exact.weights_, default.weights_).max() < 1e-6


# ---------------------------------------------------------------- training


def test_history_and_attributes(fitted: RigidMap, train: np.ndarray) -> None:
    h = fitted.history_
    assert set(h) == {"learning_rate", "sigma", "changed", "quantization_error"}
    assert all(v.shape == (fitted.n_epochs_,) for v in h.values())
    np.testing.assert_allclose(
        h["learning_rate"], 0.5 * np.exp(-0.13 * np.arange(12))[: len(h["learning_rate"])]
    )
    assert h["quantization_error"][-1] < h["quantization_error"][0]
    assert fitted.positions_.shape == fitted.weights_.shape
    np.testing.assert_allclose(np.linalg.norm(fitted.weights_, axis=1), 1.0, atol=1e-12)
    # Positions cover the hemisphere of the data's mean; weights lie in it.
    assert np.all(fitted.positions_ @ fitted.pole_ >= -1e-9)
    assert np.all(fitted.weights_ @ fitted.pole_ >= 0.0)
    assert fitted.threshold_ > 0.0
    assert fitted.is_valid(train).all()  # the threshold is the max over training


def test_convergence_stops_early_on_easy_data() -> None:
    centres = quat.from_euler("ZXY", [[0, 0, 0], [40, 0, 0], [0, 40, 0]], degrees=True)
    patterns = np.repeat(centres, 20, axis=0)
    rm = RigidMap(n_nodes=100, max_epochs=40, seed=0).fit(patterns)
    assert rm.converged_ and rm.n_epochs_ < 40
    assert rm.history_["changed"][-1] == 0


def test_determinism_by_seed(train: np.ndarray) -> None:
    a = RigidMap(n_nodes=150, max_epochs=4, seed=5).fit(train)
    b = RigidMap(n_nodes=150, max_epochs=4, seed=5).fit(train)
    c = RigidMap(n_nodes=150, max_epochs=4, seed=6).fit(train)
    np.testing.assert_array_equal(a.weights_, b.weights_)
    assert a.threshold_ == b.threshold_
    assert not np.array_equal(a.weights_, c.weights_)


@pytest.mark.parametrize(
    "kw",
    [
        {"layout": "union720"},
        {"layout": "superfib", "hemisphere": False},
        {"layout": "osphere", "init": "positions"},
        {"smooth": 3},
        {"threshold_quantile": 0.9},
    ],
)
def test_variants_fit_and_test(kw: dict, train: np.ndarray) -> None:
    rm = RigidMap(n_nodes=300, max_epochs=5, seed=0, method="paper", **kw).fit(train)
    valid = rm.is_valid(train)
    if kw.get("threshold_quantile", 1.0) < 1.0:
        assert 0.85 <= valid.mean() < 1.0
    else:
        assert valid.all()
    r = rm.respond(train[:10])
    np.testing.assert_allclose(np.linalg.norm(r, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(rm.distance(train[:10]), quat.angle(train[:10], r), atol=1e-12)


# ---------------------------------------------------------------- usage


def test_valid_inputs_pass_far_outside_fail_and_are_corrected(fitted: RigidMap) -> None:
    inside = limits.sample_virtual_limb(500, limits.SwingCone((0, 0, 1), 45.0), seed=9)
    assert fitted.is_valid(inside.quaternions).mean() > 0.97
    # Far outside: swing 150–180° about a horizontal axis.
    rng = np.random.default_rng(10)
    phi = rng.uniform(0, 2 * np.pi, 300)
    swing = np.radians(rng.uniform(150, 180, 300))
    axis = np.stack([np.cos(phi), np.sin(phi), 0 * phi], axis=1)
    far = np.concatenate([np.cos(swing / 2)[:, None], np.sin(swing / 2)[:, None] * axis], axis=1)
    assert not fitted.is_valid(far).any()
    res = fitted.correct(far, halvings=20)
    assert not res.valid.any() and res.resolved.all()
    assert np.all(res.halvings <= 20) and np.all(res.halvings > 0)
    before = CONE.distance(far)
    after = CONE.distance(res.quaternions)
    # Onto the boundary of the learned region: inside the cone or within the threshold of it.
    assert np.all(after <= fitted.threshold_ + 1e-6)
    assert np.all(after < before - np.radians(60))
    np.testing.assert_allclose(res.correction_deg, np.degrees(quat.angle(far, res.quaternions)))


def test_correct_leaves_valid_rows_bitwise(fitted: RigidMap, train: np.ndarray) -> None:
    x = np.concatenate([train[:50] * 1.0, -train[50:100]])  # any sign is valid
    res = fitted.correct(x)
    assert res.valid.all()
    np.testing.assert_array_equal(res.quaternions, x)
    assert np.all(res.halvings == 0)


def test_sign_invariance(fitted: RigidMap) -> None:
    x = quat.random(300, seed=11)
    np.testing.assert_array_equal(fitted.is_valid(x), fitted.is_valid(-x))
    np.testing.assert_allclose(fitted.distance(x), fitted.distance(-x), atol=1e-12)
    a, b = fitted.correct(x), fitted.correct(-x)
    np.testing.assert_allclose(a.quaternions, -b.quaternions, atol=1e-12)


def test_grid_search_matches_kd_tree_and_test_matches_distance(fitted: RigidMap) -> None:
    from scipy.spatial import cKDTree

    x = np.concatenate([quat.random(3000, seed=13), CONE.project(quat.random(3000, seed=14))])
    tree = cKDTree(np.concatenate([fitted.weights_, -fitted.weights_]))
    d_ref, i_ref = tree.query(x)
    d, i = fitted._nearest(x)
    np.testing.assert_array_equal(i, i_ref % fitted.n_nodes_)
    np.testing.assert_allclose(d, d_ref, rtol=0, atol=1e-15)
    # The grid answers the test for every query; it must agree exactly with the distance.
    valid = fitted.is_valid(x)
    assert 0.05 < valid.mean() < 0.95
    np.testing.assert_array_equal(valid, fitted.distance(x) <= fitted.threshold_)


def test_node_coverage_and_quantization(fitted: RigidMap, train: np.ndarray) -> None:
    cov = fitted.node_coverage(train)
    assert 0.0 < cov <= 1.0
    assert fitted.node_coverage(train[:1]) == pytest.approx(1.0 / fitted.n_nodes_)
    assert fitted.quantization_error(train) == pytest.approx(
        fitted.history_["quantization_error"][-1]
    )


# ---------------------------------------------------------------- save / load


def test_save_load_round_trip(fitted: RigidMap, tmp_path) -> None:
    path = tmp_path / "map.npz"
    fitted.save(path)
    back = RigidMap.load(path)
    assert back.threshold_ == fitted.threshold_
    assert back.get_params() == fitted.get_params()
    np.testing.assert_array_equal(back.weights_, fitted.weights_)
    np.testing.assert_array_equal(back.positions_, fitted.positions_)
    for k, v in fitted.history_.items():
        np.testing.assert_array_equal(back.history_[k], v)
    assert (back.n_epochs_, back.converged_) == (fitted.n_epochs_, fitted.converged_)
    x = quat.random(500, seed=12)
    np.testing.assert_array_equal(back.respond(x), fitted.respond(x))
    np.testing.assert_array_equal(back.is_valid(x), fitted.is_valid(x))
    np.testing.assert_array_equal(back.correct(x).quaternions, fitted.correct(x).quaternions)
    with np.load(path, allow_pickle=False) as data:
        manifest = json.loads(str(data["manifest"]))
    assert manifest["format_version"] == FORMAT_VERSION and manifest["class"] == "RigidMap"


def _rewrite_manifest(src, dst, **changes) -> None:
    with np.load(src, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    manifest = json.loads(str(arrays["manifest"]))
    manifest.update(changes)
    arrays["manifest"] = np.array(json.dumps(manifest))
    np.savez(dst, **arrays)


def test_load_rejects_other_format_version_and_class(fitted: RigidMap, tmp_path) -> None:
    path = tmp_path / "map.npz"
    fitted.save(path)
    other = tmp_path / "v99.npz"
    _rewrite_manifest(path, other, format_version=99)
    with pytest.raises(ValueError, match=r"v99\.npz.*99.*format version 1"):
        RigidMap.load(other)
    som = tmp_path / "som.npz"
    _rewrite_manifest(path, som, **{"class": "QuaternionSOM"})
    with pytest.raises(ValueError, match=r"som\.npz.*QuaternionSOM"):
        RigidMap.load(som)
    plain = tmp_path / "plain.npz"
    np.savez(plain, weights=np.zeros((2, 4)))
    with pytest.raises(ValueError, match="not a rigidmap file"):
        RigidMap.load(plain)


# ---------------------------------------------------------------- errors


def test_input_errors(fitted: RigidMap) -> None:
    with pytest.raises(ValueError, match=r"Expected `x` to have shape \(n, 4\), got \(10, 3\)"):
        fitted.is_valid(np.ones((10, 3)))
    with pytest.raises(ValueError, match=r"shape \(n, 4\), got \(4,\)"):
        fitted.respond(np.ones(4))
    bad = quat.random(5, seed=0)
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"1 of 5 .*NaN.*index \(2\)"):
        fitted.correct(bad)
    zero = quat.random(5, seed=0)
    zero[3] = 0.0
    with pytest.raises(ValueError, match=r"zero norm.*index \(3\)"):
        fitted.distance(zero)


def test_training_errors() -> None:
    with pytest.raises(ValueError, match="empty training set"):
        RigidMap().fit(np.empty((0, 4)))
    with pytest.raises(ValueError, match=r"`patterns` to have shape \(n, 4\)"):
        RigidMap().fit(np.ones((5, 3)))
    with pytest.raises(ValueError, match="NaN"):
        RigidMap().fit(np.full((5, 4), np.nan))


def test_unfitted_map_errors() -> None:
    rm = RigidMap()
    for call in (rm.is_valid, rm.respond, rm.distance, rm.correct, rm.node_coverage):
        with pytest.raises(ValueError, match="not fitted"):
            call(quat.random(3))
    with pytest.raises(ValueError, match="not fitted"):
        rm.save("never.npz")


@pytest.mark.parametrize(
    ("kw", "word"),
    [
        ({"layout": "cube"}, "layout"),
        ({"n_nodes": 0}, "n_nodes"),
        ({"max_epochs": 0}, "max_epochs"),
        ({"learning_rate": 1.5}, "learning_rate"),
        ({"sigma": 0.0}, "sigma"),
        ({"sigma_decay": -1.0}, "sigma_decay"),
        ({"init": "zeros"}, "init"),
        ({"threshold_quantile": 0.0}, "threshold_quantile"),
        ({"smooth": -1}, "smooth"),
        ({"method": "magic"}, "method"),
        ({"truncation": 1.0}, "truncation"),
    ],
)
def test_parameter_errors(kw: dict, word: str) -> None:
    with pytest.raises(ValueError, match=word):
        RigidMap(**kw)


# ---------------------------------------------------------------- default mode (issue 5)


@pytest.fixture(scope="module")
def fitted_default(train: np.ndarray) -> RigidMap:
    return RigidMap(n_nodes=300, max_epochs=12, seed=0, method="default").fit(train)


def test_default_mode_trains_the_same_map_and_delegates_to_its_boundary(
    fitted_default: RigidMap, train: np.ndarray
) -> None:
    paper = RigidMap(n_nodes=300, max_epochs=12, seed=0, method="paper").fit(train)
    # The Rigid Map itself is trained exactly as in the paper's mode.
    np.testing.assert_array_equal(paper.weights_, fitted_default.weights_)
    assert paper.boundary_ is None
    b = fitted_default.boundary_
    assert fitted_default.threshold_ == b.epsilon_
    x = np.concatenate([train[:50], quat.random(300, seed=5)])
    valid, dist = b.test(x)
    np.testing.assert_array_equal(fitted_default.is_valid(x), valid)
    np.testing.assert_array_equal(fitted_default.distance(x), dist)
    res = fitted_default.correct(x)
    ref = b.correct(x)
    np.testing.assert_array_equal(res.quaternions, ref.quaternions)
    np.testing.assert_array_equal(res.node, paper.correct(x).node)
    assert res.resolved.all() and not res.valid[50:].all()
    # The paper's mode is unchanged: its correction is the dichotomic search on its own threshold.
    pres = paper.correct(x)
    assert np.array_equal(pres.valid, paper.distance(x) <= paper.threshold_ + 1e-12)
    assert paper.threshold_ > fitted_default.threshold_


def test_default_mode_save_load_round_trip(fitted_default: RigidMap, tmp_path) -> None:
    path = tmp_path / "default.npz"
    fitted_default.save(path)
    with np.load(path, allow_pickle=False) as data:
        manifest = json.loads(str(data["manifest"]))
        assert any(k.startswith("boundary_") for k in data.files)
    assert manifest["parameters"]["method"] == "default"
    assert manifest["boundary_calibration"]["epsilon"] == fitted_default.boundary_.epsilon_
    back = RigidMap.load(path)
    assert back.method == "default" and back.threshold_ == fitted_default.threshold_
    x = quat.random(400, seed=9)
    a, b = fitted_default.correct(x), back.correct(x)
    np.testing.assert_array_equal(a.quaternions, b.quaternions)
    np.testing.assert_array_equal(a.valid, b.valid)
    assert back.boundary_.calibration_ == fitted_default.boundary_.calibration_


def test_default_mode_passes_blocks_to_the_calibration(train: np.ndarray) -> None:
    times = np.arange(train.shape[0]) / 120.0
    rm = RigidMap(n_nodes=300, max_epochs=12, seed=0, method="default")
    rm.fit(train, groups=np.zeros(train.shape[0], int), times=times)
    cal = rm.boundary_.calibration_
    assert cal["leave_out"] == "±0.5 s within group"
    # ±0.5 s, or less when a block would span more than LEAVE_OUT_MAX_SHARE of the take.
    from rigidmap.boundary import LEAVE_OUT_MAX_SHARE

    half = min(0.5, 0.5 * LEAVE_OUT_MAX_SHARE * times[-1])
    assert cal["leave_out_s_min"] == pytest.approx(half)
    assert cal["leave_out_block_max"] == 2 * math.floor(half * 120 + 1e-9) + 1


# ---------------------------------------------------------------- exact nearest (k-d tree)


def _bunched_maps() -> dict[str, np.ndarray]:
    """Weight sets shaped like real-data maps (and a uniform one), unit, in one hemisphere."""
    rng = np.random.default_rng(5)
    centre = quat.normalize(np.array([0.9, 0.2, -0.3, 0.1]))

    def near(n: int, scale: float, dims: int = 3) -> np.ndarray:
        v = np.zeros((n, 3))
        v[:, :dims] = rng.normal(size=(n, dims)) * scale
        return quat.multiply(quat.exp_map(v), centre)

    line = quat.multiply(
        quat.exp_map(np.outer(np.linspace(-1e-3, 1e-3, 500), [0.3, 0.9, 0.1])), centre
    )
    return {
        "uniform": quat.align_hemisphere(quat.random(1500, seed=3), centre),
        # most weights pulled onto one spot far tighter than the threshold, a few spread out
        "bunched": np.concatenate([near(1400, 2e-4), near(100, 0.3)]),
        "line": np.repeat(line, 3, axis=0),  # rank 1, exact duplicates
        "plane": near(1000, 0.2, dims=2),  # rank 2 (a hinge joint)
        "identical": np.repeat(centre[None], 67, axis=0),  # a constant joint
    }


def _brute_nearest(x: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First minimum over ±w of the squared chord, summed in the kernels' order."""
    pts = np.concatenate([w, -w])
    idx = np.empty(x.shape[0], dtype=np.int64)
    d = np.empty(x.shape[0])
    for s in range(0, x.shape[0], 250):
        e = x[s : s + 250, None, :] - pts[None, :, :]
        d2 = (
            e[..., 0] * e[..., 0]
            + e[..., 1] * e[..., 1]
            + e[..., 2] * e[..., 2]
            + e[..., 3] * e[..., 3]
        )
        idx[s : s + 250] = np.argmin(d2, axis=1)
        d[s : s + 250] = np.sqrt(d2[np.arange(d2.shape[0]), idx[s : s + 250]])
    return idx, d


@pytest.mark.parametrize("kind", ["uniform", "bunched", "line", "plane", "identical"])
def test_tree_nearest_is_exact_on_bunched_and_uniform_maps(kind: str) -> None:
    from rigidmap.maps import _exact_tree

    w = _bunched_maps()[kind]
    rng = np.random.default_rng(7)
    base = w[rng.integers(0, w.shape[0], 1500)]
    noise = rng.normal(size=base.shape) * 10.0 ** rng.uniform(-7, -0.5, (base.shape[0], 1))
    x = np.concatenate([quat.normalize(base + noise), quat.random(500, seed=8), w[:50]])
    x[::3] *= -1.0  # either sign
    x = np.ascontiguousarray(x)
    idx, d = _kernels.tree_nearest(x, *_exact_tree(w))
    ref_i, ref_d = _brute_nearest(x, w)
    np.testing.assert_array_equal(d, ref_d)  # bit for bit, the formula of the grid's test
    np.testing.assert_array_equal(idx, ref_i)  # ties: the smallest index, + before −


def test_map_on_nearly_constant_data_agrees_with_ckdtree_and_its_test() -> None:
    """A joint that barely moves (weights bunched far tighter than the threshold), end to end."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(4)
    centre = quat.normalize(np.array([0.7, -0.1, 0.6, 0.2]))
    v = rng.normal(size=(400, 3)) * 2e-4
    v[:4] *= 200.0  # a few frames ~2-3° off: the threshold is as wide as they are
    rm = RigidMap(n_nodes=300, max_epochs=8, seed=0).fit(quat.multiply(quat.exp_map(v), centre))
    spread = np.median(
        quat.chord(rm.weights_, rm.weights_.mean(axis=0) / np.linalg.norm(rm.weights_.mean(axis=0)))
    )
    assert spread < 0.1 * rm._chord_threshold  # the regime that made the bucket grid slow
    x = quat.multiply(
        quat.exp_map(rng.normal(size=(2000, 3)) * 10.0 ** rng.uniform(-4, -0.5, (2000, 1))), centre
    )
    x[::2] *= -1.0
    d, i = rm._nearest(x)
    d_ref, i_ref = cKDTree(np.concatenate([rm.weights_, -rm.weights_])).query(x)
    np.testing.assert_allclose(d, d_ref, rtol=0, atol=1e-15)
    np.testing.assert_allclose(
        quat.chord(rm.weights_[i], x), quat.chord(rm.weights_[i_ref % rm.n_nodes_], x), atol=1e-15
    )
    valid = rm.is_valid(x)
    assert 0.05 < valid.mean() < 0.95
    np.testing.assert_array_equal(valid, rm.distance(x) <= rm.threshold_)


def test_correct_reports_the_usage_winner(fitted: RigidMap, train: np.ndarray) -> None:
    x = np.concatenate([train[:200], quat.random(200, seed=21)])
    res = fitted.correct(x)
    _, idx = fitted._nearest(x)
    assert res.node is not None
    np.testing.assert_array_equal(res.node, idx)
    assert np.unique(res.node).size / fitted.n_nodes_ == fitted.node_coverage(x)
