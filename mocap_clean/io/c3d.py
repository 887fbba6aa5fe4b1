"""C3D files through ezc3d: segment poses (ROTATION group) and Euler joint angles (POINT data).

Two kinds of C3D carry joint rotations:

``"rotations"`` — a ROTATION group (Theia3D, Visual3D)
    A 4×4 global pose per segment per frame (``ROTATION:LABELS``, e.g. ``pelvis_4X4``). A matrix
    holding NaN is a gap: ``valid`` is False and the quaternion NaN, never filled. Joint rotations
    are ``parent⁻¹ · child`` over a segment tree (:mod:`mocap_clean.io.trees`; the Theia3D default
    tree is used when no tree is given); a root's joint rotation is its global orientation. A joint
    is valid where its segment and its parent segment both are. Rotation matrices are converted with
    scipy's ``Rotation.from_matrix``, which re-orthonormalises them: C3D stores rotations as float32,
    so the matrices are orthonormal only to ≈1e-7 and a C3D round trip is exact only to that.
    The global segment orientations are kept in ``motion.raw["segment_quaternions"]`` (F, S, 4)
    (file segment order, see :func:`segment_orientations`); translations are never changed.

``"angles"`` — Euler joint angles stored as POINT data (Vicon Plug-in-Gait)
    ``LHipAngles``, ``RKneeAngles``, … listed in ``POINT:ANGLES`` (labels ending in ``Angles`` when
    that parameter is absent), in degrees. A point is missing where it is NaN or its residual is
    negative. ``motion.values`` is the angle table (F, 3·J) exactly as read (component ``k`` of
    joint ``j`` in column ``3·j + k``), so a written file keeps every value that was not changed.

    Each joint has an intrinsic Euler *sequence* and the *axes of its three stored components*
    (Vicon, "Lower/Upper body angles as output from Plug-in Gait"): the components are, in turn,
    the angles about Y (flexion/tilt), X (ad/abduction, obliquity) and Z (rotation); the sequence
    is YXZ for every joint except the ankle (``*AnkleAngles``: sequence YZX, inversion about X''
    stored second, rotation about Z' stored third) and the wrist (``*WristAngles``: components and
    sequence XYZ). ``orders={"LAnkleAngles": "YZX"}`` overrides the sequence of a joint;
    ``orders={"LAnkleAngles": ("YZX", "YXZ")}`` gives the sequence and the stored axes.

    The quaternion is ``from_euler(sequence, angles, degrees=True)`` of the stored values taken in sequence order,
    **as stored, with no sign change**. Plug-in-Gait reports angles with anatomical signs, so that a
    positive value means the same motion on both sides: for left-side joints the second and third
    components (about X and Z) have the opposite sense to the right side, and some first components
    (knee flexion) the opposite sense to the axis. Negating the X and Z angles of a rotation is the
    same as mirroring it through the segment's sagittal (XZ) plane, so the quaternion of a left joint
    is the mirror image of its true rotation, and left and right joints doing the same motion get
    the same quaternion. It is a fixed, invertible map of the stored values, so cleanup works on it
    and a changed quaternion is written back as the nearest Euler triple in the same convention.

Writing (:func:`write_c3d`) copies the input file (``motion.path``, checked unchanged by its
SHA-256) and overwrites, in its data section, only the bytes of the changed cells: the header, every
group and parameter and every other value stay the input's own bytes (integer-format files stay
integer; a changed value there is rounded to ``POINT:SCALE``). An unchanged motion is a plain copy.
Intel files (float or integer storage) and DEC integer files are written; DEC float and MIPS files
are refused. ezc3d is used for reading only: its writer re-encodes a whole file (float32 storage, an
added ``EZC3D`` group and empty ``ROTATION`` group, renumbered ``DATA_START``, empty strings dropped).

Known ezc3d behaviours handled here: ezc3d reads a truncated file without error (fewer frames, or
garbage) and can abort the interpreter on some, so the file's header, parameter section and declared
data sizes are checked before ezc3d sees it (:func:`check_c3d_structure`); changed takes of more than
65,535 frames are refused (the header's 16-bit frame count; ezc3d's writer would truncate them);
rotations are stored as float32, so a changed pose is exact only to ≈6e-8 per matrix element. A NaN
point may carry residual 0; both NaN and a negative residual mark a gap.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import shutil
import struct
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from rigidmap import quaternion as Q

from ..errors import ConfigError, MocapError, ParseError
from ..motion import Motion
from .atomic import atomic_path, check_not_input
from .trees import SegmentTree, load_tree, theia_tree

__all__ = [
    "MAX_C3D_FRAMES",
    "SegmentOrientations",
    "angle_convention",
    "check_c3d_structure",
    "read_c3d",
    "segment_orientations",
    "write_c3d",
]

#: The C3D header counts frames in 16 bits; ezc3d silently truncates longer files on write.
MAX_C3D_FRAMES = 65_535

_KINDS = ("auto", "rotations", "angles")


# ----------------------------------------------------------------------------- structure check
def _int16(b: bytes, off: int, big: bool) -> int:
    return struct.unpack_from(">h" if big else "<h", b, off)[0]


def _uint16(b: bytes, off: int, big: bool) -> int:
    return struct.unpack_from(">H" if big else "<H", b, off)[0]


def _float32(b: bytes, off: int, proc: int) -> float:
    raw = b[off : off + 4]
    if proc == 86:  # MIPS, big-endian IEEE
        return struct.unpack(">f", raw)[0]
    if proc == 85:  # DEC F-float: words swapped, exponent bias 2 higher than IEEE
        return struct.unpack("<f", raw[2:4] + raw[0:2])[0] / 4.0
    return struct.unpack("<f", raw)[0]


def check_c3d_structure(path: str | os.PathLike[str], data: bytes | None = None) -> dict[str, Any]:
    """Check that a file is a whole C3D before ezc3d parses it; return the sizes it declares.

    ezc3d reads a truncated C3D without complaint (returning fewer frames, or garbage) and aborts
    the interpreter on some damaged ones, so this walks the header and the parameter section with
    bounds checks and compares the declared data sizes with the file length.

    Returns
    -------
    dict
        ``processor`` (84 Intel, 85 DEC, 86 MIPS), ``frames`` (point frames from the header),
        ``points``, ``float`` (storage), ``scale`` (``POINT:SCALE``, else the header's),
        ``analog_samples`` (analog samples per point frame), ``data_offset`` (byte offset of the
        data section, from the header), ``point_data_start`` (``POINT:DATA_START`` or None),
        ``rotation_segments``, ``rotation_ratio``, ``rotation_offset`` (byte offset of the
        ROTATION block; meaningful only when ``rotation_segments`` > 0), ``parameters``
        (``{(GROUP, NAME): (type, dims, bytes)}``, every parameter record).

    Raises
    ------
    ParseError
        Naming the file: not a C3D, an unknown processor type, a parameter section or data section
        that ends beyond the end of the file, a corrupt parameter record.
    """
    p = Path(path)
    b = p.read_bytes() if data is None else data
    n = len(b)
    if n == 0:
        raise ParseError("empty file, expected a C3D", file=p)
    if n < 512 or b[1] != 0x50:
        raise ParseError("not a C3D file (no C3D header key 0x50 in the first block)", file=p)
    pblock = b[0]
    if pblock < 1:
        raise ParseError("not a C3D file (parameter block number is 0)", file=p)
    poff = (pblock - 1) * 512
    if poff + 4 > n:
        raise ParseError("truncated C3D: the parameter section is missing", file=p)
    nblocks = b[poff + 2]
    proc = b[poff + 3]
    if proc not in (84, 85, 86):
        raise ParseError(f"not a C3D file (unknown processor type {proc})", file=p)
    big = proc == 86
    pend = poff + nblocks * 512
    if nblocks < 1 or pend > n:
        raise ParseError(
            f"truncated C3D: the parameter section ({nblocks} blocks) ends at byte {pend}, "
            f"the file has {n}",
            file=p,
        )
    groups: dict[int, str] = {}
    raw_params: list[tuple[int, str, int, tuple[int, ...], bytes]] = []

    def corrupt(what: str, at: int) -> ParseError:
        return ParseError(f"corrupt C3D parameter section: {what} (byte {at})", file=p)

    pos = poff + 4
    while pos + 2 <= pend:
        nlen = abs(struct.unpack_from("b", b, pos)[0])
        gid = struct.unpack_from("b", b, pos + 1)[0]
        if nlen == 0:
            break
        name_end = pos + 2 + nlen
        if name_end + 2 > pend:
            raise corrupt("record runs past the section", pos)
        name = b[pos + 2 : name_end].decode("latin-1").strip().upper()
        off_pos = name_end
        nxt = _int16(b, off_pos, big)
        q = off_pos + 2  # start of the record body
        if gid > 0:
            if q + 2 > pend:
                raise corrupt(f"parameter {name} runs past the section", pos)
            ptype = struct.unpack_from("b", b, q)[0]
            ndim = b[q + 1]
            # The C3D format allows 0–7 dimensions; ezc3d crashes on absurd ones.
            if ptype not in (-1, 1, 2, 4) or ndim > 7 or q + 2 + ndim > pend:
                raise corrupt(f"parameter {name} has type {ptype} and {ndim} dimensions", pos)
            dims = tuple(b[q + 2 : q + 2 + ndim])
            size = abs(ptype) * math.prod(dims)
            start = q + 2 + ndim
            raw_params.append((gid, name, ptype, dims, b[start : start + size]))
            q = start + size
        elif gid < 0:
            groups[-gid] = name
        else:
            raise corrupt(f"record {name} has group id 0", pos)
        # The description (length byte + text) closes the record, before the next one.
        if q + 1 > pend or q + 1 + b[q] > pend:
            raise corrupt(f"record {name} runs past the section", pos)
        end = q + 1 + b[q]
        if nxt == 0:
            break
        new = off_pos + nxt
        if new < end or new > pend:
            raise corrupt(
                f"record {name} links to byte {new}, inside or past its own data", off_pos
            )
        pos = new
    params = {(groups.get(gid, f"#{gid}"), name): (t, d, v) for gid, name, t, d, v in raw_params}

    def pint(group: str, name: str) -> int | None:
        item = params.get((group, name))
        if item is None or not item[2]:
            return None
        t, _, v = item
        if t == 2 and len(v) >= 2:
            return _uint16(v, 0, big)
        if t == 1:
            return v[0]
        if t == 4 and len(v) >= 4:
            return round(_float32(v, 0, proc))
        return None

    def pfloat(group: str, name: str) -> float | None:
        item = params.get((group, name))
        if item is None or item[0] != 4 or len(item[2]) < 4:
            return None
        return _float32(item[2], 0, proc)

    npts = _uint16(b, 2, big)
    nanalog = _uint16(b, 4, big)
    first = _uint16(b, 6, big)
    last = _uint16(b, 8, big)
    scale = pfloat("POINT", "SCALE")
    if scale is None:
        scale = _float32(b, 12, proc)
    dstart = _uint16(b, 16, big)
    frames = max(last - first + 1, 0)
    pframes = pint("POINT", "FRAMES")
    if pframes:
        frames = min(frames, pframes) if frames else pframes
    bpv = 4 if scale < 0 else 2
    if frames and (npts or nanalog):
        if dstart < 1:
            raise ParseError("corrupt C3D header: data start block is 0", file=p)
        need = (dstart - 1) * 512 + frames * (4 * npts + nanalog) * bpv
        if need > n:
            have = max(n - (dstart - 1) * 512, 0) // max((4 * npts + nanalog) * bpv, 1)
            raise ParseError(
                f"truncated C3D: the header declares {frames} frames of {npts} points and "
                f"{nanalog} analog samples ({need} bytes), the file has {n} bytes "
                f"(about {have} frames)",
                file=p,
            )
    analog_used = pint("ANALOG", "USED") or 0
    if nanalog or analog_used:
        # ezc3d dereferences one SCALE and OFFSET per channel without checking (a segfault).
        for name in ("SCALE", "OFFSET"):
            item = params.get(("ANALOG", name))
            count = math.prod(item[1]) if item is not None else 0
            if count < analog_used or (item is None and nanalog):
                raise ParseError(
                    f"corrupt C3D: ANALOG:{name} has {count} values for {analog_used} analog channels",
                    file=p,
                )
    rot_used = pint("ROTATION", "USED") or 0
    rot_start = pint("ROTATION", "DATA_START") or 0
    ratio = pint("ROTATION", "RATIO") or 1
    if rot_used and frames:
        if rot_start < 1:
            raise ParseError("corrupt C3D: ROTATION:DATA_START is missing or 0", file=p)
        need = (rot_start - 1) * 512 + frames * ratio * rot_used * 17 * 4
        if need > n:
            raise ParseError(
                f"truncated C3D: the ROTATION group declares {frames * ratio} frames of {rot_used} "
                f"segments ({need} bytes), the file has {n} bytes",
                file=p,
            )
    return {
        "processor": proc,
        "frames": frames,
        "points": npts,
        "float": scale < 0,
        "scale": scale,
        "analog_samples": nanalog,
        "data_offset": (dstart - 1) * 512,
        "point_data_start": pint("POINT", "DATA_START"),
        "rotation_segments": rot_used,
        "rotation_ratio": ratio,
        "rotation_offset": (rot_start - 1) * 512,
        "parameters": params,
    }


def _open(path: Path) -> tuple[Any, dict[str, Any], str]:
    """Check and parse a C3D with ezc3d; return (c3d, structure, sha256 of the bytes)."""
    import ezc3d

    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ParseError(f"cannot read: {exc}", file=path) from None
    info = check_c3d_structure(path, data)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            c = ezc3d.c3d(str(path))
    except Exception as exc:  # ezc3d raises assorted types (RuntimeError, OSError, ValueError...)
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ParseError(f"not a readable C3D ({msg})", file=path) from None
    n_labels = len(_labels(c, "POINT"))
    if n_labels > c["data"]["points"].shape[1]:
        raise ParseError(
            f"corrupt C3D: POINT:LABELS names {n_labels} points, the data has "
            f"{c['data']['points'].shape[1]} (POINT:USED)",
            file=path,
        )
    n_pts = c["data"]["points"].shape[2]
    if info["frames"] and (info["points"] or c["data"]["analogs"].size) and n_pts < info["frames"]:
        raise ParseError(
            f"truncated C3D: {n_pts} frames read, the header declares {info['frames']}", file=path
        )
    rot = c["data"].get("rotations")
    want = info["frames"] * info["rotation_ratio"]
    if info["rotation_segments"] and rot is not None and rot.ndim == 4 and rot.shape[3] < want:
        raise ParseError(
            f"truncated C3D: {rot.shape[3]} rotation frames read, the file declares {want}",
            file=path,
        )
    return c, info, hashlib.sha256(data).hexdigest()


def _param(c: Any, group: str, name: str, default: Any = None) -> Any:
    g = c["parameters"].get(group)
    if g is None or name not in g or not isinstance(g[name], dict):
        return default
    return g[name]["value"]


def _labels(c: Any, group: str, name: str = "LABELS") -> list[str]:
    """A string list parameter with its continuations (LABELS, LABELS2, ...), stripped."""
    out: list[str] = []
    first = _param(c, group, name)
    if first is None:
        return out
    out.extend(str(s).strip() for s in first)
    k = 2
    while (more := _param(c, group, f"{name}{k}")) is not None:
        out.extend(str(s).strip() for s in more)
        k += 1
    return out


def _rate(value: Any) -> float:
    try:
        return float(np.asarray(value, dtype=np.float64).reshape(-1)[0])
    except (TypeError, ValueError, IndexError):
        return float("nan")


def _has_rotations(c: Any) -> bool:
    rot = c["data"].get("rotations")
    return rot is not None and rot.ndim == 4 and rot.shape[2] > 0 and rot.shape[3] > 0


def _angle_labels(c: Any) -> list[int]:
    """Indices of the angle points: those POINT:ANGLES lists, else labels ending in 'Angles'."""
    labels = _labels(c, "POINT")
    listed = _labels(c, "POINT", "ANGLES")
    if listed:
        index = {lab: i for i, lab in enumerate(labels)}
        idx = [index[a] for a in listed if a in index]
        if idx:
            return idx
    return [i for i, lab in enumerate(labels) if lab.endswith("Angles")]


def _describe(c: Any) -> str:
    labels = _labels(c, "POINT")
    n_analog = c["data"]["analogs"].shape[1]
    typed = set()
    for grp in ("FORCES", "MOMENTS", "POWERS", "SCALARS"):
        typed.update(_labels(c, "POINT", grp))
    markers = [lab for lab in labels if lab not in typed]
    parts = [f"{len(markers)} marker points"]
    if typed & set(labels):
        parts.append(f"{len(typed & set(labels))} force/moment/power points")
    parts.append(f"{n_analog} analog channels")
    rot = "a ROTATION group with no data" if "ROTATION" in c["parameters"] else "no ROTATION group"
    return f"{', '.join(parts)}, {rot} and no POINT:ANGLES or *Angles points"


# ----------------------------------------------------------------------------- reading
def read_c3d(
    path: str | os.PathLike[str],
    *,
    kind: str = "auto",
    tree: str | os.PathLike[str] | Mapping[str, Any] | SegmentTree | None = None,
    orders: Mapping[str, str | tuple[str, str]] | None = None,
) -> Motion:
    """Read the joint rotations of a C3D file.

    Parameters
    ----------
    path : path-like
    kind : {"auto", "rotations", "angles"}
        ``"rotations"``: segment poses of the ROTATION group; ``"angles"``: Euler joint angles stored
        as POINT data (Plug-in-Gait); ``"auto"``: rotations when the file has a ROTATION group with
        data, else angle points.
    tree : TOML path, dict or SegmentTree, optional
        Segment tree for rotation files (schema in :mod:`mocap_clean.io.trees`); default the
        shipped Theia3D tree. ``{}`` is not a tree; give every segment ``""`` to read global
        orientations.
    orders : dict, optional
        Per-joint Euler convention overrides for angle files: ``{"LAnkleAngles": "YZX"}`` (sequence)
        or ``{"LAnkleAngles": ("YZX", "YXZ")}`` (sequence, axes of the stored components).

    Returns
    -------
    Motion
        ``format="c3d"``; ``quaternions`` (F, J, 4) joint rotations, ``valid`` (F, J).

    Raises
    ------
    ParseError
        For a file that is not a whole C3D, or one with no rotations or angles (the message says
        what the file contains).
    ConfigError
        For a bad ``kind``, a tree that does not fit the file, or an ``orders`` key that is not a
        joint of the file.
    """
    p = Path(path)
    if kind not in _KINDS:
        raise ConfigError(f"unknown C3D kind {kind!r}; expected one of {', '.join(_KINDS)}", file=p)
    c, info, sha = _open(p)
    has_rot = _has_rotations(c)
    angle_idx = _angle_labels(c)
    if kind == "auto":
        if has_rot:
            kind = "rotations"
        elif angle_idx:
            kind = "angles"
        else:
            raise ParseError(f"no joint rotations in this C3D: it has {_describe(c)}", file=p)
    if kind == "rotations":
        if not has_rot:
            raise ParseError(
                f"no ROTATION data (kind='rotations'): the file has {_describe(c)}", file=p
            )
        return _read_rotations(p, c, info, sha, tree)
    if not angle_idx:
        raise ParseError(
            f"no joint angle points (kind='angles'): the file has {_describe(c)}", file=p
        )
    return _read_angles(p, c, sha, angle_idx, orders)


def _matrices_to_quaternions(
    mats: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """(..., 3, 3) rotation matrices → (..., 4) quaternions scalar first, NaN where a matrix has NaN."""
    shape = mats.shape[:-2]
    flat = mats.reshape(-1, 3, 3)
    ok = np.isfinite(flat).all(axis=(1, 2))
    q = np.full((flat.shape[0], 4), np.nan)
    if ok.any():
        q[ok] = Q.from_rotation(Rotation.from_matrix(flat[ok]))
    return q.reshape(*shape, 4), ok.reshape(shape)


def _unit_or_nan(q: NDArray[np.float64], valid: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Normalise the valid quaternions; NaN elsewhere."""
    out = np.full(q.shape, np.nan)
    out[valid] = Q.normalize(q[valid])
    return out


def _read_rotations(p: Path, c: Any, info: dict[str, Any], sha: str, tree: Any) -> Motion:
    rot = np.asarray(c["data"]["rotations"], dtype=np.float64)  # (4, 4, S, F)
    n_seg = rot.shape[2]
    labels = _labels(c, "ROTATION")
    if len(labels) != n_seg:
        labels = (labels + [f"segment_{i}" for i in range(n_seg)])[:n_seg]
    seg_tree = theia_tree() if tree is None else load_tree(tree)
    match = seg_tree.match(labels, file=p)
    mats = np.moveaxis(rot, (0, 1), (-2, -1))  # (S, F, 4, 4)
    seg_q, seg_ok = _matrices_to_quaternions(mats[..., :3, :3])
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
    rel = t - t[:, np.maximum(parents, 0)]
    rel_local = Q.rotate(Q.conjugate(np.where(valid[..., None], pq, np.nan)), rel)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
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


_ORDER_RE = re.compile(r"^[XYZ]{3}$")


def angle_convention(label: str) -> tuple[str, str]:
    """Plug-in-Gait convention of an angle point: (intrinsic sequence, axes of the stored components).

    ``*AnkleAngles`` → ``("YZX", "YXZ")``; ``*WristAngles`` → ``("XYZ", "XYZ")``; every other
    joint (hip, knee, pelvis, foot progression, spine, neck, head, thorax, shoulder, elbow,
    ``AbsAnkleAngle``) → ``("YXZ", "YXZ")``. A trailing ``V`` (``LHipAnglesV``) is ignored.
    """
    low = label.lower()
    if "ankleangles" in low and "abs" not in low:
        return "YZX", "YXZ"
    if "wristangles" in low:
        return "XYZ", "XYZ"
    return "YXZ", "YXZ"


def _check_order(value: str, what: str, label: str, p: Path) -> str:
    if not isinstance(value, str) or not _ORDER_RE.match(value) or len(set(value)) != 3:
        raise ConfigError(
            f"{what} of {label!r} must be three distinct upper-case axes such as 'YXZ', got {value!r}",
            file=p,
            joint=label,
        )
    return value


def _read_angles(
    p: Path, c: Any, sha: str, idx: list[int], orders: Mapping[str, Any] | None
) -> Motion:
    labels = _labels(c, "POINT")
    names = [labels[i] for i in idx]
    orders = dict(orders or {})
    unknown = [k for k in orders if k not in names]
    if unknown:
        raise ConfigError(
            f"orders names {unknown[0]!r}, which is not an angle point of this file "
            f"({', '.join(names)})",
            file=p,
            joint=unknown[0],
        )
    seqs, axes = [], []
    for name in names:
        seq, ax = angle_convention(name)
        if name in orders:
            o = orders[name]
            if isinstance(o, str):
                seq = _check_order(o, "the Euler sequence", name, p)
            else:
                try:
                    seq, ax = o
                except (TypeError, ValueError):
                    raise ConfigError(
                        f"orders[{name!r}] must be a sequence such as 'YZX' or a pair "
                        f"(sequence, stored axes), got {o!r}",
                        file=p,
                        joint=name,
                    ) from None
                seq = _check_order(seq, "the Euler sequence", name, p)
                ax = _check_order(ax, "the stored axes", name, p)
        seqs.append(seq)
        axes.append(ax)
    pts = np.asarray(c["data"]["points"], dtype=np.float64)  # (4, P, F)
    res = np.asarray(c["data"]["meta_points"]["residuals"], dtype=np.float64)
    sel = pts[:3, idx, :]  # (3, J, F)
    n_frames = sel.shape[2]
    j = len(idx)
    values = np.ascontiguousarray(np.transpose(sel, (2, 1, 0)).reshape(n_frames, 3 * j))
    r = res[0][idx].T if res.size else np.zeros((n_frames, j))  # (F, J)
    angles = values.reshape(n_frames, j, 3)
    valid = np.isfinite(angles).all(axis=-1) & ~(r < 0)
    cols = np.array(
        [
            [3 * k + ax.index(a) for a in seq]
            for k, (seq, ax) in enumerate(zip(seqs, axes, strict=True))
        ],
        dtype=np.int64,
    )
    quats = np.full((n_frames, j, 4), np.nan)
    for seq in sorted(set(seqs)):
        js = np.array([k for k in range(j) if seqs[k] == seq])
        e = values[:, cols[js]]  # (F, len(js), 3) in sequence order
        ok = valid[:, js]
        qs = np.full((*e.shape[:2], 4), np.nan)
        qs[ok] = Q.from_euler(seq, e[ok], degrees=True)
        quats[:, js] = qs
    quats = Q.make_continuous(quats, axis=0)
    rate = _rate(_param(c, "POINT", "RATE", [np.nan]))
    if not np.isfinite(rate) or rate <= 0:
        raise ParseError("C3D has no usable POINT:RATE", file=p)
    units = _param(c, "POINT", "ANGLE_UNITS")
    if units and str(units[0]).strip().lower() not in ("deg", "degree", "degrees", ""):
        raise ParseError(f"angle points are in {units[0]!r}; only degrees are supported", file=p)
    raw = {
        "kind": "angles",
        "sha256": sha,
        "point_labels": names,
        "point_index": np.asarray(idx, dtype=np.int64),
        "stored_axes": axes,
    }
    return Motion(
        joint_names=names,
        parents=np.full(j, -1),
        quaternions=quats,
        frame_time=1.0 / rate,
        rotation_orders=list(seqs),
        valid=valid,
        values=values,
        rotation_columns=cols,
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


# ----------------------------------------------------------------------------- writing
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
    fidx = motion.raw.get("frame_index")
    if fidx is not None and not np.array_equal(np.asarray(fidx), np.arange(len(fidx))):
        raise MocapError("cannot write a frame selection as C3D; write the whole take", file=target)
    if not motion.changed.any():
        # A byte copy keeps everything, long takes included.
        with atomic_path(target, overwrite=overwrite) as tmp:
            shutil.copyfile(src, tmp)
        return target

    info = check_c3d_structure(src, data)
    rotations = motion.raw["kind"] == "rotations"
    n_file = info["frames"] * (info["rotation_ratio"] if rotations else 1)
    if n_file != motion.n_frames:
        raise MocapError(
            f"the motion has {motion.n_frames} frames, its input C3D {n_file}; cannot write it back",
            file=target,
        )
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
    g_file, ok_file = _matrices_to_quaternions(mats[..., :3, :3].astype(np.float64))  # (F, S, ·)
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
