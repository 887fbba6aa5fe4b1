"""BVH reader and writer: round trips on real captures and fixtures, edits, orders, errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import FIXTURES, shared_file
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mocap_clean import MocapError, Motion, ParseError, read_motion, write_motion
from mocap_clean.io.bvh import read_bvh, write_bvh
from mocap_clean.io.bvh.euler import _euler_quaternions
from rigidmap import quaternion as Q

REAL = [
    "biovision_example.bvh",
    "cmu_01_01.bvh",
    "cmu_12_01_walk.bvh",
    "games105_idle.bvh",
    "games105_run_forward.bvh",
    "games105_walk60.bvh",
    "games105_walk_and_turn_left.bvh",
]
TAIT_BRYAN = ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"]
PROPER = ["XYX", "XZX", "YXY", "YZY", "ZXZ", "ZYZ"]
ORDERS = TAIT_BRYAN + PROPER
FIXTURE_BVH = sorted(
    str(p.relative_to(FIXTURES)) for p in FIXTURES.rglob("*.bvh") if p.stat().st_size < 200_000
)


def fixture(rel: str) -> Path:
    path = FIXTURES / rel
    if not path.exists():
        pytest.skip(f"{path} missing: run python fixtures/make_fixtures.py")
    return path


def motion_rows(path: Path) -> list[list[bytes]]:
    """The frame rows of a BVH, split into their original tokens (an independent reading)."""
    lines = path.read_bytes().split(b"\n")
    k = next(i for i, ln in enumerate(lines) if ln.strip().lower().startswith(b"frame time"))
    return [ln.split() for ln in lines[k + 1 :] if ln.strip()]


def independent_values(path: Path) -> np.ndarray:
    return np.array([[float(t) for t in row] for row in motion_rows(path)], dtype=np.float64)


def file_decimals(path: Path) -> int:
    """The most digits after the decimal point among a BVH's positional frame values (an
    independent reading; numbers in exponent form do not count).
    """
    return max(
        len(t.split(b".")[1]) if b"." in t else 0
        for row in motion_rows(path)
        for t in row
        if b"e" not in t.lower()
    )


def rounding_deg(path: Path) -> float:
    """How far (degrees) a rotation written with the file's decimals may be from its float64
    value: each of the three Euler angles moves by at most half a unit of the last decimal, and
    the composed rotation by at most their sum.
    """
    return 1.5 * 10.0 ** -file_decimals(path) + 1e-9


def assert_changed_text(out: Path, values: np.ndarray, cells: np.ndarray, decimals: int) -> None:
    """The changed cells of ``out`` (boolean (F, C)) hold ``values`` with ``decimals`` decimals."""
    rows = motion_rows(out)
    for f, c in np.argwhere(cells):
        assert rows[f][c].decode() == f"{values[f, c]:.{decimals}f}", (f, c)


def scipy_quaternions(m: Motion) -> np.ndarray:
    out = np.zeros((m.n_frames, m.n_joints, 4))
    out[..., 0] = 1.0
    for j, order in enumerate(m.rotation_orders):
        if order is not None:
            angles = m.values[:, m.rotation_columns[j]]
            out[:, j] = Rotation.from_euler(order, angles, degrees=True).as_quat(scalar_first=True)
    return out


def assert_same_rotations(q: np.ndarray, ref: np.ndarray, tol: float = 1e-12) -> None:
    """q and ref agree up to sign, per quaternion."""
    if q.size == 0:
        return
    err = np.minimum(np.abs(q - ref).max(axis=-1), np.abs(q + ref).max(axis=-1))
    assert err.max() <= tol, f"max quaternion difference {err.max():.3e} > {tol}"


def perturb(m: Motion, n: int, deg: float, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n distinct (frame, joint) rotation cells and new rotations ``deg`` degrees away."""
    rot = np.flatnonzero([o is not None for o in m.rotation_orders])
    rng = np.random.default_rng(seed)
    cells = rng.choice(m.n_frames * rot.size, size=min(n, m.n_frames * rot.size), replace=False)
    fr, k = np.divmod(cells, rot.size)
    jo = rot[k]
    axis = rng.normal(size=(fr.size, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    new = Q.multiply(m.quaternions[fr, jo], Q.exp_map(np.radians(deg) * axis))
    return fr, jo, new


# -------------------------------------------------------------------------------- real files
@pytest.mark.shared_data
@pytest.mark.parametrize("name", REAL)
def test_real_file_round_trip(name: str, tmp_path: Path) -> None:
    path = shared_file("bvh", name)
    m = read_bvh(path)
    assert m.format == "bvh"
    assert m.values.shape == (m.n_frames, sum(len(c) for c in m.channels))
    assert m.quaternions.shape == (m.n_frames, m.n_joints, 4)
    assert m.valid.all()
    assert m.raw["header"].endswith(m.raw["frame_time_text"] + m.raw["newline"]) or (
        m.raw["header"].rstrip().endswith(m.raw["frame_time_text"])
    )
    # values identical to an independent float() parse of every token
    np.testing.assert_array_equal(m.values, independent_values(path))
    # quaternions as scipy's intrinsic from_euler, sign-continuous along time
    assert_same_rotations(m.quaternions, scipy_quaternions(m))
    assert (np.einsum("fjk,fjk->fj", m.quaternions[1:], m.quaternions[:-1]) >= 0).all()
    # an unchanged write reproduces the file byte for byte
    out = tmp_path / name
    write_bvh(m, out)
    assert out.read_bytes() == path.read_bytes()
    back = read_bvh(out)
    np.testing.assert_array_equal(back.values, m.values)
    assert back.joint_names == m.joint_names


@pytest.mark.shared_data
def test_real_files_all_listed(shared_data: Path) -> None:
    assert sorted(p.name for p in (shared_data / "bvh").glob("*.bvh")) == sorted(REAL)


@pytest.mark.shared_data
def test_cmu_skeleton_and_unwrapped_angles(tmp_path: Path) -> None:
    m = read_bvh(shared_file("bvh", "cmu_01_01.bvh"))
    assert (m.n_frames, m.n_joints) == (2752, 31)
    assert set(m.rotation_orders) == {"ZYX"}
    assert m.channels[0] == (
        "Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"
    )  # fmt: skip
    assert m.raw["frame_time_text"] == ".0083333"
    assert m.frame_time == pytest.approx(0.0083333)
    assert len(m.end_sites) == 7
    rot = m.values[:, m.rotation_columns[m.rotation_columns[:, 0] >= 0].reshape(-1)]
    beyond = np.argwhere(np.abs(rot) > 180.0)
    assert beyond.size, "cmu_01_01 should hold angles beyond ±180"
    # edit cells whose angles are beyond ±180: the new angles stay near the old (no 360° jump)
    cols = m.rotation_columns[m.rotation_columns[:, 0] >= 0].reshape(-1)
    frames, colk = beyond[:40].T
    joints = np.array(
        [np.flatnonzero((m.rotation_columns == cols[c]).any(axis=1))[0] for c in colk]
    )
    cells = np.unique(np.stack([frames, joints], axis=1), axis=0)
    fr, jo = cells.T
    new = Q.multiply(
        m.quaternions[fr, jo], Q.exp_map(np.radians(3.0) * np.array([[0.0, 0.6, 0.8]]))
    )
    edited = m.replace_rotations(fr, jo, new)
    out = tmp_path / "edited.bvh"
    write_bvh(edited, out)
    back = read_bvh(out)
    # written with the file's four decimals: the new rotation to within that rounding
    path = shared_file("bvh", "cmu_01_01.bvh")
    assert file_decimals(path) == 4
    ang = np.degrees(Q.angle(back.quaternions[fr, jo], new))
    assert ang.max() < rounding_deg(path)
    changed = np.zeros(m.values.shape, dtype=bool)
    for f, j in cells:
        changed[f, m.rotation_columns[j]] = True
    assert_changed_text(out, edited.values, changed, 4)
    np.testing.assert_array_equal(back.values[~changed], m.values[~changed])
    for f, j in cells:
        c = m.rotation_columns[j]
        assert np.abs(back.values[f, c] - m.values[f, c]).max() < 10.0


@pytest.mark.shared_data
def test_games105_wraparounds_are_continuous() -> None:
    m = read_bvh(shared_file("bvh", "games105_run_forward.bvh"))
    cols = m.rotation_columns.reshape(-1)
    jumps = np.abs(np.diff(m.values[:, cols], axis=0))
    assert (jumps > 300.0).any(), "games105_run_forward should hold Euler wrap-arounds"
    # the rotations themselves move little where the angles wrap
    step = np.degrees(Q.angle(m.quaternions[1:], m.quaternions[:-1]))
    f, k = np.argwhere(jumps > 300.0).T
    assert step[f, k // 3].max() < 30.0
    assert (np.einsum("fjk,fjk->fj", m.quaternions[1:], m.quaternions[:-1]) >= 0).all()


@pytest.mark.shared_data
def test_read_motion_dispatches_to_bvh(tmp_path: Path) -> None:
    path = shared_file("bvh", "games105_idle.bvh")
    m = read_motion(path)
    assert m.format == "bvh"
    out = write_motion(m, tmp_path / "idle.bvh")
    assert out.read_bytes() == path.read_bytes()


# ------------------------------------------------------------------------------- edits
@pytest.mark.shared_data
@pytest.mark.parametrize(
    "source",
    [
        ("shared", "cmu_12_01_walk.bvh"),
        ("shared", "games105_run_forward.bvh"),
        ("shared", "biovision_example.bvh"),
        ("fixture", "bvh/crlf_tabs.bvh"),
        ("fixture", "bvh/six_channels.bvh"),
        ("fixture", "bvh/orders_mixed.bvh"),
    ],
)
def test_replace_write_read(source: tuple[str, str], tmp_path: Path) -> None:
    kind, name = source
    path = shared_file("bvh", name) if kind == "shared" else fixture(name)
    m = read_bvh(path)
    fr, jo, new = perturb(m, 30, 5.0, seed=1)
    edited = m.replace_rotations(fr, jo, new)
    out = tmp_path / "edited.bvh"
    write_bvh(edited, out)
    back = read_bvh(out)
    assert back.joint_names == m.joint_names
    assert back.raw["header"] == m.raw["header"]
    # the changed cells hold the new rotation, written with the file's own decimals
    assert np.degrees(Q.angle(back.quaternions[fr, jo], new)).max() < rounding_deg(path)
    changed_cols = np.zeros(m.values.shape, dtype=bool)
    for f, j in zip(fr, jo, strict=True):
        changed_cols[f, m.rotation_columns[j]] = True
    decimals = file_decimals(path)
    assert_changed_text(out, edited.values, changed_cols, decimals)
    half = 0.5 * 10.0**-decimals
    assert np.abs(back.values - edited.values)[changed_cols].max() <= half * (1 + 1e-9)
    # every other cell keeps its text; changed rotation angles move by less than 180°
    before = motion_rows(path)
    after = motion_rows(out)
    assert len(after) == len(before)
    for f, (b_row, a_row) in enumerate(zip(before, after, strict=True)):
        keep = ~changed_cols[f]
        assert [t for t, k in zip(b_row, keep, strict=True) if k] == [
            t for t, k in zip(a_row, keep, strict=True) if k
        ]
    assert np.abs(back.values - m.values)[changed_cols].max() < 180.0
    np.testing.assert_array_equal(back.values[~changed_cols], m.values[~changed_cols])
    # unchanged cells' quaternions identical
    mask = np.ones((m.n_frames, m.n_joints), dtype=bool)
    mask[fr, jo] = False
    assert_same_rotations(back.quaternions[mask], m.quaternions[mask], tol=0.0)
    # line endings kept
    assert (b"\r\n" in out.read_bytes()) == (b"\r\n" in path.read_bytes())


def test_changed_text_has_the_files_decimals(tmp_path: Path) -> None:
    path = fixture("bvh/orders/order_ZXY.bvh")
    m = read_bvh(path)
    decimals = file_decimals(path)
    new = Q.exp_map(np.array([[0.1, 0.2, 0.3]]))
    edited = m.replace_rotations([3], [1], new)
    out = tmp_path / "a.bvh"
    write_bvh(edited, out)
    cols = m.rotation_columns[1]
    row = motion_rows(out)[3]
    assert [row[c].decode() for c in cols] == [f"{v:.{decimals}f}" for v in edited.values[3, cols]]
    back = read_bvh(out)
    assert np.degrees(Q.angle(back.quaternions[3, 1], new[0])) < rounding_deg(path)
    # every other byte as read: only the three changed numbers differ
    a, b = path.read_bytes().split(b"\n"), out.read_bytes().split(b"\n")
    k = next(i for i, ln in enumerate(a) if ln.lower().startswith(b"frame time")) + 1 + 3
    assert [i for i in range(len(a)) if a[i] != b[i]] == [k]
    assert [t for i, t in enumerate(a[k].split()) if i not in cols] == [
        t for i, t in enumerate(b[k].split()) if i not in cols
    ]
    write_bvh(edited, tmp_path / "p.bvh", precision=3)
    row3 = motion_rows(tmp_path / "p.bvh")[3]
    assert all(len(row3[c].split(b".")[1]) == 3 for c in cols)
    np.testing.assert_allclose([float(row3[c]) for c in cols], edited.values[3, cols], atol=0.0005)


def test_changed_text_without_fixed_decimals_is_shortest_round_trip(tmp_path: Path) -> None:
    """Rows whose numbers are all in exponent form have no fixed precision: float64 round trip."""
    path = fixture("bvh/orders/order_ZXY.bvh")
    lines = path.read_bytes().split(b"\n")
    k = next(i for i, ln in enumerate(lines) if ln.lower().startswith(b"frame time")) + 1 + 3
    toks = lines[k].split(b" ")
    lines[k] = b" ".join(b"%.4e" % float(t) for t in toks)
    src = tmp_path / "exp.bvh"
    src.write_bytes(b"\n".join(lines))
    m = read_bvh(src)
    edited = m.replace_rotations([3], [1], Q.exp_map(np.array([[0.1, 0.2, 0.3]])))
    write_bvh(edited, tmp_path / "a.bvh")
    row = motion_rows(tmp_path / "a.bvh")[3]
    cols = m.rotation_columns[1]
    assert [float(row[c]) for c in cols] == edited.values[3, cols].tolist()
    assert all(repr(float(row[c])) == row[c].decode() for c in cols)


@pytest.mark.shared_data
def test_select_frames_write(tmp_path: Path) -> None:
    path = shared_file("bvh", "games105_run_forward.bvh")  # last row has no newline
    m = read_bvh(path)
    idx = np.array([44, 3, 10, 44, 0])
    sub = m.select_frames(idx)
    fr, jo, new = perturb(sub, 6, 4.0, seed=3)
    sub = sub.replace_rotations(fr, jo, new)
    out = tmp_path / "sub.bvh"
    write_bvh(sub, out)
    back = read_bvh(out)
    assert back.n_frames == 5
    assert "Frames: 5" in back.raw["header"]
    assert back.raw["header"].replace("Frames: 5", "Frames: 45") == m.raw["header"]
    untouched = ~np.isin(np.arange(5), fr)
    np.testing.assert_array_equal(back.values[untouched], m.values[idx][untouched])
    assert np.degrees(Q.angle(back.quaternions[fr, jo], new)).max() < rounding_deg(path)
    # a slice keeps the original row text
    s = m.select_frames(slice(5, 9))
    write_bvh(s, tmp_path / "slice.bvh")
    assert motion_rows(tmp_path / "slice.bvh") == motion_rows(path)[5:9]


@settings(max_examples=40, deadline=None, database=None)
@given(
    decimals=st.integers(0, 9),
    seed=st.integers(0, 2**32 - 1),
    n_cells=st.integers(1, 12),
)
def test_changed_values_keep_any_files_decimals(
    decimals: int, seed: int, n_cells: int, tmp_path_factory
) -> None:
    """A file written with D decimals: edited cells get D decimals and read back within half a
    unit of the last one; every other line is byte-identical and every other value as read.
    """
    d = tmp_path_factory.mktemp("decimals")
    rng = np.random.default_rng(seed)
    m = Motion(
        joint_names=["root", "a", "b"],
        parents=[-1, 0, 1],
        quaternions=Q.random((20, 3), seed=rng),
        frame_time=1 / 60,
        offsets=np.arange(9.0).reshape(3, 3),
        rotation_orders=["ZXY", "YXZ", "XYZ"],
    )
    src = d / "src.bvh"
    write_bvh(m, src, precision=decimals, overwrite=True)
    assert file_decimals(src) == decimals
    orig = read_bvh(src)
    fr, jo, new = perturb(orig, n_cells, 10.0, seed=seed)
    edited = orig.replace_rotations(fr, jo, new)
    out = d / "out.bvh"
    write_bvh(edited, out, overwrite=True)
    back = read_bvh(out)
    changed = np.zeros(orig.values.shape, dtype=bool)
    for f, j in zip(fr, jo, strict=True):
        changed[f, orig.rotation_columns[j]] = True
    assert_changed_text(out, edited.values, changed, decimals)
    half = 0.5 * 10.0**-decimals
    assert np.abs(back.values - edited.values)[changed].max() <= half * (1 + 1e-9)
    np.testing.assert_array_equal(back.values[~changed], orig.values[~changed])
    a, b = src.read_bytes().splitlines(), out.read_bytes().splitlines()
    rows = np.flatnonzero(changed.any(axis=1))
    first = len(a) - orig.n_frames
    assert [i for i in range(len(a)) if a[i] != b[i]] == [
        first + r for r in rows if a[first + r] != b[first + r]
    ]
    for r in rows:  # in a changed row, the unchanged numbers keep their text
        ta, tb = a[first + r].split(), b[first + r].split()
        assert [t for c, t in enumerate(ta) if not changed[r, c]] == [
            t for c, t in enumerate(tb) if not changed[r, c]
        ]
    angle = np.degrees(Q.angle(back.quaternions[fr, jo], new))
    assert angle.max() < 1.5 * 10.0**-decimals + 1e-9


def test_fresh_motion_written(tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    q = Q.random((12, 4), seed=rng)
    m = Motion(
        joint_names=["root", "a", "b:c", "d e"],
        parents=[-1, 0, 1, 0],
        quaternions=q,
        frame_time=1 / 30,
        offsets=np.arange(12.0).reshape(4, 3),
        rotation_orders=["ZXY", "XYX", None, "YZX"],
        end_sites={2: np.array([0.0, 1.5, 0.0])},
    )
    out = tmp_path / "fresh.bvh"
    write_bvh(m, out)
    back = read_bvh(out)
    assert back.joint_names == m.joint_names
    np.testing.assert_array_equal(back.parents, m.parents)
    np.testing.assert_array_equal(back.offsets, m.offsets)
    assert back.rotation_orders == ["ZXY", "XYX", "ZXY", "YZX"]
    assert_same_rotations(back.quaternions, q, tol=1e-12)
    assert back.frame_time == pytest.approx(1 / 30, abs=1e-15)
    np.testing.assert_array_equal(back.end_sites[2], [0.0, 1.5, 0.0])
    # a motion with its own channel table and no raw data
    m2 = read_bvh(fixture("bvh/six_channels.bvh"))
    m2.raw = {}
    write_bvh(m2, tmp_path / "six.bvh")
    back2 = read_bvh(tmp_path / "six.bvh")
    np.testing.assert_array_equal(back2.values, m2.values)
    assert back2.channels == m2.channels


def test_fresh_motion_with_gaps_refused(tmp_path: Path) -> None:
    q = Q.random((3, 1), seed=0)
    q[1, 0] = np.nan
    m = Motion(joint_names=["r"], parents=[-1], quaternions=q, frame_time=0.01)
    with pytest.raises(MocapError, match="frame 1"):
        write_bvh(m, tmp_path / "gap.bvh")


def test_writer_safety(tmp_path: Path) -> None:
    src = tmp_path / "in.bvh"
    src.write_bytes(fixture("bvh/orders/order_XYZ.bvh").read_bytes())
    m = read_bvh(src)
    with pytest.raises(MocapError, match="input"):
        write_bvh(m, src, overwrite=True)
    out = tmp_path / "out.bvh"
    write_bvh(m, out)
    with pytest.raises(MocapError, match="exists"):
        write_bvh(m, out)
    write_bvh(m, out, overwrite=True)
    assert out.read_bytes() == src.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.bvh", "out.bvh"]


# ------------------------------------------------------------------------------- fixtures
@pytest.mark.parametrize("order", ORDERS)
def test_every_euler_order(order: str, tmp_path: Path) -> None:
    path = fixture(f"bvh/orders/order_{order}.bvh")
    m = read_bvh(path)
    assert m.rotation_orders == [order] * m.n_joints
    assert_same_rotations(m.quaternions, scipy_quaternions(m))
    ref = np.stack(
        [
            Q.from_euler(order, m.values[:, m.rotation_columns[j]], degrees=True)
            for j in range(m.n_joints)
        ],
        1,
    )
    assert_same_rotations(m.quaternions, ref)
    write_bvh(m, tmp_path / "same.bvh")
    assert (tmp_path / "same.bvh").read_bytes() == path.read_bytes()
    fr, jo, new = perturb(m, 25, 20.0, seed=5)
    write_bvh(m.replace_rotations(fr, jo, new), tmp_path / "edit.bvh")
    back = read_bvh(tmp_path / "edit.bvh")
    assert np.degrees(Q.angle(back.quaternions[fr, jo], new)).max() < rounding_deg(path)
    # the mixed file has one joint in this order
    mixed = read_bvh(fixture("bvh/orders_mixed.bvh"))
    j = mixed.joint_names.index(f"J_{order}")
    assert mixed.rotation_orders[j] == order
    assert_same_rotations(mixed.quaternions[:, j], scipy_quaternions(mixed)[:, j])


@pytest.mark.parametrize("order", ORDERS)
def test_closed_form_euler_matches_scipy(order: str) -> None:
    angles = np.random.default_rng(11).uniform(-720, 720, (2000, 3))
    angles[:5] = [[0, 90, 0], [90, 90, 90], [0, -90, 45], [180, 0, -180], [0, 0, 0]]
    ref = Rotation.from_euler(order, angles, degrees=True).as_quat(scalar_first=True)
    assert_same_rotations(_euler_quaternions(angles, order), ref, tol=1e-12)


def test_mixed_orders_unwrapped_joint() -> None:
    m = read_bvh(fixture("bvh/orders_mixed.bvh"))
    assert len(set(m.rotation_orders)) == 12
    c = m.rotation_columns[m.joint_names.index("J_ZYX"), 0]
    assert m.values[:, c].max() > 180 and m.values[:, c].min() < -160


def test_six_channel_joints(tmp_path: Path) -> None:
    path = fixture("bvh/six_channels.bvh")
    m = read_bvh(path)
    assert m.joint_names == ["Hips", "Chest", "Neck", "Head", "Prop", "Arm"]
    assert m.rotation_orders == ["ZXY", "YXZ", "ZYX", "XZY", None, "YZX"]
    assert [len(c) for c in m.channels] == [6, 6, 6, 3, 3, 4]
    np.testing.assert_array_equal(m.rotation_columns[0], [0, 1, 2])  # rotation before position
    np.testing.assert_array_equal(m.rotation_columns[1], [9, 10, 11])
    np.testing.assert_array_equal(m.rotation_columns[4], [-1, -1, -1])
    np.testing.assert_array_equal(m.rotation_columns[5], [24, 26, 27])  # Y, Z, X around Xposition
    np.testing.assert_array_equal(m.quaternions[:, 4], np.tile([1.0, 0, 0, 0], (m.n_frames, 1)))
    assert_same_rotations(m.quaternions, scipy_quaternions(m))
    assert set(m.end_sites) == {3, 5}
    write_bvh(m, tmp_path / "a.bvh")
    assert (tmp_path / "a.bvh").read_bytes() == path.read_bytes()


def test_names_with_colons_and_spaces(tmp_path: Path) -> None:
    path = fixture("bvh/names_colon_space.bvh")
    m = read_bvh(path)
    assert m.joint_names[0] == "mixamorig:Hips"
    assert "Left Fore Arm" in m.joint_names
    assert "mixamorig:Right Hand:Thumb 1" in m.joint_names
    assert m.parents.tolist() == [-1, 0, 1, 2, 1, 4]
    write_bvh(m, tmp_path / "a.bvh")
    assert (tmp_path / "a.bvh").read_bytes() == path.read_bytes()


def test_crlf_tabs_and_number_spellings(tmp_path: Path) -> None:
    path = fixture("bvh/crlf_tabs.bvh")
    m = read_bvh(path)
    assert m.raw["newline"] == "\r\n"
    assert m.raw["frame_time_text"] == "0.008333333333333333"
    assert m.frame_time == 0.008333333333333333
    np.testing.assert_array_equal(
        [m.values[k, 3 + k] for k in range(7)], [0.0, 1.5, -0.0, 25.0, 0.001, -0.25, 7.0]
    )
    # edit a rotation in every spelled row, on a joint that does not hold the spelled cell
    fr = np.arange(7)
    jo = np.full(7, 3)
    edited = m.replace_rotations(fr, jo, Q.random(7, seed=2))
    write_bvh(edited, tmp_path / "e.bvh")
    rows = motion_rows(tmp_path / "e.bvh")
    assert [rows[k][3 + k] for k in range(7)] == [
        b"0",
        b"+1.5",
        b"-0",
        b"2.5e1",
        b"1E-3",
        b"-.25",
        b"7.",
    ]
    data = (tmp_path / "e.bvh").read_bytes()
    assert data.count(b"\n") == data.count(b"\r\n")
    assert b"\t\r\n" in data  # the trailing tab of each row is kept


def test_every_fixture_round_trips(tmp_path: Path) -> None:
    assert len(FIXTURE_BVH) >= 20
    for rel in FIXTURE_BVH:
        path = FIXTURES / rel
        m = read_bvh(path)
        assert_same_rotations(m.quaternions, scipy_quaternions(m))
        out = tmp_path / path.name
        write_bvh(m, out, overwrite=True)
        assert out.read_bytes() == path.read_bytes(), rel


def test_corruption_table_matches_takes() -> None:
    import csv

    with open(fixture("corruptions.csv"), newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["kind"] for r in rows} == {"flip", "spike", "offset"}
    take = read_bvh(fixture("takes/take_01.bvh"))
    truth = read_bvh(fixture("truth/take_01_clean.bvh"))
    assert take.signature == truth.signature == read_bvh(fixture("train/train_01.bvh")).signature
    ang = np.degrees(Q.angle(take.quaternions, truth.quaternions))
    listed = np.zeros(ang.shape, dtype=bool)
    for r in rows:
        f, j = int(r["frame"]), take.joint_names.index(r["joint"])
        listed[f, j] = True
        assert ang[f, j] == pytest.approx(float(r["angle_deg"]), abs=0.05)
    assert ang[~listed].max() < 0.01  # nothing else differs (beyond the 4-decimal text)
    assert ang[listed].min() > 45.0


# ------------------------------------------------------------------------------- errors
GOOD = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 1 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 1 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
1 2 3 4 5 6 7 8 9
1 2 3 4 5 6 7 8 9
"""
# line numbers in GOOD: 1 HIERARCHY, 2 ROOT, 4 OFFSET, 5 CHANNELS, 6 JOINT, 9 CHANNELS, 15 },
# 16 MOTION, 17 Frames, 18 Frame Time, 19-20 rows


def bad(tmp_path: Path, text: str | bytes, name: str = "bad.bvh") -> str:
    path = tmp_path / name
    path.write_bytes(text.encode() if isinstance(text, str) else text)
    with pytest.raises(ParseError) as info:
        read_bvh(path)
    msg = str(info.value)
    assert name in msg
    return msg


def test_good_text_reads(tmp_path: Path) -> None:
    (tmp_path / "good.bvh").write_text(GOOD)
    m = read_bvh(tmp_path / "good.bvh")
    assert m.n_frames == 2 and m.joint_names == ["Hips", "Spine"]
    assert m.end_sites[1].tolist() == [0.0, 1.0, 0.0]


def test_error_empty_file(tmp_path: Path) -> None:
    assert ":1:" in bad(tmp_path, "")
    assert ":1:" in bad(tmp_path, " \n\n", name="blank.bvh")


def test_error_binary_file(tmp_path: Path) -> None:
    msg = bad(tmp_path, GOOD.encode()[:40] + b"\x00\x01\x02" + GOOD.encode()[40:])
    assert "binary" in msg and f":{GOOD[:40].count(chr(10)) + 1}:" in msg


def test_error_undecodable_header(tmp_path: Path) -> None:
    msg = bad(tmp_path, GOOD.replace("Spine", "Sp\udcffine", 1).encode("utf-8", "surrogateescape"))
    assert ":6:" in msg and "UTF-8" in msg


def test_error_missing_hierarchy(tmp_path: Path) -> None:
    msg = bad(tmp_path, GOOD.replace("HIERARCHY\n", "\n"))
    assert ":2:" in msg and "HIERARCHY" in msg


def test_error_missing_root(tmp_path: Path) -> None:
    text = "HIERARCHY\nMOTION\nFrames: 0\nFrame Time: 0.1\n"
    msg = bad(tmp_path, text)
    assert ":2:" in msg and "ROOT" in msg


def test_error_missing_motion(tmp_path: Path) -> None:
    text = "\n".join(GOOD.splitlines()[:15]) + "\n"
    msg = bad(tmp_path, text)
    assert ":15:" in msg and "MOTION" in msg


def test_error_missing_frames(tmp_path: Path) -> None:
    msg = bad(tmp_path, GOOD.replace("Frames: 2\n", ""))
    assert ":17:" in msg and "Frames" in msg


def test_error_missing_frame_time(tmp_path: Path) -> None:
    msg = bad(tmp_path, GOOD.replace("Frame Time: 0.04\n", ""))
    assert ":18:" in msg and "Frame Time" in msg


def test_error_keywords_out_of_order(tmp_path: Path) -> None:
    text = GOOD.replace("Frames: 2\nFrame Time: 0.04", "Frame Time: 0.04\nFrames: 2")
    msg = bad(tmp_path, text)
    assert ":17:" in msg and "Frames" in msg
    # MOTION missing before Frames:
    msg = bad(tmp_path, GOOD.replace("MOTION\n", ""), "c.bvh")
    assert ":16:" in msg and "MOTION" in msg


def test_error_unbalanced_braces(tmp_path: Path) -> None:
    msg = bad(tmp_path, GOOD.replace("}\nMOTION", "}\n}\nMOTION"))
    assert ":16:" in msg and "unbalanced" in msg
    lines = GOOD.splitlines(keepends=True)
    del lines[14]  # the root's closing brace
    msg = bad(tmp_path, "".join(lines), "open.bvh")
    assert ":15:" in msg and "unbalanced" in msg and "'Hips'" in msg
    assert "(line 2) is not closed before MOTION" in msg
    # the file ends inside the root's block
    msg = bad(tmp_path, "".join(lines[:14]), "eof.bvh")
    assert ":14:" in msg and "block of 'Hips' (line 2) is not closed at the end of the file" in msg


def test_error_joint_without_channels(tmp_path: Path) -> None:
    msg = bad(tmp_path, GOOD.replace("    CHANNELS 3 Zrotation Xrotation Yrotation\n", ""))
    assert ":9:" in msg and "no CHANNELS" in msg and "Spine" in msg


def test_error_unknown_channel(tmp_path: Path) -> None:
    msg = bad(
        tmp_path, GOOD.replace("3 Zrotation Xrotation Yrotation", "3 Zrotation Wrotation Yrotation")
    )
    assert ":9:" in msg and "Wrotation" in msg


def test_error_channel_count(tmp_path: Path) -> None:
    msg = bad(tmp_path, GOOD.replace("CHANNELS 3 Z", "CHANNELS 4 Z"))
    assert ":9:" in msg and "CHANNELS" in msg


def test_error_bad_rotation_order(tmp_path: Path) -> None:
    msg = bad(
        tmp_path, GOOD.replace("3 Zrotation Xrotation Yrotation", "3 Zrotation Zrotation Yrotation")
    )
    assert ":9:" in msg and "Euler order" in msg


def test_error_bad_offset(tmp_path: Path) -> None:
    assert ":8:" in bad(tmp_path, GOOD.replace("OFFSET 0 1 0\n    CH", "OFFSET 0 1\n    CH"))
    msg = bad(tmp_path, GOOD.replace("OFFSET 0 1 0\n    CH", "OFFSET 0 one 0\n    CH"), "b.bvh")
    assert ":8:" in msg and "'one'" in msg
    msg = bad(tmp_path, GOOD.replace("OFFSET 0 1 0\n    CH", "OFFSET 0 nan 0\n    CH"), "c.bvh")
    assert ":8:" in msg


def test_error_bad_frame_count(tmp_path: Path) -> None:
    msg = bad(tmp_path, GOOD.replace("Frames: 2", "Frames: two"))
    assert ":17:" in msg and "two" in msg
    assert ":18:" in bad(tmp_path, GOOD.replace("Time: 0.04", "Time: -1"), "t.bvh")


def test_error_frame_count_mismatch(tmp_path: Path) -> None:
    msg = bad(tmp_path, GOOD.replace("Frames: 2", "Frames: 3"))
    assert ":17:" in msg and "3" in msg and "2 frame rows" in msg
    msg = bad(tmp_path, GOOD.replace("Frames: 2", "Frames: 1"), "b.bvh")
    assert ":17:" in msg


def test_error_row_too_short(tmp_path: Path) -> None:
    text = GOOD[: GOOD.rindex("1 2 3")] + "1 2 3 4 5 6 7 8\n"
    msg = bad(tmp_path, text)
    assert ":20:" in msg and "found 8" in msg


def test_error_row_too_long(tmp_path: Path) -> None:
    text = GOOD.replace("7 8 9\n1 2", "7 8 9 10\n1 2")
    msg = bad(tmp_path, text)
    assert ":19:" in msg and "found 10" in msg
    # one row too long and the next too short: the totals match, the rows do not
    text = GOOD.replace("7 8 9\n1 2 3 4 5 6 7 8 9", "7 8 9 1\n2 3 4 5 6 7 8 9")
    assert ":19:" in bad(tmp_path, text, "b.bvh")


def test_error_truncated_file(tmp_path: Path) -> None:
    msg = bad(tmp_path, GOOD[:-6])
    assert ":20:" in msg


def test_error_non_numeric(tmp_path: Path) -> None:
    msg = bad(tmp_path, GOOD.replace("1 2 3 4 5 6 7 8 9\n", "1 2 3 4 x5 6 7 8 9\n", 1))
    assert ":19:" in msg and "'x5'" in msg
    msg = bad(tmp_path, GOOD[:-2] + "1.2.3\n", "b.bvh")
    assert ":20:" in msg and "'1.2.3'" in msg
    msg = bad(tmp_path, GOOD[:-2] + "1-2\n", "c.bvh")
    assert ":20:" in msg


@pytest.mark.parametrize("token", ["nan", "NaN", "inf", "-inf", "1e999"])
def test_error_not_finite(token: str, tmp_path: Path) -> None:
    msg = bad(tmp_path, GOOD[:-2] + token + "\n")
    assert ":20:" in msg and token in msg and "finite" in msg


def test_error_missing_file(tmp_path: Path) -> None:
    with pytest.raises(MocapError, match=r"nope.bvh.*not found"):
        read_bvh(tmp_path / "nope.bvh")


@pytest.mark.shared_data
def test_error_in_a_long_file_names_the_line(tmp_path: Path) -> None:
    path = shared_file("bvh", "cmu_01_01.bvh")
    lines = path.read_bytes().split(b"\n")
    tokens = lines[2000].split(b" ")
    tokens[5] = b"abc"
    lines[2000] = b" ".join(tokens)
    msg = bad(tmp_path, b"\n".join(lines))
    assert ":2001:" in msg and "'abc'" in msg


# ------------------------------------------------------------------------------- layouts
def test_multiple_roots_and_brace_on_keyword_line(tmp_path: Path) -> None:
    text = (
        "HIERARCHY\nROOT A {\n OFFSET 0 0 0\n CHANNELS 3 Zrotation Xrotation Yrotation\n"
        " JOINT A child\n {\n  OFFSET 1 0 0\n  CHANNELS 3 Xrotation Yrotation Zrotation\n }\n}\n"
        "ROOT B\n{\n OFFSET 5 0 0\n CHANNELS 6 Xposition Yposition Zposition Yrotation Zrotation Yrotation\n"
        " End Site {\n  OFFSET 0 1 0\n }\n}\n"
        "MOTION\nFrames: 3\nFrame Time: 0.5\n"
        + "".join(f"{k} 10 20 30 40 50 1 2 3 {k * 10} 20 30\n" for k in range(3))
    )
    path = tmp_path / "two_roots.bvh"
    path.write_text(text)
    m = read_bvh(path)
    assert m.joint_names == ["A", "A child", "B"]
    assert m.parents.tolist() == [-1, 0, -1]
    assert m.rotation_orders == ["ZXY", "XYZ", "YZY"]
    np.testing.assert_array_equal(m.end_sites[2], [0.0, 1.0, 0.0])
    assert_same_rotations(m.quaternions, scipy_quaternions(m))
    write_bvh(m, tmp_path / "out.bvh")
    assert (tmp_path / "out.bvh").read_text() == text


def test_utf8_bom_and_names(tmp_path: Path) -> None:
    text = GOOD.replace("Spine", "Épaule gauche")
    path = tmp_path / "bom.bvh"
    path.write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))
    m = read_bvh(path)
    assert m.joint_names == ["Hips", "Épaule gauche"]
    edited = m.replace_rotations([1], [1], Q.random(1, seed=4))
    write_bvh(edited, tmp_path / "out.bvh")
    data = (tmp_path / "out.bvh").read_bytes()
    assert data.startswith(b"\xef\xbb\xbfHIERARCHY") and "Épaule gauche".encode() in data
    assert read_bvh(tmp_path / "out.bvh").raw["header"] == m.raw["header"]


def test_error_cr_only_line_endings(tmp_path: Path) -> None:
    msg = bad(tmp_path, GOOD.replace("\n", "\r"))
    assert ":1:" in msg and "CR-only" in msg


def test_header_longer_than_the_first_read(tmp_path: Path) -> None:
    """A skeleton whose header is larger than the reader's first 64 kB read."""
    n = 1200
    parts = ["HIERARCHY\nROOT j0\n{\n OFFSET 0 0 0\n CHANNELS 3 Zrotation Xrotation Yrotation\n"]
    for k in range(1, n):
        parts.append(
            f" JOINT j{k}\n {{\n  OFFSET 0 1 0\n  CHANNELS 3 Xrotation Yrotation Zrotation\n }}\n"
        )
    parts.append("}\nMOTION\nFrames: 2\nFrame Time: 0.1\n")
    row = " ".join(["1.5"] * (3 * n))
    text = "".join(parts) + row + "\n" + row + "\n"
    assert len(text.split("MOTION")[0]) > 1 << 16
    path = tmp_path / "wide.bvh"
    path.write_text(text)
    m = read_bvh(path)
    assert m.n_joints == n and m.values.shape == (2, 3 * n)
    write_bvh(m, tmp_path / "out.bvh")
    assert (tmp_path / "out.bvh").read_text() == text
    msg = bad(tmp_path, text.replace("JOINT j1100\n", "JOINT j1100\n x\n"), "wide_bad.bvh")
    line = text.split("JOINT j1100\n")[0].count("\n") + 2
    assert f":{line}:" in msg


@pytest.mark.shared_data
def test_nul_byte_in_a_long_motion_block(tmp_path: Path) -> None:
    data = bytearray(shared_file("bvh", "cmu_12_01_walk.bvh").read_bytes())
    lines = data.split(b"\n")
    lines[300] = lines[300][:10] + b"\x00" + lines[300][10:]
    msg = bad(tmp_path, b"\n".join(lines))
    assert ":301:" in msg and "binary" in msg


@pytest.mark.shared_data
def test_quaternions_equal_rigidmap_from_euler_and_make_continuous() -> None:
    """The reader's closed-form, blockwise conversion is rigidmap's from_euler + make_continuous."""
    m = read_bvh(fixture("bvh/orders_mixed.bvh"))
    ref = np.zeros_like(m.quaternions)
    ref[..., 0] = 1.0
    for j, order in enumerate(m.rotation_orders):
        ref[:, j] = Q.from_euler(order, m.values[:, m.rotation_columns[j]], degrees=True)
    ref = Q.make_continuous(ref, axis=0)
    np.testing.assert_allclose(m.quaternions, ref, rtol=0, atol=1e-15)
    # long enough to cross the reader's frame blocks
    big = read_bvh(shared_file("bvh", "cmu_01_01.bvh"))
    ref = Q.make_continuous(
        np.stack(
            [
                Q.from_euler("ZYX", big.values[:, big.rotation_columns[j]], degrees=True)
                for j in range(31)
            ],
            1,
        ),
        axis=0,
    )
    np.testing.assert_allclose(big.quaternions, ref, rtol=0, atol=1e-15)


@pytest.mark.shared_data
def test_select_frames_twice_then_write(tmp_path: Path) -> None:
    path = shared_file("bvh", "cmu_12_01_walk.bvh")
    m = read_bvh(path)
    sub = m.select_frames(slice(100, 300)).select_frames(np.arange(0, 200, 7))
    write_bvh(sub, tmp_path / "s.bvh")
    assert motion_rows(tmp_path / "s.bvh") == motion_rows(path)[100:300:7]
    assert read_bvh(tmp_path / "s.bvh").n_frames == len(range(100, 300, 7))
