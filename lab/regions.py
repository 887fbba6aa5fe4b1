"""The synthetic regions of the evaluation: reference limits, training sets drawn from them
(uniform, denser at the centre, smooth walks) and the ideal correction (the nearest valid rotation).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from rigidmap import limits
from rigidmap import quaternion as quat

N_TEST = 10_000
#: Frame rate of the synthetic trajectories (``@walk`` training sets).
WALK_HZ = 120.0
#: Frames per synthetic trajectory (2 s) and its mean speed (degrees per frame, 180°/s).
WALK_FRAMES = 240
WALK_SPEED_DEG = 1.5
#: Density at the region's edge relative to its centre for ``@centre`` training sets.
CENTRE_EDGE_DENSITY = 0.1
#: The training-set kinds: uniform over the region, denser at its centre, smooth random walks.
TRAIN_KINDS = ("uniform", "centre", "walk")
#: The regions of ``--synthetic`` by default (``--regions all`` runs every region of
#: :func:`regions`; a name may end in ``@centre`` or ``@walk`` for that training set).
DEFAULT_REGIONS = "cone90,ellipse,union"


def _union(range_deg: float, apart_deg: float) -> limits.UnionLimit:
    """Two free-twist cones of ``range_deg`` whose centres are ``apart_deg`` apart (about x)."""
    h = np.radians(apart_deg) / 4.0  # each centre is a rotation by apart/2 about ±x
    cones = [
        limits.SwingCone(
            (0.0, 0.0, 1.0), range_deg, centre=np.array([np.cos(h), s * np.sin(h), 0, 0])
        )
        for s in (1.0, -1.0)
    ]
    return limits.UnionLimit(cones)


def regions() -> dict[str, limits.Limit]:
    """The reference regions of the synthetic part.

    ``cone{R}``: circular swing cone of range ``R``° (20–150), free twist; ``cone{R}t``: the same
    with the twist bounded to ±45°; ``ellipse``: 80° × 40° elliptical cone, twist ±60°;
    ``ellipse_narrow``: 50° × 20°, twist ±30°; ``ellipse_wide``: 120° × 60°, twist −30…90°;
    ``union``: two 50° cones 80° apart; ``union45``: two 45° cones 70° apart (both non-convex);
    ``hinge``: one free axis — twist −10…140° about the bone, swing within 5° (a tube around a
    one-parameter rotation).
    """
    z = (0.0, 0.0, 1.0)
    out: dict[str, limits.Limit] = {}
    for r in (20, 30, 45, 60, 90, 120, 150):
        out[f"cone{r}"] = limits.SwingCone(z, float(r))
    for r in (20, 30, 45, 60, 90, 120, 150):
        out[f"cone{r}t"] = limits.SwingCone(z, float(r), twist_deg=45.0)
    out["ellipse"] = limits.EllipticalCone(z, (80.0, 40.0), twist_deg=60.0)
    out["ellipse_narrow"] = limits.EllipticalCone(z, (50.0, 20.0), twist_deg=30.0)
    out["ellipse_wide"] = limits.EllipticalCone(z, (120.0, 60.0), twist_deg=(-30.0, 90.0))
    # The union's centres 80° apart (rotations by ±40° about x) are those of the earlier bench.
    out["union"] = _union(50.0, 80.0)
    out["union45"] = _union(45.0, 70.0)
    out["hinge"] = limits.SwingCone(z, 5.0, twist_deg=(-10.0, 140.0))
    return out


def region_names(spec: str) -> list[str]:
    """``--regions`` as a list; ``all`` stands for every region of :func:`regions` (uniform
    training)."""
    known = regions()
    names: list[str] = []
    for name in (s for s in spec.split(",") if s):
        if name == "all":
            names += [r for r in known if r not in names]
            continue
        base, _, kind = name.partition("@")
        if base not in known or (kind and kind not in TRAIN_KINDS):
            raise SystemExit(
                f"unknown region {name!r}: one of {sorted(known)} or all, "
                f"optionally @{'/@'.join(TRAIN_KINDS[1:])}"
            )
        names.append(name)
    return names


# ------------------------------------------------------------------------- training sets


class TrainSet(NamedTuple):
    """A synthetic training set: valid patterns and, for trajectories, their take and time."""

    patterns: np.ndarray
    groups: np.ndarray | None
    times: np.ndarray | None


def train_sample(n: int, limit: limits.Limit, kind: str, seed: int) -> TrainSet:
    """``n`` valid training patterns of ``limit`` (see :data:`TRAIN_KINDS`).

    * ``uniform``: uniform over the region (:func:`rigidmap.limits.sample_virtual_limb`);
    * ``centre``: uniform draws kept with probability ``f + (1 − f)(1 − a/a_max)²``, ``a`` the
      angle to the region's centre, ``a_max`` its largest value in the region and ``f`` =
      :data:`CENTRE_EDGE_DENSITY`: ten times denser at the centre than at the edge;
    * ``walk``: smooth random walks (:data:`WALK_FRAMES` frames at :data:`WALK_HZ`, mean speed
      :data:`WALK_SPEED_DEG` per frame, the angular velocity an Ornstein–Uhlenbeck process with a
      correlation time of about 0.3 s, reflected where a step would leave the region), each from a
      uniform start: sparse 1-D trajectories like real takes. ``groups`` is the walk, ``times``
      the frame time, so the local method's calibration leaves out ±0.5 s blocks.
    """
    if kind == "uniform":
        return TrainSet(limit_sample(n, limit, "valid", seed), None, None)
    rng = np.random.default_rng(seed)
    if kind == "centre":
        ref = limits.sample_virtual_limb(20_000, limit, "valid", seed=7).quaternions
        a_max = float(quat.angle(ref, limit.centre).max())
        got: list[np.ndarray] = []
        have, draw = 0, 0
        while have < n:
            q = limits.sample_virtual_limb(
                2 * n, limit, "valid", seed=seed * 1000 + draw
            ).quaternions
            draw += 1
            a = np.clip(quat.angle(q, limit.centre) / a_max, 0.0, 1.0)
            f = CENTRE_EDGE_DENSITY
            keep = rng.random(q.shape[0]) < f + (1.0 - f) * (1.0 - a) ** 2
            got.append(q[keep])
            have += int(keep.sum())
        return TrainSet(np.concatenate(got)[:n], None, None)
    if kind != "walk":
        raise ValueError(f"unknown training kind {kind!r}")
    walks = -(-n // WALK_FRAMES)
    q = limits.sample_virtual_limb(walks, limit, "valid", seed=seed).quaternions
    rho = 0.97
    # Component s.d. of the velocity such that its mean norm (√(8/π)·s in 3-D) is the speed.
    s = np.radians(WALK_SPEED_DEG) / np.sqrt(8.0 / np.pi)
    v = rng.normal(scale=s, size=(walks, 3))
    frames = np.empty((WALK_FRAMES, walks, 4))
    for t in range(WALK_FRAMES):
        frames[t] = q
        v = rho * v + rng.normal(scale=s * np.sqrt(1.0 - rho * rho), size=v.shape)
        step = quat.multiply(q, quat.exp_map(v))
        ok = limit.is_valid(step)
        v[~ok] = -v[~ok]  # reflect: reverse the velocity, stay this frame
        q = np.where(ok[:, None], step, q)
    pts = frames.transpose(1, 0, 2).reshape(-1, 4)[:n]
    groups = np.repeat(np.arange(walks), WALK_FRAMES)[:n]
    times = np.tile(np.arange(WALK_FRAMES) / WALK_HZ, walks)[:n]
    return TrainSet(quat.align_hemisphere(pts, limit.centre), groups, times)


# --------------------------------------------------------------------- the ideal correction


def _exact_projection(limit: limits.Limit) -> bool:
    """Whether ``limit.project`` is the nearest valid rotation (free-twist cones, their unions)."""
    if isinstance(limit, limits.UnionLimit):
        return all(_exact_projection(m) for m in limit.limits)
    return type(limit) is limits.SwingCone and limit.twist is None


def _chart(limit: Any) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Swing chart of a cone: unit vectors ``e1``, ``e2`` ⟂ the axis and the semi-axes ``a, b``."""
    if isinstance(limit, limits.EllipticalCone):
        return limit.e1, limit.e2, float(limit.semi_axes[0]), float(limit.semi_axes[1])
    ax = limit.axis
    ref = np.array([1.0, 0.0, 0.0]) if abs(ax[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = ref - (ref @ ax) * ax
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(ax, e1), limit.range, limit.range


def _from_params(limit: Any, e1: np.ndarray, e2: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``centre · exp(x·e1 + y·e2) · twist(τ)`` of the chart parameters ``p = (x, y, τ)`` (n, 3)."""
    swing = quat.exp_map(p[:, :1] * e1 + p[:, 1:2] * e2)
    half = 0.5 * p[:, 2:3]
    twist = np.concatenate([np.cos(half), np.sin(half) * limit.axis], axis=1)
    return quat.multiply(limit.centre, quat.multiply(swing, twist))


def _to_params(limit: Any, e1: np.ndarray, e2: np.ndarray, q: np.ndarray) -> np.ndarray:
    local = quat.multiply(quat.conjugate(limit.centre), q)
    swing, _ = limits.swing_twist(local, limit.axis)
    v = quat.log_map(swing)
    return np.stack([v @ e1, v @ e2, limits.twist_angle(local, limit.axis)], axis=1)


def _clip_params(limit: Any, a: float, b: float, p: np.ndarray) -> np.ndarray:
    """Nearest point of the (convex) valid parameter set: the filled ellipse × the twist range."""
    x, y = limits.nearest_on_ellipse(p[:, 0], p[:, 1], a, b)
    s = np.minimum(1.0, 1.0 / np.sqrt(np.maximum((x / a) ** 2 + (y / b) ** 2, 1e-300)))
    tau = p[:, 2]
    if limit.twist is None:
        tau = (tau + np.pi) % (2.0 * np.pi) - np.pi
    else:
        tau = np.clip(tau, *limit.twist)
    return np.stack([x * s, y * s, tau], axis=1)


def _boundary_grid(limit: Any, a: float, b: float, step: float) -> np.ndarray:
    """Chart parameters on the boundary of the valid set, about ``step`` apart (n, 3)."""
    lo, hi = limit.twist if limit.twist is not None else (-np.pi, np.pi)
    taus = np.linspace(lo, hi, max(2, int(np.ceil((hi - lo) / step)) + 1))
    perim = np.pi * (3 * (a + b) - np.sqrt((3 * a + b) * (a + 3 * b)))
    psi = np.linspace(0.0, 2.0 * np.pi, max(8, int(np.ceil(perim / step))), endpoint=False)
    rim = np.stack([a * np.cos(psi), b * np.sin(psi)], axis=1)
    parts = [np.column_stack([np.repeat(rim, taus.size, 0), np.tile(taus, psi.size)])]
    if limit.twist is not None:
        g = np.arange(-a, a + step / 2, step)
        h = np.arange(-b, b + step / 2, step)
        gx, gy = np.meshgrid(g, h)
        inside = (gx / a) ** 2 + (gy / b) ** 2 <= 1.0
        cap = np.column_stack([gx[inside], gy[inside]])
        for t in (lo, hi):
            parts.append(np.column_stack([cap, np.full(cap.shape[0], t)]))
    return np.concatenate(parts)


def _nearest_in_cone(limit: Any, q: np.ndarray, iterations: int = 600) -> np.ndarray:
    """Nearest valid rotation of a swing–twist cone (circular or elliptical, any twist bounds).

    The valid set is convex in the chart parameters ``(x, y, τ)`` (swing rotation vector in the
    swing plane, twist angle): the filled ellipse × the twist interval. Projected gradient descent
    on ``1 − (q·r(p))²`` (monotone in the rotation angle, smooth) from two starts — the limit's own
    ``project`` and the nearest of a 1.5° grid on the boundary — the better end kept.
    """
    from rigidmap.neighbours import NearestIndex

    e1, e2, a, b = _chart(limit)
    grid = _boundary_grid(limit, a, b, np.radians(1.5))
    idx, _ = NearestIndex(_from_params(limit, e1, e2, grid)).query(q, k=1)
    starts = [
        grid[np.asarray(idx).reshape(-1)],
        _clip_params(limit, a, b, _to_params(limit, e1, e2, limit.project(q))),
    ]

    def cost(qs: np.ndarray, p: np.ndarray) -> np.ndarray:
        return 1.0 - np.einsum("ni,ni->n", qs, _from_params(limit, e1, e2, p)) ** 2

    best_p, best_f = None, None
    h = 1e-7
    for p in starts:
        p = p.copy()
        f = cost(q, p)
        alpha = np.full(q.shape[0], 1.0)
        act = np.arange(q.shape[0])
        for _ in range(iterations):
            qa, pa, aa = q[act], p[act], alpha[act]
            grad = np.empty_like(pa)
            for j in range(3):
                dp = np.zeros(3)
                dp[j] = h
                grad[:, j] = (cost(qa, pa + dp) - cost(qa, pa - dp)) / (2 * h)
            cand = _clip_params(limit, a, b, pa - aa[:, None] * grad)
            fc = cost(qa, cand)
            better = fc < f[act]
            p[act[better]], f[act[better]] = cand[better], fc[better]
            alpha[act] = np.where(better, np.minimum(aa * 2.0, 64.0), aa * 0.5)
            act = act[alpha[act] >= 1e-8]
            if act.size == 0:
                break
        if best_f is None:
            best_p, best_f = p, f
        else:
            take = f < best_f
            best_p[take], best_f[take] = p[take], f[take]
    return quat.align_hemisphere(_from_params(limit, e1, e2, best_p), q)


def ideal_correction(limit: limits.Limit, x: np.ndarray) -> np.ndarray:
    """The nearest valid rotation of each row (valid rows as given): ``limit.project`` where that
    is exact (free-twist cones and their unions), else a numeric search (:func:`_nearest_in_cone`;
    a union takes its nearest member's)."""
    if _exact_projection(limit):
        return limit.project(x)
    out = np.array(x, dtype=np.float64, copy=True)
    bad = np.flatnonzero(~limit.is_valid(x))
    if bad.size == 0:
        return out
    xb = quat.normalize(x[bad])
    members = limit.limits if isinstance(limit, limits.UnionLimit) else (limit,)
    best, best_d = None, None
    for m in members:
        p = m.project(xb) if _exact_projection(m) else _nearest_in_cone(m, xb)
        d = quat.angle(xb, p)
        if best is None:
            best, best_d = p, d
        else:
            take = d < best_d
            best[take], best_d[take] = p[take], d[take]
    out[bad] = best
    return out


# ------------------------------------------------------------------------------- methods, scores


def limit_sample(n: int, limit: limits.Limit, kind: str, seed: int) -> Any:
    """``n`` virtual-limb samples of ``limit`` (``kind`` "valid": their quaternions, shape (n, 4))."""
    s = limits.sample_virtual_limb(n, limit, kind, seed=seed)
    return s.quaternions if kind == "valid" else s
