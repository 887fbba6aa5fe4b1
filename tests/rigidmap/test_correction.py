"""Shared threshold and dichotomic correction (rigidmap.correction), on a hand-made region."""

from __future__ import annotations

import numpy as np
import pytest

from rigidmap import quaternion as quat
from rigidmap.correction import ARC_TOLERANCE, CorrectionResult, dichotomic, global_threshold

RADIUS = np.radians(30.0)  # the region: rotations within 30° of the identity


def _region_test(q: np.ndarray) -> np.ndarray:
    return quat.angle(q, quat.identity()) <= RADIUS


def _respond_identity(q: np.ndarray) -> np.ndarray:
    return quat.identity(q.shape[0])


def _about_x(deg: np.ndarray) -> np.ndarray:
    half = np.radians(np.asarray(deg, dtype=float)) / 2.0
    return np.stack([np.cos(half), np.sin(half), 0 * half, 0 * half], axis=-1)


def _correct(x: np.ndarray, **kw) -> CorrectionResult:
    return dichotomic(
        x,
        test=_region_test,
        respond=_respond_identity,
        distance=quat.angle(x, quat.identity()),
        **kw,
    )


def test_threshold_max_and_quantile() -> None:
    d = np.array([0.1, 0.5, 0.2, 0.9, 0.3])
    assert global_threshold(d) == 0.9
    q = global_threshold(d, 0.5)
    assert q in d  # an order statistic, never an interpolated value
    assert q == 0.3
    assert global_threshold(d, 0.8) == 0.5


@pytest.mark.parametrize("bad", [0.0, -0.1, 1.5, float("nan")])
def test_threshold_rejects_bad_quantile(bad: float) -> None:
    with pytest.raises(ValueError, match="threshold_quantile"):
        global_threshold([0.1, 0.2], bad)


def test_threshold_rejects_empty() -> None:
    with pytest.raises(ValueError, match="empty"):
        global_threshold([])


def test_valid_rows_bitwise_unchanged_and_invalid_on_boundary() -> None:
    rng = np.random.default_rng(0)
    x = quat.random(400, seed=rng)
    res = _correct(x, halvings=30)
    v = res.valid
    assert v.any() and (~v).any()
    np.testing.assert_array_equal(res.quaternions[v], x[v])
    assert np.all(res.halvings[v] == 0) and np.all(res.correction[v] == 0.0)
    # Invalid rows end inside the region, within the bisection resolution of its boundary.
    ang = quat.angle(res.quaternions[~v], quat.identity())
    assert np.all(ang <= RADIUS + 1e-12)
    arc = quat.angle(x[~v], quat.identity())
    assert np.all(RADIUS - ang <= arc * 2.0**-30 + ARC_TOLERANCE)
    assert res.resolved.all()
    # The output lies on the arc from the input to the response, so it keeps the input's sign.
    assert np.all(np.sum(res.quaternions[~v] * x[~v], axis=1) > 0)
    np.testing.assert_allclose(res.correction[~v], arc - ang, rtol=1e-9, atol=np.radians(1e-9))


def test_halvings_used_bounded_and_early_stop() -> None:
    x = _about_x([10.0, 31.0, 90.0, 179.0, 30.0 + 1e-6])
    for h in (0, 1, 5, 20, 60):
        res = _correct(x, halvings=h)
        assert np.all(res.halvings <= h)
    res = _correct(x, halvings=60)
    # Every row stops once its interval is below the tolerance: far fewer than 60 halvings.
    arc = np.radians([31.0, 90.0, 179.0, 30.0 + 1e-6])
    expected_max = np.ceil(np.log2(arc / ARC_TOLERANCE)).astype(int)
    assert np.all(res.halvings[1:] <= expected_max)
    assert res.halvings[-1] < res.halvings[3]


def test_zero_halvings_returns_the_response() -> None:
    x = _about_x([10.0, 80.0])
    res = _correct(x, halvings=0)
    np.testing.assert_array_equal(res.quaternions[0], x[0])
    np.testing.assert_allclose(res.quaternions[1], quat.identity(), atol=1e-15)


def test_one_test_call_per_halving() -> None:
    calls: list[int] = []

    def counting_test(q: np.ndarray) -> np.ndarray:
        calls.append(q.shape[0])
        return _region_test(q)

    x = quat.random(50, seed=1)
    dichotomic(x, test=counting_test, respond=_respond_identity, distance=np.zeros(50), halvings=10)
    # One call for the inputs, at most one per halving, one for the final outputs.
    assert len(calls) <= 10 + 2
    assert calls[0] == 50


def test_rejects_bad_halvings() -> None:
    with pytest.raises(ValueError, match="halvings"):
        _correct(_about_x([45.0]), halvings=-1)
    with pytest.raises(ValueError, match="halvings"):
        _correct(_about_x([45.0]), halvings=2.5)


def test_all_valid_input() -> None:
    x = _about_x([0.0, 5.0, 29.0])
    res = _correct(x)
    np.testing.assert_array_equal(res.quaternions, x)
    assert res.valid.all() and res.resolved.all() and len(res) == 3


def test_node_is_optional_and_none_from_dichotomic() -> None:
    res = _correct(_about_x([0.0, 45.0]))
    assert res.node is None  # only a map that searched its weights fills it in
    assert len(res) == 2
