"""RigidMap: kernel maths against exact references, training, usage, correction, save/load, errors;
the map composed with a local boundary (``default_estimator``)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from rigidmap import LocalBoundary, NotFittedError, default_estimator, limits
from rigidmap import quaternion as quat
from rigidmap.neighbours import kernels as nearest
from rigidmap.som import kernels
from rigidmap.som.base import FORMAT_VERSION
from rigidmap.som.rigid import RigidMap, _cull_bounds, _spatial_blocks

CONE = limits.SwingCone((0.0, 0.0, 1.0), 60.0)


@pytest.fixture(scope="module")
def train() -> np.ndarray:
    return limits.sample_virtual_limb(400, CONE, "valid", seed=1).quaternions


@pytest.fixture(scope="module")
def fitted(train: np.ndarray) -> RigidMap:
    return RigidMap(n_nodes=300, max_epochs=12, seed=0).fit(train)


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
    got = kernels.slerp_rows(w, x, a)
    ref = quat.slerp(w, x, a)
    assert quat.angle(got, ref).max() < 1e-13
    assert np.abs(np.linalg.norm(got, axis=1) - 1.0).max() < 1e-14


def test_kernel_exp_and_atan_bounds() -> None:
    y = -np.linspace(0.0, 60.0, 100001)
    got = kernels.exp_rows(y)
    assert np.max(np.abs(got - np.exp(y))) < 3e-14
    near = y >= -20.0  # every update kept at the default truncation
    assert np.max(np.abs(got[near] / np.exp(y[near]) - 1.0)) < 5e-14
    assert np.max(np.abs(got / np.exp(y) - 1.0)) < 2e-8
    t = np.linspace(0.0, 1.0, 100001)
    z = np.sqrt(t[1:])
    ref = np.concatenate([[1.0], np.arctan(z) / z])
    assert np.max(np.abs(kernels.atan_ratio_rows(t) - ref)) < 3e-15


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
    n = kernels.rigid_epoch(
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
    a = default_estimator(n_nodes=150, max_epochs=4, seed=5).fit(train)
    b = default_estimator(n_nodes=150, max_epochs=4, seed=5).fit(train)
    c = default_estimator(n_nodes=150, max_epochs=4, seed=6).fit(train)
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
    rm = RigidMap(n_nodes=300, max_epochs=5, seed=0, **kw).fit(train)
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
    np.testing.assert_allclose(res.correction, quat.angle(far, res.quaternions))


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
    with pytest.raises(ValueError, match=r"v99\.npz.*99.*format versions 1, 2"):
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


@pytest.mark.parametrize("make", [RigidMap, default_estimator])
def test_unfitted_map_errors(make) -> None:
    rm = make()
    for call in (rm.is_valid, rm.respond, rm.distance, rm.correct, rm.node_coverage):
        with pytest.raises(NotFittedError, match="This RigidMap is not fitted"):
            call(quat.random(3))
    with pytest.raises(ValueError, match="not fitted"):
        rm.save("never.npz")
    for call in (lambda: rm.set_threshold(0.1), rm.without_boundary):
        with pytest.raises(NotFittedError, match="not fitted"):
            call()
    with pytest.raises(AttributeError):
        rm.boundary_  # noqa: B018  (set by fit only)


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
        ({"truncation": 1.0}, "truncation"),
    ],
)
def test_parameter_errors(kw: dict, word: str) -> None:
    with pytest.raises(ValueError, match=word):
        RigidMap(**kw)


def test_boundary_and_method_parameter_errors() -> None:
    with pytest.raises(TypeError, match="method"):
        RigidMap(method="paper")  # the method is the composition now
    with pytest.raises(TypeError, match=r"`boundary` to be a LocalBoundary or None, got str"):
        RigidMap(boundary="local")
    with pytest.raises(TypeError, match="n_node"):
        default_estimator(n_node=10)
    with pytest.raises(ValueError, match="quantile"):
        default_estimator(quantile=2.0)


# ---------------------------------------------------------------- composed with a local boundary


@pytest.fixture(scope="module")
def fitted_default(train: np.ndarray) -> RigidMap:
    return default_estimator(n_nodes=300, max_epochs=12, seed=0).fit(train)


def test_default_estimator_trains_the_same_map_and_delegates_to_its_boundary(
    fitted_default: RigidMap, train: np.ndarray
) -> None:
    paper = RigidMap(n_nodes=300, max_epochs=12, seed=0).fit(train)
    # The Rigid Map itself is trained exactly as in the paper's method.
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
    # The paper's method is unchanged: its correction is the dichotomic search on its own threshold.
    pres = paper.correct(x)
    assert np.array_equal(pres.valid, paper.distance(x) <= paper.threshold_ + 1e-12)
    assert paper.threshold_ > fitted_default.threshold_


def test_default_estimator_splits_parameters_and_seeds_both(train: np.ndarray) -> None:
    est = default_estimator(n_nodes=300, max_epochs=12, seed=4, k=20, surface=False)
    params = est.get_params()
    assert params["seed"] == 4 and params["n_nodes"] == 300
    b = params["boundary"]
    assert isinstance(b, LocalBoundary)
    assert b.get_params() == LocalBoundary(k=20, surface=False, seed=4).get_params()
    est.fit(train)
    # fit fits a copy: the given boundary stays unfitted
    assert est.boundary_ is not b and est.boundary_.k == 20 and est.boundary_.seed == 4
    with pytest.raises(ValueError, match="not fitted"):
        b.is_valid(train[:3])
    assert RigidMap().get_params()["boundary"] is None


def test_set_params_validates_and_keeps_the_fit(fitted: RigidMap, train: np.ndarray) -> None:
    rm = RigidMap(n_nodes=300, max_epochs=12, seed=0)
    assert rm.set_params(seed=3, boundary=LocalBoundary(k=8)) is rm
    assert rm.seed == 3 and rm.boundary.k == 8
    with pytest.raises(ValueError, match=r"Invalid parameters \['method'\]"):
        rm.set_params(method="paper")
    with pytest.raises(ValueError, match="n_nodes"):
        rm.set_params(n_nodes=0)
    assert rm.n_nodes == 300  # a rejected value leaves the parameters as they were
    x = quat.random(200, seed=3)
    before = fitted.distance(x)
    copy = fitted.without_boundary().set_params(smooth=3)
    assert fitted.smooth == 0 and copy.smooth == 3
    np.testing.assert_array_equal(fitted.distance(x), before)


def test_without_boundary_is_the_paper_method_of_the_same_map(
    fitted_default: RigidMap, train: np.ndarray
) -> None:
    paper = RigidMap(n_nodes=300, max_epochs=12, seed=0).fit(train)
    alone = fitted_default.without_boundary()
    assert alone.boundary is None and alone.boundary_ is None
    assert fitted_default.boundary_ is not None  # the original keeps its boundary
    assert alone.threshold_ == paper.threshold_
    x = np.concatenate([train[:50], quat.random(300, seed=5)])
    np.testing.assert_array_equal(alone.is_valid(x), paper.is_valid(x))
    np.testing.assert_array_equal(alone.distance(x), paper.distance(x))
    np.testing.assert_array_equal(alone.correct(x).quaternions, paper.correct(x).quaternions)


def test_set_threshold_moves_the_paper_threshold_and_the_boundary(train: np.ndarray) -> None:
    rm = default_estimator(n_nodes=300, max_epochs=12, seed=0).fit(train)
    paper = RigidMap(n_nodes=300, max_epochs=12, seed=0).fit(train)
    far = quat.random(300, seed=6)
    angle = 2.0 * rm.threshold_
    for m in (rm, paper):
        m.set_threshold(angle)
        assert m.threshold_ == angle
    assert rm.boundary_.epsilon_ == angle
    np.testing.assert_array_equal(rm.without_boundary().is_valid(far), paper.is_valid(far))
    # The paper's test compares chords: the threshold's rotation angle round-trips.
    assert paper.without_boundary().threshold_ == pytest.approx(angle, rel=1e-12)
    paper.set_threshold(-1.0)
    assert not paper.is_valid(train).any()


def test_default_estimator_save_load_round_trip(fitted_default: RigidMap, tmp_path) -> None:
    path = tmp_path / "default.npz"
    fitted_default.save(path)
    with np.load(path, allow_pickle=False) as data:
        manifest = json.loads(str(data["manifest"]))
        assert any(k.startswith("boundary_") for k in data.files)
    assert manifest["method"] == "local" and "method" not in manifest["parameters"]
    assert manifest["boundary_calibration"]["epsilon"] == fitted_default.boundary_.epsilon_
    back = RigidMap.load(path)
    assert back.threshold_ == fitted_default.threshold_
    assert back.boundary.get_params() == fitted_default.boundary.get_params()
    x = quat.random(400, seed=9)
    a, b = fitted_default.correct(x), back.correct(x)
    np.testing.assert_array_equal(a.quaternions, b.quaternions)
    np.testing.assert_array_equal(a.valid, b.valid)
    assert back.boundary_.calibration_ == fitted_default.boundary_.calibration_


def _as_format_1(src, dst) -> None:
    """Rewrite a saved map in format version 1: the method among the parameters, "default" for
    the local boundary, and the same arrays."""
    with np.load(src, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    manifest = json.loads(str(arrays["manifest"]))
    method = manifest.pop("method")
    manifest["parameters"]["method"] = "default" if method == "local" else method
    manifest["format_version"] = 1
    arrays["manifest"] = np.array(json.dumps(manifest, sort_keys=True))
    np.savez(dst, **arrays)


@pytest.mark.parametrize("which", ["paper", "local"])
def test_format_1_files_load_the_same(
    which: str, fitted: RigidMap, fitted_default: RigidMap, tmp_path
) -> None:
    rm = fitted if which == "paper" else fitted_default
    rm.save(tmp_path / "new.npz")
    _as_format_1(tmp_path / "new.npz", tmp_path / "old.npz")
    back = RigidMap.load(tmp_path / "old.npz")
    assert (back.boundary is None) == (which == "paper")
    assert back.threshold_ == rm.threshold_
    x = quat.random(400, seed=9)
    np.testing.assert_array_equal(back.distance(x), rm.distance(x))
    np.testing.assert_array_equal(back.correct(x).quaternions, rm.correct(x).quaternions)
    back.save(tmp_path / "again.npz")  # written in the current format
    with np.load(tmp_path / "again.npz") as data:
        manifest = json.loads(str(data["manifest"]))
    assert manifest["format_version"] == FORMAT_VERSION and manifest["method"] == which


def test_default_estimator_passes_blocks_to_the_calibration(train: np.ndarray) -> None:
    times = np.arange(train.shape[0]) / 120.0
    rm = default_estimator(n_nodes=300, max_epochs=12, seed=0)
    rm.fit(train, groups=np.zeros(train.shape[0], int), times=times)
    cal = rm.boundary_.calibration_
    assert cal["leave_out"] == "±0.5 s within group"
    # ±0.5 s, or less when a block would span more than its share of the take.
    share = rm.boundary_.tuning.leave_out_max_share
    half = min(0.5, 0.5 * share * times[-1])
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
    w = _bunched_maps()[kind]
    rng = np.random.default_rng(7)
    base = w[rng.integers(0, w.shape[0], 1500)]
    noise = rng.normal(size=base.shape) * 10.0 ** rng.uniform(-7, -0.5, (base.shape[0], 1))
    x = np.concatenate([quat.normalize(base + noise), quat.random(500, seed=8), w[:50]])
    x[::3] *= -1.0  # either sign
    x = np.ascontiguousarray(x)
    idx, d = nearest.tree_nearest(x, *nearest.exact_tree(w))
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
    rm = default_estimator(n_nodes=300, max_epochs=8, seed=0)
    rm.fit(quat.multiply(quat.exp_map(v), centre))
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
    # The map's own test (the bucket grid) agrees with its distance too.
    paper = rm.without_boundary()
    np.testing.assert_array_equal(paper.is_valid(x), paper.distance(x) <= paper.threshold_)


def test_correct_reports_the_usage_winner(fitted: RigidMap, train: np.ndarray) -> None:
    x = np.concatenate([train[:200], quat.random(200, seed=21)])
    res = fitted.correct(x)
    _, idx = fitted._nearest(x)
    assert res.node is not None
    np.testing.assert_array_equal(res.node, idx)
    assert np.unique(res.node).size / fitted.n_nodes_ == fitted.node_coverage(x)


def test_bucket_grid_is_built_on_the_first_paper_test(train: np.ndarray, tmp_path) -> None:
    # A composed map tests with its boundary: the grid (megabytes of lists) is never built;
    # the paper's test on it builds the same grid from the saved radius.
    rm = default_estimator(n_nodes=300, max_epochs=5, seed=0).fit(train)
    rm.save(tmp_path / "m.npz")
    loaded = RigidMap.load(tmp_path / "m.npz")
    x = np.concatenate([quat.random(2000, seed=21), CONE.project(quat.random(2000, seed=22))])
    loaded.is_valid(x)
    assert loaded._grid is None and loaded._grid_radius == rm._grid_radius
    paper = loaded.without_boundary()
    valid = paper.is_valid(x)
    assert loaded._grid is not None and paper._grid is loaded._grid
    assert 0.05 < valid.mean() < 0.95
    np.testing.assert_array_equal(valid, rm.without_boundary().is_valid(x))
    np.testing.assert_array_equal(valid, paper.distance(x) <= paper.threshold_)


# ---------------------------------------------------------------- weights from fewer patterns


def test_map_patterns_trains_the_weights_on_a_strided_subset(train: np.ndarray, tmp_path) -> None:
    full = default_estimator(n_nodes=120, max_epochs=6, seed=0).fit(train)
    part = default_estimator(n_nodes=120, max_epochs=6, seed=0, map_patterns=100).fit(train)
    assert part.get_params()["map_patterns"] == 100
    assert not np.array_equal(full.weights_, part.weights_)  # the weights saw 100 patterns
    # The boundary is fitted on every pattern whatever the map: the same arrays, bit for bit.
    a, b = full.boundary_.to_arrays(), part.boundary_.to_arrays()
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    # The paper's threshold is the largest distance over every pattern, not the 100.
    paper = part.without_boundary()
    assert paper.is_valid(train).all()
    assert paper.threshold_ == pytest.approx(float(np.max(quat.angle(paper.respond(train), train))))
    # Saved with the map; a map of every pattern is saved without the key, as before it existed.
    part.save(tmp_path / "part.npz")
    assert RigidMap.load(tmp_path / "part.npz").map_patterns == 100
    full.save(tmp_path / "full.npz")
    with np.load(tmp_path / "full.npz", allow_pickle=False) as data:
        assert "map_patterns" not in json.loads(str(data["manifest"]))["parameters"]
    assert RigidMap.load(tmp_path / "full.npz").map_patterns is None
    # More patterns than there are: all of them, the same map.
    same = default_estimator(n_nodes=120, max_epochs=6, seed=0, map_patterns=10_000).fit(train)
    np.testing.assert_array_equal(same.weights_, full.weights_)
    for bad in (0, 2.5, -1):
        with pytest.raises(ValueError, match="map_patterns"):
            RigidMap(map_patterns=bad)
