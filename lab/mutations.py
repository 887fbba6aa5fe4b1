"""A catalogue of file damage, to fuzz the readers with: mutated copies of real C3D and BVH files.

Each mutation takes the file's bytes and a :class:`random.Random` and returns the damaged bytes;
:func:`mutate_c3d` and :func:`mutate_bvh` draw one kind (:data:`C3D_KINDS`, :data:`BVH_KINDS`)
and apply it. The C3D kinds know the layout (parameter section, data section, ROTATION block,
scale factors; :func:`mocap_clean.io.c3d.check_c3d_structure` gives the offsets), so they reach
what random byte flips rarely do: non-rotation matrices, determinants ≤ 0, NaN/Inf words,
non-finite scale factors, dropped or repeated data lines, a parameter section longer than the
header declares. Every draw comes from the given ``Random``, so a seed repeats a run.

Usage::

    rnd = random.Random(0)
    kind, damaged = mutate_c3d(Path("take.c3d").read_bytes(), rnd)
"""

from __future__ import annotations

import math
import random
import struct
from collections.abc import Callable

import numpy as np

from mocap_clean.io.c3d import check_c3d_structure

# ---------------------------------------------------------------------------------------------
# C3D


class C3DLayout:
    """Where the parts of a C3D are, from its checked structure."""

    def __init__(self, data: bytes) -> None:
        info = check_c3d_structure("layout.c3d", data)
        self.info = info
        self.size = len(data)
        self.param_start = (data[0] - 1) * 512
        self.param_end = self.param_start + data[self.param_start + 2] * 512
        self.data_start = max(info["data_offset"], self.param_end)
        self.processor = info["processor"]
        self.float = bool(info["float"])
        self.word = 4 if self.float else 2
        self.frame_bytes = (4 * info["points"] + info["analog_samples"]) * self.word
        self.segments = int(info["rotation_segments"])
        self.rot_start = info["rotation_offset"] if self.segments else None
        self.rot_frames = info["frames"] * info["rotation_ratio"] if self.segments else 0
        self.values = _parameter_values(data, self.param_start, self.data_start)
        """``{(GROUP, NAME): (byte offset of the value, type)}``."""


def _parameter_values(data: bytes, start: int, end: int) -> dict[tuple[str, str], tuple[int, int]]:
    """``{(GROUP, NAME): (byte offset of the value, type)}`` of the parameter records."""
    groups: dict[int, str] = {}
    found: list[tuple[int, str, int, int]] = []
    pos = start + 4
    while pos + 2 <= end:
        nlen = abs(struct.unpack_from("b", data, pos)[0])
        gid = struct.unpack_from("b", data, pos + 1)[0]
        if nlen == 0:
            break
        name = data[pos + 2 : pos + 2 + nlen].decode("latin-1").upper()
        link = pos + 2 + nlen
        nxt = struct.unpack_from("<h", data, link)[0]
        if gid > 0:
            q = link + 2
            ptype = struct.unpack_from("b", data, q)[0]
            ndim = data[q + 1]
            found.append((gid, name, q + 2 + ndim, ptype))
        elif gid < 0:
            groups[-gid] = name
        if nxt <= 0:
            break
        pos = link + nxt
    return {(groups.get(g, f"#{g}"), name): (off, t) for g, name, off, t in found}


def _f32(value: float, processor: int) -> bytes:
    if processor == 86:
        return struct.pack(">f", value)
    if processor == 85:  # DEC: ×4 and the 16-bit words swapped
        raw = struct.pack("<f", value * 4.0 if math.isfinite(value) else value)
        return raw[2:4] + raw[0:2]
    return struct.pack("<f", value)


def _truncate(b: bytearray, lay: C3DLayout, rnd: random.Random) -> None:
    at = rnd.choice([rnd.randrange(len(b)), rnd.randrange(lay.data_start, len(b))])
    del b[at:]


def _flip(b: bytearray, lay: C3DLayout, rnd: random.Random) -> None:
    lo, hi = rnd.choice([(0, 512), (lay.param_start, lay.param_end), (lay.data_start, len(b))])
    for _ in range(rnd.randint(1, 4)):
        b[rnd.randrange(lo, max(hi, lo + 1))] ^= rnd.randint(1, 255)


def _span(lay: C3DLayout, rnd: random.Random) -> int:
    sizes = [1, 2, lay.word, 512]
    if lay.frame_bytes:
        sizes += [lay.frame_bytes, 4 * lay.word]
    if lay.segments:
        sizes += [68, 64, 68 * lay.segments]
    return rnd.choice(sizes)


def _drop(b: bytearray, lay: C3DLayout, rnd: random.Random) -> None:
    at = rnd.randrange(lay.data_start, len(b))
    del b[at : at + _span(lay, rnd)]


def _duplicate(b: bytearray, lay: C3DLayout, rnd: random.Random) -> None:
    at = rnd.randrange(lay.data_start, len(b))
    n = _span(lay, rnd)
    b[at:at] = b[at : at + n]


def _data_word(lay: C3DLayout, rnd: random.Random) -> int:
    n = (lay.size - lay.data_start) // lay.word
    return lay.data_start + rnd.randrange(max(n, 1)) * lay.word


def _nan_inf(b: bytearray, lay: C3DLayout, rnd: random.Random) -> None:
    for _ in range(rnd.randint(1, 8)):
        at = _data_word(lay, rnd)
        if lay.float:
            b[at : at + 4] = _f32(rnd.choice([math.nan, math.inf, -math.inf, 3e38]), lay.processor)
        else:
            b[at : at + 2] = struct.pack("<h", rnd.choice([-32768, 32767]))


def _bad_matrix(rnd: random.Random) -> np.ndarray:
    """A 3×3 that is not a rotation: a reflection, a scaled or sheared rotation, zeros, random."""
    q = np.array([rnd.uniform(-1.0, 1.0) for _ in range(4)])
    norm = np.linalg.norm(q)
    w, x, y, z = q / norm if 1e-6 < norm < 1e6 else (1.0, 0.0, 0.0, 0.0)
    r = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    kind = rnd.choice(["reflection", "scaled", "shear", "zeros", "random", "singular", "nonfinite"])
    if kind == "reflection":
        return -r  # determinant -1
    if kind == "scaled":
        return r * rnd.choice([0.5, 1.01, 2.0, 1e6])
    if kind == "shear":
        s = np.eye(3)
        s[0, 1] = rnd.uniform(0.05, 1.0)
        return r @ s
    if kind == "zeros":
        return np.zeros((3, 3))
    if kind == "singular":
        r[:, 2] = r[:, 0]
        return r
    if kind == "nonfinite":
        r[rnd.randrange(3), rnd.randrange(3)] = rnd.choice([math.inf, -math.inf, math.nan])
        return r
    return np.array([[rnd.uniform(-2, 2) for _ in range(3)] for _ in range(3)])


def _non_rotation(b: bytearray, lay: C3DLayout, rnd: random.Random) -> None:
    if not lay.segments or not lay.float:
        return _nan_inf(b, lay, rnd)
    for _ in range(rnd.choice([1, 1, 2, 5])):
        f = rnd.randrange(lay.rot_frames)
        s = rnd.randrange(lay.segments)
        base = lay.rot_start + (f * lay.segments + s) * 68
        m = _bad_matrix(rnd)
        for row in range(3):
            for col in range(3):  # column-major 4×4
                at = base + (col * 4 + row) * 4
                b[at : at + 4] = _f32(float(m[row, col]), lay.processor)
    return None


def _scale(b: bytearray, lay: C3DLayout, rnd: random.Random) -> None:
    value = rnd.choice([math.nan, math.inf, -math.inf, 0.0, -0.0, 1e-40])
    targets = [12] + [
        off for (_, name), (off, t) in lay.values.items() if "SCALE" in name and t == 4
    ]
    at = rnd.choice(targets)
    b[at : at + 4] = _f32(value, lay.processor)


def _parameter_blocks(b: bytearray, lay: C3DLayout, rnd: random.Random) -> None:
    """The header's parameter-block count made smaller or larger than the records take."""
    at = lay.param_start + 2
    b[at] = max(0, min(255, b[at] + rnd.choice([-3, -2, -1, 1, 2, 50])))


def _counts(b: bytearray, lay: C3DLayout, rnd: random.Random) -> None:
    """A count in the header or a parameter (USED, FRAMES, DATA_START, RATIO) set to another value."""
    names = {"USED", "FRAMES", "DATA_START", "RATIO", "RATE"}
    targets = [(off, t) for (_, name), (off, t) in lay.values.items() if name in names]
    targets += [(2, 2), (4, 2), (6, 2), (8, 2), (16, 2)]
    off, t = rnd.choice(targets)
    if t == 4:
        b[off : off + 4] = _f32(rnd.choice([0.0, -1.0, 1e9, math.nan]), lay.processor)
    elif t == 2:
        b[off : off + 2] = struct.pack(
            "<H", rnd.choice([0, 1, 2, 255, 65535, rnd.randrange(65536)])
        )
    elif t == 1:
        b[off] = rnd.randrange(256)


C3D_KINDS: dict[str, Callable[[bytearray, C3DLayout, random.Random], None]] = {
    "truncate": _truncate,
    "flip": _flip,
    "drop": _drop,
    "duplicate": _duplicate,
    "nan_inf": _nan_inf,
    "non_rotation": _non_rotation,
    "scale": _scale,
    "parameter_blocks": _parameter_blocks,
    "counts": _counts,
}
"""The C3D mutation kinds, by name."""


def mutate_c3d(
    data: bytes, rnd: random.Random, *, kind: str | None = None, layout: C3DLayout | None = None
) -> tuple[str, bytes]:
    """A damaged copy of a C3D: (the kind drawn, the bytes)."""
    lay = layout or C3DLayout(data)
    kind = kind or rnd.choice(list(C3D_KINDS))
    b = bytearray(data)
    C3D_KINDS[kind](b, lay, rnd)
    return kind, bytes(b)


# ---------------------------------------------------------------------------------------------
# BVH


def _bvh_lines(data: bytes) -> tuple[list[bytes], int]:
    lines = data.splitlines(keepends=True)
    motion = next((i for i, ln in enumerate(lines) if ln.strip().upper() == b"MOTION"), len(lines))
    return lines, motion


def _bvh_data_line(lines: list[bytes], motion: int, rnd: random.Random) -> int:
    first = min(motion + 3, len(lines) - 1)
    return rnd.randrange(max(first, 0), len(lines)) if lines else 0


def _b_truncate(data: bytes, rnd: random.Random) -> bytes:
    return data[: rnd.randrange(len(data) + 1)]


def _b_flip(data: bytes, rnd: random.Random) -> bytes:
    b = bytearray(data)
    for _ in range(rnd.randint(1, 4)):
        if b:
            b[rnd.randrange(len(b))] ^= rnd.randint(1, 255)
    return bytes(b)


def _b_bytes(data: bytes, rnd: random.Random) -> bytes:
    b = bytearray(data)
    at = rnd.randrange(len(b) + 1)
    if rnd.random() < 0.5:
        del b[at : at + rnd.randint(1, 8)]
    else:
        b[at:at] = rnd.choice([b"\n", b" ", b"-", b".", b"e", b"1", b"{", b"}", b"\r", b"\x00"])
    return bytes(b)


def _b_drop_line(data: bytes, rnd: random.Random) -> bytes:
    lines, motion = _bvh_lines(data)
    i = _bvh_data_line(lines, motion, rnd) if rnd.random() < 0.7 else rnd.randrange(len(lines))
    del lines[i]
    return b"".join(lines)


def _b_duplicate_line(data: bytes, rnd: random.Random) -> bytes:
    lines, motion = _bvh_lines(data)
    i = _bvh_data_line(lines, motion, rnd) if rnd.random() < 0.7 else rnd.randrange(len(lines))
    lines.insert(i, lines[i])
    return b"".join(lines)


def _b_nan_inf(data: bytes, rnd: random.Random) -> bytes:
    lines, motion = _bvh_lines(data)
    i = _bvh_data_line(lines, motion, rnd)
    tokens = lines[i].split(b" ")
    k = rnd.randrange(len(tokens))
    end = tokens[k][len(tokens[k].rstrip()) :]
    tokens[k] = (
        rnd.choice([b"nan", b"NaN", b"inf", b"-inf", b"1e309", b"-1e999", b"Infinity"]) + end
    )
    lines[i] = b" ".join(tokens)
    return b"".join(lines)


BVH_KINDS: dict[str, Callable[[bytes, random.Random], bytes]] = {
    "truncate": _b_truncate,
    "flip": _b_flip,
    "bytes": _b_bytes,
    "drop_line": _b_drop_line,
    "duplicate_line": _b_duplicate_line,
    "nan_inf": _b_nan_inf,
}
"""The BVH mutation kinds, by name."""


def mutate_bvh(data: bytes, rnd: random.Random, *, kind: str | None = None) -> tuple[str, bytes]:
    """A damaged copy of a BVH: (the kind drawn, the bytes)."""
    kind = kind or rnd.choice(list(BVH_KINDS))
    return kind, BVH_KINDS[kind](data, rnd)
