"""Tables: long/wide CSV and parquet, Xsens DOT exports, OpenSim .mot — round trips and errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import shared_file
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mocap_clean import ConfigError, MocapError, Motion, ParseError, read_motion, write_motion
from mocap_clean.io.tables import MOT_JOINTS, read_mot, read_table, write_mot, write_table
from rigidmap import quaternion as Q

XSENS = ["xsens_dot_pelvis_quat.csv", "xsens_dot_rfemur_quat.csv"]
MOTS = ["opensim_subject01_walk1_ik.mot", "opensim_subject02_running_ik.mot"]


def same_rotation(a: np.ndarray, b: np.ndarray, atol: float) -> bool:
    """q and −q are the same rotation."""
    d = np.abs(np.sum(a * b, axis=-1))
    return bool(np.all(np.abs(d - 1.0) <= atol))


def random_motion(frames: int = 12, joints: int = 3, seed: int = 0) -> Motion:
    q = Q.make_continuous(Q.random((frames, joints), seed=seed))
    return Motion(
        joint_names=[f"j_{i}_x" for i in range(joints)],  # underscores and a '_x' inside a name
        parents=[-1, *range(joints - 1)],
        quaternions=q,
        frame_time=1 / 50,
        format="test",
    )


# ------------------------------------------------------------------------- hand-written tables
LONG_QUAT = """frame,time,joint,w,x,y,z
0,0.0,hips,0.9,0.1,0.2,0.3
0,0.0,left_up_leg,1.0,0.0,0.0,0.0
1,0.01,hips,0.89,0.11,0.2,0.31
1,0.01,left_up_leg,nan,nan,nan,nan
2,0.02,hips,-0.88,-0.12,-0.2,-0.32
"""

LONG_EULER = """frame,joint,order,rx,ry,rz,note
0,hips,ZXY,10.5,-20.25,190.0,a
0,knee,XYZ,45,0,0,b
1,hips,ZXY,11.0,-20.0,200.5,c
1,knee,XYZ,46,1,2,d
2,knee,,,,,gap
"""

WIDE_QUAT = """frame,time,hips_w,hips_x,hips_y,hips_z,left_up_leg_w,left_up_leg_x,left_up_leg_y,left_up_leg_z,root_tx
0,0.0,1.0,0.0,0.0,0.0,0.5,0.5,0.5,0.5,1.25
1,0.02,0.99,0.01,0.02,0.03,0.5,0.5,0.5,-0.5,1.5
2,0.04,0.98,0.02,0.03,0.04,,,,,1.75
"""

WIDE_EULER = """frame,hips_rx,hips_ry,hips_rz,left_up_leg_rx,left_up_leg_ry,left_up_leg_rz
0,1.0,2.0,3.0,-10,20,-30
1,1.5,2.5,3.5,-11,21,-31
"""


def write_text(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / name
    p.write_bytes(text.encode())
    return p


def as_parquet(tmp_path: Path, csv: Path) -> Path:
    df = pd.read_csv(csv, keep_default_na=True)
    out = csv.with_suffix(".parquet")
    df.to_parquet(out, index=False)
    return out


TABLES = {
    "long_quat": (LONG_QUAT, {}),
    "long_euler": (LONG_EULER, {}),
    "wide_quat": (WIDE_QUAT, {}),
    "wide_euler": (WIDE_EULER, {"order": {"hips": "ZXY", "left_up_leg": "YXZ"}}),
}


@pytest.mark.parametrize("name", sorted(TABLES))
def test_csv_unchanged_round_trip_is_byte_identical(tmp_path, name):
    text, opts = TABLES[name]
    src = write_text(tmp_path, f"{name}.csv", text)
    m = read_table(src, **opts)
    assert m.format == "table" and m.raw["layout"] == name.split("_")[0]
    out = write_table(m, tmp_path / "out.csv")
    assert out.read_bytes() == src.read_bytes()
    crlf = write_text(tmp_path, f"{name}_crlf.csv", text.replace("\n", "\r\n"))
    out2 = write_table(read_table(crlf, **opts), tmp_path / "out_crlf.csv")
    assert out2.read_bytes() == crlf.read_bytes()


@pytest.mark.parametrize("name", sorted(TABLES))
def test_parquet_unchanged_round_trip_is_exact(tmp_path, name):
    text, opts = TABLES[name]
    src = as_parquet(tmp_path, write_text(tmp_path, f"{name}.csv", text))
    m = read_table(src, **opts)
    m_csv = read_table(tmp_path / f"{name}.csv", **opts)
    np.testing.assert_array_equal(m.quaternions, m_csv.quaternions)
    np.testing.assert_array_equal(m.valid, m_csv.valid)
    out = write_table(m, tmp_path / "out.parquet")
    pd.testing.assert_frame_equal(pd.read_parquet(out), pd.read_parquet(src))


def test_long_quaternion_table_contents(tmp_path):
    m = read_table(write_text(tmp_path, "t.csv", LONG_QUAT))
    assert m.joint_names == ["hips", "left_up_leg"]
    np.testing.assert_array_equal(m.parents, [-1, -1])
    assert m.n_frames == 3 and m.frame_time == pytest.approx(0.01)
    # (1, left_up_leg) is NaN and (2, left_up_leg) has no row: both gaps.
    np.testing.assert_array_equal(m.valid, [[True, True], [True, False], [True, False]])
    assert np.isnan(m.quaternions[~m.valid]).all()
    q = np.array([0.9, 0.1, 0.2, 0.3])
    np.testing.assert_allclose(m.quaternions[0, 0], q / np.linalg.norm(q), rtol=0, atol=1e-15)
    # Sign made continuous: frame 2 was written with the opposite sign.
    assert np.dot(m.quaternions[1, 0], m.quaternions[2, 0]) > 0


def test_euler_tables_agree_with_scipy(tmp_path):
    m = read_table(write_text(tmp_path, "e.csv", LONG_EULER))
    assert m.rotation_orders == ["ZXY", "XYZ"]
    # rx, ry, rz are about X, Y, Z; the order says the sequence.
    hips = Rotation.from_euler("ZXY", [[190.0, 10.5, -20.25], [200.5, 11.0, -20.0]], degrees=True)
    knee = Rotation.from_euler("XYZ", [[45, 0, 0], [46, 1, 2]], degrees=True)
    assert same_rotation(m.quaternions[:2, 0], hips.as_quat(scalar_first=True), 1e-12)
    assert same_rotation(m.quaternions[:2, 1], knee.as_quat(scalar_first=True), 1e-12)
    np.testing.assert_array_equal(m.valid, [[True, True], [True, True], [False, False]])
    np.testing.assert_array_equal(
        m.values[:2, m.rotation_columns[0]], [[190.0, 10.5, -20.25], [200.5, 11.0, -20.0]]
    )
    w = read_table(
        write_text(tmp_path, "w.csv", WIDE_EULER), order={"hips": "ZXY", "left_up_leg": "YXZ"}
    )
    ref = Rotation.from_euler("YXZ", [[20, -10, -30], [21, -11, -31]], degrees=True)
    assert same_rotation(w.quaternions[:, 1], ref.as_quat(scalar_first=True), 1e-12)


def test_wide_table_joint_names_with_underscores_and_extra_columns(tmp_path):
    src = write_text(tmp_path, "w.csv", WIDE_QUAT)
    m = read_table(src)
    assert m.joint_names == ["hips", "left_up_leg"]
    np.testing.assert_array_equal(m.valid[:, 1], [True, True, False])
    m2 = m.replace_rotations([1], [0], [[0.0, 1.0, 0.0, 0.0]])
    out = write_table(m2, tmp_path / "o.csv")
    a, b = src.read_text().splitlines(), out.read_text().splitlines()
    assert [i for i in range(len(a)) if a[i] != b[i]] == [2]
    assert b[2].split(",")[-1] == "1.5"  # root_tx kept as text
    assert b[2].split(",")[2:6] == ["0.0", "1.0", "0.0", "0.0"]


def test_changed_euler_cell_gets_nearest_triple_and_only_its_row_changes(tmp_path):
    src = write_text(tmp_path, "e.csv", LONG_EULER)
    m = read_table(src)
    target = Q.from_euler("ZXY", [203.0, 12.0, -19.0], degrees=True)  # angle about Z beyond 180
    m2 = m.replace_rotations([1], [0], target[None])
    out = write_table(m2, tmp_path / "o.csv")
    a, b = src.read_text().splitlines(), out.read_text().splitlines()
    assert [i for i in range(len(a)) if a[i] != b[i]] == [3]
    cells = b[3].split(",")
    assert cells[:3] == ["1", "hips", "ZXY"] and cells[-1] == "c"
    np.testing.assert_allclose([float(c) for c in cells[3:6]], [12.0, -19.0, 203.0], atol=1e-9)
    back = read_table(out)
    assert same_rotation(back.quaternions[1, 0], target, 1e-12)


def test_changed_gap_cell_in_long_table_appends_a_row(tmp_path):
    m = read_table(write_text(tmp_path, "t.csv", LONG_QUAT))
    q = Q.from_euler("XYZ", [10.0, 20.0, 30.0], degrees=True)
    m2 = dataclasses_replace_valid(m, 2, 1)
    m2 = m2.replace_rotations([2], [1], q[None])
    out = write_table(m2, tmp_path / "o.csv")
    back = read_table(out)
    assert back.valid[2, 1] and same_rotation(back.quaternions[2, 1], q, 1e-15)
    assert out.read_text().splitlines()[:6] == LONG_QUAT.splitlines()[:6]


def dataclasses_replace_valid(m: Motion, f: int, j: int) -> Motion:
    """A cleanup may fill a gap on request: mark the cell valid before replacing it."""
    import dataclasses

    valid = m.valid.copy()
    valid[f, j] = True
    return dataclasses.replace(m, valid=valid)


def test_nan_gap_stays_a_gap_through_fresh_writes(tmp_path):
    m = read_table(write_text(tmp_path, "t.csv", LONG_QUAT))
    for form in ("long", "wide"):
        for suffix in (".csv", ".parquet"):
            out = write_table(m, tmp_path / f"fresh_{form}{suffix}", form=form)
            back = read_table(out)
            np.testing.assert_array_equal(back.valid, m.valid)
            np.testing.assert_array_equal(back.quaternions, m.quaternions)


def test_parent_column_and_option(tmp_path):
    text = "frame,joint,parent,w,x,y,z\n0,root,,1,0,0,0\n0,a_b,root,1,0,0,0\n0,c,a_b,1,0,0,0\n"
    m = read_table(write_text(tmp_path, "p.csv", text))
    np.testing.assert_array_equal(m.parents, [-1, 0, 1])
    w = read_table(write_text(tmp_path, "w.csv", WIDE_QUAT), parents={"left_up_leg": "hips"})
    np.testing.assert_array_equal(w.parents, [-1, 0])


@pytest.mark.parametrize("form", ["long", "wide"])
@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
@pytest.mark.parametrize("rotations", ["quaternion", "euler"])
def test_any_motion_writes_and_reads_back(tmp_path, form, suffix, rotations):
    m = random_motion()
    m.rotation_orders = ["ZXY", "XYZ", "YZX"]
    valid = m.valid.copy()
    valid[3, 1] = False
    m.valid = valid
    m.quaternions[3, 1] = np.nan
    out = write_table(m, tmp_path / f"m{suffix}", form=form, rotations=rotations)
    back = read_table(out, order=dict(zip(m.joint_names, m.rotation_orders, strict=True)))
    assert back.joint_names == m.joint_names
    np.testing.assert_array_equal(back.valid, m.valid)
    if form == "long":
        np.testing.assert_array_equal(back.parents, m.parents)
    assert back.frame_time == pytest.approx(m.frame_time, rel=1e-12)
    ok = m.valid
    if rotations == "quaternion":
        np.testing.assert_array_equal(back.quaternions[ok], m.quaternions[ok])
    else:
        assert same_rotation(back.quaternions[ok], m.quaternions[ok], 1e-12)


def test_dispatch_through_read_motion_and_write_motion(tmp_path):
    src = write_text(tmp_path, "t.csv", LONG_QUAT)
    m = read_motion(src)
    out = write_motion(m, tmp_path / "copy.csv")
    assert out.read_bytes() == src.read_bytes()
    with pytest.raises(Exception, match="exists"):
        write_motion(m, out)


# ----------------------------------------------------------------------------------- hypothesis
@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    frames=st.integers(1, 8),
    joints=st.integers(1, 4),
    seed=st.integers(0, 2**31),
    form=st.sampled_from(["long", "wide"]),
    suffix=st.sampled_from([".csv", ".parquet"]),
)
def test_random_quaternion_tables_round_trip_exactly(tmp_path, frames, joints, seed, form, suffix):
    m = random_motion(frames, joints, seed)
    out = tmp_path / f"r{suffix}"
    write_table(m, out, form=form, overwrite=True)
    back = read_table(out)
    np.testing.assert_array_equal(back.quaternions, m.quaternions)
    # and the table read back writes itself back unchanged
    again = tmp_path / f"again{suffix}"
    write_table(back, again, overwrite=True)
    assert read_table(again).quaternions.tobytes() == m.quaternions.tobytes()


_GARBAGE = st.text(alphabet="abcxyzQ#%/:;!?", min_size=1, max_size=6).filter(
    lambda s: s.strip().lower() not in ("nan", "inf", "infinity")
)


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.data(), garbage=_GARBAGE)
def test_garbage_cells_raise_parse_error_with_line_and_column(tmp_path, data, garbage):
    lines = LONG_QUAT.splitlines()
    row = data.draw(st.integers(1, len(lines) - 1))
    cols = lines[0].split(",")
    col = data.draw(st.sampled_from([c for c in cols if c != "joint"]))
    cells = lines[row].split(",")
    cells[cols.index(col)] = garbage
    lines[row] = ",".join(cells)
    p = tmp_path / "g.csv"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(ParseError) as err:
        read_table(p)
    msg = str(err.value)
    assert msg.startswith(f"{p}:{row + 1}: ")
    assert repr(col) in msg and repr(garbage.strip()) in msg


# ------------------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    ("text", "opts", "where", "what"),
    [
        (
            "frame,joint,w,x,y,z\n0,a,1,0,0,0\n1,a,0,0,0,0\n",
            {},
            ":3: frame 1, joint 'a'",
            "zero-norm",
        ),
        (
            "frame,joint,w,x,y,z\n0,a,1,0,0,0\n0,a,1,0,0,0\n",
            {},
            ":3: frame 0, joint 'a'",
            "duplicate",
        ),
        ("frame,joint,w,x,y,z\n0,a,1,0,0\n", {}, ":2:", "expected 6 values"),
        ("frame,joint,w,x,y,z\n0.5,a,1,0,0,0\n", {}, ":2:", "integer"),
        ("frame,joint,w,x,y,z\n0,a,1,inf,0,0\n", {}, ":2:", "infinite value in column 'x'"),
        ("frame,joint,w,x,y,z\n0,,1,0,0,0\n", {}, ":2:", "empty joint"),
        (
            "frame,joint,rx,ry,rz,order\n0,a,1,2,3,ZXY\n1,a,1,2,3,XYZ\n",
            {},
            ":3: joint 'a'",
            "two Euler orders",
        ),
        ("frame,joint,w,x,y\n0,a,1,0,0\n", {}, ": ", "w, x, y, z"),
        ("frame,a_w,a_x,a_y\n0,1,0,0\n", {}, ":1: joint 'a'", "missing a_z"),
        ("frame,value\n0,1\n", {}, ":1:", "cannot tell the table form"),
        (
            "frame,joint,parent,w,x,y,z\n0,a,b,1,0,0,0\n0,b,,1,0,0,0\n",
            {},
            ": joint 'a'",
            "earlier joint",
        ),
        ("", {}, ": ", "empty file"),
    ],
)
def test_parse_errors_name_file_and_place(tmp_path, text, opts, where, what):
    p = write_text(tmp_path, "bad.csv", text)
    with pytest.raises(ParseError) as err:
        read_table(p, **opts)
    assert str(err.value).startswith(f"{p}{where}"), str(err.value)
    assert what in str(err.value)


def test_parquet_errors_name_row_frame_and_joint(tmp_path):
    p = tmp_path / "z.parquet"
    pd.DataFrame(
        {
            "frame": [0, 1],
            "joint": ["a", "a"],
            "w": [1.0, 0.0],
            "x": [0.0, 0.0],
            "y": [0.0, 0.0],
            "z": [0.0, 0.0],
        }
    ).to_parquet(p)
    with pytest.raises(ParseError, match=r"z\.parquet: frame 1, joint 'a': row 1: zero-norm"):
        read_table(p)
    pd.DataFrame(
        {"frame": [0], "joint": ["a"], "w": ["one"], "x": [0.0], "y": [0.0], "z": [0.0]}
    ).to_parquet(p)
    with pytest.raises(ParseError, match=r"row 0, non-numeric value 'one' in column 'w'"):
        read_table(p)
    (tmp_path / "junk.parquet").write_bytes(b"not parquet at all")
    with pytest.raises(ParseError, match="not a readable parquet file"):
        read_table(tmp_path / "junk.parquet")


def test_binary_file_and_bad_options(tmp_path):
    p = tmp_path / "b.csv"
    p.write_bytes(b"frame,joint\x00\x01\x02")
    with pytest.raises(ParseError, match="binary file"):
        read_table(p)
    e = write_text(tmp_path, "e.csv", "frame,joint,rx,ry,rz\n0,a,1,2,3\n")
    with pytest.raises(ConfigError, match="no order"):
        read_table(e)
    with pytest.raises(ConfigError, match="intrinsic Euler order"):
        read_table(e, order="zxy")
    with pytest.raises(ConfigError, match="three distinct axes"):
        read_table(e, order="ZXZ")
    with pytest.raises(ConfigError, match="unknown table form"):
        read_table(e, form="tall")
    m = read_table(e, order="ZXY")
    with pytest.raises(ConfigError, match=r"\.csv or \.parquet"):
        write_table(m, tmp_path / "x.txt")


# ----------------------------------------------------------------------------------- Xsens DOT
@pytest.mark.shared_data
@pytest.mark.parametrize("name", XSENS)
def test_xsens_unchanged_round_trip_is_byte_identical(tmp_path, name):
    src = shared_file("tables", name)
    m = read_table(src)
    assert m.joint_names == [name.split("_")[2]]  # xsens_dot_pelvis_quat → pelvis
    assert m.raw["layout"] == "xsens" and m.valid.all()
    assert m.frame_time == pytest.approx(1 / 60, rel=1e-3)
    out = write_table(m, tmp_path / name)
    assert out.read_bytes() == src.read_bytes()


@pytest.mark.shared_data
@pytest.mark.parametrize("name", XSENS)
def test_xsens_quaternions_and_changed_frames(tmp_path, name):
    src = shared_file("tables", name)
    m = read_table(src, joint="imu")
    assert m.joint_names == ["imu"]
    df = pd.read_csv(src, skiprows=11)
    q = df[["Quat_W", "Quat_X", "Quat_Y", "Quat_Z"]].to_numpy()
    assert same_rotation(m.quaternions[:, 0], q / np.linalg.norm(q, axis=1, keepdims=True), 1e-15)
    assert np.all(np.sum(m.quaternions[1:, 0] * m.quaternions[:-1, 0], axis=1) > 0)
    new = Q.from_euler("XYZ", np.array([[10.0, 20.0, 30.0], [0.0, 0.0, 90.0]]), degrees=True)
    m2 = m.replace_rotations([5, 100], [0, 0], new)
    out = write_table(m2, tmp_path / name)
    a, b = src.read_text().splitlines(), out.read_text().splitlines()
    diff = [i for i in range(len(a)) if a[i] != b[i]]
    assert diff == [12 + 5, 12 + 100]  # 11 header lines + column row, 0-based
    for i in diff:
        ca, cb = a[i].split(","), b[i].split(",")
        assert ca[:2] == cb[:2] and ca[6:] == cb[6:]  # counters, FreeAcc, Status untouched
        # written with the sign nearest the file's original quaternion
        assert np.dot(np.array(ca[2:6], float), np.array(cb[2:6], float)) >= 0
    back = read_table(out)
    assert same_rotation(back.quaternions[[5, 100], 0], new, 1e-15)


@pytest.mark.shared_data
def test_xsens_zero_quaternion_names_line_and_frame(tmp_path):
    src = shared_file("tables", XSENS[0])
    lines = src.read_text().splitlines()
    cells = lines[20].split(",")
    cells[2:6] = ["0", "0", "0", "0"]
    lines[20] = ",".join(cells)
    p = tmp_path / "x.csv"
    p.write_text("\n".join(lines))
    with pytest.raises(ParseError, match=rf"x\.csv:21: frame {cells[0]}, joint 'x': zero-norm"):
        read_table(p)


# ---------------------------------------------------------------------------------- OpenSim .mot
@pytest.mark.shared_data
@pytest.mark.parametrize("name", MOTS)
def test_mot_unchanged_round_trip_is_byte_identical(tmp_path, name):
    src = shared_file("tables", name)
    m = read_mot(src)
    assert m.format == "mot"
    out = write_motion(m, tmp_path / name)
    assert out.read_bytes() == src.read_bytes()


@pytest.mark.shared_data
@pytest.mark.parametrize("name", MOTS)
def test_mot_joint_mapping_agrees_with_scipy(name):
    src = shared_file("tables", name)
    m = read_mot(src)
    df = pd.read_csv(src, sep="\t", skiprows=10)
    df.columns = [c.strip() for c in df.columns]
    for joint in ("pelvis", "hip_r", "lumbar"):
        j = m.joint_names.index(joint)
        coords = list(m.channels[j])
        ref = Rotation.from_euler("ZXY", df[coords].to_numpy(), degrees=True)
        assert same_rotation(m.quaternions[:, j], ref.as_quat(scalar_first=True), 1e-12)
    j = m.joint_names.index("hip_l")  # mirrored: adduction about −X, rotation about −Y
    a = df[["hip_flexion_l", "hip_adduction_l", "hip_rotation_l"]].to_numpy() * [1, -1, -1]
    ref = Rotation.from_euler("ZXY", a, degrees=True).as_quat(scalar_first=True)
    assert same_rotation(m.quaternions[:, j], ref, 1e-12)
    j = m.joint_names.index("knee_r")
    ref = Rotation.from_rotvec(np.deg2rad(df["knee_angle_r"].to_numpy())[:, None] * [0, 0, 1])
    assert same_rotation(m.quaternions[:, j], ref.as_quat(scalar_first=True), 1e-12)
    assert m.parents[m.joint_names.index("knee_r")] == m.joint_names.index("hip_r")
    assert m.valid.all()


@pytest.mark.shared_data
def test_mot_changed_joints_rewrite_only_their_coordinates(tmp_path):
    src = shared_file("tables", MOTS[1])
    m = read_mot(src)
    jh, jk, ja = (m.joint_names.index(n) for n in ("hip_l", "knee_r", "ankle_r"))
    hip = Q.multiply(m.quaternions[10, jh], Q.from_euler("XYZ", [5.0, -3.0, 2.0], degrees=True))
    # knee target with an off-axis part: written as its twist about Z (the projection)
    knee = Q.multiply(
        Q.from_euler("XYZ", [0.0, 0.0, -40.0], degrees=True),
        Q.from_euler("XYZ", [4.0, 0.0, 0.0], degrees=True),
    )
    m2 = m.replace_rotations(
        [10, 10, 20], [jh, jk, ja], np.stack([hip, knee, m.quaternions[20, ja]])
    )
    out = write_mot(m2, tmp_path / "o.mot")
    a, b = src.read_text().splitlines(), out.read_text().splitlines()
    assert [i for i in range(len(a)) if a[i] != b[i]] == [11 + 10, 11 + 20]
    cols = [c.strip() for c in a[10].split("\t")]
    changed = {
        cols[k]
        for k, (x, y) in enumerate(zip(a[21].split("\t"), b[21].split("\t"), strict=True))
        if x != y
    }
    assert changed <= {"hip_flexion_l", "hip_adduction_l", "hip_rotation_l", "knee_angle_r"}
    assert "knee_angle_r" in changed
    back = read_mot(out)
    assert same_rotation(back.quaternions[10, jh], hip, 1e-12)
    knee_angle = float(b[21].split("\t")[cols.index("knee_angle_r")])
    twist = np.rad2deg(2 * np.arctan2(knee[3], knee[0]))
    assert knee_angle == pytest.approx(twist, abs=1e-9)
    # an unchanged rotation written back gives the same angle (1-DOF, skewed ankle axis)
    x = float(a[31].split("\t")[cols.index("ankle_angle_r")])
    y = float(b[31].split("\t")[cols.index("ankle_angle_r")])
    assert y == pytest.approx(x, abs=1e-9)


@pytest.mark.shared_data
def test_mot_radians_and_errors(tmp_path):
    src = shared_file("tables", MOTS[0])
    text = src.read_text()
    deg = read_mot(src)
    lines = text.splitlines()
    head, body = lines[:11], lines[11:]
    rad_rows = []
    for ln in body:
        cells = ln.split("\t")
        rad_rows.append(
            "\t".join([cells[0]] + [repr(float(np.deg2rad(float(c)))) for c in cells[1:]])
        )
    head = [h.replace("inDegrees=yes", "inDegrees=no") for h in head]
    p = write_text(tmp_path, "r.mot", "\n".join(head + rad_rows) + "\n")
    rad = read_mot(p)
    assert same_rotation(rad.quaternions, deg.quaternions, 1e-12)
    m2 = rad.replace_rotations([0], [1], deg.quaternions[1, 1][None])
    back = read_mot(write_mot(m2, tmp_path / "r2.mot"))
    assert same_rotation(back.quaternions[0, 1], deg.quaternions[1, 1], 1e-12)

    cases = {
        "no_end.mot": (text.replace("endheader", "end"), r": no 'endheader'"),
        "rows.mot": (text.replace("nRows=73", "nRows=74"), r":84: header says nRows=74"),
        "cols.mot": (text.replace("nColumns=24", "nColumns=25"), r":11: header says nColumns"),
    }
    bad_lines = text.splitlines()
    cells = bad_lines[40].split("\t")
    cells[7] = "  oops"
    bad_lines[40] = "\t".join(cells)
    cases["cell.mot"] = (
        "\n".join(bad_lines) + "\n",
        r":41: non-numeric value 'oops' in column 'hip_flexion_r'",
    )
    short = text.splitlines()
    short[50] = short[50].rsplit("\t", 1)[0]
    cases["short.mot"] = ("\n".join(short) + "\n", r":51: expected 24 values")
    for fname, (body_text, pattern) in cases.items():
        p = write_text(tmp_path, fname, body_text)
        with pytest.raises(ParseError, match=rf"{fname}{pattern}"):
            read_mot(p)


def test_mot_table_is_consistent():
    names = [j for j, _, _ in MOT_JOINTS]
    assert len(set(names)) == len(names)
    for j, parent, coords in MOT_JOINTS:
        assert parent is None or names.index(parent) < names.index(j)
        for _, axis in coords:
            assert np.linalg.norm(axis) == pytest.approx(1.0, abs=1e-6)
        if j.endswith("_l"):
            right = dict(next(c for n, _, c in MOT_JOINTS if n == j[:-2] + "_r"))
            for coord, axis in coords:
                mirror = right[coord[:-2] + "_r"] * np.array([-1, -1, 1])
                np.testing.assert_allclose(axis, mirror)


@pytest.mark.shared_data
def test_mot_motion_can_also_be_written_as_a_table(tmp_path):
    m = read_mot(shared_file("tables", MOTS[0]))
    out = write_table(m, tmp_path / "mot.parquet", form="wide")
    back = read_table(out)
    assert back.joint_names == m.joint_names
    np.testing.assert_array_equal(back.quaternions, m.quaternions)
    with pytest.raises(ConfigError, match=r"only a motion read from a \.mot"):
        write_mot(back, tmp_path / "x.mot")


# ------------------------------------------------------------------------------------ fuzzing
@pytest.mark.shared_data
@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    which=st.sampled_from(["xsens", "mot", "long", "wide"]),
    cut=st.floats(0.0, 1.0),
    flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), max_size=4),
)
def test_damaged_files_raise_only_project_errors(tmp_path, which, cut, flips):
    if which == "xsens":
        data = shared_file("tables", XSENS[0]).read_bytes()
    elif which == "mot":
        data = shared_file("tables", MOTS[0]).read_bytes()
    else:
        data = (LONG_QUAT if which == "long" else WIDE_QUAT).encode()
    buf = bytearray(data[: max(1, int(len(data) * cut))])
    for pos, byte in flips:
        buf[min(len(buf) - 1, int(pos * len(buf)))] = byte
    p = tmp_path / ("f.mot" if which == "mot" else "f.csv")
    p.write_bytes(bytes(buf))
    try:
        m = read_motion(p)
    except MocapError:
        return
    assert m.quaternions.shape == (m.n_frames, m.n_joints, 4)
    ok = m.valid
    np.testing.assert_allclose(np.linalg.norm(m.quaternions[ok], axis=-1), 1.0, atol=1e-12)
    assert np.isnan(m.quaternions[~ok]).all()


def test_selected_frames_are_written_fresh_with_their_frame_numbers(tmp_path):
    m = read_table(write_text(tmp_path, "t.csv", LONG_QUAT))
    sub = m.select_frames([1, 2])
    out = write_table(sub, tmp_path / "sub.csv")
    df = pd.read_csv(out)
    assert sorted(set(df["frame"])) == [1, 2]
    back = read_table(out)
    np.testing.assert_array_equal(back.valid, m.valid[1:])
    np.testing.assert_array_equal(back.quaternions[back.valid], m.quaternions[1:][m.valid[1:]])
