"""The limit regions: the :class:`Limit` interface, swing–twist and elliptical cones, unions.

Each has an exact membership test and its ideal correction; conventions as in :mod:`rigidmap.limits`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rigidmap import quaternion as quat
from rigidmap.limits.decomposition import (
    _Parts,
    _parts,
    _swing_angle,
    _twist_angle,
    _unit_vector,
)

Array = NDArray[np.float64]

#: Tolerance of the validity tests (radians for angles, relative for the ellipse): a projected
#: rotation lies on the boundary up to rounding and must still test valid.
VALID_TOL = 1e-9


class Limit(ABC):
    """A region of valid rotations with an exact membership test and an ideal correction.

    Attributes
    ----------
    centre : ndarray, shape (4,)
        A rotation inside the region (unit, scalar part ≥ 0); samples and hemisphere alignment are
        taken relative to it.
    """

    centre: Array

    @abstractmethod
    def is_valid(self, q: ArrayLike) -> NDArray[np.bool_]:
        """Whether each rotation lies in the region (any sign). Shape ``(...)`` for ``q`` ``(..., 4)``."""

    @abstractmethod
    def project(self, q: ArrayLike) -> Array:
        """The ideal correction of each rotation, ``(..., 4)``; valid rows are returned as given."""

    def distance(self, q: ArrayLike) -> Array:
        """Rotation angle (radians) between ``q`` and :meth:`project` ``(q)``; 0 for valid inputs."""
        q = quat.as_quat(q)
        return quat.angle(q, self.project(q))


def _check_centre(centre: ArrayLike | None) -> Array:
    if centre is None:
        return quat.identity(())
    c = np.asarray(centre, dtype=np.float64)
    if c.shape != (4,):
        raise ValueError(f"Expected `centre` to have shape (4,), got {c.shape}.")
    c = quat.normalize(c, "centre")
    return c if c[0] >= 0.0 else -c


def _check_twist(twist_deg: float | tuple[float, float] | None) -> tuple[float, float] | None:
    """Twist bounds in radians ``(lo, hi)`` with ``−π ≤ lo ≤ hi ≤ π``, or None (free)."""
    if twist_deg is None:
        return None
    arr = np.asarray(twist_deg, dtype=np.float64)
    if arr.shape == ():
        if not 0.0 <= float(arr) <= 180.0:
            raise ValueError(f"`twist_deg` must lie in [0, 180] degrees, got {float(arr)}.")
        lo, hi = -float(arr), float(arr)
    elif arr.shape == (2,):
        lo, hi = float(arr[0]), float(arr[1])
        if not -180.0 <= lo <= hi <= 180.0:
            raise ValueError(
                f"`twist_deg` as (min, max) needs −180 ≤ min ≤ max ≤ 180 degrees, got ({lo}, {hi})."
            )
    else:
        raise ValueError(
            f"`twist_deg` must be None, a number or a (min, max) pair, got {twist_deg!r}."
        )
    return float(np.radians(lo)), float(np.radians(hi))


def _wrap(angle: Array) -> Array:
    """Wrap angles to ``[−π, π)``."""
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


class _SwingTwistLimit(Limit):
    """Shared part of the cones: a swing region (subclass) times a twist interval, about a centre."""

    def __init__(
        self,
        axis: ArrayLike,
        twist_deg: float | tuple[float, float] | None,
        centre: ArrayLike | None,
    ) -> None:
        self.axis = _unit_vector(axis, "axis")
        self.twist = _check_twist(twist_deg)
        self.centre = _check_centre(centre)

    # -- subclass hooks, on the local rotation r = centre⁻¹·q --------------------------------
    @abstractmethod
    def _swing_valid(self, parts: _Parts) -> NDArray[np.bool_]: ...

    @abstractmethod
    def _clamp_swing(self, parts: _Parts) -> Array:
        """Swing quaternions ``(..., 4)`` of the corrected rotation (valid rows: any value)."""

    @abstractmethod
    def _swing_fraction(self) -> float: ...

    # -------------------------------------------------------------------------------------------
    def _local_parts(self, q: ArrayLike) -> tuple[Array, _Parts]:
        q = quat.normalize(q)
        r = quat.multiply(quat.conjugate(self.centre), q)
        return q, _parts(r, self.axis)

    def _twist_valid(self, parts: _Parts) -> NDArray[np.bool_]:
        if self.twist is None:
            return np.ones(parts.w.shape, dtype=bool)
        ang = _twist_angle(parts)
        lo, hi = self.twist

        def inside(x: Array) -> NDArray[np.bool_]:
            return (x >= lo - VALID_TOL) & (x <= hi + VALID_TOL)

        # Twist angles live on a circle: +π and −π are one twist, and rounding may report either.
        return inside(ang) | inside(ang + 2.0 * np.pi) | inside(ang - 2.0 * np.pi)

    def is_valid(self, q: ArrayLike) -> NDArray[np.bool_]:
        """Whether each rotation is inside the swing region and the twist bounds.

        Parameters
        ----------
        q : array_like, shape (..., 4)
            Any sign.

        Returns
        -------
        ndarray of bool, shape (...)
            Boundary points (within :data:`VALID_TOL`) count as valid.
        """
        _, parts = self._local_parts(q)
        return self._swing_valid(parts) & self._twist_valid(parts)

    def swing_twist_angles(self, q: ArrayLike) -> tuple[Array, Array]:
        """Swing angle ``[0, π]`` and twist angle ``[−π, π]`` of ``centre⁻¹·q``, radians, shapes ``(...)``."""
        _, parts = self._local_parts(q)
        return _swing_angle(parts), _twist_angle(parts)

    def project(self, q: ArrayLike) -> Array:
        """The ideal correction: clamp the swing into the region, keep (or clamp) the twist.

        Parameters
        ----------
        q : array_like, shape (..., 4)
            Any sign.

        Returns
        -------
        ndarray, shape (..., 4)
            Valid rows are returned bit for bit as given. Invalid rows become
            ``centre · swing' · twist'``: ``swing'`` is the swing clamped into the region (see the
            class), ``twist'`` the twist, or, when bounded and outside, the nearer bound (on the
            circle). Corrected rows are unit and sign-aligned with the input (``q·q' ≥ 0``).
        """
        q_in = quat.as_quat(q)
        qn, parts = self._local_parts(q_in)
        swing_ok = self._swing_valid(parts)
        twist_ok = self._twist_valid(parts)
        valid = swing_ok & twist_ok
        if valid.all():
            return np.array(q_in, dtype=np.float64, copy=True)

        swing = np.concatenate([parts.n[..., None], parts.s_vec], axis=-1)
        swing = swing / np.linalg.norm(swing, axis=-1, keepdims=True)
        swing = np.where(swing_ok[..., None], swing, self._clamp_swing(parts))

        # Twist: keep the exact twist of the input unless it is out of bounds.
        safe_n = np.where(parts.singular, 1.0, parts.n)[..., None]
        twist = (
            np.concatenate([parts.w[..., None], parts.p[..., None] * self.axis], axis=-1) / safe_n
        )
        twist = np.where(parts.singular[..., None], quat.identity(()), twist)
        if self.twist is not None:
            lo, hi = self.twist
            ang = _twist_angle(parts)
            d_lo = np.abs(_wrap(ang - lo))
            d_hi = np.abs(_wrap(ang - hi))
            target = np.where(d_hi < d_lo, hi, lo)
            half = 0.5 * target[..., None]
            clamped = np.concatenate([np.cos(half), np.sin(half) * self.axis], axis=-1)
            twist = np.where(twist_ok[..., None], twist, clamped)

        out = quat.multiply(self.centre, quat.multiply(swing, twist))
        out = quat.align_hemisphere(out, qn)
        return np.where(valid[..., None], q_in, out)

    def volume_fraction(self) -> float:
        """Fraction of SO(3) (Haar measure) inside the limit, exact.

        Under the uniform distribution on rotations the bone direction is uniform on S², so the
        swing angle φ has density ``sin φ / 2`` on ``[0, π]`` and the swing direction is uniform about
        the axis; the twist angle is uniform on ``[−π, π]`` and independent of the swing (the
        rotations taking the axis to a given direction form one coset of the twist group, which the
        Haar measure covers uniformly). Hence ``P(φ ≤ θ) = (1 − cos θ)/2`` and the fraction is the
        swing fraction times ``(twist range)/(2π)``. Equivalently, for ``q = (w, x, y, z)`` uniform on
        S³ and axis z, ``w² + z²`` is uniform on ``[0, 1]`` and ``cos²(φ/2) = w² + z²``.
        """
        tw = 1.0 if self.twist is None else (self.twist[1] - self.twist[0]) / (2.0 * np.pi)
        return self._swing_fraction() * tw

    def _twist_repr(self) -> str:
        if self.twist is None:
            return "None"
        lo, hi = np.degrees(self.twist)
        return f"({lo:g}, {hi:g})"


class SwingCone(_SwingTwistLimit):
    """Circular swing–twist cone: swing angle ≤ ``range_deg``, twist free or bounded.

    Parameters
    ----------
    axis : array_like, shape (3,)
        Bone axis in the joint's local frame (the twist axis). Default ``(0, 0, 1)``.
    range_deg : float
        The cone's **range = its half-angle**: the largest swing angle (degrees, in ``(0, 180]``),
        i.e. the largest angle between the bone direction and the cone's central direction
        ``rotate(centre, axis)``. ``range_deg=90`` allows a hemisphere of bone directions.
    twist_deg : None, float or (float, float)
        None: twist free. A number ``t``: ``|twist| ≤ t``. A pair: ``min ≤ twist ≤ max``. Degrees in
        ``[−180, 180]``, measured by :func:`twist_angle` on ``centre⁻¹·q``.
    centre : array_like, shape (4,), optional
        Rotation the cone is centred on (default identity).

    Notes
    -----
    :meth:`project` keeps the swing direction and the twist and sets the swing angle to the range.
    With the twist free this is the geodesically nearest valid rotation: the rotations with a given
    bone direction ``b`` are at least ``∠(rotate(q, axis), b)`` from ``q`` (a rotation moving the
    bone by that much has at least that angle), the nearest valid ``b`` lies on the great circle
    from the axis to the bone at the cone's edge, and clamping the swing reaches it with a rotation
    of exactly ``swing − range`` about the swing axis. So the geodesic distance to the cone is
    ``max(0, swing − range)`` (see :meth:`distance`). With the twist bounded the correction clamps
    swing and twist separately, the convention of animation tools, which is not always the
    geodesically nearest rotation.
    """

    def __init__(
        self,
        axis: ArrayLike = (0.0, 0.0, 1.0),
        range_deg: float = 90.0,
        twist_deg: float | tuple[float, float] | None = None,
        *,
        centre: ArrayLike | None = None,
    ) -> None:
        super().__init__(axis, twist_deg, centre)
        range_deg = float(range_deg)
        if not 0.0 < range_deg <= 180.0:
            raise ValueError(f"`range_deg` must lie in (0, 180] degrees, got {range_deg}.")
        self.range_deg = range_deg
        self.range = float(np.radians(range_deg))

    def _swing_valid(self, parts: _Parts) -> NDArray[np.bool_]:
        return _swing_angle(parts) <= self.range + VALID_TOL

    def _clamp_swing(self, parts: _Parts) -> Array:
        safe = np.where(parts.s_norm > 0.0, parts.s_norm, 1.0)[..., None]
        u = parts.s_vec / safe
        half = 0.5 * self.range
        return np.concatenate(
            [np.full((*parts.w.shape, 1), np.cos(half)), np.sin(half) * u], axis=-1
        )

    def _swing_fraction(self) -> float:
        return 0.5 * (1.0 - np.cos(self.range))

    def distance(self, q: ArrayLike) -> Array:
        """Rotation angle (radians) from ``q`` to :meth:`project` ``(q)``.

        With the twist free this is the closed form ``max(0, swing − range)``, the geodesic
        distance from ``q`` to the cone.
        """
        if self.twist is None:
            _, parts = self._local_parts(q)
            d = _swing_angle(parts) - self.range
            return np.where(d > VALID_TOL, d, 0.0)
        return super().distance(q)

    def __repr__(self) -> str:
        return (
            f"SwingCone(axis={self.axis.tolist()}, range_deg={self.range_deg:g}, "
            f"twist_deg={self._twist_repr()}, centre={self.centre.tolist()})"
        )


class EllipticalCone(_SwingTwistLimit):
    """Elliptical swing–twist limit: the swing rotation vector lies inside an ellipse.

    The swing of ``centre⁻¹·q`` is written as its rotation vector ``φ·u`` (``u`` ⟂ ``axis``), with
    coordinates ``(x, y)`` along ``e1`` = ``reference`` made perpendicular to ``axis`` and
    ``e2 = axis × e1``. ``q`` is valid when ``(x/a)² + (y/b)² ≤ 1`` (and the twist is in bounds):
    ``a`` is the largest swing **about** ``e1`` and ``b`` the largest swing about ``e2`` — the
    "swing1/swing2" elliptical cone of physics engines. With ``a == b`` it is :class:`SwingCone`.

    Parameters
    ----------
    axis : array_like, shape (3,)
        Bone (twist) axis in the local frame.
    range_deg : (float, float)
        Semi-axes ``(a, b)`` of the ellipse, degrees in ``(0, 180]``.
    twist_deg : None, float or (float, float)
        As for :class:`SwingCone`.
    reference : array_like, shape (3,)
        Direction of the first semi-axis; must not be parallel to ``axis``.
    centre : array_like, shape (4,), optional
        Rotation the cone is centred on (default identity).

    Notes
    -----
    :meth:`project` moves the swing vector to the **nearest point of the ellipse in the
    swing-vector plane** (the 2-D chart ``(x, y)``), keeping the twist (clamped when bounded). That
    point is the nearest in the chart, not necessarily the geodesically nearest rotation in SO(3)
    (the chart distorts distances away from the centre); for ``a == b`` they coincide. The
    nearest-point problem is solved exactly: for ``(x0, y0)`` outside, the nearest point is
    ``(a²x0/(t+a²), b²y0/(t+b²))`` for the unique root ``t > 0`` of
    ``F(t) = (a·x0/(t+a²))² + (b·y0/(t+b²))² − 1``. ``F`` is convex and decreasing on ``t > 0`` with
    ``F(0) > 0``, so Newton's method started at ``t = 0`` increases monotonically to the root
    without overshooting; it runs vectorised until every row has converged.
    """

    def __init__(
        self,
        axis: ArrayLike = (0.0, 0.0, 1.0),
        range_deg: tuple[float, float] = (90.0, 45.0),
        twist_deg: float | tuple[float, float] | None = None,
        reference: ArrayLike = (1.0, 0.0, 0.0),
        *,
        centre: ArrayLike | None = None,
    ) -> None:
        super().__init__(axis, twist_deg, centre)
        rng = np.asarray(range_deg, dtype=np.float64)
        if rng.shape != (2,) or not np.all((rng > 0.0) & (rng <= 180.0)):
            raise ValueError(
                f"`range_deg` must be a pair (a, b) of semi-axes in (0, 180] degrees, got {range_deg!r}."
            )
        self.range_deg = (float(rng[0]), float(rng[1]))
        self.semi_axes = np.radians(rng)
        ref = _unit_vector(reference, "reference")
        e1 = ref - (ref @ self.axis) * self.axis
        if np.linalg.norm(e1) < 1e-6:
            raise ValueError(
                f"`reference` {ref.tolist()} is parallel to `axis` {self.axis.tolist()}; "
                "it must span the swing plane."
            )
        self.e1 = e1 / np.linalg.norm(e1)
        self.e2 = np.cross(self.axis, self.e1)

    def _chart(self, parts: _Parts) -> tuple[Array, Array]:
        phi = _swing_angle(parts)
        safe = np.where(parts.s_norm > 0.0, parts.s_norm, 1.0)
        k = phi / safe
        return k * (parts.s_vec @ self.e1), k * (parts.s_vec @ self.e2)

    def swing_coordinates(self, q: ArrayLike) -> Array:
        """Swing-vector chart coordinates ``(x, y)`` of ``centre⁻¹·q`` in radians, shape ``(..., 2)``."""
        _, parts = self._local_parts(q)
        return np.stack(self._chart(parts), axis=-1)

    def _swing_valid(self, parts: _Parts) -> NDArray[np.bool_]:
        x, y = self._chart(parts)
        a, b = self.semi_axes
        return (x / a) ** 2 + (y / b) ** 2 <= 1.0 + VALID_TOL

    def _clamp_swing(self, parts: _Parts) -> Array:
        x0, y0 = self._chart(parts)
        x, y = nearest_on_ellipse(x0, y0, *self.semi_axes)
        vec = x[..., None] * self.e1 + y[..., None] * self.e2
        return quat.exp_map(vec)

    def _swing_fraction(self) -> float:
        # Swing direction ψ uniform, P(φ ≤ r) = (1 − cos r)/2: average over ψ of the ellipse's radius.
        # The integrand is smooth and periodic, so the trapezoid rule converges geometrically.
        a, b = self.semi_axes
        psi = np.linspace(0.0, 2.0 * np.pi, 4096, endpoint=False)
        r = a * b / np.hypot(b * np.cos(psi), a * np.sin(psi))
        return float(np.mean(0.5 * (1.0 - np.cos(r))))

    def __repr__(self) -> str:
        return (
            f"EllipticalCone(axis={self.axis.tolist()}, range_deg={self.range_deg}, "
            f"twist_deg={self._twist_repr()}, reference={self.e1.tolist()}, "
            f"centre={self.centre.tolist()})"
        )


def nearest_on_ellipse(
    x0: ArrayLike, y0: ArrayLike, a: float, b: float, *, max_iter: int = 200
) -> tuple[Array, Array]:
    """Nearest point of the ellipse ``(x/a)² + (y/b)² = 1`` to points on or outside it.

    Parameters
    ----------
    x0, y0 : array_like, shape (...)
        Query points; points inside are returned unchanged (they are their own nearest point of the
        filled ellipse).
    a, b : float
        Semi-axes, > 0.
    max_iter : int
        Bound on Newton steps; each step at least multiplies ``t + min(a², b²)`` by 1.5 while far
        from the root and converges quadratically near it, so 200 is never reached in practice.

    Returns
    -------
    x, y : ndarray, shape (...)
        The nearest point, with the signs of ``(x0, y0)``.
    """
    x0 = np.asarray(x0, dtype=np.float64)
    y0 = np.asarray(y0, dtype=np.float64)
    a2, b2 = a * a, b * b
    ax, by = a * np.abs(x0), b * np.abs(y0)
    outside = (x0 / a) ** 2 + (y0 / b) ** 2 > 1.0
    t = np.zeros(np.broadcast(x0, y0).shape)
    active = outside.copy()
    for _ in range(max_iter):
        if not active.any():
            break
        ra = ax / (t + a2)
        rb = by / (t + b2)
        f = ra * ra + rb * rb - 1.0
        df = -2.0 * (ra * ra / (t + a2) + rb * rb / (t + b2))
        step = np.where(active, -f / np.where(active, df, -1.0), 0.0)
        t = t + np.maximum(step, 0.0)
        active &= step > 1e-15 * np.maximum(t, a2 + b2)
    x = np.where(outside, a2 * x0 / (t + a2), x0)
    y = np.where(outside, b2 * y0 / (t + b2), y0)
    return x, y


class UnionLimit(Limit):
    """Union of limits: a possibly non-convex region (e.g. two cones with different centres).

    Parameters
    ----------
    limits : sequence of Limit
        At least one.
    centre : array_like, shape (4,), optional
        Reference rotation for hemisphere alignment and sampling; default the sign-robust mean of
        the members' centres (:func:`rigidmap.quaternion.mean`).

    Notes
    -----
    Valid when any member is valid. :meth:`project` takes, per row, the member projection with the
    smallest rotation angle to the input — the nearest valid rotation whenever each member's
    projection is its nearest (e.g. free-twist :class:`SwingCone` members).
    """

    def __init__(self, limits: Sequence[Limit], *, centre: ArrayLike | None = None) -> None:
        limits = tuple(limits)
        if not limits or not all(isinstance(lim, Limit) for lim in limits):
            raise ValueError("`limits` must be a non-empty sequence of Limit objects.")
        self.limits = limits
        if centre is None:
            self.centre = quat.mean(np.stack([lim.centre for lim in limits]))
        else:
            self.centre = _check_centre(centre)

    def is_valid(self, q: ArrayLike) -> NDArray[np.bool_]:
        """Whether each rotation lies in at least one member, shape ``(...)``."""
        q = quat.normalize(q)
        out = np.zeros(q.shape[:-1], dtype=bool)
        for lim in self.limits:
            out |= lim.is_valid(q)
        return out

    def project(self, q: ArrayLike) -> Array:
        """Member projection nearest the input (rotation angle), ``(..., 4)``; valid rows as given."""
        q_in = quat.as_quat(q)
        qn = quat.normalize(q_in)
        valid = self.is_valid(qn)
        if valid.all():
            return np.array(q_in, dtype=np.float64, copy=True)
        best = np.array(q_in, dtype=np.float64, copy=True)
        best_d = np.full(q_in.shape[:-1], np.inf)
        for lim in self.limits:
            p = lim.project(qn)
            d = quat.angle(qn, p)
            better = ~valid & (d < best_d)
            best = np.where(better[..., None], p, best)
            best_d = np.where(better, d, best_d)
        return best

    def __repr__(self) -> str:
        return f"UnionLimit({list(self.limits)!r})"
