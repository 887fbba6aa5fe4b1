"""Swing–twist decomposition about a bone axis: :func:`swing_twist` and the swing and twist angles.

Conventions (scalar-first quaternions, ``q = swing · twist``) are those of :mod:`rigidmap.limits`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rigidmap import quaternion as quat

Array = NDArray[np.float64]

#: ``|(w, v·axis)|`` below this is the singular swing of 180° (the bone points exactly backwards):
#: the twist is then undefined and is set to the identity.
_SINGULAR = 1e-100


def _unit_vector(v: ArrayLike, name: str) -> Array:
    arr = np.asarray(v, dtype=np.float64)
    if arr.shape != (3,):
        raise ValueError(f"Expected `{name}` to have shape (3,), got {arr.shape}.")
    norm = np.linalg.norm(arr)
    if not np.isfinite(norm) or norm < 1e-12:
        raise ValueError(f"`{name}` must be a finite non-zero 3-vector, got {arr.tolist()}.")
    return arr / norm


class _Parts(NamedTuple):
    """Swing–twist pieces of unit quaternions about a unit axis (all shapes ``(...)`` or ``(..., 3)``)."""

    w: Array  # scalar part of q
    p: Array  # v · axis (twist component)
    n: Array  # |(w, p)| = cos(swing/2), ≥ 0
    vperp: Array  # component of v perpendicular to axis, |vperp| = sin(swing/2)
    s_vec: Array  # vector part of the swing quaternion (⟂ axis)
    s_norm: Array  # |s_vec| = sin(swing/2)
    singular: NDArray[np.bool_]


def _parts(q: Array, a: Array) -> _Parts:
    w = q[..., 0]
    v = q[..., 1:]
    p = v @ a
    vperp = v - p[..., None] * a
    n = np.hypot(w, p)
    singular = n < _SINGULAR
    safe_n = np.where(singular, 1.0, n)[..., None]
    # swing = q · twist⁻¹ with twist = (w, p·a)/n, written out so that the swing is exactly ⟂ axis:
    # swing = (n, (w·vperp − p·(v × a)) / n).
    s_vec = (w[..., None] * vperp - p[..., None] * np.cross(v, a)) / safe_n
    s_vec = np.where(singular[..., None], vperp, s_vec)
    s_norm = np.linalg.norm(vperp, axis=-1)
    return _Parts(w, p, np.where(singular, 0.0, n), vperp, s_vec, s_norm, singular)


def swing_twist(q: ArrayLike, axis: ArrayLike) -> tuple[Array, Array]:
    """Decompose rotations into swing and twist about ``axis``: ``q = swing · twist``.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Quaternions (any sign; normalised here).
    axis : array_like, shape (3,)
        Bone axis in the joint's local frame (normalised here).

    Returns
    -------
    swing : ndarray, shape (..., 4)
        Rotation about an axis perpendicular to ``axis``, in canonical form (scalar part ≥ 0); its
        angle is the angle between ``axis`` and ``rotate(q, axis)``.
    twist : ndarray, shape (..., 4)
        Rotation about ``axis``, ``(w, (v·axis)·axis) / |(w, v·axis)|``; it carries the sign of ``q``,
        so that ``swing · twist`` reproduces ``q`` itself (not only the same rotation).

    Notes
    -----
    Singular case: when the swing is 180° the twist projection ``(w, v·axis)`` vanishes and every
    twist is equally right. Then (``|(w, v·axis)| < 1e-100``) the twist is the identity and the swing
    is ``(0, v⊥/|v⊥|)``, deterministically. Near that case the twist is ill-conditioned by nature.
    """
    q = quat.normalize(q)
    a = _unit_vector(axis, "axis")
    parts = _parts(q, a)
    swing = np.concatenate([parts.n[..., None], parts.s_vec], axis=-1)
    safe_n = np.where(parts.singular, 1.0, parts.n)[..., None]
    twist = np.concatenate([parts.w[..., None], parts.p[..., None] * a], axis=-1) / safe_n
    twist = np.where(parts.singular[..., None], quat.identity(()), twist)
    swing = np.where(
        parts.singular[..., None], swing / np.linalg.norm(swing, axis=-1, keepdims=True), swing
    )
    return swing, twist


def _twist_angle(parts: _Parts) -> Array:
    # Shortest form of the twist: the scalar part made ≥ 0, so the angle lands in [−π, π].
    s = np.where(parts.w < 0.0, -1.0, 1.0)
    ang = 2.0 * np.arctan2(s * parts.p, s * parts.w)
    return np.where(parts.singular, 0.0, ang)


def _swing_angle(parts: _Parts) -> Array:
    return 2.0 * np.arctan2(parts.s_norm, parts.n)


def twist_angle(q: ArrayLike, axis: ArrayLike) -> Array:
    """Signed twist angle about ``axis``, radians in ``[−π, π]`` (right-hand rule about ``axis``).

    Parameters
    ----------
    q : array_like, shape (..., 4)
    axis : array_like, shape (3,)

    Returns
    -------
    ndarray, shape (...)
        The angle of the twist of :func:`swing_twist` in its shortest form; 0 in the singular case.
        The same for ``q`` and ``−q``.
    """
    return _twist_angle(_parts(quat.normalize(q), _unit_vector(axis, "axis")))


def swing_angle(q: ArrayLike, axis: ArrayLike) -> Array:
    """Swing angle about ``axis``, radians in ``[0, π]``: the angle between ``axis`` and ``rotate(q, axis)``.

    Parameters
    ----------
    q : array_like, shape (..., 4)
    axis : array_like, shape (3,)

    Returns
    -------
    ndarray, shape (...)
        ``2·atan2(|v⊥|, |(w, v·axis)|)``, accurate at both ends of the range.
    """
    return _swing_angle(_parts(quat.normalize(q), _unit_vector(axis, "axis")))
