"""OpenSim gait-model joints: the coordinate table :data:`MOT_JOINTS` and the body-fixed axis chain
between coordinates and quaternions, both ways."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from rigidmap import quaternion as Q

from ...errors import ConfigError

_X = (1.0, 0.0, 0.0)
_Y = (0.0, 1.0, 0.0)
_Z = (0.0, 0.0, 1.0)
_NX = (-1.0, 0.0, 0.0)
_NY = (0.0, -1.0, 0.0)

#: OpenSim coordinates → joints: ``(joint, parent, ((coordinate, axis), ...))``; axes in the
#: parent frame, applied as a body-fixed sequence. See the package docstring for the sources.
MOT_JOINTS: tuple[
    tuple[str, str | None, tuple[tuple[str, tuple[float, float, float]], ...]], ...
] = (
    ("pelvis", None, (("pelvis_tilt", _Z), ("pelvis_list", _X), ("pelvis_rotation", _Y))),
    ("hip_r", "pelvis", (("hip_flexion_r", _Z), ("hip_adduction_r", _X), ("hip_rotation_r", _Y))),
    ("knee_r", "hip_r", (("knee_angle_r", _Z),)),
    ("ankle_r", "knee_r", (("ankle_angle_r", (-0.10501355, -0.17402245, 0.97912632)),)),
    ("subtalar_r", "ankle_r", (("subtalar_angle_r", (0.78717961, 0.60474746, -0.12094949)),)),
    ("mtp_r", "subtalar_r", (("mtp_angle_r", (-0.5809544, 0.0, 0.81393611)),)),
    ("hip_l", "pelvis", (("hip_flexion_l", _Z), ("hip_adduction_l", _NX), ("hip_rotation_l", _NY))),
    ("knee_l", "hip_l", (("knee_angle_l", _Z),)),
    ("ankle_l", "knee_l", (("ankle_angle_l", (0.10501355, 0.17402245, 0.97912632)),)),
    ("subtalar_l", "ankle_l", (("subtalar_angle_l", (-0.78717961, -0.60474746, -0.12094949)),)),
    ("mtp_l", "subtalar_l", (("mtp_angle_l", (0.5809544, 0.0, 0.81393611)),)),
    (
        "lumbar",
        "pelvis",
        (("lumbar_extension", _Z), ("lumbar_bending", _X), ("lumbar_rotation", _Y)),
    ),
    ("shoulder_r", "lumbar", (("arm_flex_r", _Z), ("arm_add_r", _X), ("arm_rot_r", _Y))),
    ("shoulder_l", "lumbar", (("arm_flex_l", _Z), ("arm_add_l", _NX), ("arm_rot_l", _NY))),
)


def _axes_order(
    axes: NDArray[np.float64], joint: str, path: Path
) -> tuple[str | None, NDArray[np.float64]]:
    """``(order, signs)`` for three signed unit axes; ``(None, [])`` for one axis."""
    if axes.shape[0] == 1:
        return None, np.ones(0)
    if axes.shape[0] == 3:
        k = np.argmax(np.abs(axes), axis=1)
        unit = np.isclose(np.abs(axes[np.arange(3), k]), 1.0, atol=1e-9)
        if unit.all() and len(set(k.tolist())) == 3:
            return "".join("XYZ"[i] for i in k), np.sign(axes[np.arange(3), k])
    raise ConfigError(
        f"joint {joint!r}: only one coordinate (any axis) or three about distinct ±X/±Y/±Z "
        f"axes are supported, got {axes.shape[0]} axes",
        file=path,
    )


def _chain(axes: NDArray[np.float64], angles_deg: NDArray[np.float64]) -> NDArray[np.float64]:
    """Body-fixed product ``exp(a1·θ1)·exp(a2·θ2)·...``: axes ``(k, 3)``, angles ``(F, k)``."""
    half = np.deg2rad(angles_deg) / 2.0
    q = Q.identity(angles_deg.shape[0])
    for i in range(axes.shape[0]):
        qi = np.concatenate(
            [np.cos(half[:, i : i + 1]), np.sin(half[:, i : i + 1]) * axes[i]], axis=1
        )
        q = Q.multiply(q, qi)
    return q


def _coordinates_of(
    q: NDArray[np.float64],
    axes: NDArray[np.float64],
    ref_deg: NDArray[np.float64],
    joint: str,
    path: Path,
) -> NDArray[np.float64]:
    """Coordinates (degrees) of rotations ``q (n, 4)`` for a joint, nearest ``ref_deg (n, k)``."""
    order, signs = _axes_order(axes, joint, path)
    ref = np.where(np.isfinite(ref_deg), ref_deg, 0.0)
    if order is None:
        # Twist about the axis: the nearest rotation about it (maximises |<q, twist>|).
        theta = np.rad2deg(2.0 * np.arctan2(q[:, 1:] @ axes[0], q[:, 0]))[:, None]
        return theta + 360.0 * np.round((ref - theta) / 360.0)
    return Q.euler_nearest(q, order, ref * signs, degrees=True) * signs
