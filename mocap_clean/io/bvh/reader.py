"""BVH reading: the file split into header and MOTION block, and :func:`read_bvh`, which builds
the Motion and the raw data a lossless write needs.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...errors import MocapError, ParseError
from ...motion import Motion
from .euler import _quaternions
from .header import _Joint, _parse_header
from .motion_block import _parse_body

#: bytes read to find the header before the MOTION block is read on its own
_HEAD = 1 << 16


def _read_parts(p: Path) -> tuple[dict[str, Any], bytes, bytes]:
    """Parse the header; return it with the header bytes and the MOTION block bytes.

    The header is parsed from the first 64 kB when it fits there, and the MOTION block is then
    read on its own (no copy of a large file); otherwise, and for every error, from the whole file.
    """
    try:
        with open(p, "rb") as f:
            head = f.read(_HEAD)
            if len(head) == _HEAD and b"\x00" not in head:
                try:
                    info = _parse_header(head, p)
                except ParseError:
                    info = None
                if info is not None and head[info["end"] - 1 : info["end"]] == b"\n":
                    f.seek(info["end"])
                    body = f.read()
                    nul = body.find(b"\x00")
                    if nul >= 0:
                        raise ParseError(
                            "binary file (NUL byte), not a BVH text file",
                            file=p,
                            line=info["lines"] + body.count(b"\n", 0, nul) + 1,
                        )
                    return info, head[: info["end"]], body
            data = head + f.read() if len(head) == _HEAD else head
    except FileNotFoundError:
        raise MocapError("file not found", file=p) from None
    except IsADirectoryError:
        raise MocapError("is a folder, expected a BVH file", file=p) from None
    except OSError as exc:
        raise MocapError(f"cannot read: {exc.strerror}", file=p) from None
    if not data or data.isspace():
        raise ParseError("empty file", file=p, line=1)
    nul = data.find(b"\x00")
    if nul >= 0:
        raise ParseError(
            "binary file (NUL byte), not a BVH text file",
            file=p,
            line=data.count(b"\n", 0, nul) + 1,
        )
    info = _parse_header(data, p)
    return info, data[: info["end"]], data[info["end"] :]


def read_bvh(path: str | os.PathLike[str]) -> Motion:
    """Read a BVH file into a :class:`~mocap_clean.Motion` (``format="bvh"``).

    Parameters
    ----------
    path : path-like
        The ``.bvh`` file.

    Returns
    -------
    Motion
        ``joint_names`` in file order (End Sites are not joints; their offsets are in
        ``end_sites``), ``values`` ``(F, C)`` float64 — the channel table exactly as read (degrees
        for rotations, file units for positions), ``rotation_columns`` ``(J, 3)``,
        ``rotation_orders`` (intrinsic, from the order of the joint's rotation channels:
        ``Zrotation Xrotation Yrotation`` → ``"ZXY"``; ``None`` for a joint without rotation
        channels, whose quaternion is the identity), ``quaternions`` ``(F, J, 4)`` scalar first,
        sign-continuous along time, ``valid`` all True. ``raw`` holds ``header`` (the exact text
        before the numbers), ``body`` (the MOTION block bytes), ``row_starts`` ``(F + 1,)`` (byte
        offset of each frame row in ``body``, then ``len(body)``), ``newline``,
        ``frame_time_text``, ``frames_span`` (character span of the frame count in ``header``).

    Raises
    ------
    MocapError
        The file does not exist or is a folder.
    ParseError
        The file is not a readable BVH; the message names the file and the line.
    """
    p = Path(path)
    info, header_bytes, body = _read_parts(p)
    header = header_bytes.decode("utf-8")
    first_eol = header_bytes.find(b"\n")
    newline = "\r\n" if first_eol > 0 and header_bytes[first_eol - 1] == 13 else "\n"
    n_frames, frames_line, fb0, fb1 = info["frames"]
    frames_span = (len(header_bytes[:fb0].decode("utf-8")), len(header_bytes[:fb1].decode("utf-8")))

    nodes: list[_Joint] = info["joints"]
    joint_ids = [i for i, nd in enumerate(nodes) if not nd.end_site]
    new_index = {old: new for new, old in enumerate(joint_ids)}
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    orders: list[str | None] = []
    rot_cols = np.full((len(joint_ids), 3), -1, dtype=np.int64)
    end_sites: dict[int, NDArray[np.float64]] = {}
    col = 0
    for old, nd in enumerate(nodes):
        if nd.end_site:
            end_sites.setdefault(new_index[nd.parent], np.asarray(nd.offset, dtype=np.float64))
            continue
        j = new_index[old]
        names.append(nd.name)
        parents.append(-1 if nd.parent < 0 else new_index[nd.parent])
        offsets.append(nd.offset or [0.0, 0.0, 0.0])
        chans = tuple(nd.channels or ())
        channels.append(chans)
        rc = [col + k for k, c in enumerate(chans) if c.endswith("rotation")]
        if rc:
            rot_cols[j] = rc
            orders.append("".join(chans[k - col][0] for k in rc))
        else:
            orders.append(None)
        col += len(chans)
    n_channels = col
    if n_channels == 0:
        raise ParseError("the skeleton declares no channels", file=p, line=frames_line)

    values, row_starts = _parse_body(body, n_channels, n_frames, info["lines"] + 1, frames_line, p)
    quats = _quaternions(values, rot_cols, orders)
    return Motion(
        joint_names=names,
        parents=np.asarray(parents, dtype=np.int64),
        quaternions=quats,
        frame_time=info["frame_time"],
        offsets=np.asarray(offsets, dtype=np.float64).reshape(-1, 3),
        channels=channels,
        rotation_orders=orders,
        end_sites=end_sites,
        valid=np.ones(quats.shape[:2], dtype=bool),
        values=values,
        rotation_columns=rot_cols,
        path=p,
        format="bvh",
        raw={
            "header": header,
            "body": body,
            "row_starts": row_starts,
            "newline": newline,
            "frame_time_text": info["frame_time_text"],
            "frames_span": frames_span,
            "n_frames_file": n_frames,
        },
    )
