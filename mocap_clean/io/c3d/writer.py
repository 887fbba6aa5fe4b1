""":func:`write_c3d`: a byte copy of the input C3D with only the changed rotation or angle cells
overwritten in its data section.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rigidmap import quaternion as Q

from ...errors import MocapError, MocapWarning
from ...motion import Motion
from ..atomic import atomic_path, check_not_input
from .rotations import _matrices_to_quaternions, _pose_status
from .structure import MAX_C3D_FRAMES, check_c3d_structure

#: Column-major positions of the 3×3 rotation block in a stored 4×4 pose (element k is row k % 4,
#: column k // 4), ordered column by column.
_ROT3_ELEMENTS = np.array([0, 1, 2, 4, 5, 6, 8, 9, 10])

#: 16 pose values + 1 residual per segment per rotation frame.
_ROT_WORDS = 17

_PROCESSORS = {84: "Intel", 85: "DEC", 86: "MIPS"}


def write_c3d(motion: Motion, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
    """Write ``motion`` into a byte copy of its input C3D, overwriting only the changed cells.

    The output is the input file with the bytes of the changed cells replaced in its data section;
    the header, every parameter and every other data value are the input's own bytes. Nothing is
    re-encoded, so the file keeps its storage format, its processor type and its block layout.

    Rotation files: a changed joint rotation ``R`` of segment ``s`` with parent ``p`` becomes the
    new global orientation ``G_p · R`` (``G_p`` the parent's global orientation as written);
    descendants keep their own joint rotations, so their global orientations move with it. Only the
    nine 3×3 rotation words of those poses are written (float32, so exact to ≈6e-8 per element);
    translations, the bottom row and the residual word are kept. Byte layout (checked against
    ezc3d on the Theia3D example): the ROTATION block starts at block ``ROTATION:DATA_START``; per
    rotation frame, per segment (``ROTATION:USED``, file order), 16 float32 of the 4×4 pose in
    column-major order, then a float32 residual (−1 at a gap).

    Angle files: the three stored components of each changed joint are written into its POINT
    words (per frame: ``POINT:USED`` × (x, y, z, residual/camera word), then the analog samples).
    Float storage (``POINT:SCALE`` < 0) holds float32. Integer storage holds int16 counts of
    ``POINT:SCALE``: a changed value is rounded to the nearest count, so it is exact only to
    ``POINT:SCALE / 2`` (the file's own precision; unchanged values keep their counts). A cell that
    was missing (negative residual word) gets residual word 0 (residual 0, no camera bits), which
    readers take as present.

    Supported storage: Intel (processor 84) float or integer, DEC (85) integer (its int16 are
    little-endian like Intel's). DEC float and MIPS (86) files are refused rather than risk
    writing wrong bytes. There is no fallback through ezc3d's writer, which would re-encode the
    whole file (integer → float32, an added EZC3D group, renumbered DATA_START, dropped empty
    strings). An unchanged motion is copied byte for byte, whatever its format.

    Raises
    ------
    MocapError
        If the input file is missing or changed since it was read, the motion is a frame subset or
        its frame count differs from the file's, a changed cell lies in a gap or under a missing
        parent segment, a changed angle is not finite or beyond the int16 range of an integer file,
        the storage format is not supported, or a changed file has more than 65,535 frames (the
        header's 16-bit frame count cannot address them; an unchanged one is copied whole);
        ``output exists`` without ``overwrite``; the output is the input file.
    """
    target = Path(path)
    check_not_input(target, [motion.path])
    if motion.path is None or motion.raw.get("kind") not in ("rotations", "angles"):
        raise MocapError(
            "this motion was not read from a C3D file; cannot write it as C3D", file=target
        )
    src = motion.path
    if not src.exists():
        raise MocapError(
            f"the input C3D {src} is gone; it is needed to write the output", file=target
        )
    data = src.read_bytes()
    if hashlib.sha256(data).hexdigest() != motion.raw.get("sha256"):
        raise MocapError(
            f"the input C3D {src} changed since it was read; read it again", file=target
        )
    with warnings.catch_warnings():  # the reader warned about the tolerated defects already
        warnings.simplefilter("ignore", MocapWarning)
        info = check_c3d_structure(src, data)
    rotations = motion.raw["kind"] == "rotations"
    n_file = info["frames"] * (info["rotation_ratio"] if rotations else 1)
    fidx = motion.raw.get("frame_index")
    whole = fidx is None or np.array_equal(np.asarray(fidx), np.arange(n_file))
    if not whole or n_file != motion.n_frames:
        # Checked before the byte copy below: a selection of frames is never written as the take.
        raise MocapError(
            f"the motion holds {motion.n_frames} of its input C3D's {n_file} frames: a frame "
            "selection cannot be written as C3D; write the whole take, or write it as .csv or "
            ".parquet",
            file=target,
        )
    if not motion.changed.any():
        # A byte copy keeps everything, long takes included.
        with atomic_path(target, overwrite=overwrite) as tmp:
            shutil.copyfile(src, tmp)
        return target

    if n_file > MAX_C3D_FRAMES:
        _refuse_frames(n_file, target)
    out = bytearray(data)
    if rotations:
        _patch_rotations(motion, info, out, target)
    else:
        _patch_angles(motion, info, out, target)
    with atomic_path(target, overwrite=overwrite) as tmp:
        tmp.write_bytes(bytes(out))
    return target


def _refuse_frames(n: int, target: Path) -> None:
    raise MocapError(
        f"{n} frames: a C3D header counts at most {MAX_C3D_FRAMES} frames, so the cells of a "
        "longer take cannot be located safely (nothing written, nothing truncated); "
        "split the take first",
        file=target,
    )


def _refuse_storage(info: dict[str, Any], what: str, target: Path) -> None:
    proc = _PROCESSORS.get(info["processor"], str(info["processor"]))
    kind = "float" if info["float"] else "integer"
    raise MocapError(
        f"cannot write changed {what} into a {proc} {kind}-format C3D (only Intel float/integer "
        "and DEC integer storage are written in place); convert the file to Intel format first",
        file=target,
    )


def _patch_rotations(motion: Motion, info: dict[str, Any], out: bytearray, target: Path) -> None:
    """Overwrite the 3×3 rotation words of the changed (and moved descendant) poses in ``out``."""
    if info["processor"] != 84 or not info["float"]:
        _refuse_storage(info, "rotations", target)
    n_seg = int(info["rotation_segments"])
    segs = np.asarray(motion.raw["segment_index"], dtype=np.int64)
    if n_seg != len(motion.raw["segment_labels"]) or segs.max(initial=-1) >= n_seg:
        raise MocapError("the input C3D's segments no longer match the motion", file=target)
    n_frames = motion.n_frames
    # A writable view of the ROTATION block in the output copy: (F, S, 17) float32.
    block = np.frombuffer(
        out, dtype="<f4", count=n_frames * n_seg * _ROT_WORDS, offset=info["rotation_offset"]
    ).reshape(n_frames, n_seg, _ROT_WORDS)
    mats = block[..., :16].reshape(n_frames, n_seg, 4, 4).swapaxes(-1, -2)  # [f, s, row, col]
    # the reader's own notion of a pose: NaN, residual −1 and damaged poses are gaps
    file_poses = mats[..., :3, :].astype(np.float64)
    valid = _pose_status(file_poses, block[..., 16].astype(np.float64))[0]
    g_file, ok_file = _matrices_to_quaternions(file_poses[..., :3], valid)  # (F, S, ·)
    g_file = g_file[:, segs]  # (F, J, 4)
    ok = ok_file[:, segs]
    parents = motion.parents
    changed = motion.changed
    bad = changed & ~ok
    if bad.any():
        f, j = np.argwhere(bad)[0]
        raise MocapError(
            "changed rotation lies in a gap of the C3D (no segment pose to replace)",
            file=target,
            frame=int(f),
            joint=motion.joint_names[j],
        )
    local = motion.quaternions
    new_g = g_file.copy()
    affected = np.zeros_like(changed)
    for j in range(motion.n_joints):  # parents come before children
        p = int(parents[j])
        if p < 0:
            aff = changed[:, j]
            new = local[:, j]
        else:
            aff = (changed[:, j] | affected[:, p]) & ok[:, j]
            if (changed[:, j] & ~ok[:, p]).any():
                f = int(np.flatnonzero(changed[:, j] & ~ok[:, p])[0])
                raise MocapError(
                    f"changed rotation has no parent pose (segment {motion.joint_names[p]!r} is "
                    "missing in this frame)",
                    file=target,
                    frame=f,
                    joint=motion.joint_names[j],
                )
            new = Q.multiply(
                new_g[:, p], np.where(changed[:, [j]], local[:, j], _local(g_file, p, j))
            )
        affected[:, j] = aff
        if aff.any():
            new_g[aff, j] = new[aff]
    f_idx, j_idx = np.nonzero(affected)
    if f_idx.size:
        r = Q.as_rotation(new_g[f_idx, j_idx]).as_matrix()
        # r[n, row, col] → column-major words 0, 1, 2, 4, 5, 6, 8, 9, 10.
        words = np.swapaxes(r, 1, 2).reshape(-1, 9).astype("<f4")
        block[f_idx[:, None], segs[j_idx][:, None], _ROT3_ELEMENTS[None, :]] = words


def _local(g: NDArray[np.float64], p: int, j: int) -> NDArray[np.float64]:
    """Joint rotation parent⁻¹·child of joint ``j`` from file globals, (F, 4)."""
    return Q.multiply(Q.conjugate(g[:, p]), g[:, j])


def _patch_angles(motion: Motion, info: dict[str, Any], out: bytearray, target: Path) -> None:
    """Overwrite the x, y, z words (and a missing cell's residual word) of changed angle points."""
    is_float = bool(info["float"])
    if info["processor"] not in ((84,) if is_float else (84, 85)):
        _refuse_storage(info, "angles", target)
    if info["point_data_start"] and (info["point_data_start"] - 1) * 512 != info["data_offset"]:
        raise MocapError(
            "the input C3D's header and POINT:DATA_START disagree on where the data starts; "
            "cannot locate the cells to write",
            file=target,
        )
    n_pts = int(info["points"])
    idx = np.asarray(motion.raw["point_index"], dtype=np.int64)
    if idx.max(initial=-1) >= n_pts:
        raise MocapError("the input C3D's angle points no longer match the motion", file=target)
    stride = 4 * n_pts + int(info["analog_samples"])  # words per frame
    frames = np.frombuffer(
        out,
        dtype="<f4" if is_float else "<i2",
        count=motion.n_frames * stride,
        offset=info["data_offset"],
    ).reshape(motion.n_frames, stride)
    f_idx, j_idx = np.nonzero(motion.changed)
    vals = motion.values.reshape(motion.n_frames, motion.n_joints, 3)[f_idx, j_idx]  # (n, 3)
    if not np.isfinite(vals).all():
        k = int(np.flatnonzero(~np.isfinite(vals).all(axis=1))[0])
        raise MocapError(
            "changed joint angles are not finite",
            file=target,
            frame=int(f_idx[k]),
            joint=motion.joint_names[j_idx[k]],
        )
    if is_float:
        words = vals.astype("<f4")
    else:
        counts = np.rint(vals / info["scale"])
        over = np.abs(counts) > np.iinfo(np.int16).max
        if over.any():
            k = int(np.flatnonzero(over.any(axis=1))[0])
            raise MocapError(
                f"changed joint angle {vals[k][over[k]][0]:g} is beyond the int16 range of this "
                f"integer-format C3D (POINT:SCALE {info['scale']:g})",
                file=target,
                frame=int(f_idx[k]),
                joint=motion.joint_names[j_idx[k]],
            )
        words = counts.astype("<i2")
    col = 4 * idx[j_idx]  # (n,) first word of each changed point
    frames[f_idx[:, None], col[:, None] + np.arange(3)] = words
    res = frames[f_idx, col + 3]
    missing = res < 0
    if is_float:
        missing |= ~np.isfinite(res)
    frames[f_idx[missing], col[missing] + 3] = 0
