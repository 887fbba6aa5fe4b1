"""Fitting a swing–twist cone to training rotations (:func:`fit_swing_cone`), as animation tools do."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from rigidmap import quaternion as quat
from rigidmap.limits.decomposition import _parts, _swing_angle, _twist_angle, _unit_vector
from rigidmap.limits.regions import SwingCone

Array = NDArray[np.float64]


def _minimal_rotation(u: Array, v: Array) -> Array:
    """Smallest rotation taking unit vector ``u`` to unit vector ``v`` (shape (4,))."""
    c = float(u @ v)
    cr = np.cross(u, v)
    if c < -1.0 + 1e-12:
        # Antiparallel: 180° about any axis ⟂ u; pick the one nearest a coordinate axis, deterministically.
        helper = np.eye(3)[int(np.argmin(np.abs(u)))]
        perp = np.cross(u, helper)
        return np.concatenate([[0.0], perp / np.linalg.norm(perp)])
    q = np.concatenate([[1.0 + c], cr])
    return q / np.linalg.norm(q)


def fit_swing_cone(
    patterns: ArrayLike,
    axis: ArrayLike | None = None,
    *,
    bone_axis: ArrayLike = (0.0, 0.0, 1.0),
    bound_twist: bool = True,
) -> SwingCone:
    """Fit a swing–twist cone to training rotations, the way animation tools set joint limits.

    Parameters
    ----------
    patterns : array_like, shape (n, 4)
        Training rotations (any sign), n ≥ 1.
    axis : array_like, shape (3,), optional
        The cone's central bone direction in the parent frame. None: the **mean bone direction**,
        the normalised mean of ``rotate(q, bone_axis)`` over the patterns.
    bone_axis : array_like, shape (3,)
        The bone (twist) axis in the joint's local frame. Default ``(0, 0, 1)``.
    bound_twist : bool
        True: twist bounds = observed min/max twist; False: twist free.

    Returns
    -------
    SwingCone
        ``axis = bone_axis``, ``centre`` = the smallest rotation taking ``bone_axis`` to the cone
        direction, ``range_deg`` = the largest observed swing angle of ``centre⁻¹·q``, and twist
        bounds = the observed min/max of its twist angle. Twist angles are circular: when the
        observed twists straddle ±180° (the largest gap between them does not contain ±180°), the
        centre is turned about the bone by the middle of the covering arc so the bounds do not wrap.
        Every pattern is valid for the returned cone.

    Raises
    ------
    ValueError
        Empty or malformed patterns, or bone directions that cancel out (no mean direction).
    """
    q = quat.as_quat(patterns, "patterns")
    if q.ndim != 2 or q.shape[0] == 0:
        raise ValueError(f"Expected `patterns` to have shape (n, 4) with n ≥ 1, got {q.shape}.")
    q = quat.normalize(q, "patterns")
    b = _unit_vector(bone_axis, "bone_axis")
    if axis is None:
        m = quat.rotate(q, b).mean(axis=0)
        if np.linalg.norm(m) < 1e-9:
            raise ValueError(
                "The bone directions of `patterns` cancel out (mean ≈ 0); pass `axis` explicitly."
            )
        direction = m / np.linalg.norm(m)
    else:
        direction = _unit_vector(axis, "axis")
    centre = _minimal_rotation(b, direction)

    parts = _parts(quat.multiply(quat.conjugate(centre), q), b)
    swing = _swing_angle(parts)
    range_deg = float(np.clip(np.degrees(swing.max()), 1e-9, 180.0))
    twist_deg: tuple[float, float] | None = None
    if bound_twist:
        tw = np.sort(_twist_angle(parts))
        gaps = np.diff(np.concatenate([tw, [tw[0] + 2.0 * np.pi]]))
        k = int(np.argmax(gaps))
        if k != tw.size - 1:
            # The largest gap is inside (−π, π): the observed arc wraps through ±π. Re-centre.
            start, width = tw[k + 1], 2.0 * np.pi - gaps[k]
            mid = start + 0.5 * width
            centre = quat.multiply(centre, np.concatenate([[np.cos(mid / 2)], np.sin(mid / 2) * b]))
            lo, hi = -0.5 * width, 0.5 * width
        else:
            lo, hi = tw[0], tw[-1]
        twist_deg = (
            float(np.clip(np.degrees(lo), -180.0, 180.0)),
            float(np.clip(np.degrees(hi), -180.0, 180.0)),
        )
    return SwingCone(b, range_deg, twist_deg, centre=centre)
