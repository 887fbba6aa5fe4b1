"""Unit-quaternion maths, vectorised over leading axes.

Convention: arrays of shape ``(..., 4)``, **scalar first** ``(w, x, y, z)``, float64, Hamilton product.
``q`` and ``-q`` are the same rotation; every distance here is antipodal-aware. Angles are radians;
the Euler conversions take ``degrees=True``, in scipy's argument order (``from_euler(seq, angles)``).

scipy's :class:`~scipy.spatial.transform.Rotation` is scalar last by default; the conversions in this
module pass ``scalar_first=True`` and are the only place that boundary is crossed. scipy is
imported by the functions that need it: :func:`as_euler` is numpy (it writes cleaned files), and
importing ``scipy.spatial`` costs a reader or a command that needs no other part of it ~0.4 s.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from scipy.spatial.transform import Rotation

__all__ = [
    "align_hemisphere",
    "angle",
    "as_euler",
    "as_quat",
    "as_rotation",
    "as_unit_rows",
    "check_seq",
    "chord",
    "conjugate",
    "dot",
    "euler_nearest",
    "exp_map",
    "from_euler",
    "from_rotation",
    "identity",
    "inverse",
    "log_map",
    "make_continuous",
    "mean",
    "multiply",
    "normalize",
    "random",
    "rotate",
    "slerp",
]

Array = NDArray[np.float64]

#: Norms below this are treated as zero by :func:`normalize`.
ZERO_NORM = 1e-12


def as_quat(q: ArrayLike, name: str = "q") -> Array:
    """Return ``q`` as a float64 array of shape ``(..., 4)`` or raise ``ValueError``.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Quaternions, scalar first.
    name : str
        Name used in the error message.
    """
    arr = np.asarray(q, dtype=np.float64)
    if arr.ndim == 0 or arr.shape[-1] != 4:
        raise ValueError(f"Expected `{name}` to have shape (..., 4), got {arr.shape}.")
    return arr


def _bad_rows_message(bad: NDArray[np.bool_], what: str, name: str) -> str:
    flat = np.flatnonzero(bad.reshape(-1))
    first = np.unravel_index(flat[0], bad.shape) if bad.ndim > 1 else (int(flat[0]),)
    first_txt = ", ".join(str(int(i)) for i in first)
    return (
        f"`{name}` has {flat.size} of {bad.size} quaternions with {what} "
        f"(first at index ({first_txt})); they cannot be normalised."
    )


def normalize(q: ArrayLike, name: str = "q") -> Array:
    """Scale quaternions to unit norm.

    Parameters
    ----------
    q : array_like, shape (..., 4)

    Returns
    -------
    ndarray, shape (..., 4)

    Raises
    ------
    ValueError
        If any quaternion is non-finite or has (near) zero norm; the message says how many and the
        index of the first.
    """
    arr = as_quat(q, name)
    finite = np.isfinite(arr).all(axis=-1)
    if not finite.all():
        raise ValueError(_bad_rows_message(~finite, "NaN or infinite components", name))
    norm = np.linalg.norm(arr, axis=-1)
    zero = norm < ZERO_NORM
    if zero.any():
        raise ValueError(_bad_rows_message(zero, "zero norm", name))
    return arr / norm[..., None]


def as_unit_rows(q: ArrayLike, name: str = "q") -> Array:
    """Validate a stack of quaternions, shape ``(n, 4)``, and return its rows normalised.

    Parameters
    ----------
    q : array_like, shape (n, 4)
        Quaternions, scalar first, any sign; ``n`` may be 0.
    name : str
        Name used in the error messages.

    Returns
    -------
    ndarray, shape (n, 4)
        Unit quaternions, float64 (a new array).

    Raises
    ------
    ValueError
        If ``q`` is not 2-D with 4 columns, or (from :func:`normalize`) has a non-finite or
        zero-norm row.
    """
    arr = np.asarray(q, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise ValueError(f"Expected `{name}` to have shape (n, 4), got {arr.shape}.")
    return normalize(arr, name)


def identity(shape: int | tuple[int, ...] = ()) -> Array:
    """Identity quaternions of the given leading shape."""
    shape = (shape,) if isinstance(shape, int) else tuple(shape)
    out = np.zeros((*shape, 4))
    out[..., 0] = 1.0
    return out


def random(n: int | tuple[int, ...], *, seed: int | np.random.Generator | None = 0) -> Array:
    """Uniformly distributed unit quaternions (normalised 4-D Gaussian samples), seeded."""
    rng = np.random.default_rng(seed)
    shape = (n,) if isinstance(n, int) else tuple(n)
    g = rng.standard_normal((*shape, 4))
    return g / np.linalg.norm(g, axis=-1, keepdims=True)


def multiply(p: ArrayLike, q: ArrayLike) -> Array:
    """Hamilton product ``p * q`` with broadcasting; ``(p*q)`` applies ``q`` first, then ``p``."""
    p = as_quat(p, "p")
    q = as_quat(q, "q")
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def conjugate(q: ArrayLike) -> Array:
    """Conjugate ``(w, -x, -y, -z)``; the inverse of a unit quaternion."""
    out = np.array(as_quat(q), dtype=np.float64, copy=True)
    out[..., 1:] *= -1.0
    return out


def inverse(q: ArrayLike) -> Array:
    """Multiplicative inverse ``conj(q) / |q|²`` (for any non-zero quaternion)."""
    arr = as_quat(q)
    n2 = np.sum(arr * arr, axis=-1, keepdims=True)
    if np.any(n2 < ZERO_NORM**2):
        raise ValueError(_bad_rows_message(n2[..., 0] < ZERO_NORM**2, "zero norm", "q"))
    return conjugate(arr) / n2


def rotate(q: ArrayLike, v: ArrayLike) -> Array:
    """Rotate 3-vectors ``v`` (shape ``(..., 3)``) by unit quaternions ``q``, broadcasting."""
    q = as_quat(q)
    v = np.asarray(v, dtype=np.float64)
    if v.shape[-1] != 3:
        raise ValueError(f"Expected `v` to have shape (..., 3), got {v.shape}.")
    w = q[..., :1]
    u = q[..., 1:]
    # v' = v + 2w (u × v) + 2 u × (u × v)
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def dot(p: ArrayLike, q: ArrayLike) -> Array:
    """4-D dot product, broadcasting over leading axes."""
    return np.sum(as_quat(p, "p") * as_quat(q, "q"), axis=-1)


def _aligned_difference(p: Array, q: Array) -> tuple[Array, Array]:
    s = np.where(np.sum(p * q, axis=-1, keepdims=True) < 0.0, -1.0, 1.0)
    qs = q * s
    return np.linalg.norm(p - qs, axis=-1), np.linalg.norm(p + qs, axis=-1)


def angle(p: ArrayLike, q: ArrayLike) -> Array:
    """Rotation angle between unit quaternions, ``2·acos|p·q|``, in radians, in ``[0, π]``.

    Computed as ``4·atan2(|p − q|, |p + q|)`` (with ``q`` sign-aligned to ``p``), which stays accurate
    for tiny angles where ``acos`` loses half its digits.
    """
    diff, summ = _aligned_difference(as_quat(p, "p"), as_quat(q, "q"))
    return 4.0 * np.arctan2(diff, summ)


def chord(p: ArrayLike, q: ArrayLike) -> Array:
    """Antipodal-aware 4-D chord distance ``min(|p − q|, |p + q|)``, in ``[0, √2]``."""
    diff, _ = _aligned_difference(as_quat(p, "p"), as_quat(q, "q"))
    return diff


def slerp(p: ArrayLike, q: ArrayLike, t: ArrayLike) -> Array:
    """Spherical linear interpolation from ``p`` (t=0) to ``q`` (t=1) along the shortest arc.

    Parameters
    ----------
    p, q : array_like, shape (..., 4)
        Unit quaternions; broadcast against each other.
    t : array_like, shape (...)
        Interpolation parameter, broadcast against the leading shape of ``p`` and ``q``. Values outside
        ``[0, 1]`` extrapolate along the same great circle.

    Returns
    -------
    ndarray, shape (..., 4)
        Unit quaternions; the result at ``t=1`` is ``q`` or ``-q``, whichever is nearer ``p``.
    """
    p = as_quat(p, "p")
    q = as_quat(q, "q")
    t = np.asarray(t, dtype=np.float64)[..., None]
    d = np.sum(p * q, axis=-1, keepdims=True)
    q = np.where(d < 0.0, -q, q)
    d = np.abs(d)
    # Angle between the 4-vectors, accurate at both ends.
    theta = 2.0 * np.arctan2(
        np.linalg.norm(p - q, axis=-1, keepdims=True), np.linalg.norm(p + q, axis=-1, keepdims=True)
    )
    sin_theta = np.sin(theta)
    small = sin_theta < 1e-9
    safe = np.where(small, 1.0, sin_theta)
    a = np.where(small, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    b = np.where(small, t, np.sin(t * theta) / safe)
    out = a * p + b * q
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def align_hemisphere(q: ArrayLike, reference: ArrayLike) -> Array:
    """Flip each quaternion into the hemisphere of ``reference`` (``q·ref ≥ 0``)."""
    q = as_quat(q)
    ref = as_quat(reference, "reference")
    return np.where(np.sum(q * ref, axis=-1, keepdims=True) < 0.0, -q, q)


def make_continuous(q: ArrayLike, axis: int = 0) -> Array:
    """Choose signs so that consecutive quaternions along ``axis`` lie in the same hemisphere.

    Rows containing NaN (gaps) are left as they are and skipped: the sign after a gap is chosen
    against the last finite quaternion before it. The first finite quaternion keeps its sign.
    """
    q = np.moveaxis(as_quat(q), axis, 0)
    n = q.shape[0]
    if n < 2:
        return np.moveaxis(q.copy(), 0, axis)
    finite = np.isfinite(q).all(axis=-1)
    idx = np.arange(n).reshape((n,) + (1,) * (q.ndim - 2))
    idx = np.broadcast_to(idx, finite.shape)
    # Index of the last finite row strictly before each row (−1 when none).
    last = np.maximum.accumulate(np.where(finite, idx, -1), axis=0)
    prev = np.concatenate([np.full((1, *finite.shape[1:]), -1), last[:-1]], axis=0)
    prev_q = np.take_along_axis(q, np.maximum(prev, 0)[..., None], axis=0)
    d = np.sum(q * prev_q, axis=-1)
    flip = finite & (prev >= 0) & (d < 0.0)
    sign = np.cumprod(np.where(flip, -1.0, 1.0), axis=0)
    return np.moveaxis(q * sign[..., None], 0, axis)


def mean(q: ArrayLike, weights: ArrayLike | None = None) -> Array:
    """Sign-robust mean of unit quaternions ``(n, 4)``: the principal eigenvector of ``Σ w qqᵀ``.

    The result does not depend on the signs of the inputs; it is returned with ``w ≥ 0``.
    """
    q = as_quat(q)
    if q.ndim != 2 or q.shape[0] == 0:
        raise ValueError(f"Expected `q` to have shape (n, 4) with n ≥ 1, got {q.shape}.")
    w = np.ones(q.shape[0]) if weights is None else np.asarray(weights, dtype=np.float64)
    m = (q * w[:, None]).T @ q
    _, vecs = np.linalg.eigh(m)
    out = vecs[:, -1]
    return out if out[0] >= 0.0 else -out


def log_map(q: ArrayLike, base: ArrayLike | None = None) -> Array:
    """Logarithm of unit quaternions as rotation vectors ``angle · axis`` (radians), shape (..., 3).

    With ``base``, the tangent vector at ``base``: ``log(base⁻¹ · q)``. The shorter rotation is taken
    (``q`` and ``-q`` give the same vector), so the norm is the rotation angle in ``[0, π]``.
    """
    q = as_quat(q)
    if base is not None:
        q = multiply(conjugate(base), q)
    q = np.where(q[..., :1] < 0.0, -q, q)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    half = np.arctan2(s, q[..., :1])
    # angle/ sin(angle/2) → 2 as s → 0
    scale = np.where(s > 1e-12, 2.0 * half / np.where(s > 1e-12, s, 1.0), 2.0)
    return v * scale


def exp_map(v: ArrayLike, base: ArrayLike | None = None) -> Array:
    """Inverse of :func:`log_map`: rotation vectors ``(..., 3)`` to unit quaternions (``base · exp(v)``)."""
    v = np.asarray(v, dtype=np.float64)
    if v.shape[-1] != 3:
        raise ValueError(f"Expected `v` to have shape (..., 3), got {v.shape}.")
    a = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * a
    # sin(a/2)/a → 1/2 as a → 0
    k = np.where(a > 1e-12, np.sin(half) / np.where(a > 1e-12, a, 1.0), 0.5)
    out = np.concatenate([np.cos(half), v * k], axis=-1)
    if base is not None:
        out = multiply(base, out)
    return out


def from_rotation(rotation: Rotation) -> Array:
    """scipy ``Rotation`` → quaternions ``(..., 4)`` scalar first."""
    return np.asarray(rotation.as_quat(scalar_first=True), dtype=np.float64)


def as_rotation(q: ArrayLike) -> Rotation:
    """Quaternions ``(..., 4)`` scalar first → scipy ``Rotation`` (normalised)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat(normalize(q), scalar_first=True)


def check_seq(seq: str) -> str:
    """Return ``seq`` if it is an intrinsic Euler axis sequence, else raise ``ValueError``.

    A sequence is three upper-case axes from ``"XYZ"`` with no axis twice in a row: the six
    Tait–Bryan orders (``"ZXY"``) and the six proper Euler orders (``"ZXZ"``).
    """
    if (
        len(seq) != 3
        or not seq.isupper()
        or set(seq) - set("XYZ")
        or seq[0] == seq[1]
        or seq[1] == seq[2]
    ):
        raise ValueError(
            f"Expected an intrinsic Euler order of three upper-case axes from 'XYZ' with no axis "
            f"repeated twice in a row (e.g. 'ZXY'), got {seq!r}."
        )
    return seq


def from_euler(seq: str, angles: ArrayLike, *, degrees: bool = False) -> Array:
    """Intrinsic Euler angles → quaternions, as ``Rotation.from_euler(seq, angles)``.

    Parameters
    ----------
    seq : str
        Intrinsic axis sequence, three upper-case letters from ``"XYZ"`` (Tait–Bryan ``"ZXY"`` or
        proper Euler ``"ZXZ"``); angle ``i`` is about axis ``seq[i]``. A BVH channel list
        ``Zrotation Xrotation Yrotation`` is ``"ZXY"``.
    angles : array_like, shape (..., 3)
        Angles, radians (degrees with ``degrees=True``).
    degrees : bool
        Whether ``angles`` are in degrees.

    Returns
    -------
    ndarray, shape (..., 4)
        Unit quaternions, scalar first.
    """
    angles = np.asarray(angles, dtype=np.float64)
    if angles.shape[-1] != 3:
        raise ValueError(f"Expected `angles` to have shape (..., 3), got {angles.shape}.")
    from scipy.spatial.transform import Rotation

    rot = Rotation.from_euler(check_seq(seq), angles.reshape(-1, 3), degrees=degrees)
    return from_rotation(rot).reshape(*angles.shape[:-1], 4)


def as_euler(q: ArrayLike, seq: str, *, degrees: bool = False) -> Array:
    """Quaternions → intrinsic Euler angles in scipy's principal range, as ``Rotation.as_euler``.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Quaternions, scalar first (normalised here).
    seq : str
        Intrinsic axis sequence (see :func:`from_euler`).
    degrees : bool
        Whether to return degrees.

    Returns
    -------
    ndarray, shape (..., 3)
        Angles, radians (degrees with ``degrees=True``), in ``[-π, π]``; the second in
        ``[-π/2, π/2]`` for Tait–Bryan orders and ``[0, π]`` for proper Euler orders. At gimbal
        lock the third angle is 0 (silently; the rotation is still exact).

    Notes
    -----
    The direct quaternion method of Bernardes & Viollet (PLoS ONE 17(11), 2022), which scipy's
    ``Rotation.as_euler`` uses, with scipy's arithmetic step by step (its normalisation, its
    singularity threshold, its wrap into ``[-π, π]``), so that the angles are the same floats
    (tested bitwise on every order), in numpy without importing scipy.
    """
    seq = check_seq(seq)
    q = as_quat(q)
    shape = q.shape[:-1]
    q = normalize(q.reshape(-1, 4))
    # scipy normalises again, summing the squares in its own (x, y, z, w) order
    w, v = q[:, 0], (q[:, 1], q[:, 2], q[:, 3])
    norm = np.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + w * w)
    w = w / norm
    v = tuple(c / norm for c in v)
    # the paper's algorithm is extrinsic: an intrinsic sequence is the reversed extrinsic one
    i, j, k = ("XYZ".index(a) for a in seq[::-1])
    proper = i == k
    if proper:
        k = 3 - i - j
    sign = (i - j) * (j - k) * (k - i) // 2  # +1 for an even permutation (i, j, k), -1 odd
    if proper:
        a, b, c, d = w, v[i], v[j], v[k] * sign
    else:
        a, b, c, d = w - v[j], v[i] + v[k] * sign, v[j] + w, v[k] * sign - v[i]
    angles = np.zeros((len(q), 3))
    with np.errstate(invalid="ignore"):
        middle = 2.0 * np.arctan2(np.hypot(c, d), np.hypot(a, b))
        half_sum = np.arctan2(b, a)
        half_diff = np.arctan2(d, c)
    at_zero = np.abs(middle) <= 1e-7
    at_pi = np.abs(middle - np.pi) <= 1e-7
    regular = ~(at_zero | at_pi)
    # intrinsic: the first and third angles swap places
    angles[:, 2] = np.where(regular, half_sum - half_diff, 0.0)
    third = np.where(
        regular, half_sum + half_diff, np.where(at_zero, 2.0 * half_sum, 2.0 * half_diff)
    )
    if proper:
        angles[:, 1] = middle
        angles[:, 0] = third
    else:
        angles[:, 1] = middle - np.pi / 2
        angles[:, 0] = third * sign
    angles = np.where(
        angles < -np.pi, angles + 2 * np.pi, np.where(angles > np.pi, angles - 2 * np.pi, angles)
    )
    if degrees:
        angles = np.rad2deg(angles)
    return angles.reshape(*shape, 3)


def euler_nearest(q: ArrayLike, seq: str, reference: ArrayLike, *, degrees: bool = False) -> Array:
    """Euler angles of ``q`` in ``seq``, chosen among all equivalent triples nearest ``reference``.

    Each rotation has two Euler triples in the principal range (for Tait–Bryan orders
    ``(a, b, c)`` and ``(a + π, π − b, c + π)``; for proper Euler orders ``(a + π, −b, c + π)``),
    and each angle may be shifted by whole turns. This picks, per row, the triple with the smallest
    sum of squared differences to ``reference`` — so a corrected frame written back to a file with
    unwrapped angles (beyond ±180°) does not introduce a 360° jump.

    Parameters
    ----------
    q : array_like, shape (..., 4)
        Quaternions, scalar first.
    seq : str
        Intrinsic axis sequence, e.g. ``"ZXY"`` (see :func:`from_euler`).
    reference : array_like, shape (..., 3)
        Angles to stay near, same units as the output.
    degrees : bool
        Whether ``reference`` and the result are in degrees.

    Returns
    -------
    ndarray, shape (..., 3)
        Angles, radians (degrees with ``degrees=True``).
    """
    full = 360.0 if degrees else 2.0 * np.pi
    half = full / 2.0
    ref = np.asarray(reference, dtype=np.float64)
    e1 = as_euler(q, seq, degrees=degrees)
    e2 = e1.copy()
    if seq[0] == seq[2]:
        e2[..., 0] += half
        e2[..., 1] = -e2[..., 1]
        e2[..., 2] += half
    else:
        e2[..., 0] += half
        e2[..., 1] = half - e2[..., 1]
        e2[..., 2] += half

    def unwrap(e: Array) -> Array:
        return e + full * np.round((ref - e) / full)

    e1 = unwrap(e1)
    e2 = unwrap(e2)
    d1 = np.sum((e1 - ref) ** 2, axis=-1, keepdims=True)
    d2 = np.sum((e2 - ref) ** 2, axis=-1, keepdims=True)
    return np.where(d2 < d1, e2, e1)
