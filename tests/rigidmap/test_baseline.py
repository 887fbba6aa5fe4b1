"""Tests of rigidmap.baseline.NearestFrameBaseline (the nearest-training-frame rule)."""

from __future__ import annotations

import numpy as np
import pytest

from rigidmap import limits
from rigidmap import quaternion as quat
from rigidmap.baseline import NearestFrameBaseline


def _about_x(deg: np.ndarray) -> np.ndarray:
    a = np.radians(np.asarray(deg, dtype=np.float64))
    return np.stack([np.cos(a / 2), np.sin(a / 2), 0 * a, 0 * a], axis=-1)


@pytest.fixture
def hinge():
    # training frames every 10° about x, from 0° to 90°
    return NearestFrameBaseline(25.0).fit(_about_x(np.arange(0.0, 91.0, 10.0)))


def test_threshold_rule_by_hand(hinge):
    # 24° from the nearest frame (114° vs 90°) is valid, 26° (116°) is not; likewise below 0°
    x = _about_x([5.0, 114.0, 116.0, -24.0, -26.0])
    valid, dist = hinge.test(x)
    np.testing.assert_array_equal(valid, [True, True, False, True, False])
    np.testing.assert_allclose(np.degrees(dist), [5.0, 24.0, 26.0, 24.0, 26.0], atol=1e-6)
    np.testing.assert_array_equal(hinge.is_valid(x), valid)
    np.testing.assert_allclose(hinge.distance(-x), dist, atol=1e-9)  # antipodal-aware


def test_correct_replaces_by_the_nearest_frame(hinge):
    x = _about_x([5.0, 116.0, -26.0, 200.0])
    x[1] *= -1.0  # an input on the other hemisphere keeps its sign
    res = hinge.correct(x)
    np.testing.assert_array_equal(res.valid, [True, False, False, False])
    np.testing.assert_array_equal(res.quaternions[0], x[0])
    expected = _about_x([90.0, 0.0, 90.0])
    np.testing.assert_allclose(
        np.degrees(quat.angle(res.quaternions[1:], expected)), 0.0, atol=1e-6
    )
    assert np.all(np.sum(res.quaternions[1:] * x[1:], axis=1) >= 0.0)
    np.testing.assert_allclose(np.degrees(res.correction), [0.0, 26.0, 26.0, 110.0], atol=1e-6)
    assert res.resolved.all() and np.all(res.halvings == 0)
    assert hinge.is_valid(res.quaternions).all()


def test_valid_rows_bitwise_unchanged():
    lim = limits.SwingCone((0, 0, 1), 60.0)
    train = limits.sample_virtual_limb(2000, lim, seed=1).quaternions
    x = limits.sample_virtual_limb(1000, lim, "mixed", seed=2).quaternions
    x = x * 1.0000000001  # not exactly unit: the valid rows must still come back as given
    res = NearestFrameBaseline().fit(train).correct(x)
    np.testing.assert_array_equal(res.quaternions[res.valid], x[res.valid])
    assert res.valid.mean() > 0.4


def test_errors():
    with pytest.raises(ValueError, match="not fitted"):
        NearestFrameBaseline().is_valid(_about_x([0.0]))
    with pytest.raises(ValueError, match=r"shape \(n, 4\), got \(3,\)"):
        NearestFrameBaseline().fit(np.zeros(3))
    with pytest.raises(ValueError, match="at least 1"):
        NearestFrameBaseline().fit(np.zeros((0, 4)))
    with pytest.raises(ValueError, match="threshold_deg"):
        NearestFrameBaseline(-1.0)
    assert "25" in repr(NearestFrameBaseline())
