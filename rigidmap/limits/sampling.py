"""Uniform sampling of virtual-limb orientations inside and/or outside a limit (rejection sampling)."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from rigidmap import quaternion as quat
from rigidmap.limits.regions import Limit

Array = NDArray[np.float64]


class Sample(NamedTuple):
    """Output of :func:`sample_virtual_limb`.

    Attributes
    ----------
    quaternions : ndarray, shape (n, 4)
        Unit quaternions.
    valid : ndarray of bool, shape (n,)
        The exact truth, ``limit.is_valid(quaternions)``.
    """

    quaternions: Array
    valid: NDArray[np.bool_]


def sample_virtual_limb(
    n: int,
    limit: Limit,
    kind: str = "valid",
    *,
    seed: int | np.random.Generator | None = 0,
    fraction_valid: float = 0.5,
    hemisphere: bool = True,
    max_draws: int = 50_000_000,
) -> Sample:
    """Draw orientations of a virtual limb inside and/or outside a limit, uniformly.

    Parameters
    ----------
    n : int
        Number of samples, ≥ 0.
    limit : Limit
        The region (e.g. a :class:`SwingCone`).
    kind : {"valid", "invalid", "mixed"}
        Valid only, invalid only, or a shuffled mix with ``round(n·fraction_valid)`` valid rows.
    seed : int or numpy Generator
        Makes the draw repeatable.
    fraction_valid : float
        Share of valid rows for ``kind="mixed"``, in ``[0, 1]``.
    hemisphere : bool
        True: every quaternion is flipped into the hemisphere of ``limit.centre`` (``q·centre ≥ 0``),
        i.e. hemisphere-aligned as a map expects. False: signs as drawn (either sign).
    max_draws : int
        Bound on the uniform rotations drawn; a region too small (or too large, for invalid rows)
        to reach ``n`` within it raises ``ValueError``.

    Returns
    -------
    Sample
        ``(quaternions (n, 4), valid (n,))``.

    Notes
    -----
    Method: **rejection sampling** from uniform rotations (Haar measure: normalised 4-D Gaussian
    vectors), vectorised in batches sized from the acceptance rate seen so far. Valid rows are the
    accepted draws, invalid rows the rejected ones, both kept in draw order from one stream, so
    each is exactly uniform over its region (restricted Haar measure). The tests check the swing
    and twist distributions against the analytic ones.
    """
    if kind not in ("valid", "invalid", "mixed"):
        raise ValueError(f"`kind` must be 'valid', 'invalid' or 'mixed', got {kind!r}.")
    if not isinstance(limit, Limit):
        raise ValueError(f"`limit` must be a Limit, got {type(limit).__name__}.")
    n = int(n)
    if n < 0:
        raise ValueError(f"`n` must be ≥ 0, got {n}.")
    if not 0.0 <= fraction_valid <= 1.0:
        raise ValueError(f"`fraction_valid` must lie in [0, 1], got {fraction_valid}.")
    rng = np.random.default_rng(seed)
    n_valid = {"valid": n, "invalid": 0, "mixed": round(n * fraction_valid)}[kind]
    n_invalid = n - n_valid

    got_v: list[Array] = []
    got_i: list[Array] = []
    have_v = have_i = draws = acc = 0
    while have_v < n_valid or have_i < n_invalid:
        if draws >= max_draws:
            raise ValueError(
                f"Could not sample {n_valid} valid and {n_invalid} invalid rotations of {limit!r} "
                f"within {max_draws} uniform draws (accepted {acc} of {draws}); the region or its "
                "complement is too small for rejection sampling."
            )
        # Acceptance estimate with a weak prior (½), so a tiny region grows batches quickly.
        rate = (acc + 1.0) / (draws + 2.0)
        need = max((n_valid - have_v) / rate, (n_invalid - have_i) / (1.0 - rate))
        batch = int(np.clip(1.2 * need + 64, 1024, 1_000_000))
        batch = min(batch, max_draws - draws)
        x = quat.random(batch, seed=rng)
        ok = limit.is_valid(x)
        draws += batch
        acc += int(ok.sum())
        if have_v < n_valid:
            got_v.append(x[ok][: n_valid - have_v])
            have_v += got_v[-1].shape[0]
        if have_i < n_invalid:
            got_i.append(x[~ok][: n_invalid - have_i])
            have_i += got_i[-1].shape[0]

    qv = np.concatenate(got_v) if got_v else np.empty((0, 4))
    qi = np.concatenate(got_i) if got_i else np.empty((0, 4))
    q = np.concatenate([qv, qi])
    valid = np.concatenate([np.ones(qv.shape[0], bool), np.zeros(qi.shape[0], bool)])
    if kind == "mixed":
        order = rng.permutation(n)
        q, valid = q[order], valid[order]
    if hemisphere:
        q = quat.align_hemisphere(q, limit.centre)
    return Sample(q.reshape(n, 4), valid)
