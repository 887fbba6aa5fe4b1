"""Reference joint limits with exact answers: swing–twist cones, elliptical cones, unions, a sampler.

These limits are the ground truth of every experiment: a rotation is valid or not by a formula, and
the ideal correction (:meth:`Limit.project`) is known in closed form, so a learned map can be scored
against it.

Conventions
-----------
Quaternions are ``(..., 4)``, scalar first, float64 (see :mod:`rigidmap.quaternion`). ``q`` rotates
the joint's local (child) frame into its parent frame, so the bone, along the unit vector ``axis`` in
the local frame, points along ``rotate(q, axis)`` in the parent frame.

**Swing–twist** (Lee's decomposition): ``q = swing · twist``, where ``twist`` is a rotation about
``axis`` (applied first, in the local frame) and ``swing`` a rotation about an axis perpendicular to
``axis``. The swing is the smallest rotation taking ``axis`` to the bone direction ``rotate(q, axis)``,
so the **swing angle** is the angle between ``axis`` and the bone direction, in ``[0, π]``; the twist
is what is left. Both angles are independent of the sign of ``q``.

**Centre**: every limit may be centred on a rotation ``centre`` (default identity): ``q`` is valid
when ``centre⁻¹ · q`` is valid for the limit at the identity. The bone then points, at the cone's
centre, along ``rotate(centre, axis)``. Distances are left-invariant, so "nearest" is unchanged.

Inputs of either sign are accepted everywhere. Angles are radians internally; constructor ranges are
in degrees (``*_deg``) because a person writes them.

Modules: :mod:`~rigidmap.limits.decomposition` (swing–twist), :mod:`~rigidmap.limits.regions`
(the limits), :mod:`~rigidmap.limits.fitting` (the cone fit) and :mod:`~rigidmap.limits.sampling`
(the virtual-limb sampler); every public name is importable from here.
"""

from __future__ import annotations

from rigidmap.limits.decomposition import swing_angle, swing_twist, twist_angle
from rigidmap.limits.fitting import fit_swing_cone

# Public but, as before the split, not in __all__: the tolerance the validity tests document.
from rigidmap.limits.regions import VALID_TOL as VALID_TOL
from rigidmap.limits.regions import (
    EllipticalCone,
    Limit,
    SwingCone,
    UnionLimit,
    nearest_on_ellipse,
)
from rigidmap.limits.sampling import Sample, sample_virtual_limb

__all__ = [
    "EllipticalCone",
    "Limit",
    "Sample",
    "SwingCone",
    "UnionLimit",
    "fit_swing_cone",
    "nearest_on_ellipse",
    "sample_virtual_limb",
    "swing_angle",
    "swing_twist",
    "twist_angle",
]
