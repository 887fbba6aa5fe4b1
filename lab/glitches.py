"""A catalogue of glitches real motion-capture pipelines produce, to corrupt a take with.

One module of the evaluation: :func:`corrupt` injects glitches of one kind (:data:`KINDS`) into
about ``share`` of the cells of a :class:`~mocap_clean.motion.Motion`, and returns the corrupted
take with the truth (which cells, which glitches). Each kind is parameterised by its duration in
seconds (converted to frames at the take's rate) and its size in degrees; everything is seeded
(:class:`numpy.random.Generator`) and vectorised over frames (the loop is over glitches).

Beside the glitches, real motion the cleaner must leave alone: :func:`resample` (the take at
another frame rate), :func:`retime` (the same moves played faster or slower) and :func:`jitter`
(per-frame sensor noise).

Kinds (``q`` is the joint's rotation relative to its parent, ``r`` a rotation of the drawn size;
``q·r`` applies ``r`` in the joint's local frame):

* ``pop`` — one frame rotated by ``q·r`` about a random axis, 45–180°;
* ``offset`` — a run of 0.05–3 s rotated by one constant ``q·r`` (random axis), 45–180°;
* ``twist`` — a run of 0.03–1 s flipped 180° about the bone axis (``q·r``, axis: the offset of the
  joint's first child with a non-zero offset, else its End Site, else a random axis);
* ``euler`` — a run of 1–8 frames at 120 Hz (1/120–8/120 s) where one Euler channel of the joint's
  own order (``motion.rotation_orders``, ``"ZXY"`` where none) jumps by ±90–180°;
* ``swap`` — left/right labelling swap: two mirror joints (:func:`mirror_pairs`) exchange their
  rotations for 0.2–1 s;
* ``hold`` — a limb held at a wrong pose (occlusion): for 0.3–3 s every frame is the rotation of
  the frame before the run times a constant 30–90° offset, ``q[start-1]·r``;
* ``small`` — small glitches inside the joint's region: a constant 20–40° ``q·r`` for 0.05–0.2 s.

Usage::

    from lab import glitches
    res = glitches.corrupt(motion, "offset", seed=0)       # ~2 % of the eligible cells
    res.motion, res.mask, res.table()
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mocap_clean.motion import Motion, mirror_pairs
from rigidmap import quaternion as Q

__all__ = [
    "DEFAULT_EULER_ORDER",
    "KINDS",
    "Corruption",
    "Glitch",
    "Kind",
    "corrupt",
    "default_columns",
    "jitter",
    "resample",
    "retime",
]

#: Euler order of the ``euler`` kind for joints without one (the BVH writer's default too).
DEFAULT_EULER_ORDER = "ZXY"
#: Longest glitch, as a share of the take's frames (a glitch over most of a take is its motion).
MAX_TAKE_SHARE = 1 / 3
#: Mirror joints whose rotations are this close (median over the frames where both are present)
#: are not swapped: exchanging equal rotations changes nothing (constant twin joints).
SWAP_MIN_APART_DEG = 20.0
#: A track whose present rotations all lie within this angle of its first one is constant.
CONSTANT_TOL_DEG = 1e-6
#: :func:`resample` / :func:`retime` treat a frame-step ratio within this relative distance of a
#: fraction with a denominator ≤ :data:`MAX_DENOMINATOR` as that fraction (frame times are stored
#: rounded: CMU's 0.0083333 s is 120.00048 Hz), so kept frames are kept exactly.
RATE_TOL = 1e-4
MAX_DENOMINATOR = 16
#: :func:`corrupt` stops after this many glitches in a row found no room.
MAX_FAILURES = 200


@dataclass(frozen=True)
class Kind:
    """One kind of glitch and its default ranges.

    Attributes
    ----------
    name : str
    duration_s : (float, float)
        Range of run durations, seconds; a run lasts ``round(duration · rate)`` frames, at least 1
        (lengths are drawn uniformly among the whole frame counts of the range).
    size_deg : (float, float) or None
        Range of the glitch's size, degrees (drawn uniformly); ``None`` for ``swap``, whose size
        is what the two joints' rotations differ by.
    summary : str
    """

    name: str
    duration_s: tuple[float, float]
    size_deg: tuple[float, float] | None
    summary: str


#: The catalogue: kind name → :class:`Kind` (see the module docstring for what each kind does).
KINDS: dict[str, Kind] = {
    k.name: k
    for k in (
        Kind("pop", (0.0, 0.0), (45.0, 180.0), "one frame rotated about a random axis"),
        Kind("offset", (0.05, 3.0), (45.0, 180.0), "a run rotated by one constant local offset"),
        Kind("twist", (0.03, 1.0), (180.0, 180.0), "a run flipped about the bone axis"),
        Kind("euler", (1 / 120, 8 / 120), (90.0, 180.0), "one Euler channel jumps by ±size"),
        Kind("swap", (0.2, 1.0), None, "two mirror joints exchange their rotations"),
        Kind("hold", (0.3, 3.0), (30.0, 90.0), "the pose before the run, offset, held constant"),
        Kind("small", (0.05, 0.2), (20.0, 40.0), "a small constant local offset"),
    )
}


@dataclass(frozen=True)
class Glitch:
    """One injected glitch.

    Attributes
    ----------
    kind : str
    joints : tuple of int
        The joint (one; two for ``swap``: the pair as :func:`mirror_pairs` gives it).
    start, length : int
        Frames ``start .. start + length - 1``.
    size_deg : float
        The drawn size: angle of the local offset ``r`` (``pop``, ``offset``, ``twist``,
        ``small``), of the held pose from the frame before the run (``hold``), of the channel
        jump (``euler``, ``|delta_deg|``); for ``swap`` the median angle between the two
        joints' rotations over the run.
    rotation : tuple of 4 float or None
        The offset ``r`` (scalar first) for ``pop``, ``offset``, ``twist``, ``small``, ``hold``.
    order : str or None
        ``euler``: the intrinsic Euler order used.
    channel : int or None
        ``euler``: the index in ``order`` of the channel that jumps.
    delta_deg : float or None
        ``euler``: the signed jump.
    """

    kind: str
    joints: tuple[int, ...]
    start: int
    length: int
    size_deg: float
    rotation: tuple[float, float, float, float] | None = None
    order: str | None = None
    channel: int | None = None
    delta_deg: float | None = None

    @property
    def frames(self) -> NDArray[np.int64]:
        """The glitch's frames, shape ``(length,)``."""
        return np.arange(self.start, self.start + self.length)


@dataclass(frozen=True, eq=False)
class Corruption:
    """What :func:`corrupt` returns.

    Attributes
    ----------
    motion : Motion
        The corrupted take (a new object; its ``changed`` marks the corrupted cells, so a writer
        writes them).
    mask : ndarray of bool, shape (F, J)
        The corrupted cells (read-only).
    glitches : tuple of Glitch
        In the order they were drawn.
    columns : tuple of int
        The eligible joints the share is counted on.
    kind : str
    """

    motion: Motion
    mask: NDArray[np.bool_]
    glitches: tuple[Glitch, ...]
    columns: tuple[int, ...]
    kind: str

    @property
    def share(self) -> float:
        """Corrupted cells / present cells of the eligible columns."""
        cols = list(self.columns)
        present = int(self.motion.valid[:, cols].sum())
        return float(self.mask[:, cols].sum() / present) if present else 0.0

    def table(self) -> Any:
        """The glitches as a :class:`pandas.DataFrame`, one row each.

        Columns ``kind``, ``joint`` (names, ``"a/b"`` for a swap), ``joints`` (indices),
        ``start``, ``length``, ``start_s``, ``duration_s``, ``size_deg``, ``channel``,
        ``delta_deg``.
        """
        import pandas as pd

        ft = self.motion.frame_time
        names = self.motion.joint_names
        return pd.DataFrame(
            {
                "kind": [g.kind for g in self.glitches],
                "joint": ["/".join(names[j] for j in g.joints) for g in self.glitches],
                "joints": [g.joints for g in self.glitches],
                "start": np.array([g.start for g in self.glitches], dtype=np.int64),
                "length": np.array([g.length for g in self.glitches], dtype=np.int64),
                "start_s": np.array([g.start * ft for g in self.glitches], dtype=float),
                "duration_s": np.array([g.length * ft for g in self.glitches], dtype=float),
                "size_deg": np.array([g.size_deg for g in self.glitches], dtype=float),
                "channel": [g.channel for g in self.glitches],
                "delta_deg": [g.delta_deg for g in self.glitches],
            }
        )


# ------------------------------------------------------------------------------- mirror pairs

# ---------------------------------------------------------------------------------- columns


def _apart_deg(motion: Motion, pair: tuple[int, int]) -> float:
    """Median angle (degrees) between the two joints' rotations where both are present."""
    a, b = pair
    both = motion.valid[:, a] & motion.valid[:, b]
    if not both.any():
        return 0.0
    qa, qb = motion.quaternions[both, a], motion.quaternions[both, b]
    return float(np.degrees(np.median(Q.angle(qa, qb))))


def default_columns(motion: Motion) -> list[int]:
    """The joints :func:`corrupt` and :func:`jitter` use by default.

    Every joint except the roots (``parents == -1``) and joints that never move (all present
    rotations within :data:`CONSTANT_TOL_DEG` of the first; joints without present frames).

    Returns
    -------
    list of int
    """
    return [int(j) for j in np.flatnonzero(_moving(motion)) if motion.parents[j] >= 0]


def _moving(motion: Motion) -> NDArray[np.bool_]:
    """Per joint: has present frames and is not constant, shape (J,)."""
    valid = motion.valid
    if motion.n_frames == 0:
        return np.zeros(motion.n_joints, dtype=bool)
    first = np.argmax(valid, axis=0)
    ref = motion.quaternions[first, np.arange(motion.n_joints)]
    ref = np.where(np.isfinite(ref), ref, 0.0)[None]
    q = np.where(valid[..., None], motion.quaternions, ref)
    # 4-D chord to the first rotation, sign-aligned: 2·sin(angle/4).
    s = np.where(np.sum(q * ref, axis=-1, keepdims=True) < 0.0, -1.0, 1.0)
    chord = np.linalg.norm(q - ref * s, axis=-1).max(axis=0)
    return valid.any(axis=0) & (chord > 2.0 * np.sin(np.radians(CONSTANT_TOL_DEG) / 4.0))


def _columns(motion: Motion, columns: Sequence[str | int] | None) -> list[int]:
    if columns is None:
        return default_columns(motion)
    return sorted({motion.joint_index(c) for c in columns})


# --------------------------------------------------------------------------------- corrupt


def _range(value: float | tuple[float, float] | None, default: Any, what: str) -> Any:
    if value is None:
        return default
    lo, hi = (value, value) if np.isscalar(value) else value
    lo, hi = float(lo), float(hi)
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo < 0 or hi < lo:
        raise ValueError(f"Expected `{what}` as a number or (low, high) with 0 ≤ low ≤ high.")
    return lo, hi


class _Stream:
    """Uniform draws in [0, 1) from a Generator, fetched in blocks (per-glitch draws stay cheap)."""

    def __init__(self, rng: np.random.Generator, block: int = 4096) -> None:
        self.rng, self.block = rng, block
        self.buf: list[float] = []
        self.pos = 0

    def uniform(self, lo: float = 0.0, hi: float = 1.0) -> float:
        if self.pos == len(self.buf):
            self.buf, self.pos = self.rng.random(self.block).tolist(), 0
        u = self.buf[self.pos]
        self.pos += 1
        return lo + (hi - lo) * u

    def integer(self, lo: int, hi: int) -> int:
        """Uniform in ``lo .. hi`` inclusive."""
        return min(hi, lo + int(self.uniform() * (hi - lo + 1)))

    def axis(self) -> tuple[float, float, float]:
        """A uniformly distributed unit 3-vector."""
        z = self.uniform(-1.0, 1.0)
        phi = self.uniform(0.0, 2.0 * np.pi)
        r = np.sqrt(max(0.0, 1.0 - z * z))
        return (r * np.cos(phi), r * np.sin(phi), z)


def _bone_axis(motion: Motion, j: int) -> NDArray[np.float64] | None:
    """Unit direction of joint ``j``'s bone in its own frame: its first child with a non-zero
    offset, else its End Site; ``None`` when it has neither."""
    for c in np.flatnonzero(motion.parents == j):
        v = motion.offsets[c]
        if np.linalg.norm(v) > 1e-12:
            return v / np.linalg.norm(v)
    v = motion.end_sites.get(j)
    if v is not None and np.linalg.norm(v) > 1e-12:
        return np.asarray(v, dtype=np.float64) / np.linalg.norm(v)
    return None


def _free_start(blocked: NDArray[np.bool_], length: int, edges: bool, draw: _Stream) -> int | None:
    """A start ``s``, uniform among those whose window ``s-1 .. s+length`` holds no blocked frame.

    ``blocked`` (F,): gaps, frames next to a gap, frames already glitched. Outside the take
    counts as blocked unless ``edges``. A few random starts are tried first (cost ``O(length)``
    each, so long takes stay fast), then every start is scanned; ``None`` when none is free.
    """
    n = blocked.size
    first, last = (0, n - length) if edges else (1, n - length - 1)
    if last < first:
        return None
    for _ in range(8):
        s = draw.integer(first, last)
        if not blocked[max(s - 1, 0) : s + length + 1].any():
            return s
    pad = np.concatenate([[not edges], blocked, [not edges]]).astype(np.int64)
    c = np.concatenate([[0], np.cumsum(pad)])
    s = np.arange(first, last + 1)
    # Window s-1 .. s+length is padded indices s .. s+length+1.
    free = s[c[s + length + 2] - c[s] == 0]
    return int(free[draw.integer(0, free.size - 1)]) if free.size else None


def corrupt(
    motion: Motion,
    kind: str,
    *,
    seed: int | np.random.Generator,
    share: float = 0.02,
    columns: Sequence[str | int] | None = None,
    duration_s: float | tuple[float, float] | None = None,
    size_deg: float | tuple[float, float] | None = None,
    edges: bool = False,
) -> Corruption:
    """Corrupt about ``share`` of the present cells of ``columns`` with glitches of one kind.

    Glitches are drawn one by one — a joint (for ``swap`` a mirror pair, both in ``columns``),
    a length, a free start, a size — until ``share`` of the columns' present cells are hit; the
    last one is cut to what is left when that keeps it within the duration range (else it is
    kept at the shortest length if that overshoots by less than stopping would undershoot).
    No glitch is longer than :data:`MAX_TAKE_SHARE` of the take's frames. Glitches never overlap,
    never touch a gap or a frame next to one, and keep at least one
    clean frame on each side: no glitch starts at frame 0 or ends at the last frame unless
    ``edges`` (take edges are a case of their own); ``hold`` starting at frame 0 holds the first
    frame's pose. Cells outside the mask are returned bitwise unchanged.

    Parameters
    ----------
    motion : Motion
        The take (left unchanged).
    kind : str
        A key of :data:`KINDS`.
    seed : int or numpy.random.Generator
    share : float
        Target share of the present cells of ``columns``, in ``[0, 1)``.
    columns : sequence of (str or int), optional
        Joints to corrupt; default :func:`default_columns` (no roots, no constant tracks).
    duration_s, size_deg : float or (float, float), optional
        Override the kind's ranges (:class:`Kind`); ``size_deg`` is ignored for ``swap``.
    edges : bool
        Allow glitches at the first and last frames.

    Returns
    -------
    Corruption

    Raises
    ------
    ValueError
        For an unknown kind, a bad range or share, or no eligible columns (pairs for ``swap``).
    """
    if kind not in KINDS:
        raise ValueError(f"Unknown glitch kind {kind!r}; expected one of {', '.join(KINDS)}.")
    spec = KINDS[kind]
    if not 0.0 <= share < 1.0:
        raise ValueError(f"Expected `share` in [0, 1), got {share!r}.")
    dur = _range(duration_s, spec.duration_s, "duration_s")
    size = _range(size_deg, spec.size_deg, "size_deg") if kind != "swap" else (0.0, 0.0)
    draw = _Stream(np.random.default_rng(seed))
    cols = _columns(motion, columns)
    if kind == "swap":
        units = [
            p for p in mirror_pairs(motion.joint_names)
            if p[0] in cols and p[1] in cols and _apart_deg(motion, p) >= SWAP_MIN_APART_DEG
        ]  # fmt: skip
    else:
        units = [(j,) for j in cols]
    if not units:
        what = "mirror pairs" if kind == "swap" else "columns"
        raise ValueError(f"{motion.name}: no eligible {what} to corrupt; pass `columns=`.")
    rate = motion.frame_rate
    lo = max(1, round(dur[0] * rate))
    hi = max(lo, round(dur[1] * rate))
    # A glitch is the minority of its joint's frames: over most of a take it would be the motion.
    hi = max(1, min(hi, int(MAX_TAKE_SHARE * motion.n_frames)))
    lo = min(lo, hi)

    # Per joint (rows, contiguous): gaps, frames next to a gap, and glitched frames.
    gap = ~motion.valid.T
    blocked = gap.copy()
    blocked[:, 1:] |= gap[:, :-1]
    blocked[:, :-1] |= gap[:, 1:]
    goal = round(share * int(motion.valid[:, cols].sum()))
    hit = failures = 0
    placed: list[tuple[tuple[int, ...], int, int]] = []
    draws: list[tuple[float, tuple[float, float, float], int, float]] = []
    while hit < goal and failures < MAX_FAILURES:
        unit = units[draw.integer(0, len(units) - 1)]
        per = len(unit)
        length = draw.integer(lo, hi)
        left = (goal - hit) / per  # frames of this unit still to hit
        if length > left:
            if left >= lo:
                length = int(left)
            elif lo - left < left:  # overshooting by less than stopping undershoots
                length = lo
            else:
                break
        rows = blocked[unit[0]] if per == 1 else blocked[list(unit)].any(axis=0)
        s = _free_start(rows, length, edges, draw)
        if s is None:
            failures += 1
            continue
        failures = 0
        for j in unit:
            blocked[j, s : s + length] = True
        placed.append((unit, s, length))
        # size, random axis, channel, sign: drawn for every kind, so the stream is one shape.
        draws.append(
            (draw.uniform(*size), draw.axis(), draw.integer(0, 2), draw.integer(0, 1) * 2.0 - 1.0)
        )
        hit += length * per
    return _build(motion, kind, cols, placed, draws)


def _build(
    motion: Motion,
    kind: str,
    cols: list[int],
    placed: list[tuple[tuple[int, ...], int, int]],
    draws: list[tuple[float, tuple[float, float, float], int, float]],
) -> Corruption:
    """Apply the placed glitches (vectorised over all their cells) and record them."""
    q = motion.quaternions
    mask = np.zeros(motion.valid.shape, dtype=bool)
    if not placed:
        bad = dataclasses.replace(
            motion,
            quaternions=q.copy(),
            values=None if motion.values is None else motion.values.copy(),
            changed=motion.changed.copy(),
        )
        mask.setflags(write=False)
        return Corruption(bad, mask, (), tuple(cols), kind)
    n_g = len(placed)
    joint = np.array([u[0] for u, _, _ in placed], dtype=np.int64)
    start = np.array([s for _, s, _ in placed], dtype=np.int64)
    length = np.array([n for _, _, n in placed], dtype=np.int64)
    deg = np.array([d[0] for d in draws])
    # Cells: glitch index and frame of each.
    g_idx = np.repeat(np.arange(n_g), length)
    fr = start[g_idx] + np.arange(g_idx.size) - np.repeat(np.cumsum(length) - length, length)
    jo = joint[g_idx]
    glitches: list[Glitch] = []
    if kind == "swap":
        other = np.array([u[1] for u, _, _ in placed], dtype=np.int64)[g_idx]
        qa, qb = q[fr, jo], q[fr, other]
        ang = np.degrees(Q.angle(qa, qb))
        med = [float(np.median(a)) for a in np.split(ang, np.cumsum(length)[:-1])]
        glitches = [Glitch(kind, u, s, n, m) for (u, s, n), m in zip(placed, med, strict=True)]
        frames = np.concatenate([fr, fr])
        joints = np.concatenate([jo, other])
        new = np.concatenate([qb, qa])
    elif kind == "euler":
        orders = [motion.rotation_orders[j] or DEFAULT_EULER_ORDER for j in joint]
        channel = np.array([d[2] for d in draws], dtype=np.int64)
        delta = deg * np.array([d[3] for d in draws])
        cell_order = np.array(orders)[g_idx]
        new = np.empty((fr.size, 4))
        for order in set(orders):
            sel = cell_order == order
            e = Q.as_euler(q[fr[sel], jo[sel]], order, degrees=True)
            e[np.arange(e.shape[0]), channel[g_idx[sel]]] += delta[g_idx[sel]]
            new[sel] = Q.from_euler(order, e, degrees=True)
        glitches = [
            Glitch(kind, u, s, n, float(deg[i]), order=orders[i], channel=int(channel[i]),
                   delta_deg=float(delta[i]))
            for i, (u, s, n) in enumerate(placed)
        ]  # fmt: skip
        frames, joints = fr, jo
    else:
        axes = np.array([d[1] for d in draws], dtype=np.float64)
        if kind == "twist":
            bone = {int(j): _bone_axis(motion, int(j)) for j in np.unique(joint)}
            for i, j in enumerate(joint):
                if bone[int(j)] is not None:
                    axes[i] = bone[int(j)]
        r = Q.exp_map(np.radians(deg)[:, None] * axes)
        if kind == "hold":
            held = Q.multiply(q[np.maximum(start - 1, 0), joint], r)
            new = held[g_idx]
        else:
            new = Q.multiply(q[fr, jo], r[g_idx])
        glitches = [
            Glitch(kind, u, s, n, d, rotation=tuple(rot))
            for (u, s, n), d, rot in zip(placed, deg.tolist(), r.tolist(), strict=True)
        ]
        frames, joints = fr, jo
    mask[frames, joints] = True
    mask.setflags(write=False)
    bad = motion.replace_rotations(frames, joints, new)
    return Corruption(bad, mask, tuple(glitches), tuple(cols), kind)


# ----------------------------------------------------------------------------- resampling


def _snap(ratio: float) -> tuple[int, int] | None:
    """``(p, q)`` with ``p/q`` within :data:`RATE_TOL` of ``ratio`` (denominator ≤ 16), or None."""
    f = Fraction(ratio).limit_denominator(MAX_DENOMINATOR)
    if f > 0 and abs(float(f) - ratio) <= RATE_TOL * ratio:
        return f.numerator, f.denominator
    return None


def _sample(motion: Motion, ratio: float, frame_time: float) -> Motion:
    """The take sampled at source positions ``k · ratio`` (k = 0, 1, ...), at ``frame_time``."""
    n, nj = motion.n_frames, motion.n_joints
    pq = _snap(ratio)
    if n == 0:
        k = np.zeros(0, dtype=np.int64)
    elif pq is not None:
        k = np.arange((n - 1) * pq[1] // pq[0] + 1)
    else:
        k = np.arange(int(np.floor((n - 1) / ratio + 1e-9)) + 1)
    if pq is not None:
        num = k * pq[0]
        i0 = num // pq[1]
        w = (num % pq[1]) / pq[1]
    else:
        u = k * ratio
        i0 = np.floor(u).astype(np.int64)
        w = u - i0
    i0 = np.minimum(i0, max(n - 1, 0))
    i1 = np.minimum(i0 + 1, max(n - 1, 0))
    w = np.where(i1 == i0, 0.0, w)
    exact = w == 0.0
    src_q, src_v = motion.quaternions, motion.valid
    valid = src_v[i0] & (exact[:, None] | src_v[i1])
    quats = src_q[i0].copy()
    mix = valid & ~exact[:, None]
    if mix.any():
        fm, jm = np.nonzero(mix)
        quats[fm, jm] = Q.slerp(src_q[i0[fm], jm], src_q[i1[fm], jm], w[fm])
    quats[~valid] = np.nan
    if k.size > 1:
        quats = Q.make_continuous(quats)
    values = None
    if motion.values is not None:
        v0, v1 = motion.values[i0], motion.values[i1]
        values = np.where(exact[:, None], v0, v0 + w[:, None] * (v1 - v0))
        for j in range(nj):
            order, cols = motion.rotation_orders[j], motion.rotation_columns[j]
            if order is None or (cols < 0).any():
                continue
            rows = np.flatnonzero(mix[:, j])
            if rows.size:
                ref = values[np.ix_(rows, cols)]
                ref = np.where(np.isfinite(ref), ref, 0.0)
                values[np.ix_(rows, cols)] = Q.euler_nearest(
                    quats[rows, j], order, ref, degrees=True
                )
            values[np.ix_(np.flatnonzero(~valid[:, j]), cols)] = np.nan
    return Motion(
        joint_names=list(motion.joint_names),
        parents=motion.parents.copy(),
        quaternions=quats,
        frame_time=frame_time,
        offsets=motion.offsets.copy(),
        channels=list(motion.channels),
        rotation_orders=list(motion.rotation_orders),
        end_sites={j: v.copy() for j, v in motion.end_sites.items()},
        valid=valid,
        values=values,
        rotation_columns=motion.rotation_columns.copy(),
        path=motion.path,
        # The BVH writer writes a take without its file's raw text from the channel table; the
        # other writers need raw data a resampled take does not have.
        format=motion.format if motion.format == "bvh" else "resampled",
        raw={},
    )


def resample(motion: Motion, rate_hz: float) -> Motion:
    """The take at another frame rate: slerp between the neighbouring frames.

    New frame ``k`` is at time ``k / rate_hz`` (up to the last source frame). A new frame falling
    on a source frame is that frame, bitwise; one between two frames is their slerp, present only
    when both are. The channel table ``values`` (root translations, Euler angles), when the take
    has one, is interpolated linearly, its Euler angles recomputed from the new rotations (nearest
    the interpolated angles). A step ratio within :data:`RATE_TOL` of a simple fraction is taken
    as that fraction, so 120 → 30 Hz keeps every 4th frame exactly even where the file's frame
    time is rounded (the new frame time is then the source's times the fraction).

    Parameters
    ----------
    motion : Motion
    rate_hz : float
        The new frame rate, > 0.

    Returns
    -------
    Motion
        A new take (``raw`` empty, ``changed`` all False; ``format`` kept for BVH, whose writer
        writes it from the channel table, ``"resampled"`` otherwise).
    """
    rate_hz = float(rate_hz)
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"Expected a frame rate > 0, got {rate_hz!r}.")
    ratio = motion.frame_rate / rate_hz
    pq = _snap(ratio)
    frame_time = motion.frame_time * pq[0] / pq[1] if pq is not None else 1.0 / rate_hz
    return _sample(motion, ratio, frame_time)


def retime(motion: Motion, factor: float) -> Motion:
    """The same motion played ``factor`` times faster (``< 1``: slower), at the same frame rate.

    New frame ``k`` is the take at source frame ``k · factor``, sampled as :func:`resample` does
    (slerp, a frame between two present only when both are; exact where it falls on a frame).

    Parameters
    ----------
    motion : Motion
    factor : float
        Speed-up, > 0; ``1.0`` gives the take back.

    Returns
    -------
    Motion
        About ``n_frames / factor`` frames, the source's ``frame_time``.
    """
    factor = float(factor)
    if not (np.isfinite(factor) and factor > 0):
        raise ValueError(f"Expected a speed factor > 0, got {factor!r}.")
    return _sample(motion, factor, motion.frame_time)


def jitter(
    motion: Motion,
    size_deg: float,
    *,
    seed: int | np.random.Generator,
    columns: Sequence[str | int] | None = None,
) -> Motion:
    """Small independent random rotations on every present cell of ``columns`` (sensor noise).

    Each cell becomes ``q·exp(v)`` with ``v`` an isotropic Gaussian rotation vector whose RMS
    angle is ``size_deg`` (each component ``N(0, (size/√3)²)``).

    Parameters
    ----------
    motion : Motion
    size_deg : float
        RMS rotation angle, degrees, ≥ 0.
    seed : int or numpy.random.Generator
    columns : sequence of (str or int), optional
        Default :func:`default_columns`.

    Returns
    -------
    Motion
        A new take; other cells bitwise unchanged.
    """
    if not (np.isfinite(size_deg) and size_deg >= 0):
        raise ValueError(f"Expected `size_deg` ≥ 0, got {size_deg!r}.")
    rng = np.random.default_rng(seed)
    cols = _columns(motion, columns)
    present = np.zeros_like(motion.valid)
    present[:, cols] = motion.valid[:, cols]
    fr, jo = np.nonzero(present)
    v = rng.standard_normal((fr.size, 3)) * (np.radians(size_deg) / np.sqrt(3.0))
    new = Q.multiply(motion.quaternions[fr, jo], Q.exp_map(v))
    return motion.replace_rotations(fr, jo, new)
