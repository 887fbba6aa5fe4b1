"""QuaternionSOM: kernel against a numpy reference, and the same interface as RigidMap."""

from __future__ import annotations

import numpy as np
import pytest

from rigidmap import limits
from rigidmap import quaternion as quat
from rigidmap.som import QuaternionSOM, RigidMap, kernels

CONE = limits.SwingCone((0.0, 0.0, 1.0), 60.0)


@pytest.fixture(scope="module")
def train() -> np.ndarray:
    return limits.sample_virtual_limb(400, CONE, "valid", seed=1).quaternions


@pytest.fixture(scope="module")
def som(train: np.ndarray) -> QuaternionSOM:
    return QuaternionSOM(rows=10, cols=10, max_epochs=15, seed=0).fit(train)


def _reference_som_epoch(w, grid, x, lam, sigma, phi, eps):
    w = w.copy()
    winners = []
    for xi in x:
        c = int(np.argmin(quat.angle(w, xi)))  # winner by WEIGHT, before this update
        winners.append(c)
        d2 = np.sum((grid - grid[c]) ** 2, axis=1)
        alpha = lam * np.exp(-d2 / (phi * sigma**2))
        keep = alpha >= eps
        w[keep] = quat.slerp(w[keep], xi, alpha[keep])
    return w, np.array(winners)


@pytest.mark.parametrize("eps", [0.0, 1e-3])
def test_som_kernel_matches_numpy_reference(eps: float) -> None:
    r, c = np.divmod(np.arange(36), 6)
    grid = np.stack([r, c], axis=1).astype(float)
    w = quat.random(36, seed=2)
    x = quat.random(30, seed=3)
    for lam, sigma in ((0.8, 3.0), (0.3, 0.7)):
        ref, ref_win = _reference_som_epoch(w, grid, x, lam, sigma, 2.0, eps)
        w_t = np.ascontiguousarray(w.T)
        win = kernels.som_epoch(
            w_t, np.ascontiguousarray(grid.T), x, lam, 1.0 / (2.0 * sigma**2), eps
        )
        np.testing.assert_array_equal(win, ref_win)
        assert quat.angle(w_t.T, ref).max() < 1e-9


def test_fit_threshold_and_test(som: QuaternionSOM, train: np.ndarray) -> None:
    assert som.weights_.shape == (100, 4) and som.grid_.shape == (100, 2)
    assert som.threshold_ > 0.0
    assert som.is_valid(train).all()
    assert set(som.history_) == {"learning_rate", "sigma", "changed", "quantization_error"}
    assert som.history_["sigma"][0] == 5.0  # default σ0 = max(rows, cols) / 2
    inside = limits.sample_virtual_limb(300, limits.SwingCone((0, 0, 1), 40.0), seed=4)
    assert som.is_valid(inside.quaternions).mean() > 0.97


def test_far_outside_fail_and_are_corrected(som: QuaternionSOM) -> None:
    rng = np.random.default_rng(5)
    phi = rng.uniform(0, 2 * np.pi, 200)
    swing = np.radians(rng.uniform(150, 180, 200))
    axis = np.stack([np.cos(phi), np.sin(phi), 0 * phi], axis=1)
    far = np.concatenate([np.cos(swing / 2)[:, None], np.sin(swing / 2)[:, None] * axis], axis=1)
    assert not som.is_valid(far).any()
    res = som.correct(far)
    assert res.resolved.all() and np.all(res.halvings <= 20)
    assert np.all(CONE.distance(res.quaternions) <= som.threshold_ + 1e-6)


def test_valid_rows_bitwise_unchanged(som: QuaternionSOM, train: np.ndarray) -> None:
    res = som.correct(train[:80])
    np.testing.assert_array_equal(res.quaternions, train[:80])


def test_determinism(train: np.ndarray) -> None:
    a = QuaternionSOM(rows=6, cols=6, max_epochs=3, seed=1).fit(train)
    b = QuaternionSOM(rows=6, cols=6, max_epochs=3, seed=1).fit(train)
    np.testing.assert_array_equal(a.weights_, b.weights_)


def test_save_load_round_trip_and_class_check(som: QuaternionSOM, tmp_path) -> None:
    path = tmp_path / "som.npz"
    som.save(path)
    back = QuaternionSOM.load(path)
    assert back.get_params() == som.get_params() and back.threshold_ == som.threshold_
    x = quat.random(300, seed=6)
    np.testing.assert_array_equal(back.respond(x), som.respond(x))
    np.testing.assert_array_equal(back.is_valid(x), som.is_valid(x))
    np.testing.assert_array_equal(back.grid_, som.grid_)
    with pytest.raises(ValueError, match=r"som\.npz.*QuaternionSOM.*RigidMap"):
        RigidMap.load(path)


def test_errors() -> None:
    with pytest.raises(ValueError, match="not fitted"):
        QuaternionSOM().is_valid(quat.random(2))
    with pytest.raises(ValueError, match="empty training set"):
        QuaternionSOM().fit(np.empty((0, 4)))
    with pytest.raises(ValueError, match=r"shape \(n, 4\), got \(3, 5\)"):
        QuaternionSOM().fit(np.ones((3, 5)))
    with pytest.raises(ValueError, match="rows"):
        QuaternionSOM(rows=0)


@pytest.mark.parametrize("n_nodes", [200, 1500])
def test_rigid_epochs_on_node_lists_give_the_block_kernels_bits(monkeypatch, n_nodes) -> None:
    """Late epochs visit per-winner node lists instead of blocks: the same weights, bit for bit."""
    from rigidmap.som import rigid

    lim = limits.SwingCone((0.0, 0.0, 1.0), 70.0, twist_deg=(-20.0, 20.0))
    x = limits.sample_virtual_limb(2000, lim, "valid", seed=5).quaternions
    used: list[str] = []
    real_lists, real_blocks = kernels.rigid_epoch_lists, kernels.rigid_epoch

    def lists(*a):
        used.append("lists")
        return real_lists(*a)

    def blocks(*a):
        used.append("blocks")
        return real_blocks(*a)

    monkeypatch.setattr(kernels, "rigid_epoch_lists", lists)
    monkeypatch.setattr(kernels, "rigid_epoch", blocks)
    fast = RigidMap(n_nodes=n_nodes, max_epochs=25, seed=3).fit(x)
    assert "lists" in used and "blocks" in used
    monkeypatch.setattr(rigid, "_LIST_SHARE", -1.0)  # never the lists
    used.clear()
    ref = RigidMap(n_nodes=n_nodes, max_epochs=25, seed=3).fit(x)
    assert set(used) == {"blocks"}
    assert np.array_equal(fast.weights_, ref.weights_)
    assert fast.n_updates_ == ref.n_updates_
    for key in ref.history_:
        assert np.array_equal(fast.history_[key], ref.history_[key])



@pytest.mark.parametrize("spread", [0.0, 1e-9, 0.02, 0.5])
def test_usage_by_blocks_matches_the_brute_force_scan(train: np.ndarray, spread: float) -> None:
    """Pruned by blocks, the usage winners and chords are the scan's bits, ties included."""
    from rigidmap.neighbours import kernels as nearest

    rng = np.random.default_rng(4)
    n_nodes = 700
    w = quat.normalize(train[0] + spread * rng.normal(size=(n_nodes, 4)))
    w[100:200] = w[0]  # exact duplicates: ties go to the lowest node
    bounds = np.arange(0, n_nodes + 1, 64)
    bounds[-1] = n_nodes
    of = np.repeat(np.arange(bounds.size - 1), np.diff(bounds))
    centres = np.add.reduceat(quat.align_hemisphere(w, w[bounds[:-1]][of]), bounds[:-1], axis=0)
    centres /= np.linalg.norm(centres, axis=1, keepdims=True)
    radii = np.maximum.reduceat(quat.chord(w, centres[of]), bounds[:-1]) + 1e-7
    start = rng.integers(0, n_nodes, size=len(train))
    got = kernels.usage_by_blocks(np.ascontiguousarray(w.T), bounds, centres, radii, train, start)
    want = nearest.nearest_by_dot(np.ascontiguousarray(w.T), train)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
