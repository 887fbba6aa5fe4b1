"""BVH MOTION block: the frame rows tokenised and read as numbers (vectorised fast path, and the
slow walk that names the first bad line and token).
"""

from __future__ import annotations

import io
import warnings
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ...errors import ParseError

#: MOTION block chunk size for the vectorised pass (bytes); bounds the temporary arrays.
_CHUNK = 1 << 22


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
