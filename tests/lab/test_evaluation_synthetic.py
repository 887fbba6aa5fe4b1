"""The synthetic scores of lab.evaluation: the error split by the input's distance to the region."""

from __future__ import annotations

import numpy as np

from lab.evaluation import DISTANCE_BINS, score
from lab.regions import ideal_correction, limit_sample
from rigidmap import limits
from rigidmap import quaternion as quat


class _Shrink:
    """A corrector that moves every input halfway to the ideal (its error is known exactly)."""

    def __init__(self, limit: limits.Limit) -> None:
        self.limit = limit

    def correct(self, x: np.ndarray):
        ideal = ideal_correction(self.limit, x)
        valid = self.limit.is_valid(x)
        out = quat.slerp(x, ideal, np.where(valid, 1.0, 0.5))
        out[valid] = x[valid]

        class R:
            quaternions, resolved = out, np.ones(len(x), dtype=bool)

        R.valid = valid
        return R


def test_error_by_distance_bins_partition_the_mean():
    lim = limits.SwingCone((0.0, 0.0, 1.0), 30.0)
    test = limit_sample(2000, lim, "mixed", seed=3)
    r = score(lim, _Shrink(lim), test)
    inv = ~test.valid
    dist = np.degrees(
        quat.angle(test.quaternions[inv], ideal_correction(lim, test.quaternions)[inv])
    )
    counts = [np.sum((dist >= lo) & (dist < hi)) for lo, hi in DISTANCE_BINS]
    means = [r[f"err_{lo:g}_{hi:g}"] for lo, hi in DISTANCE_BINS]
    # Halfway to the ideal: each bin's error is half its inputs' distance, and the bins' weighted
    # mean is the overall mean.
    for (lo, hi), m, c in zip(DISTANCE_BINS, means, counts, strict=True):
        if c:
            assert lo / 2 - 1e-9 <= m <= hi / 2 + 1e-9
    total = sum(m * c for m, c in zip(means, counts, strict=True) if c)
    np.testing.assert_allclose(total / sum(counts), r["err_inv"], rtol=1e-9)
