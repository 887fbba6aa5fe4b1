"""BVH rotation channels to quaternions: intrinsic Euler angles in degrees, in closed form, made
sign-continuous in time.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray


def _euler_into(out: NDArray[np.float64], angles: NDArray[np.float64], order: str) -> None:
    """Intrinsic Euler angles ``(..., 3)`` in degrees → quaternions written into ``out`` ``(..., 4)``.

    The product of the three axis rotations ``q = e_i(a0) · e_j(a1) · e_k(a2)`` for
    ``order = "ijk"``, scalar first — the rotation ``Rotation.from_euler(order, angles,
    degrees=True)`` gives (tested to 1e-12), written out in closed form: scipy's ``from_euler``
    took ~3 s for the 3 million rotations of a 100,000-frame file, most of the time of a read.
    """
    h = angles * (np.pi / 360.0)
    c = np.cos(h)
    s = np.sin(h, out=h)
    i, j, k = ("XYZ".index(a) for a in order)
    c0, c1, cc = c[..., 0], c[..., 1], c[..., 2]
    s0, s1, sc = s[..., 0], s[..., 1], s[..., 2]
    # p = e_i(a0) · e_j(a1), i ≠ j: w = c0·c1, vector s0·c1 on i, c0·s1 on j, ±s0·s1 on the third
    # axis (+ when i → j is cyclic: XY, YZ, ZX).
    p: list[Any] = [c0 * c1, None, None, None]
    p[1 + i] = s0 * c1
    p[1 + j] = c0 * s1
    third = 1 + 3 - i - j
    p[third] = s0 * s1
    if (j - i) % 3 != 1:
        np.negative(p[third], out=p[third])
    # q = p · e_k(a2), with k1, k2 the axes after k (cyclically):
    # w = pw·cc − pk·sc, qk = pw·sc + pk·cc, qk1 = pk1·cc + pk2·sc, qk2 = pk2·cc − pk1·sc.
    pk, pk1, pk2 = p[1 + k], p[1 + (k + 1) % 3], p[1 + (k + 2) % 3]
    np.multiply(p[0], cc, out=out[..., 0])
    out[..., 0] -= pk * sc
    np.multiply(p[0], sc, out=out[..., 1 + k])
    out[..., 1 + k] += pk * cc
    np.multiply(pk1, cc, out=out[..., 1 + (k + 1) % 3])
    out[..., 1 + (k + 1) % 3] += pk2 * sc
    np.multiply(pk2, cc, out=out[..., 1 + (k + 2) % 3])
    out[..., 1 + (k + 2) % 3] -= pk1 * sc


def _euler_quaternions(angles: NDArray[np.float64], order: str) -> NDArray[np.float64]:
    """Intrinsic Euler angles ``(..., 3)`` in degrees → new quaternion array ``(..., 4)``."""
    angles = np.asarray(angles, dtype=np.float64)
    out = np.empty((*angles.shape[:-1], 4), dtype=np.float64)
    _euler_into(out, angles, order)
    return out


def _quaternions(
    values: NDArray[np.float64], rot_cols: NDArray[np.int64], orders: list[str | None]
) -> NDArray[np.float64]:
    """Per-joint intrinsic Euler (degrees) → quaternions ``(F, J, 4)``, sign-continuous in time.

    Worked in blocks of frames (one vectorised call per block and Euler order) so temporary
    arrays stay small. Continuity is what :func:`rigidmap.quaternion.make_continuous` does for
    finite data (a BVH has no gaps), done in place per block, carrying the sign across blocks:
    that function's general gap handling costs ~0.5 s on a 100,000-frame file. Joints without
    rotation channels get the identity.
    """
    f, nj = values.shape[0], len(orders)
    q = np.empty((f, nj, 4), dtype=np.float64)
    none = [j for j, o in enumerate(orders) if o is None]
    q[:, none] = (1.0, 0.0, 0.0, 0.0)
    groups = [
        (order, [j for j, o in enumerate(orders) if o == order])
        for order in sorted({o for o in orders if o is not None})
    ]
    step = max(1, (1 << 15) // max(nj, 1))
    for a in range(0, f, step):
        b = min(f, a + step)
        for order, js in groups:
            if len(js) == nj:
                _euler_into(q[a:b], values[a:b][:, rot_cols], order)
            else:
                q[a:b, js] = _euler_quaternions(values[a:b][:, rot_cols[js]], order)
        # blk[0] is the last frame of the previous block, already final; flip the rest to match.
        blk = q[max(a - 1, 0) : b]
        neg = np.einsum("fjk,fjk->fj", blk[1:], blk[:-1]) < 0.0
        if neg.any():
            sign = np.where(neg, -1.0, 1.0)
            np.cumprod(sign, axis=0, out=sign)
            blk[1:] *= sign[..., None]
    return q
