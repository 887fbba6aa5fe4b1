"""BVH reader and writer: own parser, vectorised over the MOTION block, lossless round trip.

Reading keeps what a writer needs to reproduce the file: the header text exactly as read (HIERARCHY,
``MOTION``, ``Frames:`` and ``Frame Time:`` lines), the MOTION block as its original bytes, and the
byte offset of every frame row in it. A write of an unmodified motion is therefore the input file
byte for byte; a write after :meth:`Motion.replace_rotations` splices new text into the changed
rotation cells only, so every other value keeps its original text and every separator stays as it
was.

Reading
    The header is parsed line by line (names may hold spaces and colons; keywords, braces,
    OFFSET and CHANNELS are checked as they come). The MOTION block is read in one call to
    ``np.loadtxt`` (numpy's C reader: every field must be a number, every row as wide as the
    first) plus one vectorised pass over its newlines for the row offsets; only if that fails is
    the block walked again, chunk by chunk and then line by line, to name the first bad line and
    token. Euler angles become quaternions in closed form, in blocks of frames.

Line endings
    Lines end at ``\\n``; a ``\\r`` before it belongs to the line ending. Everything read is written
    back with its own line ending (a file with mixed endings keeps them mixed). Only where the
    writer has to add a line break — a row that was the file's last line without a newline written
    before another row, or a file written from scratch — it uses ``raw["newline"]`` (the ending of
    the file's first line) or ``"\\n"`` for a new file.

Errors are :class:`~mocap_clean.errors.ParseError` naming the file and the 1-based line.
"""

from __future__ import annotations

import io
import itertools
import os
import re
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rigidmap import quaternion as Q

from ..errors import MocapError, ParseError
from ..motion import Motion
from .atomic import atomic_path, check_not_input

__all__ = ["read_bvh", "write_bvh"]

#: lower-case channel name → (canonical name, axis, is_rotation)
_CHANNELS: dict[str, tuple[str, str, bool]] = {
    f"{a.lower()}{kind}": (f"{a}{kind}", a, kind == "rotation")
    for a in "XYZ"
    for kind in ("position", "rotation")
}
_VALID_ORDERS = frozenset(
    a + b + c for a in "XYZ" for b in "XYZ" for c in "XYZ" if a != b and b != c
)

#: MOTION block chunk size for the vectorised pass (bytes); bounds the temporary arrays.
_CHUNK = 1 << 22
#: writer gather block (bytes) and the segment length written straight from the source.
_WCHUNK = 1 << 20
_BIG = 1 << 16
#: bytes read to find the header before the MOTION block is read on its own
_HEAD = 1 << 16
_FRAMES_RE = re.compile(r"Frames\s*:\s*(\S*)\s*$")
_FRAME_TIME_RE = re.compile(r"Frame\s+Time\s*:\s*(\S*)\s*$", re.IGNORECASE)


# ---------------------------------------------------------------------------------------- reading
class _Joint:
    __slots__ = ("channels", "end_site", "line", "name", "offset", "parent")

    def __init__(self, name: str, parent: int, line: int, end_site: bool = False) -> None:
        self.name = name
        self.parent = parent
        self.line = line
        self.end_site = end_site
        self.offset: list[float] | None = None
        self.channels: list[str] | None = None


def _header_lines(data: bytes) -> Any:
    """Yield ``(line_number, start, end_of_content, end_with_newline)`` for each line of ``data``."""
    pos = 0
    n = len(data)
    number = 0
    while pos < n:
        number += 1
        nl = data.find(b"\n", pos)
        stop = n if nl < 0 else nl + 1
        content_end = nl if nl >= 0 else n
        if content_end > pos and data[content_end - 1 : content_end] == b"\r":
            content_end -= 1
        yield number, pos, content_end, stop
        pos = stop


def _float(text: str, what: str, path: Path, line: int) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ParseError(f"bad {what}: {text!r} is not a number", file=path, line=line) from None
    if not np.isfinite(v) or "_" in text:
        raise ParseError(f"bad {what}: {text!r} is not a finite number", file=path, line=line)
    return v


def _parse_header(data: bytes, path: Path) -> dict[str, Any]:
    """Parse HIERARCHY … ``Frame Time:``; return the skeleton and where the numbers begin."""
    joints: list[_Joint] = []
    stack: list[_Joint] = []
    state = "start"  # start → roots → (block) → motion → frames → frame_time
    pending: _Joint | None = None  # a ROOT/JOINT/End Site waiting for its "{"
    frames_info: tuple[int, int, int, int] | None = None  # (n, line, byte start, byte end)
    last_line = 0
    for number, start, cend, stop in _header_lines(data):
        last_line = number
        raw = data[start:cend]
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError:
            raise ParseError(
                "not a text file (bytes that are not UTF-8; a binary file?)", file=path, line=number
            ) from None
        if number == 1:
            text = text.lstrip("\ufeff")
        s = text.strip()
        if not s:
            continue
        if state == "start":
            if s != "HIERARCHY":
                hint = (
                    " (lines must end in LF or CRLF; CR-only files are not read)"
                    if "\r" in s
                    else ""
                )
                raise ParseError(
                    f"expected 'HIERARCHY', found {s[:40]!r}{hint}", file=path, line=number
                )
            state = "roots"
            continue
        if state == "motion":
            m = _FRAMES_RE.match(s)
            if not m:
                raise ParseError(
                    f"expected 'Frames: N' after MOTION, found {s[:40]!r}", file=path, line=number
                )
            ftext = m.group(1)
            if not ftext.isdigit() or not ftext.isascii():
                raise ParseError(
                    f"bad frame count {ftext!r}: expected a whole number", file=path, line=number
                )
            # byte offset of the count in the file (the count is the line's last token)
            at = text.rstrip().rindex(ftext)
            b0 = start + len(text[:at].encode("utf-8"))
            frames_info = (int(ftext), number, b0, b0 + len(ftext))
            state = "frames"
            continue
        if state == "frames":
            m = _FRAME_TIME_RE.match(s)
            if not m:
                raise ParseError(
                    f"expected 'Frame Time: T' after 'Frames:', found {s[:40]!r}",
                    file=path,
                    line=number,
                )
            ft_text = m.group(1)
            frame_time = _float(ft_text, "frame time", path, number)
            if frame_time <= 0.0:
                raise ParseError(
                    f"bad frame time {ft_text!r}: must be positive", file=path, line=number
                )
            assert frames_info is not None
            return {
                "joints": joints,
                "end": stop,
                "lines": number,
                "frames": frames_info,
                "frame_time": frame_time,
                "frame_time_text": ft_text,
            }
        # ----- hierarchy
        words = s.split(None, 1)
        key = words[0]
        rest = words[1].strip() if len(words) > 1 else ""
        if pending is not None:
            if s != "{":
                raise ParseError(
                    f"expected '{{' to open {pending.name!r}, found {s[:40]!r}",
                    file=path,
                    line=number,
                )
            stack.append(pending)
            pending = None
            continue
        opens = False
        if key in ("ROOT", "JOINT") or (key == "End" and rest.lower().startswith("site")):
            if rest.endswith("{"):
                rest = rest[:-1].rstrip()
                opens = True
            if key == "End":
                if rest.lower() != "site":
                    raise ParseError(
                        f"expected 'End Site', found {s[:40]!r}", file=path, line=number
                    )
                if not stack:
                    raise ParseError("End Site outside a joint", file=path, line=number)
                if stack[-1].end_site:
                    raise ParseError("End Site inside an End Site", file=path, line=number)
                _check_complete(stack[-1], path, number)
                node = _Joint("End Site", joints.index(stack[-1]), number, end_site=True)
            else:
                if not rest:
                    raise ParseError(f"{key} without a name", file=path, line=number)
                if key == "ROOT":
                    if stack:
                        raise ParseError(
                            f"ROOT {rest!r} inside joint {stack[-1].name!r} (unbalanced braces?)",
                            file=path,
                            line=number,
                        )
                    parent = -1
                else:
                    if not stack:
                        raise ParseError(
                            f"JOINT {rest!r} outside a ROOT block (unbalanced braces?)",
                            file=path,
                            line=number,
                        )
                    if stack[-1].end_site:
                        raise ParseError(
                            f"JOINT {rest!r} inside an End Site", file=path, line=number
                        )
                    _check_complete(stack[-1], path, number)
                    parent = joints.index(stack[-1])
                node = _Joint(rest, parent, number)
            joints.append(node)
            if opens:
                stack.append(node)
            else:
                pending = node
            continue
        if set(s) <= {"{", "}", " ", "\t"}:
            for ch in s:
                if ch == "{":
                    raise ParseError(
                        "'{' without a ROOT, JOINT or End Site", file=path, line=number
                    )
                if ch == "}":
                    if not stack:
                        raise ParseError(
                            "unbalanced braces: '}' closes nothing", file=path, line=number
                        )
                    _check_complete(stack[-1], path, number)
                    stack.pop()
            continue
        if key == "OFFSET":
            if not stack:
                raise ParseError("OFFSET outside a joint block", file=path, line=number)
            node = stack[-1]
            if node.offset is not None:
                raise ParseError(f"second OFFSET for {node.name!r}", file=path, line=number)
            parts = rest.split()
            if len(parts) != 3:
                raise ParseError(
                    f"bad OFFSET: expected 3 numbers, found {len(parts)}", file=path, line=number
                )
            node.offset = [_float(p, "OFFSET", path, number) for p in parts]
            continue
        if key == "CHANNELS":
            if not stack:
                raise ParseError("CHANNELS outside a joint block", file=path, line=number)
            node = stack[-1]
            if node.end_site:
                raise ParseError("CHANNELS in an End Site", file=path, line=number)
            if node.channels is not None:
                raise ParseError(f"second CHANNELS for {node.name!r}", file=path, line=number)
            parts = rest.split()
            if not parts or not parts[0].isdigit() or not parts[0].isascii():
                raise ParseError(
                    "bad CHANNELS: expected a count then channel names", file=path, line=number
                )
            count = int(parts[0])
            names = parts[1:]
            if count != len(names):
                raise ParseError(
                    f"CHANNELS says {count} but lists {len(names)} names", file=path, line=number
                )
            canon = []
            for nm in names:
                if nm.lower() not in _CHANNELS:
                    raise ParseError(
                        f"unknown channel name {nm!r} for {node.name!r} "
                        "(expected X/Y/Z + position/rotation)",
                        file=path,
                        line=number,
                    )
                canon.append(_CHANNELS[nm.lower()][0])
            rot = "".join(c[0] for c in canon if c.endswith("rotation"))
            pos = [c for c in canon if c.endswith("position")]
            if rot and rot not in _VALID_ORDERS:
                raise ParseError(
                    f"joint {node.name!r}: rotation channels {rot!r} are not an Euler order "
                    "(expected three rotation channels such as ZXY or ZXZ)",
                    file=path,
                    line=number,
                )
            if len(set(pos)) != len(pos):
                raise ParseError(
                    f"joint {node.name!r}: a position channel is listed twice",
                    file=path,
                    line=number,
                )
            node.channels = canon
            continue
        if key == "MOTION":
            if s != "MOTION":
                raise ParseError(f"expected 'MOTION', found {s[:40]!r}", file=path, line=number)
            _check_closed(pending, stack, "before MOTION", path, number)
            if not joints:
                raise ParseError("MOTION before any ROOT", file=path, line=number)
            state = "motion"
            continue
        if key in ("Frames:", "Frames") or s.lower().startswith("frame time"):
            raise ParseError(f"{key!r} before MOTION", file=path, line=number)
        if key == "HIERARCHY":
            raise ParseError("second HIERARCHY", file=path, line=number)
        if not stack and state == "roots":
            raise ParseError(
                f"expected 'ROOT' or 'MOTION', found {s[:40]!r}", file=path, line=number
            )
        raise ParseError(f"unexpected line {s[:40]!r}", file=path, line=number)
    # ran out of lines
    line = max(last_line, 1)
    if state == "start":
        raise ParseError("empty file (no 'HIERARCHY')", file=path, line=line)
    if state == "roots" and not joints:
        raise ParseError("missing 'ROOT' after HIERARCHY", file=path, line=line)
    if state == "roots":
        _check_closed(pending, stack, "at the end of the file", path, line)
        raise ParseError("missing 'MOTION' section", file=path, line=line)
    if state == "motion":
        raise ParseError("missing 'Frames:' after MOTION", file=path, line=line)
    raise ParseError("missing 'Frame Time:' after 'Frames:'", file=path, line=line)


def _check_closed(
    pending: _Joint | None, stack: list[_Joint], where: str, path: Path, line: int
) -> None:
    """Every ROOT/JOINT/End Site block must be closed ``where`` ("before MOTION", ...)."""
    if pending is None and not stack:
        return
    node = pending or stack[-1]
    raise ParseError(
        f"unbalanced braces: block of {node.name!r} (line {node.line}) is not closed {where}",
        file=path,
        line=line,
    )


def _check_complete(node: _Joint, path: Path, line: int) -> None:
    """A block is being closed or given a child: it must have had its OFFSET (and CHANNELS)."""
    if node.offset is None:
        raise ParseError(f"{node.name!r} (line {node.line}) has no OFFSET", file=path, line=line)
    if not node.end_site and node.channels is None:
        raise ParseError(
            f"joint {node.name!r} (line {node.line}) has no CHANNELS", file=path, line=line
        )


def _line_error(body: bytes, a: int, b: int, n_channels: int, first_line: int, path: Path) -> None:
    """Slow path, only after the vectorised pass failed: find the first bad line in ``body[a:b]``."""
    for k, ln in enumerate(body[a:b].split(b"\n")):
        toks = ln.split()
        if not toks:
            continue
        line = first_line + k
        if len(toks) != n_channels:
            raise ParseError(
                f"expected {n_channels} numbers on this frame row, found {len(toks)}",
                file=path,
                line=line,
            )
        for t in toks:
            ok = True
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("error")
                    ok = np.fromstring(t, sep=" ").size == 1
            except (ValueError, DeprecationWarning):
                ok = False
            if not ok:
                shown = t[:40].decode("utf-8", "backslashreplace")
                raise ParseError(f"non-numeric value {shown!r}", file=path, line=line)
    raise ParseError(  # pragma: no cover - the fast path and this scan disagree
        "could not read the numbers in this part of the MOTION block", file=path, line=first_line
    )


def _scan_lines(
    u: NDArray[np.uint8], a: int, b: int
) -> tuple[NDArray[np.int64], NDArray[np.int32]]:
    """Start offsets (relative to ``a``) and token counts of the lines of ``u[a:b]``.

    ``a`` is a line start. Every byte ≤ 0x20 separates tokens here; ``np.fromstring`` rejects the
    control characters among them, which sends the chunk to the slow path that names the token.
    """
    c = u[a:b]
    ws = c <= 32
    start = np.empty(c.size, dtype=bool)
    start[0] = not ws[0]
    np.greater(ws[:-1], ws[1:], out=start[1:])
    line_begin = np.flatnonzero(c == 10)
    line_begin += 1
    line_begin = np.concatenate(([0], line_begin[line_begin < c.size]))
    counts = np.add.reduceat(start.view(np.uint8), line_begin, dtype=np.int32)
    return line_begin, counts


def _chunks(body: bytes) -> list[tuple[int, int]]:
    """``[a, b)`` ranges of ~``_CHUNK`` bytes that start and end at line boundaries."""
    n = len(body)
    out = []
    a = 0
    while a < n:
        b = body.find(b"\n", min(a + _CHUNK, n) - 1)
        b = n if b < 0 else b + 1
        out.append((a, b))
        a = b
    return out


def _parse_numbers(body: bytes) -> NDArray[np.float64] | None:
    """All numbers of ``body`` (one ``np.fromstring`` call), or None where it cannot read them."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            return np.fromstring(body, sep=" ")
    except (ValueError, DeprecationWarning):
        return None


def _row_starts(
    u: NDArray[np.uint8], chunks: list[tuple[int, int]], n_channels: int
) -> tuple[NDArray[np.int64], NDArray[np.int64]] | None:
    """Byte offset and line index of every non-blank line; None if one has not ``C`` tokens."""
    starts_l: list[NDArray[np.int64]] = []
    lines_l: list[NDArray[np.int64]] = []
    lines_before = 0
    for a, b in chunks:
        line_begin, counts = _scan_lines(u, a, b)
        nonblank = np.flatnonzero(counts)
        if (counts[nonblank] != n_channels).any():
            return None
        starts_l.append(line_begin[nonblank] + a)
        lines_l.append(nonblank + lines_before)
        lines_before += line_begin.size
    if not starts_l:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate(starts_l), np.concatenate(lines_l)


def _parse_body(
    body: bytes, n_channels: int, n_frames: int, first_line: int, frames_line: int, path: Path
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The frame rows: values ``(F, C)`` and each row's byte offset ``(F + 1,)`` (last = len(body)).

    Fast path: ``np.loadtxt`` (numpy's C reader; every field must be a whole number, every row
    the same width) reads the numbers in one call, and one vectorised pass over the newlines
    gives the row offsets — plus a token count per line when the block has blank lines. Only when
    that fails is the block walked chunk by chunk, then line by line, to name the first bad line
    and token. ``first_line`` is the file line number of ``body``'s first line.
    """
    u = np.frombuffer(body, dtype=np.uint8)
    n = u.size
    values: NDArray[np.float64] | None = None
    why = ""
    # Non-ASCII bytes go to the slow path: numpy's reader would take some of them for spaces.
    if body.isascii() and not body.isspace() and n:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                values = np.loadtxt(
                    io.BytesIO(body), dtype=np.float64, comments=None, ndmin=2, quotechar=None
                )
        except ValueError as exc:
            why = str(exc)
        if values is not None and values.shape[1] != n_channels:
            values = None
    elif not body.strip():
        values = np.zeros((0, n_channels))
    found = None
    if values is not None:
        nl = np.flatnonzero(u == 10)
        nl += 1
        begin = np.concatenate(([0], nl[nl < n]))
        if begin.size == values.shape[0]:
            found = (begin, np.arange(begin.size))
        else:  # blank lines: find the rows by their tokens
            found = _row_starts(u, _chunks(body), n_channels)
            if found is not None and found[0].size != values.shape[0]:
                found = None
    if found is None:
        lines_before = 0
        for a, b in _chunks(body):
            line_begin, counts = _scan_lines(u, a, b)
            bad = (counts[counts > 0] != n_channels).any()
            if counts.any() and not bad:
                vals = _parse_numbers(body[a:b])
                bad = vals is None or vals.size != int(counts.sum())
            if bad:
                _line_error(body, a, b, n_channels, first_line + lines_before, path)
            lines_before += line_begin.size
        raise ParseError(
            f"could not read the numbers of the MOTION block ({why or 'unreadable'})",
            file=path,
            line=first_line,
        )
    assert values is not None
    starts, line_idx = found
    rows = starts.size
    if rows != n_frames:
        where = f"; the last frame row is line {first_line + int(line_idx[-1])}" if rows else ""
        raise ParseError(
            f"'Frames: {n_frames}' but the MOTION block has {rows} frame rows{where}",
            file=path,
            line=frames_line,
        )
    if not np.isfinite(values).all():
        r, col = (int(i) for i in np.argwhere(~np.isfinite(values))[0])
        tok = body[starts[r] :].split(b"\n", 1)[0].split()[col]
        raise ParseError(
            f"value {tok[:40].decode('ascii', 'backslashreplace')!r} in column {col + 1} is not "
            "finite (NaN/inf)",
            file=path,
            line=first_line + int(line_idx[r]),
        )
    return values, np.append(starts, n).astype(np.int64)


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


# ---------------------------------------------------------------------------------------- writing
def _format_values(vals: NDArray[np.float64], precision: int | None) -> list[str]:
    """Text for new cell values: shortest round-trip (positional) or ``precision`` decimals."""
    if vals.size and not np.isfinite(vals).all():
        raise MocapError("cannot write non-finite channel values to BVH")
    if precision is not None:
        fmt = f"{{:.{int(precision)}f}}".format
        return list(map(fmt, vals.tolist()))
    out = list(map(repr, vals.tolist()))
    # repr uses exponent form below 1e-4 and from 1e16; BVH readers expect positional numbers.
    for k in [i for i, s in enumerate(out) if "e" in s]:
        out[k] = np.format_float_positional(vals[k], unique=True, trim="0")
    return out


def _token_bounds(
    u: NDArray[np.uint8], span_start: NDArray[np.int64], span_end: NDArray[np.int64], n_tok: int
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Byte offsets ``(k, n_tok)`` of the token starts and ends in each span of ``u``, vectorised."""
    k = span_start.size
    starts = np.empty((k, n_tok), dtype=np.int64)
    ends = np.empty((k, n_tok), dtype=np.int64)
    lens = span_end - span_start
    cum = np.concatenate(([0], np.cumsum(lens)))
    itype = np.int32 if u.size < 2**31 - 1 else np.int64
    i = 0
    while i < k:
        # rows [i, j) hold about _WCHUNK bytes
        j = max(i + 1, int(np.searchsorted(cum, cum[i] + _WCHUNK, side="right")) - 1)
        j = min(j, k)
        ln = lens[i:j]
        first = np.concatenate(([0], np.cumsum(ln)[:-1]))
        # consecutive spans (rows in file order) are read in place, others gathered
        contiguous = bool(np.array_equal(span_start[i + 1 : j], span_end[i : j - 1]))
        if contiguous:
            base = int(span_start[i])
            c = u[base : int(span_end[j - 1])]
        else:
            idx = np.repeat((span_start[i:j] - first).astype(itype), ln)
            idx += np.arange(idx.size, dtype=itype)
            c = u[idx]
        ws = c <= 32
        st = ~ws
        st[1:] &= ws[:-1]
        en = ~ws
        en[:-1] &= ws[1:]
        has = ln > 0
        st[first[has]] = ~ws[first[has]]
        last = first + ln - 1
        en[last[has]] = ~ws[last[has]]
        if contiguous:
            s_pos = np.flatnonzero(st) + base
            e_pos = np.flatnonzero(en) + (base + 1)
        else:
            s_pos = idx[np.flatnonzero(st)]
            e_pos = idx[np.flatnonzero(en)] + 1
        if s_pos.size != (j - i) * n_tok or e_pos.size != s_pos.size:
            raise MocapError("raw BVH data does not match its channel count (was raw edited?)")
        starts[i:j] = s_pos.reshape(j - i, n_tok)
        ends[i:j] = e_pos.reshape(j - i, n_tok)
        i = j
    return starts, ends


def _emit(
    f: Any, src: NDArray[np.uint8], seg_start: NDArray[np.int64], seg_len: NDArray[np.int64]
) -> None:
    """Write the concatenation of ``src[seg_start[i] : seg_start[i] + seg_len[i]]`` to ``f``."""
    keep = seg_len > 0
    seg_start = seg_start[keep]
    seg_len = seg_len[keep]
    if seg_start.size == 0:
        return
    # Merge segments that continue each other in the source (long unchanged stretches).
    brk = np.flatnonzero(seg_start[1:] != seg_start[:-1] + seg_len[:-1]) + 1
    heads = np.concatenate(([0], brk))
    seg_start = seg_start[heads]
    seg_len = np.add.reduceat(seg_len, heads)
    out_start = np.concatenate(([0], np.cumsum(seg_len)[:-1]))
    big = seg_len >= _BIG
    new = np.ones(seg_len.size, dtype=bool)
    new[1:] = big[1:] | big[:-1] | ((out_start[1:] // _WCHUNK) != (out_start[:-1] // _WCHUNK))
    groups = np.append(np.flatnonzero(new), seg_len.size)
    itype = np.int32 if src.size < 2**31 - 1 else np.int64
    ramp = np.arange(_WCHUNK + _BIG, dtype=itype)
    mv = memoryview(src)
    for g0, g1 in itertools.pairwise(groups.tolist()):
        if g1 - g0 == 1 and big[g0]:
            s = int(seg_start[g0])
            f.write(mv[s : s + int(seg_len[g0])])
            continue
        ln = seg_len[g0:g1]
        first = out_start[g0:g1] - out_start[g0]
        idx = np.repeat((seg_start[g0:g1] - first).astype(itype), ln)
        idx += ramp[: idx.size]
        f.write(src[idx])


def _write_preserving(motion: Motion, f: Any, precision: int | None) -> None:
    raw = motion.raw
    body: bytes = raw["body"]
    rs = np.asarray(raw["row_starts"], dtype=np.int64)
    n_orig = rs.size - 1
    fi = raw.get("frame_index")
    identity = fi is None
    fi = np.arange(n_orig) if fi is None else np.asarray(fi, dtype=np.int64).reshape(-1)
    nf = motion.n_frames
    if fi.size != nf or (nf and (fi.min() < 0 or fi.max() >= n_orig)):
        raise MocapError(
            f"raw BVH rows ({n_orig}, frame_index {fi.size}) do not match the motion's {nf} frames",
            file=motion.path,
        )
    if not identity:
        identity = bool(nf == n_orig and np.array_equal(fi, np.arange(n_orig)))
    values = motion.values
    n_ch = sum(len(c) for c in motion.channels)
    if values is None or values.shape != (nf, n_ch):
        raise MocapError(
            f"motion values {None if values is None else values.shape} do not match the BVH "
            f"header ({nf} frames × {n_ch} channels)",
            file=motion.path,
        )

    header: str = raw["header"]
    if nf != raw.get("n_frames_file", n_orig):
        a, b = raw["frames_span"]
        header = header[:a] + str(nf) + header[b:]
    f.write(header.encode("utf-8"))

    # The changed rotation cells: (output row, column), row-major.
    rc = motion.rotation_columns
    has_rot = (rc >= 0).all(axis=1)
    ch = motion.changed & has_rot[None, :]
    rr, jj = np.nonzero(ch)
    cell_r = np.repeat(rr, 3)
    cell_c = rc[jj].reshape(-1)
    if cell_r.size == 0 and identity:
        f.write(body)
        return
    order = np.lexsort((cell_c, cell_r))
    cell_r = cell_r[order]
    cell_c = cell_c[order]

    u = np.frombuffer(body, dtype=np.uint8)
    text = _format_values(values[cell_r, cell_c], precision)
    new_buf = "".join(text).encode("ascii")
    new_len = np.fromiter(map(len, text), dtype=np.int64, count=len(text))
    new_off = np.concatenate(([0], np.cumsum(new_len)[:-1])) + u.size
    nl_bytes = raw.get("newline", "\n").encode("ascii")
    nl_off = u.size + len(new_buf)
    src = np.concatenate((u, np.frombuffer(new_buf, np.uint8), np.frombuffer(nl_bytes, np.uint8)))

    # Token bounds of the changed cells, from the rows that hold them.
    rows_needed, inv = np.unique(cell_r, return_inverse=True)
    o_needed = fi[rows_needed]
    t_start, t_end = _token_bounds(u, rs[o_needed], rs[o_needed + 1], n_ch)
    c_start = t_start[inv, cell_c]
    c_end = t_end[inv, cell_c]

    # Per output row r with k changed cells: body pieces [row start, s1), [e1, s2), …,
    # [ek, row end) with the new texts between them (2k + 1 segments), then a line ending if
    # the row had none (the file's last line) and rows follow. Segment positions are computed,
    # not sorted: row r starts at seg0[r]; piece j at seg0 + 2j, new text j at seg0 + 2j + 1.
    row_start = rs[fi]
    row_end = rs[fi + 1]
    k_per_row = np.bincount(cell_r, minlength=nf)
    first_cell = np.cumsum(k_per_row) - k_per_row
    rank = np.arange(cell_r.size) - np.repeat(first_cell, k_per_row)
    needs_nl = (u[np.maximum(row_end - 1, 0)] != 10) & (np.arange(nf) < nf - 1)
    per_row = 2 * k_per_row + 1 + needs_nl
    seg0 = np.cumsum(per_row) - per_row
    total = int(per_row.sum())
    seg_start = np.empty(total, dtype=np.int64)
    seg_end = np.empty(total, dtype=np.int64)
    cell_seg = seg0[cell_r] + 2 * rank
    seg_start[seg0] = row_start
    seg_start[cell_seg + 2] = c_end
    seg_end[cell_seg] = c_start
    seg_end[seg0 + 2 * k_per_row] = row_end
    seg_start[cell_seg + 1] = new_off
    seg_end[cell_seg + 1] = new_off + new_len
    nl_seg = (seg0 + 2 * k_per_row + 1)[needs_nl]
    seg_start[nl_seg] = nl_off
    seg_end[nl_seg] = nl_off + len(nl_bytes)
    prefix = np.array([0], dtype=np.int64), np.array([rs[0] if n_orig else u.size], dtype=np.int64)
    _emit(
        f,
        src,
        np.concatenate((prefix[0], seg_start)),
        np.concatenate((prefix[1], seg_end - seg_start)),
    )


def _fresh_header(motion: Motion, channels: list[tuple[str, ...]], nl: str) -> str:
    children: dict[int, list[int]] = {}
    for j, p in enumerate(motion.parents.tolist()):
        children.setdefault(p, []).append(j)
    lines = ["HIERARCHY"]

    def fmt(v: NDArray[np.float64]) -> str:
        return " ".join(_format_values(np.asarray(v, dtype=np.float64), None))

    def emit(j: int, depth: int) -> None:
        pad = "\t" * depth
        kw = "ROOT" if motion.parents[j] < 0 else "JOINT"
        lines.append(f"{pad}{kw} {motion.joint_names[j]}")
        lines.append(pad + "{")
        lines.append(f"{pad}\tOFFSET {fmt(motion.offsets[j])}")
        lines.append(f"{pad}\tCHANNELS {len(channels[j])} {' '.join(channels[j])}".rstrip())
        for c in children.get(j, []):
            emit(c, depth + 1)
        if j in motion.end_sites:
            lines.extend([f"{pad}\tEnd Site", pad + "\t{"])
            lines.append(f"{pad}\t\tOFFSET {fmt(motion.end_sites[j])}")
            lines.append(pad + "\t}")
        lines.append(pad + "}")

    for r in children.get(-1, []):
        emit(r, 0)
    lines += ["MOTION", f"Frames: {motion.n_frames}", f"Frame Time: {motion.frame_time!r}"]
    return nl.join(lines) + nl


def _write_fresh(motion: Motion, f: Any, precision: int | None) -> None:
    """A BVH from the skeleton fields: the motion's channel table, or Euler angles from quaternions."""
    nl = "\n"
    nf, nj = motion.n_frames, motion.n_joints
    if (
        not np.all(np.diff(np.flatnonzero(motion.parents < 0)) >= 0)
        or (motion.parents >= np.arange(nj)).any()
    ):
        raise MocapError("parents must come before their children to write BVH", file=motion.path)
    n_ch = sum(len(c) for c in motion.channels)
    if motion.values is not None and motion.values.shape == (nf, n_ch) and n_ch > 0:
        channels = list(motion.channels)
        values = motion.values
    else:
        # Build a channel table: the root gets positions (zeros), every joint its rotation order.
        if not motion.valid.all():
            fr, jo = (int(i) for i in np.argwhere(~motion.valid)[0])
            raise MocapError(
                "BVH cannot hold gaps: fill or drop frames with missing rotations first",
                file=motion.path,
                frame=fr,
                joint=motion.joint_names[jo],
            )
        channels = []
        cols: list[NDArray[np.float64]] = []
        col = 0
        for j in range(nj):
            order = motion.rotation_orders[j] or "ZXY"
            chans: list[str] = []
            if motion.parents[j] < 0:
                chans += ["Xposition", "Yposition", "Zposition"]
                cols.append(np.zeros((nf, 3)))
                col += 3
            chans += [f"{a}rotation" for a in order]
            cols.append(Q.as_euler(motion.quaternions[:, j], order, degrees=True))
            col += 3
            channels.append(tuple(chans))
        values = np.concatenate(cols, axis=1) if cols else np.zeros((nf, 0))
        n_ch = col
    f.write(_fresh_header(motion, channels, nl).encode("utf-8"))
    if nf == 0:
        return
    text = _format_values(values.reshape(-1), precision)
    seps = np.full(nf * n_ch, " ", dtype=object)
    seps[n_ch - 1 :: n_ch] = nl
    f.write("".join(itertools.chain.from_iterable(zip(text, seps.tolist(), strict=True))).encode())


def write_bvh(
    motion: Motion,
    path: str | os.PathLike[str],
    *,
    overwrite: bool = False,
    precision: int | None = None,
) -> Path:
    """Write ``motion`` as BVH, atomically; returns the path written.

    A motion read by :func:`read_bvh` is written from its raw data: the header text exactly as read
    (the ``Frames:`` count corrected for a frame subset), every cell not in ``motion.changed``
    with its original text, and the rotation cells of changed (frame, joint) pairs as
    ``motion.values`` holds them — shortest round-trip text (float64 exact, positional
    notation), or ``precision`` digits after the decimal point. An unmodified motion is written
    back byte for byte. A motion without BVH raw data is written fresh from its skeleton fields and
    values (or from its quaternions, as Euler angles in each joint's order, ``"ZXY"`` by default).

    Parameters
    ----------
    motion : Motion
    path : path-like
        Output file; never one of the motion's inputs.
    overwrite : bool
        Replace an existing file.
    precision : int, optional
        Decimals for changed (or fresh) values instead of the shortest round-trip text.

    Raises
    ------
    MocapError
        The output exists (without ``overwrite``), is the input, or the motion cannot be written.
    """
    target = Path(path)
    check_not_input(target, [motion.path])
    if precision is not None and (int(precision) != precision or precision < 0):
        raise MocapError(f"precision must be a whole number ≥ 0, got {precision!r}", file=target)
    raw = motion.raw or {}
    preserving = all(k in raw for k in ("header", "body", "row_starts"))
    with atomic_path(target, overwrite=overwrite) as tmp, open(tmp, "wb") as f:
        if preserving:
            _write_preserving(motion, f, precision)
        else:
            _write_fresh(motion, f, precision)
    return target
