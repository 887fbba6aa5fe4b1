"""Map-quality metrics in rigidmap.metrics: analytic cases, brute force, summaries split by validity."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rigidmap import layouts, metrics, quaternion


def rotation_about_z(deg):
    """Unit quaternions of rotations by `deg` degrees about z, shape (len(deg), 4)."""
    half = np.radians(np.asarray(deg, float)) / 2
    return np.stack([np.cos(half), 0 * half, 0 * half, np.sin(half)], axis=-1)


def brute_nearest(queries, points, k):
    """Reference: rotation angle to every point, sorted."""
    ang = quaternion.angle(queries[:, None, :], points[None, :, :])
    order = np.argsort(ang, axis=1, kind="stable")[:, :k]
    return order, np.take_along_axis(ang, order, axis=1)


# --------------------------------------------------------------------------- against the ideal


def test_identical_outputs_have_zero_error():
    q = quaternion.random(100, seed=1)
    assert metrics.mse_against_ideal(q, q) == 0.0
    np.testing.assert_array_equal(metrics.angular_errors(q, q), 0.0)


def test_antipodal_outputs_are_not_errors():
    q = quaternion.random(100, seed=2)
    assert metrics.mse_against_ideal(-q, q) == pytest.approx(0.0, abs=1e-30)
    np.testing.assert_allclose(metrics.angular_errors(q, -q), 0.0, atol=1e-15)


def test_known_angle_offsets():
    deg = np.array([0.0, 10.0, 45.0, 90.0, 180.0])
    ideal = quaternion.random(len(deg), seed=3)
    output = quaternion.multiply(ideal, rotation_about_z(deg))
    np.testing.assert_allclose(np.degrees(metrics.angular_errors(output, ideal)), deg, atol=1e-9)
    # chord² = 2 − 2|cos(θ/2)| for a rotation by θ.
    expected = np.mean(2 - 2 * np.abs(np.cos(np.radians(deg) / 2)))
    assert metrics.mse_against_ideal(output, ideal) == pytest.approx(expected, rel=1e-12)


def test_inputs_are_normalised_and_checked():
    q = quaternion.random(5, seed=0)
    np.testing.assert_allclose(metrics.angular_errors(3 * q, q), 0.0, atol=1e-7)
    with pytest.raises(
        ValueError, match=r"`ideal` to have the shape of `output` \(5, 4\), got \(4, 4\)"
    ):
        metrics.mse_against_ideal(q, q[:4])
    with pytest.raises(ValueError, match=r"`output` to have shape \(n, 4\), got \(5, 3\)"):
        metrics.angular_errors(q[:, :3], q[:, :3])
    bad = q.copy()
    bad[2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        metrics.angular_errors(bad, q)
    assert math.isnan(metrics.mse_against_ideal(np.zeros((0, 4)), np.zeros((0, 4))))


def test_error_summary_splits_by_true_validity():
    deg = np.array([0.0, 0.0, 0.0, 10.0, 20.0, 30.0, 40.0])
    valid = np.array([True, True, True, False, False, False, False])
    ideal = quaternion.random(len(deg), seed=5)
    output = quaternion.multiply(ideal, rotation_about_z(deg))
    s = metrics.error_summary(output, ideal, valid)
    assert (s["n"], s["valid_n"], s["invalid_n"]) == (7, 3, 4)
    assert s["valid_mean_deg"] == pytest.approx(0.0, abs=1e-9)
    assert s["valid_mse"] == pytest.approx(0.0, abs=1e-20)
    assert s["invalid_mean_deg"] == pytest.approx(25.0)
    assert s["invalid_max_deg"] == pytest.approx(40.0)
    assert s["invalid_p95_deg"] == pytest.approx(np.percentile([10, 20, 30, 40], 95))
    assert s["mean_deg"] == pytest.approx(100.0 / 7)
    assert s["p95_deg"] == pytest.approx(np.percentile(deg, 95))
    chord2 = 2 - 2 * np.cos(np.radians(deg) / 2)
    assert s["mse"] == pytest.approx(chord2.mean())
    assert s["invalid_mse"] == pytest.approx(chord2[3:].mean())
    assert s["mse"] == pytest.approx(metrics.mse_against_ideal(output, ideal))
    # A missing group is reported as empty, not an error.
    s_all = metrics.error_summary(output, ideal, np.ones(len(deg), bool))
    assert s_all["invalid_n"] == 0 and math.isnan(s_all["invalid_mean_deg"])
    with pytest.raises(ValueError, match=r"`valid_truth` to have shape \(7,\)"):
        metrics.error_summary(output, ideal, valid[:5])


# --------------------------------------------------------------------------- classification


def test_classification_accuracy_and_confusion():
    truth = np.array([1, 1, 1, 1, 0, 0, 0, 0, 0, 0], bool)
    pred = np.array([1, 1, 1, 0, 1, 0, 0, 0, 0, 0], bool)
    assert metrics.classification_accuracy(pred, truth) == pytest.approx(0.8)
    c = metrics.confusion(pred, truth)
    assert (c["tp"], c["fp"], c["fn"], c["tn"]) == (3, 1, 1, 5)
    assert c["accuracy"] == pytest.approx(0.8)
    assert c["precision"] == pytest.approx(0.75)
    assert c["recall"] == pytest.approx(0.75)
    assert c["f1"] == pytest.approx(0.75)
    # Detecting the invalid class: swap roles.
    inv = metrics.confusion(~pred, ~truth)
    assert (inv["tp"], inv["fp"], inv["fn"], inv["tn"]) == (5, 1, 1, 3)
    assert inv["precision"] == pytest.approx(5 / 6)


def test_confusion_undefined_scores_are_nan_and_masks_are_checked():
    c = metrics.confusion(np.zeros(4, bool), np.zeros(4, bool))
    assert c["tn"] == 4 and c["accuracy"] == 1.0
    assert math.isnan(c["precision"]) and math.isnan(c["recall"]) and math.isnan(c["f1"])
    assert metrics.classification_accuracy([1, 0], [1, 1]) == 0.5  # 0/1 accepted
    with pytest.raises(ValueError, match="boolean"):
        metrics.classification_accuracy(np.array([0.5, 1.0]), np.array([True, True]))
    with pytest.raises(ValueError, match=r"`true_valid` to have shape \(2,\)"):
        metrics.classification_accuracy([True, False], [True])


def test_fraction_changed():
    x = quaternion.random(6, seed=7)
    y = x.copy()
    y[1] = -y[1]  # same rotation
    y[2] = quaternion.multiply(y[2], rotation_about_z([0.01])[0])  # 0.01° ≈ 1.7e-4 rad
    y[4] = quaternion.multiply(y[4], rotation_about_z([5.0])[0])
    mask = np.array([True, True, True, True, False, False])
    assert metrics.fraction_changed(x, y, mask) == pytest.approx(1 / 4)
    assert metrics.fraction_changed(x, y, ~mask) == pytest.approx(1 / 2)
    assert metrics.fraction_changed(x, y, mask, tol_rad=1e-4) == pytest.approx(1 / 4)
    assert metrics.fraction_changed(x, y, mask, tol_rad=1e-2) == 0.0
    assert math.isnan(metrics.fraction_changed(x, y, np.zeros(6, bool)))


# --------------------------------------------------------------------------- map quality


def test_quantization_error_against_brute_force():
    patterns = quaternion.random(300, seed=8)
    weights = layouts.get("superfib", 200)
    _, ref = brute_nearest(patterns, weights, 1)
    assert metrics.quantization_error(patterns, weights) == pytest.approx(ref.mean(), rel=1e-12)
    assert metrics.quantization_error(weights, weights) == 0.0
    assert metrics.quantization_error(-weights[:10], weights) == 0.0


def test_quantization_error_known_offset():
    weights = layouts.get("600cell", hemisphere=True)
    patterns = quaternion.multiply(weights, rotation_about_z([6.0])[0])  # well inside every cell
    assert math.degrees(metrics.quantization_error(patterns, weights)) == pytest.approx(6.0)


def test_topographic_error_on_an_ordered_and_a_scrambled_map():
    positions = layouts.get("600cell", hemisphere=True)
    neighbour = math.radians(72.0) + 1e-6
    # Patterns at the midpoints of edges: the two best weights are the edge's end nodes.
    gram = positions @ positions.T
    i, j = np.nonzero(np.triu(np.abs(gram - (1 + 5**0.5) / 4) < 1e-9, 1))
    mid = positions[i] + positions[j] * np.sign(gram[i, j])[:, None]
    patterns = mid / np.linalg.norm(mid, axis=1, keepdims=True)
    patterns = quaternion.multiply(patterns, rotation_about_z([0.5])[0])  # break the exact ties
    assert metrics.topographic_error(patterns, positions, positions, neighbour) == 0.0
    # Scramble which node owns which weight: most best-matching pairs stop being neighbours.
    perm = np.random.default_rng(0).permutation(len(positions))
    err = metrics.topographic_error(patterns, positions[perm], positions, neighbour)
    idx, _ = brute_nearest(patterns, positions[perm], 2)
    ref = np.mean(quaternion.angle(positions[idx[:, 0]], positions[idx[:, 1]]) > neighbour)
    assert err == pytest.approx(ref) and err > 0.5
    with pytest.raises(ValueError, match="shape of `weights`"):
        metrics.topographic_error(patterns, positions, positions[:10], neighbour)
    with pytest.raises(ValueError, match="at least 2 nodes"):
        metrics.topographic_error(patterns, positions[:1], positions[:1], neighbour)


def test_node_coverage():
    weights = layouts.get("600cell", hemisphere=True)
    assert metrics.node_coverage(weights, weights) == 1.0
    assert metrics.node_coverage(-weights[:15], weights) == pytest.approx(15 / 60)
    assert metrics.node_coverage(np.repeat(weights[:1], 100, axis=0), weights) == pytest.approx(
        1 / 60
    )
    assert metrics.node_coverage(np.zeros((0, 4)), weights) == 0.0
    patterns = quaternion.random(2000, seed=9)
    idx, _ = brute_nearest(patterns, weights, 1)
    assert metrics.node_coverage(patterns, weights) == pytest.approx(np.unique(idx).size / 60)
