"""BVH header: the HIERARCHY (joints, OFFSET, CHANNELS) and the ``Frames:`` / ``Frame Time:``
lines, parsed and checked line by line.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import ParseError

#: lower-case channel name → (canonical name, axis, is_rotation)
_CHANNELS: dict[str, tuple[str, str, bool]] = {
    f"{a.lower()}{kind}": (f"{a}{kind}", a, kind == "rotation")
    for a in "XYZ"
    for kind in ("position", "rotation")
}
_VALID_ORDERS = frozenset(
    a + b + c for a in "XYZ" for b in "XYZ" for c in "XYZ" if a != b and b != c
)

_FRAMES_RE = re.compile(r"Frames\s*:\s*(\S*)\s*$")
_FRAME_TIME_RE = re.compile(r"Frame\s+Time\s*:\s*(\S*)\s*$", re.IGNORECASE)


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
