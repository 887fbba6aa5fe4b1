"""Calibration of a local boundary by leave-out on its training data.

For up to ``n_calibration`` patterns (seeded), the hull distance to the ``k`` nearest exemplars
*outside the pattern's leave-out block*; ``ε`` is the ``quantile`` of these distances. A block is
the pattern itself for unordered data; for captures, where neighbouring frames are
near-duplicates, every frame of the same take within ``±leave_out_s`` seconds (never more than
:attr:`BoundaryTuning.leave_out_max_share` of the take). A fresh valid rotation lies outside the
hull of the training data by about as much as a held-out pattern lies outside the hull of the
rest, so ``ε`` keeps ``quantile`` of valid inputs untouched.

The surface test is calibrated on the same held-out patterns (their blocks also left out of the
fitted patch): ``ε_s`` is the quantile of their signed distances that passes as many of them as the
hull test does, so it moves the boundary, not the share of valid inputs untouched. It is used when
enough of them take the surface path (:attr:`BoundaryTuning.surface_min`,
:attr:`BoundaryTuning.surface_min_share`). The gate is the largest leave-out hull distance; the
cover radius is :attr:`BoundaryTuning.cover_factor` × the largest leave-out distance to the
nearest exemplar, plus ``ε``.
"""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rigidmap import quaternion as quat
from rigidmap.boundary._leaveout import leave_out_neighbours
from rigidmap.boundary._radii import interior_radii_rows
from rigidmap.boundary.hull import hull_distances, tangent_rows
from rigidmap.boundary.pools import Exemplars
from rigidmap.boundary.surface import surface_rows
from rigidmap.boundary.tuning import BoundaryTuning
from rigidmap.neighbours import NearestIndex

__all__ = ["Blocks", "Calibration", "calibrate", "interior_radii", "leave_out_blocks"]

Array = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
IntArray = NDArray[np.intp]


class Blocks(NamedTuple):
    """The leave-out block of each training pattern."""

    #: shape (n,): group code of each pattern.
    codes: IntArray
    #: shape (n,): frame times in seconds (0 when not given).
    times: Array
    #: shape (n,): half-width of each pattern's block in seconds (when ``timed``).
    half: Array
    #: Blocks are time windows within a group (else whole groups, or single patterns).
    timed: bool
    #: ``"pattern"``, ``"group"`` or ``"±… s within group"``.
    kind: str


class Calibration(NamedTuple):
    """Tolerances of a fitted boundary (radians) and the JSON-ready record of how they were set."""

    epsilon: float
    gate: float
    cover: float
    surface_epsilon: float | None
    record: dict[str, Any]


def leave_out_blocks(
    n: int,
    groups: ArrayLike | None,
    times: ArrayLike | None,
    leave_out_s: float,
    max_share: float,
) -> Blocks:
    """The leave-out blocks of ``n`` patterns (see :meth:`LocalBoundary.fit` for ``groups`` and
    ``times``); a block spans at most ``max_share`` of its take."""
    if groups is None:
        codes = np.arange(n, dtype=np.intp) if times is None else np.zeros(n, dtype=np.intp)
    else:
        g = np.asarray(groups)
        if g.shape != (n,):
            raise ValueError(f"Expected `groups` to have shape ({n},), got {g.shape}.")
        codes = np.unique(g, return_inverse=True)[1].astype(np.intp)
    if times is None:
        t = np.zeros(n)
    else:
        t = np.asarray(times, dtype=np.float64)
        if t.shape != (n,):
            raise ValueError(f"Expected `times` to have shape ({n},), got {t.shape}.")
        if not np.isfinite(t).all():
            raise ValueError("`times` contains NaN or infinite values.")
    # leave_out_s, but at most max_share of the take (a short take would be left out almost whole).
    span = np.zeros(codes.max() + 1)
    np.maximum.at(span, codes, t)
    low = np.full(codes.max() + 1, np.inf)
    np.minimum.at(low, codes, t)
    half = np.minimum(leave_out_s, 0.5 * max_share * (span - low)[codes])
    if groups is None and times is None:
        kind = "pattern"
    else:
        kind = "group" if times is None else f"±{leave_out_s:g} s within group"
    return Blocks(codes, t, half, times is not None, kind)


def interior_radii(points: Array, index: NearestIndex, k: int) -> Array:
    """Radius of the largest ball about each exemplar inside the tangent hull of its ``k``
    nearest others (radians; 0 for an extreme exemplar), shape (N,).

    Compiled hulls (:func:`rigidmap.boundary._radii.interior_radii_rows`); an exemplar whose hull
    they cannot close (NaN) is computed by Qhull instead, as every exemplar was before.
    """
    n = points.shape[0]
    idx, _ = index.query(points, k=k + 1)
    idx = idx.reshape(n, k + 1)
    others = _drop_self(idx, k)
    if k < 4:
        return np.zeros(n)  # a hull with < 4 points has no interior in 3-D
    rad = interior_radii_rows(points, others)
    redo = np.flatnonzero(np.isnan(rad))
    if redo.size:
        rad[redo] = _qhull_radii(points, others[redo], redo)
    return rad


def _qhull_radii(points: Array, others: IntArray, rows: IntArray) -> Array:
    """:func:`interior_radii` of exemplars ``rows`` by one Qhull call each."""
    from scipy.spatial import ConvexHull, QhullError  # fit time only: off the path of a clean

    rad = np.zeros(rows.size)
    P = np.empty((others.shape[1], 3))
    for j, i in enumerate(rows):
        tangent_rows(points[i], points, others[j], P)
        try:
            eq = ConvexHull(P).equations
        except QhullError:
            continue  # flat neighbourhood (e.g. a 1-DOF joint): no interior
        # Inside: normal·v + offset ≤ 0; the origin's distance to each facet plane is −offset.
        rad[j] = max(0.0, float((-eq[:, 3]).min()))
    return rad


class _LeaveOut(NamedTuple):
    distance: Array  # (m,) hull distance of each calibration pattern outside its block
    nearest: Array  # (m,) its angle to the nearest exemplar outside its block
    rows: IntArray  # (m,) the calibration patterns
    kept: IntArray  # (m, k) their k nearest exemplars outside their blocks
    block_max: int  # the largest block


def _leave_out_distances(
    ex: Exemplars, blocks: Blocks, k: int, n_calibration: int, seed: int
) -> _LeaveOut:
    e = ex.points
    n = e.shape[0]
    codes, t, half = blocks.codes, blocks.times, blocks.half
    rng = np.random.default_rng(seed)
    n_cal = min(n, n_calibration)
    cal = np.sort(rng.choice(n, size=n_cal, replace=False)) if n_cal < n else np.arange(n)
    # Size of each calibration pattern's block, to know how many neighbours to fetch.
    if blocks.timed:
        order = np.lexsort((t, codes))
        key_c, key_t = codes[order], t[order]
        lo = _sorted_bound(key_c, key_t, codes[cal], t[cal] - half[cal], "left")
        hi = _sorted_bound(key_c, key_t, codes[cal], t[cal] + half[cal], "right")
        block = hi - lo
    else:
        block = np.bincount(codes, minlength=codes.max() + 1)[codes[cal]]
    block_max = int(block.max())
    if n - block_max < 1:
        raise ValueError(
            f"Cannot calibrate: a leave-out block holds {block_max} of the {n} patterns; "
            "pass smaller blocks (`groups`/`times`) or more training data."
        )
    fetch = min(n, k + block_max)
    kept, _ = _nearest_outside(ex.index, np.arange(n), e[cal], cal, blocks, k, fetch)
    d = hull_distances(e[cal], e, kept, np.empty((n_cal, 3)))
    nearest = quat.angle(e[cal], e[kept[:, 0]])
    return _LeaveOut(d, nearest, cal, kept, block_max)


def _nearest_outside(
    index: NearestIndex,
    ids: IntArray,
    queries: Array,
    rows: IntArray,
    blocks: Blocks,
    k: int,
    fetch: int,
    need: int = 1,
) -> tuple[IntArray, BoolArray]:
    """The first ``k`` points outside the block of pattern ``rows[j]`` among the ``fetch`` nearest
    points of ``index`` (patterns ``ids``) to ``queries[j]``, nearest first, and whether at least
    ``need`` of those ``fetch`` lie outside it (``need ≤ k``; ``fetch`` is all the points or at
    least ``k`` plus the largest block).

    One compiled scan a query (:func:`rigidmap.boundary._leaveout.leave_out_neighbours`: the
    tree's neighbours and order, without fetching the block); the tree query is kept for a row
    whose ``fetch``-th neighbour is a right angle away, where it treats ``±p`` specially.
    """
    pts = index.points
    q = quat.as_unit_rows(queries, "queries")  # as the tree query normalises them
    ids = np.asarray(ids, dtype=np.intp)
    kept, found, near = leave_out_neighbours(
        pts, q, ids, rows, blocks.codes, blocks.times, blocks.half, blocks.timed, k
    )
    kept = kept.astype(np.intp)
    enough = found >= need  # need ≤ k: found is k or every point outside the block
    # Rows whose fetch-th neighbour is a right angle away or more: the tree query's own rule.
    redo = np.flatnonzero(near < fetch)
    if redo.size:
        idx, _ = index.query(q[redo], k=fetch)
        idx = idx.reshape(redo.size, fetch)
        keep = ~_in_block(blocks, ids[idx], rows[redo])
        kept[redo] = _first_kept(idx, keep, k)
        enough[redo] = keep.sum(axis=1) >= need
    return kept, enough


def _in_block(blocks: Blocks, idx: IntArray, rows: IntArray) -> BoolArray:
    """Whether each ``idx[j, :]`` lies in the leave-out block of pattern ``rows[j]``."""
    out = blocks.codes[idx] == blocks.codes[rows][:, None]
    if blocks.timed:
        t = blocks.times
        out &= np.abs(t[idx] - t[rows][:, None]) <= blocks.half[rows][:, None]
    return out


def _surface_leave_out(ex: Exemplars, blocks: Blocks, held: _LeaveOut) -> Array:
    """Surface-test distance of each calibration pattern outside its leave-out hull, with its
    own block left out of the boundary patch too (NaN: inside its hull, or the hull rule)."""
    out = np.full(held.rows.size, np.nan)
    rows = np.flatnonzero(held.distance > ex.tuning.inside_tol)
    shell = ex.shell()
    m = ex.patch_size()
    if rows.size == 0 or m < 6:
        return out
    ci = held.rows[rows]
    fetch = min(len(shell.index), m + held.block_max)
    patch, enough = _nearest_outside(shell.index, shell.ids, ex.points[ci], ci, blocks, m, fetch, 6)
    rows, ci, patch = rows[enough], ci[enough], np.ascontiguousarray(patch[enough])
    if rows.size == 0:
        return out
    out[rows] = surface_rows(ex, ex.points[ci], patch, held.kept[rows])
    return out


def calibrate(ex: Exemplars, blocks: Blocks, k: int, params: dict[str, Any]) -> Calibration:
    """Tolerances of the boundary over ``ex`` by block leave-out.

    Parameters
    ----------
    ex : Exemplars
    blocks : Blocks
    k : int
        Exemplars per local hull (at most ``N − 1``).
    params : dict
        The estimator's parameters (:meth:`LocalBoundary.get_params`).
    """
    tuning: BoundaryTuning = params["tuning"]
    held = _leave_out_distances(ex, blocks, k, params["n_calibration"], params["seed"])
    d_cal = held.distance
    raw = float(np.quantile(d_cal, params["quantile"], method="higher"))
    epsilon = max(raw, math.radians(params["min_epsilon_deg"]))
    gate = max(float(d_cal.max()), epsilon)
    surface_epsilon = None
    s_cal = np.full(d_cal.size, np.nan)
    if params["surface"]:
        s_cal = _surface_leave_out(ex, blocks, held)
    on = np.isfinite(s_cal)
    inside = d_cal <= tuning.inside_tol
    q_surface = None
    outside = int((~inside).sum())
    if on.sum() >= max(tuning.surface_min, tuning.surface_min_share * outside):
        # The surface test rejects as many of the patterns it decides as the hull test did,
        # so the share of valid inputs left untouched stays the calibrated one.
        q_surface = max(tuning.surface_min_quantile, float(np.mean(d_cal[on] <= epsilon)))
        surface_epsilon = float(np.quantile(s_cal[on], q_surface, method="higher"))
    # A valid rotation may lie ε outside the hull, so the cover reaches ε past the farthest
    # held-out nearest-exemplar distance (scaled).
    cover = tuning.cover_factor * float(held.nearest.max()) + epsilon
    timed = blocks.timed
    qs = (0.5, 0.9, 0.99, 0.995, 0.999, 1.0)
    record: dict[str, Any] = {
        "k": k,
        "epsilon": epsilon,
        "epsilon_quantile_deg": math.degrees(raw),
        "min_epsilon_deg": params["min_epsilon_deg"],
        "epsilon_deg": math.degrees(epsilon),
        "quantile": params["quantile"],
        "leave_out": blocks.kind,
        "leave_out_s": params["leave_out_s"] if timed else None,
        "leave_out_block_max": int(held.block_max),
        "leave_out_max_share": tuning.leave_out_max_share,
        "leave_out_s_min": float(blocks.half.min()) if timed else None,
        "n_exemplars": len(ex),
        "n_calibration": int(held.rows.size),
        "seed": params["seed"],
        "leave_out_distance_deg": {
            f"q{q:g}": math.degrees(float(np.quantile(d_cal, q))) for q in qs
        },
        "extreme_fraction": float(np.mean(ex.radius == 0.0)),
        "cover_deg": math.degrees(cover),
        "cover_factor": tuning.cover_factor,
        "surface": surface_epsilon is not None,
        "surface_epsilon_deg": (
            math.degrees(surface_epsilon) if surface_epsilon is not None else None
        ),
        "surface_quantile": q_surface,
        "surface_share": float(on.mean()),
        "inside_share": float(inside.mean()),
        "gate_deg": math.degrees(gate),
        "tuning": asdict(tuning),
    }
    return Calibration(epsilon, gate, cover, surface_epsilon, record)


# ------------------------------------------------------------------------------ numpy helpers


def _drop_self(idx: IntArray, k: int) -> IntArray:
    """Rows of ``k + 1`` neighbour indices (self among them) → the ``k`` others, order kept."""
    n = idx.shape[0]
    keep = idx != np.arange(n)[:, None]
    return _first_kept(idx, keep, k)


def _first_kept(idx: IntArray, keep: BoolArray, k: int) -> IntArray:
    """First ``k`` kept entries of each row; short rows repeat their last kept entry (a repeated
    point leaves a hull unchanged). Every row must keep at least one entry."""
    rank = np.cumsum(keep, axis=1) - 1
    count = rank[:, -1] + 1
    if (count < 1).any():
        raise ValueError("A leave-out row kept no neighbour.")
    out = np.empty((idx.shape[0], k), dtype=np.intp)
    rows, cols = np.nonzero(keep & (rank < k))
    out[rows, rank[rows, cols]] = idx[rows, cols]
    short = np.flatnonzero(count < k)
    for r in short:  # rare: only when a block leaves fewer than k neighbours in the fetched rows
        out[r, count[r] :] = out[r, count[r] - 1]
    return np.ascontiguousarray(out)


def _sorted_bound(
    key_c: IntArray, key_t: Array, c: IntArray, t: Array, side: str
) -> NDArray[np.int64]:
    """Position of ``(c, t)`` in rows sorted by ``(key_c, key_t)`` (vectorised two-key search)."""
    # Map (code, time) to one sortable float: code · span + (time − min), span > the time range.
    t0 = float(min(key_t.min(), t.min()))
    span = float(max(key_t.max(), t.max()) - t0) + 1.0
    key = key_c * span + (key_t - t0)
    return np.searchsorted(key, c * span + (t - t0), side=side)
