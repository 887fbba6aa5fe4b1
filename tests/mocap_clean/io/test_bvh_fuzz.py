"""Fuzzing the BVH parser: damaged real files and fixtures give ParseError or consistent data.

Mutations: truncation, byte flips (xor), insertions and deletions, biased toward the header (where
the grammar is) as well as anywhere in the file. A read must either raise
:class:`~mocap_clean.ParseError` or return a motion that is consistent (shapes, finite values,
unit quaternions), equal to the original wherever the bytes were not touched, and written back
byte for byte. Runs are derandomised (repeatable) and have deadlines (no hangs).
"""

from __future__ import annotations

import contextlib
import tempfile
from collections.abc import Iterator
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest
from conftest import FIXTURES, SHARED_DATA
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.errors import InvalidArgument

from mocap_clean import ParseError
from mocap_clean.io.bvh import read_bvh, write_bvh

SMALL = [
    FIXTURES / "bvh" / "crlf_tabs.bvh",
    FIXTURES / "bvh" / "six_channels.bvh",
    FIXTURES / "bvh" / "names_colon_space.bvh",
    FIXTURES / "bvh" / "orders" / "order_ZXZ.bvh",
    SHARED_DATA / "bvh" / "biovision_example.bvh",
    SHARED_DATA / "bvh" / "games105_run_forward.bvh",
]
LARGE = [SHARED_DATA / "bvh" / "cmu_12_01_walk.bvh", SHARED_DATA / "bvh" / "cmu_01_01.bvh"]


class Source:
    def __init__(self, path: Path) -> None:
        self.path = path
        self.data = path.read_bytes()
        self.motion = read_bvh(path)
        self.header_len = len(self.motion.raw["header"].encode("utf-8"))


@pytest.fixture(scope="module")
def workdir() -> Iterator[Path]:
    with tempfile.TemporaryDirectory(prefix="bvh_fuzz_") as d:
        yield Path(d)


def sources(paths: list[Path]) -> list[Source]:
    have = [p for p in paths if p.exists()]
    if not have:
        pytest.skip("no BVH files to fuzz (fixtures or ../shared/data missing)")
    return [Source(p) for p in have]


@st.composite
def mutation(draw: st.DrawFn, src: Source) -> tuple[bytes, list[int]]:
    """A damaged copy of ``src.data`` and the byte positions that were touched."""
    data = bytearray(src.data)
    n_mut = draw(st.integers(1, 3))
    touched: list[int] = []
    for _ in range(n_mut):
        if not data:
            break
        in_header = draw(st.booleans())
        hi = min(src.header_len, len(data)) if in_header else len(data)
        pos = draw(st.integers(0, max(hi - 1, 0)))
        kind = draw(st.sampled_from(["truncate", "flip", "insert", "delete", "replace", "digit"]))
        if kind == "digit":
            # a digit changed into another keeps the file valid: the untouched rows must not move
            at = next((i for i in range(pos, len(data)) if 48 <= data[i] <= 57), None)
            if at is None:
                continue
            data[at] = 48 + (data[at] - 48 + draw(st.integers(1, 9))) % 10
            pos = at
        elif kind == "truncate":
            del data[pos:]
        elif kind == "flip":
            data[pos] ^= draw(st.integers(1, 255))
        elif kind == "insert":
            data[pos:pos] = draw(
                st.one_of(
                    st.binary(min_size=1, max_size=4),
                    st.sampled_from([b"\n", b" ", b"-", b".", b"e", b"1", b"{", b"}", b"\r"]),
                )
            )
        elif kind == "delete":
            del data[pos : pos + draw(st.integers(1, 8))]
        else:
            data[pos : pos + 1] = draw(st.sampled_from([b"n", b"x", b"\t", b"+", b"0", b"\x00"]))
        touched.append(pos)
    return bytes(data), touched


def _event(name: str) -> None:
    """Count outcomes in hypothesis' statistics (outside a hypothesis test: nothing)."""
    with contextlib.suppress(InvalidArgument):
        event(name)


def check(src: Source, data: bytes, touched: list[int], workdir: Path) -> object:
    path = workdir / "mutant.bvh"
    path.write_bytes(data)
    try:
        m = read_bvh(path)
    except ParseError as exc:
        _event("ParseError")
        assert "mutant.bvh" in str(exc)
        assert exc.line is not None and exc.line >= 1
        return exc
    _event("read")
    # consistent data
    n_ch = sum(len(c) for c in m.channels)
    assert m.values.shape == (m.n_frames, n_ch)
    assert m.quaternions.shape == (m.n_frames, m.n_joints, 4)
    assert np.isfinite(m.values).all() and np.isfinite(m.quaternions).all()
    np.testing.assert_allclose(np.linalg.norm(m.quaternions, axis=-1), 1.0, atol=1e-12)
    assert m.valid.all()
    assert len(m.parents) == m.n_joints and (m.parents < np.arange(m.n_joints)).all()
    orig = src.motion
    # the MOTION block untouched → the same numbers
    if m.raw["body"] == orig.raw["body"] and m.values.shape == orig.values.shape:
        np.testing.assert_array_equal(m.values, orig.values)
    # only body bytes touched, one mutation → every row but the touched one is as before
    if len(touched) == 1 and m.raw["header"] == orig.raw["header"] and m.n_frames == orig.n_frames:
        body_pos = touched[0] - src.header_len
        rs = orig.raw["row_starts"]
        k = int(np.searchsorted(rs, body_pos, side="right")) - 1
        keep = np.ones(orig.n_frames, dtype=bool)
        keep[max(k - 1, 0) : k + 2] = False  # the touched row (and a row a deletion reached)
        np.testing.assert_array_equal(m.values[keep], orig.values[keep])
    # and it is written back as read
    out = workdir / "mutant_out.bvh"
    write_bvh(m, out, overwrite=True)
    assert out.read_bytes() == data
    return m


FUZZ = settings(
    max_examples=500,
    deadline=timedelta(seconds=5),
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    database=None,
)


@pytest.mark.shared_data
@FUZZ
@given(data=st.data())
def test_fuzz_small_files(data: st.DataObject, workdir: Path) -> None:
    src = data.draw(st.sampled_from(_SMALL))
    mutant, touched = data.draw(mutation(src))
    check(src, mutant, touched, workdir)


@pytest.mark.shared_data
@settings(FUZZ, max_examples=60)
@given(data=st.data())
def test_fuzz_large_files(data: st.DataObject, workdir: Path) -> None:
    src = data.draw(st.sampled_from(_LARGE))
    mutant, touched = data.draw(mutation(src))
    check(src, mutant, touched, workdir)


def test_truncations_everywhere_in_the_header(workdir: Path) -> None:
    """Every truncation point of a small file's header: a ParseError, never anything else."""
    src = sources([FIXTURES / "bvh" / "six_channels.bvh"])[0]
    for pos in range(0, src.header_len + 1):
        assert isinstance(check(src, src.data[:pos], [pos], workdir), ParseError), pos


def test_mutant_with_untouched_rows(workdir: Path) -> None:
    """A flip inside one number that keeps it a number: only that row changes."""
    src = sources([FIXTURES / "bvh" / "orders" / "order_XYZ.bvh"])[0]
    data = bytearray(src.data)
    start = src.header_len + int(src.motion.raw["row_starts"][5])
    pos = next(i for i in range(start + 2, len(data)) if chr(data[i]).isdigit())
    data[pos] = ord("7") if data[pos] != ord("7") else ord("3")
    m = check(src, bytes(data), [pos], workdir)
    assert not isinstance(m, ParseError)
    diff = np.flatnonzero((m.values != src.motion.values).any(axis=1))
    assert diff.tolist() == [5]


def _load(paths: list[Path]) -> list[Source]:
    return [Source(p) for p in paths if p.exists()]


_SMALL = _load(SMALL) or pytest.skip("no fixtures to fuzz", allow_module_level=True)
_LARGE = _load(LARGE) or _SMALL
