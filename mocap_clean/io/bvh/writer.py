"""BVH writing: :func:`write_bvh`, splicing changed cells into the original bytes, or a fresh file
from the skeleton fields.
"""

from __future__ import annotations

import itertools
import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from rigidmap import quaternion as Q

from ...errors import MocapError
from ...motion import Motion
from ..atomic import atomic_path, check_not_input

#: writer gather block (bytes) and the segment length written straight from the source.
_WCHUNK = 1 << 20
_BIG = 1 << 16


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


def _file_decimals(
    u: NDArray[np.uint8], t_start: NDArray[np.int64], t_end: NDArray[np.int64]
) -> int | None:
    """The most digits after the decimal point among the positional numbers of the given tokens:
    the precision the file was written with (exporters write a fixed number of decimals, some
    trimming trailing zeros). Numbers in exponent form do not count; None when every number is
    in exponent form (no fixed precision to keep).
    """
    starts = t_start.reshape(-1)
    ends = t_end.reshape(-1)
    if starts.size == 0:
        return None
    lens = ends - starts
    idx = np.repeat(starts - np.concatenate(([0], np.cumsum(lens)[:-1])), lens)
    idx += np.arange(idx.size)
    c = u[idx]
    ends_at = np.cumsum(lens)
    exp = np.zeros(lens.size, dtype=bool)
    exp[np.searchsorted(ends_at, np.flatnonzero((c == ord("e")) | (c == ord("E"))), "right")] = True
    if exp.all():
        return None
    dots = np.flatnonzero(c == ord("."))
    token = np.searchsorted(ends_at, dots, side="right")
    keep = ~exp[token]
    return int((ends_at[token[keep]] - dots[keep] - 1).max(initial=0))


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
    # Token bounds of the changed cells, from the rows that hold them.
    rows_needed, inv = np.unique(cell_r, return_inverse=True)
    o_needed = fi[rows_needed]
    t_start, t_end = _token_bounds(u, rs[o_needed], rs[o_needed + 1], n_ch)
    c_start = t_start[inv, cell_c]
    c_end = t_end[inv, cell_c]
    if precision is None:
        precision = _file_decimals(u, t_start, t_end)
    text = _format_values(values[cell_r, cell_c], precision)
    new_buf = "".join(text).encode("ascii")
    new_len = np.fromiter(map(len, text), dtype=np.int64, count=len(text))
    new_off = np.concatenate(([0], np.cumsum(new_len)[:-1])) + u.size
    nl_bytes = raw.get("newline", "\n").encode("ascii")
    nl_off = u.size + len(new_buf)
    src = np.concatenate((u, np.frombuffer(new_buf, np.uint8), np.frombuffer(nl_bytes, np.uint8)))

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
    ``motion.values`` holds them, rounded to the file's own number of decimals (the most digits
    after the point among the numbers of the rows they are written into; a file with numbers
    in exponent form gets the shortest round-trip text, float64 exact, positional), or to
    ``precision`` decimals. An unmodified motion is written back byte for byte. A motion without BVH raw data is written fresh from its skeleton fields and
    values (or from its quaternions, as Euler angles in each joint's order, ``"ZXY"`` by default).

    Parameters
    ----------
    motion : Motion
    path : path-like
        Output file; never one of the motion's inputs.
    overwrite : bool
        Replace an existing file.
    precision : int, optional
        Decimals for changed (or fresh) values, instead of the file's own (or, for a fresh file,
        the shortest round-trip text).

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
