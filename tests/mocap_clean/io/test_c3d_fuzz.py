"""Damaged C3D files: a MocapError naming the file (and the segment and frame of a damaged pose),
or a consistent motion equal to the original wherever the bytes were not touched.

Damage is made by :mod:`lab.mutations` (truncation, byte flips, dropped and repeated data, NaN/Inf,
non-rotation matrices, determinants ≤ 0, non-finite scale factors, wrong counts, a parameter
section longer than the header declares) on the generated fixture and on the real captures.
Property runs are derandomised (repeatable) and have deadlines (no hangs).
"""

from __future__ import annotations

import random
import struct
import warnings
from datetime import timedelta
from pathlib import Path

import ezc3d
import numpy as np
import pytest
from conftest import FIXTURES, shared_file
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_c3d import SYN_LABELS, SYN_TREE, make_rotation_c3d, synthetic_poses

from lab.mutations import C3D_KINDS, C3DLayout, mutate_c3d
from mocap_clean import MocapWarning
from mocap_clean.errors import ConfigError, MocapError, ParseError
from mocap_clean.io import write_motion
from mocap_clean.io.c3d import read_c3d

FIXTURE = FIXTURES / "c3d" / "rotations.c3d"
THEIA = ("c3d", "theia_rotation_example.c3d")
REAL = [THEIA, ("c3d", "pig_motion3_ff.c3d"), ("c3d", "pig_plugin_sample09.c3d")]


def read_quietly(path: Path, **options) -> object:
    """read_c3d, failing on any warning (a clean file reads without one)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return read_c3d(path, **options)


def same_up_to_sign(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per cell: a == b or a == −b exactly (sign continuity may pick either)."""
    return (a == b).all(axis=-1) | (a == -b).all(axis=-1)


def pose_offset(layout: C3DLayout, frame: int, segment: int) -> int:
    """Byte offset of a pose's 17-word record in the ROTATION block."""
    return layout.rot_start + (frame * layout.segments + segment) * 68


# ----------------------------------------------------------------------------- damaged poses
BAD = {
    "reflection": (lambda r: -r, "determinant -1"),
    "zeros": (lambda r: np.zeros((3, 3)), "determinant 0"),
    "scaled": (lambda r: 2.0 * r, "not orthonormal"),
    "shear": (lambda r: r @ np.array([[1, 0.3, 0], [0, 1, 0], [0, 0, 1]]), "not orthonormal"),
    "inf": (lambda r: np.where(np.eye(3) > 0, np.inf, r), "holds Inf"),
}


def damaged_synthetic(tmp_path: Path, kind: str) -> tuple[Path, Path]:
    """A clean synthetic ROTATION C3D and a copy whose shank pose at frame 7 is ``kind``."""
    mats = synthetic_poses(len(SYN_LABELS), 30)
    clean = make_rotation_c3d(tmp_path / "clean.c3d", mats, SYN_LABELS)
    bad = mats.copy()
    bad[2, 7, :3, :3] = BAD[kind][0](bad[2, 7, :3, :3])
    return clean, make_rotation_c3d(tmp_path / "damaged.c3d", bad, SYN_LABELS)


@pytest.mark.parametrize("kind", sorted(BAD))
def test_damaged_pose_is_named(tmp_path: Path, kind: str) -> None:
    _, path = damaged_synthetic(tmp_path, kind)
    with pytest.raises(ParseError) as err:
        read_c3d(path, tree=SYN_TREE)
    msg = str(err.value)
    assert msg.startswith(f"{path}: frame 7: segment 'shank_4X4': the pose is not a rotation")
    assert BAD[kind][1] in msg and "1 of 150 poses" in msg and "bad_poses='gap'" in msg
    assert err.value.frame == 7 and "\n" not in msg


@pytest.mark.parametrize("kind", sorted(BAD))
def test_damaged_pose_read_as_gap(tmp_path: Path, kind: str) -> None:
    clean_path, path = damaged_synthetic(tmp_path, kind)
    clean = read_quietly(clean_path, tree=SYN_TREE)
    with pytest.warns(MocapWarning, match=r"frame 7: segment 'shank_4X4'.*read as gaps"):
        m = read_c3d(path, tree=SYN_TREE, bad_poses="gap")
    shank = m.joint_names.index("shank")
    expect = clean.valid.copy()
    expect[7, shank] = False
    np.testing.assert_array_equal(m.valid, expect)
    assert np.isnan(m.quaternions[7, shank]).all()
    # every other cell is the clean file's own rotation
    assert same_up_to_sign(m.quaternions[expect], clean.quaternions[expect]).all()
    # nothing is filled or rewritten: the unchanged motion is written back as the input's bytes
    out = tmp_path / "out.c3d"
    write_motion(m, out)
    assert out.read_bytes() == path.read_bytes()


def test_float32_noise_is_not_damage(tmp_path: Path) -> None:
    mats = synthetic_poses(len(SYN_LABELS), 30)
    mats[1, 3, 0, :3] *= 1 + 1e-4  # far above float32 rounding, far below a damaged word
    m = read_quietly(make_rotation_c3d(tmp_path / "noisy.c3d", mats, SYN_LABELS), tree=SYN_TREE)
    assert m.valid.all()


def test_gaps_marked_by_the_file_read_silently(tmp_path: Path) -> None:
    """NaN poses, and finite poses whose residual word is −1, are the exporter's gaps: no warning."""
    mats = synthetic_poses(len(SYN_LABELS), 30)
    mats[1, 5, :3, :] = np.nan
    path = make_rotation_c3d(tmp_path / "gaps.c3d", mats, SYN_LABELS)
    data = bytearray(path.read_bytes())
    lay = C3DLayout(bytes(data))
    struct.pack_into("<f", data, pose_offset(lay, 9, 3) + 64, -1.0)  # arm, frame 9: residual −1
    path.write_bytes(bytes(data))
    m = read_quietly(path, tree=SYN_TREE)
    names = m.joint_names
    invalid = {(int(f), names[j]) for f, j in np.argwhere(~m.valid)}
    assert invalid == {(5, "thigh"), (5, "shank"), (9, "arm")}


def test_bad_poses_option_is_checked(tmp_path: Path) -> None:
    path = make_rotation_c3d(tmp_path / "ok.c3d", synthetic_poses(5, 4), SYN_LABELS)
    with pytest.raises(ConfigError, match="unknown bad_poses 'skip'; expected one of error, gap"):
        read_c3d(path, tree=SYN_TREE, bad_poses="skip")


@pytest.mark.shared_data
def test_theia_dropped_word_names_segment_and_frame(tmp_path: Path) -> None:
    """A word dropped inside the ROTATION block shifts every later pose (scipy raised before)."""
    src = shared_file(*THEIA)
    data = src.read_bytes()
    lay = C3DLayout(data)
    at = pose_offset(lay, 100, 4) + 8
    path = tmp_path / "dropped.c3d"
    path.write_bytes(data[:at] + data[at + 4 :])
    with pytest.raises(ParseError) as err:
        read_c3d(path)
    assert err.value.frame == 100 and "segment 'l_foot_4X4'" in str(err.value)
    with pytest.warns(MocapWarning, match="read as gaps"):
        m = read_c3d(path, bad_poses="gap")
    orig = read_c3d(src)
    before = orig.valid[:100]
    assert (m.valid[:100] == before).all()
    assert same_up_to_sign(m.quaternions[:100][before], orig.quaternions[:100][before]).all()


def test_repeated_pose_record_is_refused(tmp_path: Path) -> None:
    """A repeated 68-byte line shifts every later pose onto the next segment: all still rotations."""
    path = make_rotation_c3d(tmp_path / "ok.c3d", synthetic_poses(5, 30), SYN_LABELS)
    data = path.read_bytes()
    at = pose_offset(C3DLayout(data), 12, 2)
    bad = tmp_path / "repeated.c3d"
    bad.write_bytes(data[: at + 68] + data[at:])
    with pytest.raises(ParseError) as err:
        read_c3d(bad, tree=SYN_TREE, bad_poses="gap")
    assert err.value.frame == 12 and "segment 'arm_4X4'" in str(err.value)
    assert "repeats the one before it ('shank_4X4')" in str(err.value)


def test_segment_equal_to_the_one_before_in_every_frame_is_read(tmp_path: Path) -> None:
    """An alias segment (always the same pose as the segment before it) is the exporter's."""
    mats = synthetic_poses(len(SYN_LABELS), 30)
    mats[4] = mats[3]
    mats[3:5, 6, :3, :] = np.nan  # a gap in both
    m = read_quietly(make_rotation_c3d(tmp_path / "alias.c3d", mats, SYN_LABELS), tree=SYN_TREE)
    assert m.n_frames == 30


@pytest.mark.shared_data
def test_theia_repeated_line_is_refused(tmp_path: Path) -> None:
    data = shared_file(*THEIA).read_bytes()
    at = pose_offset(C3DLayout(data), 100, 6)
    path = tmp_path / "repeated.c3d"
    path.write_bytes(data[: at + 68] + data[at:])
    with pytest.raises(ParseError, match="frame 100: segment 'r_shank_4X4': the pose record"):
        read_c3d(path)


# ----------------------------------------------------------------------------- declared sizes
def with_parameter_blocks(data: bytes, blocks: int) -> bytes:
    b = bytearray(data)
    b[(b[0] - 1) * 512 + 2] = blocks
    return bytes(b)


def check_short_parameter_section(src: Path, tmp_path: Path) -> None:
    data = src.read_bytes()
    lay = C3DLayout(data)
    declared = data[lay.param_start + 2]
    path = tmp_path / "short_params.c3d"
    path.write_bytes(with_parameter_blocks(data, declared - 1))
    with pytest.warns(MocapWarning, match=f"past the {declared - 1} parameter blocks"):
        m = read_c3d(path)
    orig = read_quietly(src)
    # ezc3d reads it too, the same poses
    theirs = ezc3d.c3d(str(path))["data"]["rotations"]
    np.testing.assert_array_equal(theirs, ezc3d.c3d(str(src))["data"]["rotations"])
    assert m.joint_names == orig.joint_names and m.n_frames == orig.n_frames
    np.testing.assert_array_equal(m.valid, orig.valid)
    np.testing.assert_array_equal(m.quaternions, orig.quaternions)
    out = tmp_path / "out.c3d"
    write_motion(m, out)
    assert out.read_bytes() == path.read_bytes()


def test_parameter_records_past_the_declared_blocks(tmp_path: Path) -> None:
    """Records that run past the declared parameter blocks but end before the data: read, warned."""
    check_short_parameter_section(FIXTURE, tmp_path)


@pytest.mark.shared_data
def test_theia_parameter_records_past_the_declared_blocks(tmp_path: Path) -> None:
    check_short_parameter_section(shared_file(*THEIA), tmp_path)


def test_parameter_records_into_the_data_are_refused(tmp_path: Path) -> None:
    """Past the declared blocks and into the data section: not complete records, refused."""
    data = bytearray(with_parameter_blocks(FIXTURE.read_bytes(), 2))
    struct.pack_into("<H", data, 16, 4)  # data from block 4 (byte 1536); records run to 1703
    path = tmp_path / "overlap.c3d"
    path.write_bytes(bytes(data))
    with pytest.raises(ParseError, match="runs past the section"):
        read_c3d(path)


def set_parameter(data: bytes, group: str, name: str, value: float) -> bytes:
    lay = C3DLayout(data)
    off, t = lay.values[(group, name)]
    b = bytearray(data)
    struct.pack_into({2: "<H", 4: "<f"}[t], b, off, value)
    return bytes(b)


def test_point_frames_beyond_the_data(tmp_path: Path) -> None:
    """POINT:FRAMES is what ezc3d reads (it aborted the interpreter on this file)."""
    path = tmp_path / "frames.c3d"
    path.write_bytes(set_parameter(FIXTURE.read_bytes(), "POINT", "FRAMES", 100))
    with pytest.raises(ParseError, match="ROTATION group declares 100 frames"):
        read_c3d(path)


@pytest.mark.parametrize("value", [np.nan, np.inf, 1e9])
def test_analog_rate_without_channels(tmp_path: Path, value: float) -> None:
    """ezc3d allocates the analog subframes even with no channel (1e9 Hz made it hang)."""
    path = tmp_path / "rate.c3d"
    path.write_bytes(set_parameter(FIXTURE.read_bytes(), "ANALOG", "RATE", value))
    with pytest.raises(ParseError, match=r"analog samples per frame .* with no analog channel"):
        read_c3d(path)
    path.write_bytes(set_parameter(FIXTURE.read_bytes(), "ANALOG", "RATE", 2000.0))
    assert read_quietly(path).n_frames == 80  # 20 empty subframes per frame: a rate, not damage


@pytest.mark.parametrize("value", [np.nan, np.inf, 0.0])
@pytest.mark.shared_data
def test_analog_rate_inconsistent(tmp_path: Path, value: float) -> None:
    """ezc3d allocates ANALOG:RATE / POINT:RATE samples per frame (1e9 made it hang)."""
    src = shared_file("c3d", "pig_motion3_ff.c3d")
    for v in (value, 1e9, 2000.0):
        path = tmp_path / "rate.c3d"
        path.write_bytes(set_parameter(src.read_bytes(), "ANALOG", "RATE", v))
        with pytest.raises(ParseError, match="ANALOG:RATE"):
            read_c3d(path)


@pytest.mark.parametrize("value", [np.nan, np.inf, 0.0])
@pytest.mark.shared_data
def test_non_finite_scale_of_integer_file(tmp_path: Path, value: float) -> None:
    src = shared_file("c3d", "pig_plugin_sample09.c3d")  # DEC integer storage
    data = bytearray(src.read_bytes())
    off, _ = C3DLayout(bytes(data)).values[("POINT", "SCALE")]
    raw = struct.pack("<f", value * 4.0)  # DEC F-float: ×4, words swapped
    data[off : off + 4] = raw[2:4] + raw[0:2]
    path = tmp_path / "scale.c3d"
    path.write_bytes(bytes(data))
    with pytest.raises(ParseError, match="point scale factor"):
        read_c3d(path)


def test_nan_scale_factor(tmp_path: Path) -> None:
    path = tmp_path / "scale.c3d"
    path.write_bytes(set_parameter(FIXTURE.read_bytes(), "POINT", "SCALE", np.nan))
    with pytest.raises(ParseError, match="point scale factor is nan"):
        read_c3d(path)


# ----------------------------------------------------------------------------- command line
def test_cli_damaged_pose_one_error_line_and_gap_option(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from mocap_clean import cli

    data = bytearray(FIXTURE.read_bytes())
    lay = C3DLayout(bytes(data))
    struct.pack_into("<f", data, pose_offset(lay, 40, 3), np.inf)  # l_shank, frame 40
    path = tmp_path / "damaged.c3d"
    path.write_bytes(bytes(data))
    runner = CliRunner()
    result = runner.invoke(cli.app, ["inspect", str(path)])
    assert result.exit_code == 2 and result.stdout == "" and "Traceback" not in result.output
    assert result.stderr.splitlines() == [
        f"error: {path}: frame 40: segment 'l_shank_4X4': the pose is not a rotation matrix (it "
        "holds Inf); 1 of 1680 poses are damaged; bad_poses='gap' reads them as gaps"
    ]
    result = runner.invoke(cli.app, ["inspect", str(path), "--read-option", "c3d.bad_poses=gap"])
    assert result.exit_code == 0, result.output
    assert result.stderr.splitlines() == [
        f"warning: {path}: frame 40: segment 'l_shank_4X4': the pose is not a rotation matrix (it "
        "holds Inf); 1 of 1680 poses are damaged, read as gaps"
    ]


def test_cli_short_parameter_section_one_warning_line(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from mocap_clean import cli

    path = tmp_path / "short_params.c3d"
    path.write_bytes(with_parameter_blocks(FIXTURE.read_bytes(), 2))
    result = CliRunner().invoke(cli.app, ["inspect", str(path)])
    assert result.exit_code == 0, result.output
    [line] = result.stderr.splitlines()
    assert line.startswith(f"warning: {path}: the parameter records run to byte")


# ----------------------------------------------------------------------------- fuzzing
class Source:
    def __init__(self, path: Path) -> None:
        self.path = path
        self.data = path.read_bytes()
        self.layout = C3DLayout(self.data)
        self.motion = read_quietly(path)


def check(src: Source, mutant: bytes, workdir: Path) -> object:
    """Read a mutant: a MocapError naming it, or a consistent motion (also with bad_poses='gap')."""
    path = workdir / "mutant.c3d"
    path.write_bytes(mutant)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MocapWarning)
        try:
            m = read_c3d(path)
        except MocapError as exc:
            assert str(exc).startswith(str(path)) and "\n" not in str(exc)
            if "bad_poses='gap'" not in str(exc):
                return exc
            m = read_c3d(path, bad_poses="gap")
    assert m.quaternions.shape == (m.n_frames, m.n_joints, 4)
    assert m.valid.shape == (m.n_frames, m.n_joints)
    np.testing.assert_allclose(np.linalg.norm(m.quaternions[m.valid], axis=-1), 1.0, atol=1e-9)
    assert np.isnan(m.quaternions[~m.valid]).all()
    assert np.isfinite(m.frame_time) and m.frame_time > 0
    if m.values is not None:
        assert m.values.shape == (m.n_frames, 3 * m.n_joints)
    return m


def untouched_poses_equal(src: Source, mutant: bytes, m: object) -> None:
    """For a mutant of the same length: a joint whose own and parent poses' bytes are untouched
    is the original's rotation, exactly (up to sign).
    """
    lay = src.layout
    n_f, n_s = lay.rot_frames, lay.segments
    span = slice(lay.rot_start, lay.rot_start + n_f * n_s * 68)
    a = np.frombuffer(src.data[span], np.uint8).reshape(n_f, n_s, 68)
    b = np.frombuffer(mutant[span], np.uint8).reshape(n_f, n_s, 68)
    touched = (a != b).any(axis=-1)  # (F, S)
    segs = m.raw["segment_index"]
    parents = m.parents
    hit = touched[:, segs] | np.where(parents >= 0, touched[:, segs[np.maximum(parents, 0)]], False)
    keep = ~hit
    orig = src.motion
    np.testing.assert_array_equal(m.valid[keep], orig.valid[keep])
    both = keep & orig.valid
    assert same_up_to_sign(m.quaternions[both], orig.quaternions[both]).all()


FUZZ = settings(
    max_examples=150,
    deadline=timedelta(seconds=10),
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    database=None,
)


@pytest.fixture(scope="module")
def fixture_source() -> Source:
    return Source(FIXTURE)


@FUZZ
@given(kind=st.sampled_from(sorted(C3D_KINDS)), rnd=st.randoms(use_true_random=False))
def test_fuzz_generated_file(
    kind: str, rnd: random.Random, fixture_source: Source, tmp_path_factory
) -> None:
    _, mutant = mutate_c3d(fixture_source.data, rnd, kind=kind, layout=fixture_source.layout)
    check(fixture_source, mutant, tmp_path_factory.getbasetemp())


@settings(FUZZ, max_examples=100)
@given(kind=st.sampled_from(["non_rotation", "nan_inf", "flip"]), rnd=st.randoms())
def test_fuzz_damaged_poses_leave_the_rest_intact(
    kind: str, rnd: random.Random, fixture_source: Source, tmp_path_factory
) -> None:
    """Words changed in place: every pose the change did not reach reads as before."""
    _, mutant = mutate_c3d(fixture_source.data, rnd, kind=kind, layout=fixture_source.layout)
    m = check(fixture_source, mutant, tmp_path_factory.getbasetemp())
    if not isinstance(m, MocapError):
        untouched_poses_equal(fixture_source, mutant, m)


@pytest.fixture(scope="module")
def real_sources() -> list[Source]:
    return [Source(shared_file(*parts)) for parts in REAL]


@pytest.mark.shared_data
@settings(FUZZ, max_examples=120)
@given(data=st.data())
def test_fuzz_real_files(data: st.DataObject, real_sources: list[Source], tmp_path_factory) -> None:
    src = data.draw(st.sampled_from(real_sources))
    kind = data.draw(st.sampled_from(sorted(C3D_KINDS)))
    rnd = data.draw(st.randoms(use_true_random=False))
    _, mutant = mutate_c3d(src.data, rnd, kind=kind, layout=src.layout)
    check(src, mutant, tmp_path_factory.getbasetemp())


def test_truncations_everywhere_in_the_parameter_section(
    fixture_source: Source, tmp_path: Path
) -> None:
    """Every 7th truncation point up to the data: a ParseError, never anything else."""
    for pos in range(0, fixture_source.layout.data_start + 8, 7):
        assert isinstance(check(fixture_source, fixture_source.data[:pos], tmp_path), ParseError)


@pytest.mark.slow
@pytest.mark.shared_data
def test_offline_fuzzer_runs(shared_data: Path) -> None:
    """The command docs/robustness.md gives, at a small size: counts printed, exit 0."""
    import subprocess
    import sys

    root = Path(__file__).resolve().parents[3]
    run = subprocess.run(
        [sys.executable, "benchmarks/fuzz_readers.py", "--n", "40", "--seed", "3"],
        cwd=root,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    for fmt in ("C3D: 40 inputs", "BVH: 40 inputs"):
        assert fmt in run.stdout
    assert run.stdout.count("other exceptions     0") == 2
    assert run.stdout.count("crashes              0") == 2
    assert run.stdout.count("hangs                0") == 2
