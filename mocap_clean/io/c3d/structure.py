"""C3D binary layout: the header and parameter section walked with bounds checks before ezc3d
sees a file, and the sizes they declare.
"""

from __future__ import annotations

import math
import os
import struct
import warnings
from pathlib import Path
from typing import Any

from ...errors import MocapWarning, ParseError

#: The C3D header counts frames in 16 bits; ezc3d silently truncates longer files on write.
MAX_C3D_FRAMES = 65_535

#: Analog subframes ezc3d may allocate for a file without analog channels (it takes about a
#: second per 10⁶; real files have at most a few hundred per frame).
_MAX_ANALOG_SUBFRAMES = 10_000_000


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
    declared_end = poff + nblocks * 512
    if nblocks < 1 or declared_end > n:
        raise ParseError(
            f"truncated C3D: the parameter section ({nblocks} blocks) ends at byte {declared_end}, "
            f"the file has {n}",
            file=p,
        )
    # Some exporters (Theia3D) declare fewer parameter blocks than their records take; ezc3d
    # follows the records' links instead. Records are allowed up to the data section (or the end
    # of the file), and a file whose records do run past the declared blocks is read with a warning.
    dstart_block = _uint16(b, 16, big)
    pend = n
    if (dstart_block - 1) * 512 >= declared_end:
        pend = min(n, (dstart_block - 1) * 512)
    groups: dict[int, str] = {}
    last_end = poff + 4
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
        last_end = end
        if nxt == 0:
            break
        new = off_pos + nxt
        if new < end or new > pend:
            raise corrupt(
                f"record {name} links to byte {new}, inside or past its own data", off_pos
            )
        pos = new
    params = {(groups.get(gid, f"#{gid}"), name): (t, d, v) for gid, name, t, d, v in raw_params}
    if last_end > declared_end:
        warnings.warn(
            MocapWarning(
                f"the parameter records run to byte {last_end}, past the {nblocks} parameter "
                f"blocks the header declares (byte {declared_end}); read as the records link them",
                file=p,
            ),
            stacklevel=2,
        )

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
        frames = pframes  # ezc3d reads POINT:FRAMES frames whatever the header's range says
    if math.isnan(scale) or (scale >= 0 and (math.isinf(scale) or scale == 0)):
        # NaN leaves the storage (float or integer) unknown; 0 or ±Inf would scale every
        # integer value to 0 or Inf.
        raise ParseError(f"corrupt C3D: the point scale factor is {scale}", file=p)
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
    # ezc3d reads ANALOG:RATE / POINT:RATE samples of each channel per frame, not the header's
    # count, and allocates them even without channels: an inconsistent rate would have it read the
    # data misaligned, or allocate without bound (a hang).
    arate, prate = pfloat("ANALOG", "RATE"), pfloat("POINT", "RATE")
    if arate is not None and prate is not None and (arate != 0 or nanalog):
        ok = math.isfinite(arate) and math.isfinite(prate) and prate > 0 and arate >= 0
        per_frame = arate / prate if ok else math.nan
        rates = f"ANALOG:RATE {arate:g} / POINT:RATE {prate:g}"
        if analog_used and (
            not math.isfinite(per_frame) or round(per_frame) * analog_used != nanalog
        ):
            raise ParseError(
                f"corrupt C3D: {rates} × {analog_used} channels does not give the {nanalog} "
                "analog samples per frame of the header",
                file=p,
            )
        if not analog_used and not (per_frame * max(frames, 1) <= _MAX_ANALOG_SUBFRAMES):
            raise ParseError(
                f"corrupt C3D: {rates} asks for {per_frame:g} analog samples per frame "
                f"(over {frames} frames) with no analog channel",
                file=p,
            )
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
