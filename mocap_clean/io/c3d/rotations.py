"""ROTATION group → Motion: segment poses to joint rotations over a segment tree, and the raw
global segment orientations.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from rigidmap import quaternion as Q

from ...errors import ConfigError, MocapError, MocapWarning, ParseError
from ...motion import Motion
from ..trees import load_tree, theia_tree
from .source import _labels, _param, _rate

#: Largest |RᵀR − I| element of a stored pose that is still a rotation. C3D stores float32 (≈1e-7)
#: and exporters compose poses in float32; a flipped or shifted word gives errors of order 1.
POSE_TOLERANCE = 1e-2

_BAD_POSES = ("error", "gap")


def _pose_status(
    poses: NDArray[np.float64], residuals: NDArray[np.float64] | None = None
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """(..., 3, 4) stored poses (rotation block and translation) → (valid, damaged), both (...).

    A gap is a pose holding NaN or one whose residual word is negative (how Theia3D and
    Visual3D mark a frame they could not solve); every other pose must hold a rotation matrix
    (orthonormal within :data:`POSE_TOLERANCE`, determinant > 0) and no Inf, else it is damaged.
    """
    gap = np.isnan(poses).any(axis=(-2, -1))
    if residuals is not None:
        gap |= residuals < 0
    finite = np.isfinite(poses).all(axis=(-2, -1))
    m = np.where(finite[..., None, None], poses[..., :3], 0.0)
    with np.errstate(over="ignore", invalid="ignore"):
        err = np.abs(np.swapaxes(m, -1, -2) @ m - np.eye(3)).max(axis=(-2, -1))
        rotation = finite & (err <= POSE_TOLERANCE) & (np.linalg.det(m) > 0)
    return ~gap & rotation, ~gap & ~rotation


def _pose_problem(pose: NDArray[np.float64]) -> str:
    """What is wrong with one damaged (3, 4) pose, in a few words."""
    if not np.isfinite(pose).all():
        return "it holds Inf"
    mat = pose[:, :3]
    with np.errstate(over="ignore", invalid="ignore"):
        det = float(np.linalg.det(mat))
        err = float(np.abs(mat.T @ mat - np.eye(3)).max())
    if not det > 0:
        return f"determinant {det:.3g}"
    return f"not orthonormal, |RᵀR − I| up to {err:.3g}"


def _repeated_record(
    p: Path, mats: NDArray[np.float64], residuals: NDArray[np.float64] | None, labels: list[str]
) -> None:
    """Refuse a pose record that repeats the one before it, byte for byte, once.

    A repeated line of the data section shifts every later pose onto the next segment; each is
    still a rotation, so only the repetition shows it. A segment that always equals the one
    before it (an alias, a placeholder) is the exporter's, not damage.
    """
    n_seg, n_frames = mats.shape[:2]
    if n_seg < 2 or n_frames == 0:
        return
    rec = np.swapaxes(mats, 0, 1).reshape(n_frames * n_seg, 16)  # file order
    if residuals is not None:
        rec = np.concatenate((rec, residuals.reshape(-1, 1)), axis=1)
    same = np.zeros(rec.shape[0], dtype=bool)
    same[1:] = (rec[1:] == rec[:-1]).all(axis=1)  # NaN (gaps) never compare equal
    comparable = np.zeros(rec.shape[0], dtype=bool)
    comparable[1:] = ~np.isnan(rec[1:]).any(axis=1) & ~np.isnan(rec[:-1]).any(axis=1)
    same = same.reshape(n_frames, n_seg)
    comparable = comparable.reshape(n_frames, n_seg)
    alias = (same | ~comparable).all(axis=0)
    bad = same & ~alias[None, :]
    if bad.any():
        f, s = (int(i) for i in np.argwhere(bad)[0])
        before = labels[s - 1] if s else labels[-1]
        raise ParseError(
            f"segment {labels[s]!r}: the pose record repeats the one before it ({before!r}) byte "
            "for byte, a repeated line of the ROTATION data that puts every later pose on the "
            "wrong segment",
            file=p,
            frame=f,
        )


def _matrices_to_quaternions(
    mats: NDArray[np.float64], valid: NDArray[np.bool_] | None = None
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """(..., 3, 3) rotation matrices → (..., 4) quaternions scalar first, NaN where not ``valid``.

    ``valid`` defaults to the rotations :func:`_pose_status` finds valid (no residuals).
    """
    shape = mats.shape[:-2]
    ok = (_pose_status(mats)[0] if valid is None else valid).reshape(-1)
    flat = mats.reshape(-1, 3, 3)
    q = np.full((flat.shape[0], 4), np.nan)
    if ok.any():
        q[ok] = Q.from_rotation(Rotation.from_matrix(flat[ok]))
    return q.reshape(*shape, 4), ok.reshape(shape)


def _damaged_poses(
    p: Path,
    mats: NDArray[np.float64],
    damaged: NDArray[np.bool_],
    labels: list[str],
    bad_poses: str,
) -> None:
    """Refuse damaged poses (``bad_poses="error"``) or warn that they are read as gaps."""
    n_bad = int(damaged.sum())
    if not n_bad:
        return
    f = int(np.flatnonzero(damaged.any(axis=0))[0])
    s = int(np.flatnonzero(damaged[:, f])[0])
    what = (
        f"segment {labels[s]!r}: the pose is not a rotation matrix ({_pose_problem(mats[s, f])}); "
        f"{n_bad} of {damaged.size} poses are damaged"
    )
    if bad_poses == "error":
        raise ParseError(f"{what}; bad_poses='gap' reads them as gaps", file=p, frame=f)
    warnings.warn(MocapWarning(f"{what}, read as gaps", file=p, frame=f), stacklevel=4)


def _unit_or_nan(q: NDArray[np.float64], valid: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Normalise the valid quaternions; NaN elsewhere."""
    out = np.full(q.shape, np.nan)
    out[valid] = Q.normalize(q[valid])
    return out


def _read_rotations(
    p: Path,
    c: Any,
    info: dict[str, Any],
    sha: str,
    tree: Any,
    residuals: NDArray[np.float64] | None,
    bad_poses: str = "error",
) -> Motion:
    if bad_poses not in _BAD_POSES:
        raise ConfigError(
            f"unknown bad_poses {bad_poses!r}; expected one of {', '.join(_BAD_POSES)}", file=p
        )
    rot = np.asarray(c["data"]["rotations"], dtype=np.float64)  # (4, 4, S, F)
    n_seg = rot.shape[2]
    labels = _labels(c, "ROTATION")
    if len(labels) != n_seg:
        labels = (labels + [f"segment_{i}" for i in range(n_seg)])[:n_seg]
    seg_tree = theia_tree() if tree is None else load_tree(tree)
    match = seg_tree.match(labels, file=p)
    mats = np.moveaxis(rot, (0, 1), (-2, -1))  # (S, F, 4, 4)
    if residuals is not None and residuals.shape != (mats.shape[1], n_seg):
        residuals = None  # the block is not where the parameters say; NaN marks the gaps then
    valid, damaged = _pose_status(mats[..., :3, :], None if residuals is None else residuals.T)
    _repeated_record(p, mats, residuals, labels)
    _damaged_poses(p, mats[..., :3, :], damaged, labels, bad_poses)
    seg_q, seg_ok = _matrices_to_quaternions(mats[..., :3, :3], valid)
    seg_q = Q.make_continuous(np.swapaxes(seg_q, 0, 1), axis=0)  # (F, S, 4)
    seg_ok = seg_ok.T  # (F, S)
    translations = np.swapaxes(mats[..., :3, 3], 0, 1).copy()  # (F, S, 3)

    segs = match.segments
    parents = match.parents
    g = seg_q[:, segs]  # (F, J, 4)
    ok = seg_ok[:, segs]
    has_parent = parents >= 0
    pq = g[:, np.maximum(parents, 0)]
    local = np.where(has_parent[None, :, None], Q.multiply(Q.conjugate(pq), g), g)
    valid = ok & np.where(has_parent[None, :], ok[:, np.maximum(parents, 0)], True)
    local = Q.make_continuous(_unit_or_nan(local, valid), axis=0)

    # Mean offset of each segment origin in its parent's frame (file units), for display only.
    t = translations[:, segs]
    with warnings.catch_warnings(), np.errstate(all="ignore"):  # NaN at gaps; huge translations
        warnings.simplefilter("ignore", RuntimeWarning)
        rel = t - t[:, np.maximum(parents, 0)]
        rel_local = Q.rotate(Q.conjugate(np.where(valid[..., None], pq, np.nan)), rel)
        offsets = np.nanmean(np.where(valid[..., None], rel_local, np.nan), axis=0)
    offsets = np.where(has_parent[:, None] & np.isfinite(offsets), offsets, 0.0)

    ratio = int(np.asarray(_param(c, "ROTATION", "RATIO", [1])).reshape(-1)[0] or 1)
    # RATIO fixes how rotation frames interleave with point frames, so POINT:RATE × RATIO is the
    # rotation rate; ROTATION:RATE is used only without a point rate (ezc3d writes RATE = POINT:RATE
    # whatever the RATIO unless told otherwise, so it cannot be trusted over RATIO).
    rate = _rate(_param(c, "POINT", "RATE", [np.nan])) * ratio
    if not np.isfinite(rate) or rate <= 0:
        rate = _rate(_param(c, "ROTATION", "RATE", [np.nan]))
    if not np.isfinite(rate) or rate <= 0:
        raise ParseError("C3D has no usable ROTATION:RATE or POINT:RATE", file=p)
    raw = {
        "kind": "rotations",
        "sha256": sha,
        "segment_labels": labels,
        "segment_index": segs.copy(),
        "segment_quaternions": seg_q,
        "segment_valid": seg_ok,
        "segment_translations": translations,
        "unlisted_segments": match.unlisted,
        "tree": seg_tree.as_dict(),
        "tree_source": seg_tree.source,
        "rotation_ratio": ratio,
        "processor": info["processor"],
    }
    return Motion(
        joint_names=match.names,
        parents=parents,
        quaternions=local,
        frame_time=1.0 / rate,
        offsets=offsets,
        valid=valid,
        path=p,
        format="c3d",
        raw=raw,
    )


class SegmentOrientations(NamedTuple):
    """Global segment orientations of a rotation C3D, in file segment order."""

    names: list[str]
    """``ROTATION:LABELS`` as in the file."""
    quaternions: NDArray[np.float64]
    """(F, S, 4) scalar first, sign-continuous, NaN at gaps."""
    valid: NDArray[np.bool_]
    """(F, S)."""
    translations: NDArray[np.float64]
    """(F, S, 3) segment origins in file units (``POINT:UNITS``), NaN at gaps."""


def segment_orientations(motion: Motion) -> SegmentOrientations:
    """The raw global segment orientations of a Motion read from a ROTATION C3D.

    Frames follow ``motion`` (a frame selection is applied). These are the poses as read; they do
    not include rotations replaced since.
    """
    raw = motion.raw
    if raw.get("kind") != "rotations":
        raise MocapError(
            "segment orientations exist only for C3D files with a ROTATION group", file=motion.path
        )
    idx = raw.get("frame_index")
    sel = slice(None) if idx is None else np.asarray(idx)
    return SegmentOrientations(
        list(raw["segment_labels"]),
        raw["segment_quaternions"][sel],
        raw["segment_valid"][sel],
        raw["segment_translations"][sel],
    )
