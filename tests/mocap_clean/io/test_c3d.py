"""C3D reading and writing: ROTATION segment poses (Theia3D) and Plug-in-Gait angle points."""

from __future__ import annotations

from pathlib import Path

import ezc3d
import numpy as np
import pytest
from conftest import shared_file
from scipy.spatial.transform import Rotation

from mocap_clean.errors import ConfigError, MocapError, ParseError
from mocap_clean.io import c3d as c3d_mod
from mocap_clean.io import read_motion, write_motion
from mocap_clean.io.c3d import angle_convention, read_c3d, segment_orientations, write_c3d
from mocap_clean.io.c3d import writer as c3d_writer
from mocap_clean.io.trees import load_tree, segment_base_name, theia_tree
from rigidmap import quaternion as Q

THEIA = ("c3d", "theia_rotation_example.c3d")
PIG = [("c3d", "pig_motion3_ff.c3d"), ("c3d", "pig_plugin_sample09.c3d")]
MARKERS = ("c3d", "kinetics_tennis_serve_markers.c3d")

#: Float32 storage of rotations: a round trip is exact only to about this.
F32 = 2e-6


# ----------------------------------------------------------------------------- helpers
def raw_c3d(path: Path) -> ezc3d.c3d:
    return ezc3d.c3d(str(path))


def flat_params(c: ezc3d.c3d) -> dict[tuple[str, str], object]:
    out = {}
    for g, gv in c["parameters"].items():
        for k, v in gv.items():
            if isinstance(v, dict) and "value" in v:
                val = v["value"]
                out[(g, k)] = list(val) if isinstance(val, list) else np.asarray(val).tolist()
    return out


def differing_bytes(a: Path, b: Path) -> np.ndarray:
    """Offsets of the bytes that differ between two files of the same length."""
    x = np.frombuffer(a.read_bytes(), dtype=np.uint8)
    y = np.frombuffer(b.read_bytes(), dtype=np.uint8)
    assert x.shape == y.shape
    return np.flatnonzero(x != y)


def point_layout(path: Path) -> tuple[int, int, int]:
    """(data offset, bytes per frame, bytes per word) of the POINT/analog data, from the header.

    Per frame: POINT:USED × (x, y, z, residual word), then the analog samples; float32 words when
    POINT:SCALE < 0, else int16 (the test files are Intel or DEC, both little-endian integers).
    """
    b = path.read_bytes()
    scale = raw_c3d(path)["parameters"]["POINT"]["SCALE"]["value"][0]
    word = 4 if scale < 0 else 2
    n_points, n_analog = int.from_bytes(b[2:4], "little"), int.from_bytes(b[4:6], "little")
    start = int.from_bytes(b[16:18], "little")
    return (start - 1) * 512, (4 * n_points + n_analog) * word, word


def rotation_bytes(path: Path, frames: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Byte offsets of the 3×3 rotation words of the given (frame, segment) poses.

    ROTATION block at block ROTATION:DATA_START; per frame, per segment: 16 float32 (4×4,
    column-major) and a float32 residual.
    """
    c = raw_c3d(path)
    start = int(c["parameters"]["ROTATION"]["DATA_START"]["value"][0])
    n_seg = int(c["parameters"]["ROTATION"]["USED"]["value"][0])
    k = np.array([4 * col + row for col in range(3) for row in range(3)])
    words = ((frames * n_seg + segments) * 17)[:, None] + k[None, :]
    return ((start - 1) * 512 + 4 * words.reshape(-1, 1) + np.arange(4)).reshape(-1)


def scipy_quat(mats: np.ndarray) -> np.ndarray:
    """(n, 3, 3) → (n, 4) scalar first, via scipy directly."""
    return Rotation.from_matrix(mats).as_quat(scalar_first=True)


def same_rotation(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Angle in radians between rotations (antipodal-aware)."""
    r = Q.multiply(Q.conjugate(p), q)
    return 2.0 * np.arctan2(np.linalg.norm(r[..., 1:], axis=-1), np.abs(r[..., 0]))


def make_rotation_c3d(
    path: Path,
    mats: np.ndarray,
    labels: list[str],
    *,
    point_rate: float = 50.0,
    ratio: int = 1,
) -> Path:
    """Write a C3D holding only a ROTATION group: mats (S, F, 4, 4), F = ratio × point frames."""
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [point_rate]
    c.add_parameter("ROTATION", "LABELS", labels)
    c.add_parameter("ROTATION", "USED", [len(labels)])
    # ezc3d writes ROTATION:RATE = POINT:RATE unless it is set (a pitfall when RATIO ≠ 1).
    c.add_parameter("ROTATION", "RATE", [point_rate * ratio])
    c.add_parameter("TRIAL", "NOTE", ["synthetic"])
    c["data"]["rotations"] = np.moveaxis(mats, (-2, -1), (0, 1)).copy()
    # ezc3d fails with no point frames; an empty (4, 0, frames) array works.
    c["data"]["points"] = np.zeros((4, 0, mats.shape[1] // ratio))
    c.write(str(path))
    return path


def synthetic_poses(n_seg: int, n_frames: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    mats = np.zeros((n_seg, n_frames, 4, 4))
    # Smooth random motions so the quaternion tracks are continuous.
    base = Rotation.random(n_seg, random_state=seed)
    for s in range(n_seg):
        rv = np.cumsum(rng.normal(scale=0.05, size=(n_frames, 3)), axis=0)
        mats[s, :, :3, :3] = (base[s] * Rotation.from_rotvec(rv)).as_matrix()
    mats[:, :, :3, 3] = rng.normal(scale=100.0, size=(n_seg, n_frames, 3))
    mats[:, :, 3, 3] = 1.0
    return mats


SYN_TREE = {"segments": {"root": "", "thigh": "root", "shank": "thigh", "arm": "root"}}
SYN_LABELS = ["root_4X4", "thigh_4X4", "shank_4X4", "arm_4X4", "prop_4X4"]


@pytest.fixture
def synthetic(tmp_path: Path) -> tuple[Path, np.ndarray]:
    mats = synthetic_poses(len(SYN_LABELS), 30)
    mats[1, 5, :3, :] = np.nan  # thigh gap → thigh and shank joints invalid at frame 5
    mats[0, 12:14, :3, :] = np.nan  # root gap → root, thigh, arm invalid; shank stays valid
    return make_rotation_c3d(tmp_path / "syn.c3d", mats, SYN_LABELS), mats


# ----------------------------------------------------------------------------- trees
def test_theia_tree_is_shipped_and_documented() -> None:
    tree = theia_tree()
    assert len(tree.segments) == 21
    assert tree.parents["pelvis"] is None and tree.parents["worldbody"] is None
    assert tree.parents["l_shank"] == "l_thigh" and tree.parents["head"] == "neck"
    assert tree.parents["l_uarm"] == "l_clavicle" and tree.parents["torso"] == "pelvis"


def test_tree_from_toml_file(tmp_path: Path) -> None:
    p = tmp_path / "tree.toml"
    p.write_text('name = "x"\n[segments]\nb = "a"\nc = "b"\na = ""\n', encoding="utf-8")
    tree = load_tree(p)
    assert tree.parents == {"b": "a", "c": "b", "a": None}
    m = tree.match(["c", "b_4X4", "a", "z"])
    # Parents come before children; the unmentioned segment is kept as a root.
    assert m.names == ["a", "b", "c", "z"]
    assert m.parents.tolist() == [-1, 0, 1, -1]
    assert m.segments.tolist() == [2, 1, 0, 3]
    assert m.unlisted == ["z"]


@pytest.mark.parametrize(
    ("tree", "needle"),
    [
        ({"a": "b", "b": "c", "c": "a"}, "cycle"),
        ({"a": "a"}, "its own parent"),
        ({"a": 3}, "must be a segment name"),
        ({"segments": {"a": ""}, "segmets": {}}, "unknown key"),
        ({}, "no segments"),
    ],
)
def test_bad_tree_is_config_error(tree: dict, needle: str) -> None:
    with pytest.raises(ConfigError, match=needle):
        load_tree(tree)


def test_bad_toml_tree(tmp_path: Path) -> None:
    p = tmp_path / "bad.toml"
    p.write_text("[segments\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"bad\.toml"):
        load_tree(p)
    with pytest.raises(ConfigError, match="not found"):
        load_tree(tmp_path / "missing.toml")


def test_segment_base_name() -> None:
    assert segment_base_name("pelvis_4X4") == "pelvis"
    assert segment_base_name("l_foot_4x4") == "l_foot"
    assert segment_base_name("_4X4") == "_4X4"


# ----------------------------------------------------------------------------- synthetic rotations
def test_synthetic_joint_rotations_match_scipy(synthetic: tuple[Path, np.ndarray]) -> None:
    path, mats = synthetic
    m = read_c3d(path, tree=SYN_TREE)
    assert m.format == "c3d" and m.frame_rate == pytest.approx(50.0)
    assert m.joint_names == ["root", "thigh", "shank", "arm", "prop"]
    assert m.parents.tolist() == [-1, 0, 1, 0, -1]
    assert m.raw["unlisted_segments"] == ["prop_4X4"]
    # Expected validity: own segment and parent segment present.
    seg_ok = np.isfinite(mats[..., :3, :3]).all(axis=(-2, -1)).T  # (F, S)
    expect_valid = seg_ok.copy()
    expect_valid[:, 1] &= seg_ok[:, 0]
    expect_valid[:, 2] &= seg_ok[:, 1]
    expect_valid[:, 3] &= seg_ok[:, 0]
    assert np.array_equal(m.valid, expect_valid)
    assert np.isnan(m.quaternions[~m.valid]).all()
    # Joint rotations: parent⁻¹ · child with scipy, from the float32 matrices as stored.
    stored = np.moveaxis(raw_c3d(path)["data"]["rotations"], (0, 1), (-2, -1))  # (S, F, 4, 4)
    for j, parent in [(0, None), (1, 0), (2, 1), (3, 0), (4, None)]:
        ok = m.valid[:, j]
        child = Rotation.from_matrix(stored[j, ok, :3, :3])
        r = (
            child
            if parent is None
            else Rotation.from_matrix(stored[parent, ok, :3, :3]).inv() * child
        )
        assert same_rotation(m.quaternions[ok, j], r.as_quat(scalar_first=True)).max() < 1e-9
        # and the stored matrices are the synthetic ones to float32 precision
        assert np.abs(stored[j, ok, :3, :3] - mats[j, ok, :3, :3]).max() < 1e-6
    # Sign-continuous along time across the gaps.
    q = m.quaternions
    for j in range(m.n_joints):
        f = np.flatnonzero(m.valid[:, j])
        assert (np.sum(q[f[1:], j] * q[f[:-1], j], axis=-1) > 0).all()
    so = segment_orientations(m)
    assert so.names == SYN_LABELS and so.quaternions.shape == (30, 5, 4)
    assert np.array_equal(so.valid, seg_ok)
    assert np.allclose(
        so.translations[seg_ok], np.swapaxes(mats[..., :3, 3], 0, 1)[seg_ok], atol=1e-3
    )


def test_synthetic_default_tree_does_not_fit(synthetic: tuple[Path, np.ndarray]) -> None:
    path, _ = synthetic
    with pytest.raises(ConfigError, match="worldbody") as err:
        read_c3d(path)
    assert str(path) in str(err.value)


def test_tree_naming_missing_segment(synthetic: tuple[Path, np.ndarray]) -> None:
    path, _ = synthetic
    with pytest.raises(ConfigError, match="'elbow'") as err:
        read_c3d(path, tree={"root": "", "elbow": "root"})
    assert "root_4X4" in str(err.value)  # lists the file's segments


def test_synthetic_write_changed_rotation_moves_descendants(
    synthetic: tuple[Path, np.ndarray], tmp_path: Path
) -> None:
    path, _ = synthetic
    m = read_c3d(path, tree=SYN_TREE)
    thigh = m.joint_index("thigh")
    frames = np.array([2, 20])
    new = Q.multiply(
        m.quaternions[frames, thigh], Q.from_euler("XYZ", [[0.0, 30.0, 0.0]] * 2, degrees=True)
    )
    out = write_c3d(m.replace_rotations(frames, [thigh, thigh], new), tmp_path / "out.c3d")
    back = read_c3d(out, tree=SYN_TREE)
    assert same_rotation(back.quaternions[frames, thigh], new).max() < 1e-6
    # Every other joint rotation is unchanged, including the shank below the changed thigh.
    keep = np.ones_like(m.valid)
    keep[frames, thigh] = False
    diff = same_rotation(back.quaternions, m.quaternions)
    assert np.nanmax(np.where(keep & m.valid, diff, np.nan)) < F32
    assert np.array_equal(back.valid, m.valid)
    # Globally the thigh and the shank moved in those frames, nothing else did; translations kept.
    a = raw_c3d(path)["data"]["rotations"]
    b = raw_c3d(out)["data"]["rotations"]
    moved = np.abs(np.nan_to_num(a[:3, :3] - b[:3, :3])).max(axis=(0, 1)) > 1e-6  # (S, F)
    expect = np.zeros_like(moved)
    expect[1, frames] = expect[2, frames] = True
    assert np.array_equal(moved, expect)
    assert np.array_equal(np.isnan(a[:3]), np.isnan(b[:3]))
    assert np.array_equal(a[:3, 3], b[:3, 3], equal_nan=True)
    assert flat_params(raw_c3d(out))[("TRIAL", "NOTE")] == ["synthetic"]
    s_idx, f_idx = np.nonzero(expect)
    diff = differing_bytes(path, out)
    assert diff.size and np.isin(diff, rotation_bytes(path, f_idx, s_idx)).all()


def test_ratio_two_rate_and_write(tmp_path: Path) -> None:
    mats = synthetic_poses(2, 20, seed=3)
    path = make_rotation_c3d(tmp_path / "r2.c3d", mats, ["a", "b"], point_rate=50.0, ratio=2)
    tree = {"a": "", "b": "a"}
    m = read_c3d(path, tree=tree)
    assert m.n_frames == 20 and m.frame_rate == pytest.approx(100.0)
    new = Q.from_euler("ZXY", [[10.0, 20.0, 30.0]], degrees=True)
    out = write_c3d(m.replace_rotations([7], [1], new), tmp_path / "r2out.c3d")
    c = raw_c3d(out)
    assert c["data"]["rotations"].shape == (4, 4, 2, 20)
    assert c["parameters"]["ROTATION"]["RATIO"]["value"][0] == 2
    assert c["parameters"]["ROTATION"]["RATE"]["value"][0] == pytest.approx(100.0)
    back = read_c3d(out, tree=tree)
    assert same_rotation(back.quaternions[7, 1], new[0]) < 1e-6
    # Rotation frame 7 of segment b (frames = point frames × RATIO); nothing else written.
    diff = differing_bytes(path, out)
    assert diff.size and np.isin(diff, rotation_bytes(path, np.array([7]), np.array([1]))).all()


# ----------------------------------------------------------------------------- Theia
@pytest.fixture(scope="module")
def theia() -> tuple[Path, object]:
    path = shared_file(*THEIA)
    return path, read_c3d(path)


def test_theia_read(theia) -> None:
    path, m = theia
    assert m.n_frames == 340 and m.n_joints == 21 and m.frame_rate == pytest.approx(85.0)
    assert m.joint_names[:3] == ["worldbody", "pelvis", "l_thigh"]
    assert m.raw["unlisted_segments"] == []
    assert m.parents[m.joint_index("pelvis")] == -1
    assert m.parents[m.joint_index("l_shank")] == m.joint_index("l_thigh")
    gaps = np.flatnonzero(~m.valid.all(axis=1))
    assert gaps.tolist() == [0, 336, 337, 338, 339]
    assert m.valid[:, m.joint_index("worldbody")].all()
    # Frames 336–337: the pelvis and legs are missing, so the torso (child of the pelvis) is too,
    # while the arms (children of the torso) are not.
    assert not m.valid[336, m.joint_index("torso")]
    assert m.valid[336, m.joint_index("l_uarm")]
    stored = np.moveaxis(raw_c3d(path)["data"]["rotations"], (0, 1), (-2, -1))
    so = segment_orientations(m)
    for j, name in enumerate(m.joint_names):
        s = so.names.index(name + "_4X4")
        ok = m.valid[:, j]
        p = m.parents[j]
        child = Rotation.from_matrix(stored[s, ok, :3, :3])
        if p >= 0:
            ps = so.names.index(m.joint_names[p] + "_4X4")
            child = Rotation.from_matrix(stored[ps, ok, :3, :3]).inv() * child
        assert same_rotation(m.quaternions[ok, j], child.as_quat(scalar_first=True)).max() < 1e-9
    assert so.quaternions.shape == (340, 21, 4)
    assert np.isnan(so.quaternions[0, 1]).all() and not so.valid[0, 1]


def test_theia_unchanged_write_is_identical(theia, tmp_path: Path) -> None:
    path, m = theia
    out = write_motion(m, tmp_path / "same.c3d")
    assert out.read_bytes() == path.read_bytes()
    back = read_motion(out)
    assert np.array_equal(back.valid, m.valid)
    assert np.array_equal(back.quaternions, m.quaternions, equal_nan=True)


def test_theia_replaced_rotation_round_trip(theia, tmp_path: Path) -> None:
    path, m = theia
    knee = m.joint_index("l_shank")
    frames = np.array([10, 11, 200])
    new = Q.multiply(
        m.quaternions[frames, knee], Q.from_euler("XYZ", [[25.0, -5.0, 3.0]] * 3, degrees=True)
    )
    changed = m.replace_rotations(frames, np.full(3, knee), new)
    out = write_c3d(changed, tmp_path / "knee.c3d")
    back = read_c3d(out)
    assert same_rotation(back.quaternions[frames, knee], new).max() < 1e-6
    keep = m.valid.copy()
    keep[frames, knee] = False
    assert np.nanmax(np.where(keep, same_rotation(back.quaternions, m.quaternions), np.nan)) < F32
    assert np.array_equal(back.valid, m.valid)
    # Only the shank and the segments below it (foot, toes) moved, only in those frames.
    a = raw_c3d(path)["data"]["rotations"]
    b = raw_c3d(out)["data"]["rotations"]
    moved = np.abs(np.nan_to_num(a[:3, :3] - b[:3, :3])).max(axis=(0, 1)) > 0
    labels = m.raw["segment_labels"]
    expect = np.zeros_like(moved)
    for name in ("l_shank_4X4", "l_foot_4X4", "l_toes_4X4"):
        expect[labels.index(name), frames] = True
    assert np.array_equal(moved, expect)
    # Untouched matrices are bit-identical; translations, bottom rows and gaps kept.
    assert np.array_equal(a[:, :, ~expect], b[:, :, ~expect], equal_nan=True)
    assert np.array_equal(a[:, 3], b[:, 3], equal_nan=True)
    assert np.array_equal(a[3], b[3])
    assert np.array_equal(np.isnan(a[:3, :3]), np.isnan(b[:3, :3]))
    assert flat_params(raw_c3d(path)) == flat_params(raw_c3d(out))
    # Byte level: only the 3×3 rotation words of the moved poses differ.
    s_idx, f_idx = np.nonzero(expect)
    diff = differing_bytes(path, out)
    assert diff.size and np.isin(diff, rotation_bytes(path, f_idx, s_idx)).all()
    # The written matrices are the float32 of the new orientations (orthonormal to float32).
    r = np.moveaxis(b[:3, :3, s_idx, f_idx], -1, 0)
    assert np.abs(r @ np.swapaxes(r, 1, 2) - np.eye(3)).max() < 1e-6


def test_theia_changed_root_moves_whole_body(theia, tmp_path: Path) -> None:
    _, m = theia
    pelvis = m.joint_index("pelvis")
    new = Q.multiply(
        Q.from_euler("XYZ", [[0.0, 0.0, 90.0]], degrees=True), m.quaternions[[100], pelvis]
    )
    out = write_c3d(m.replace_rotations([100], [pelvis], new), tmp_path / "root.c3d")
    back = read_c3d(out)
    assert same_rotation(back.quaternions[100], m.quaternions[100]).tolist()[pelvis] > 1.5
    others = np.delete(np.arange(m.n_joints), pelvis)
    assert same_rotation(back.quaternions[100, others], m.quaternions[100, others]).max() < F32
    b = segment_orientations(back)
    a = segment_orientations(m)
    moved = same_rotation(a.quaternions[100], b.quaternions[100]) > 1e-3
    assert moved.sum() == 20  # the pelvis and its 19 descendants; the world body stays
    assert not moved[a.names.index("worldbody_4X4")]


def test_theia_gap_cells_cannot_be_written(theia, tmp_path: Path) -> None:
    _, m = theia
    with pytest.raises(MocapError, match="gap") as err:
        write_c3d(m.replace_rotations([0], [1], Q.identity((1,))), tmp_path / "x.c3d")
    assert "frame 0" in str(err.value) and "pelvis" in str(err.value)
    torso = m.joint_index("torso")
    with pytest.raises(MocapError, match="parent") as err:
        write_c3d(m.replace_rotations([336], [torso], Q.identity((1,))), tmp_path / "x.c3d")
    assert "frame 336" in str(err.value) and "torso" in str(err.value)
    assert not (tmp_path / "x.c3d").exists()


def test_frame_limit_refused(theia, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _, m = theia
    monkeypatch.setattr(c3d_writer, "MAX_C3D_FRAMES", 300)
    changed = m.replace_rotations([5], [3], m.quaternions[[5], 3])
    with pytest.raises(MocapError, match="at most 300 frames") as err:
        write_c3d(changed, tmp_path / "long.c3d")
    assert "truncate" in str(err.value)
    assert list(tmp_path.iterdir()) == []
    # An unchanged take is copied byte for byte, so nothing can be truncated: allowed.
    assert write_c3d(m, tmp_path / "copy.c3d").read_bytes() == m.path.read_bytes()


def test_real_frame_limit_constant() -> None:
    assert c3d_mod.MAX_C3D_FRAMES == 65_535


def test_write_refusals(theia, tmp_path: Path) -> None:
    path, _ = theia
    copy = tmp_path / "in.c3d"
    copy.write_bytes(path.read_bytes())
    m = read_c3d(copy)
    with pytest.raises(MocapError, match="frame selection"):
        write_c3d(m.select_frames(slice(10, 20)), tmp_path / "sub.c3d")
    (tmp_path / "exists.c3d").write_bytes(b"x")
    with pytest.raises(MocapError, match="overwrite"):
        write_c3d(m, tmp_path / "exists.c3d")
    write_c3d(m, tmp_path / "exists.c3d", overwrite=True)
    with pytest.raises(MocapError, match="input file"):
        write_motion(m, copy, overwrite=True)
    copy.write_bytes(path.read_bytes()[:-1] + b"\x01")
    with pytest.raises(MocapError, match="changed since it was read"):
        write_c3d(m, tmp_path / "y.c3d")


# ----------------------------------------------------------------------------- Plug-in-Gait
@pytest.mark.shared_data
@pytest.mark.parametrize("parts", PIG)
def test_pig_read(parts: tuple[str, str]) -> None:
    path = shared_file(*parts)
    m = read_c3d(path)
    c = raw_c3d(path)
    labels = c["parameters"]["POINT"]["LABELS"]["value"]
    assert m.joint_names == c["parameters"]["POINT"]["ANGLES"]["value"]
    idx = [labels.index(n) for n in m.joint_names]
    pts = c["data"]["points"][:3, idx]  # (3, J, F)
    res = c["data"]["meta_points"]["residuals"][0, idx]  # (J, F)
    assert np.array_equal(m.values, pts.transpose(2, 1, 0).reshape(m.n_frames, -1), equal_nan=True)
    assert np.array_equal(m.valid, (np.isfinite(pts).all(axis=0) & (res >= 0)).T)
    assert m.frame_rate == pytest.approx(float(c["parameters"]["POINT"]["RATE"]["value"][0]))
    for j, name in enumerate(m.joint_names):
        seq, axes = angle_convention(name)
        assert m.rotation_orders[j] == seq
        ok = m.valid[:, j]
        comp = m.values[ok, 3 * j : 3 * j + 3]
        # Stored components in sequence order, angles as stored (no sign change).
        e = comp[:, [axes.index(a) for a in seq]]
        expect = Rotation.from_euler(seq, e, degrees=True).as_quat(scalar_first=True)
        assert same_rotation(m.quaternions[ok, j], expect).max() < 1e-12
    ankle = next(j for j, n in enumerate(m.joint_names) if n.startswith("LAnkleAngles"))
    assert m.rotation_orders[ankle] == "YZX"
    assert m.rotation_columns[ankle].tolist() == [3 * ankle, 3 * ankle + 2, 3 * ankle + 1]


@pytest.mark.shared_data
def test_pig_sample09_has_gaps() -> None:
    m = read_c3d(shared_file(*PIG[1]))
    assert 0.3 < (~m.valid).mean() < 0.45
    assert np.isnan(m.quaternions[~m.valid]).all()


@pytest.mark.shared_data
@pytest.mark.parametrize("parts", PIG)
def test_pig_unchanged_round_trip(parts: tuple[str, str], tmp_path: Path) -> None:
    path = shared_file(*parts)
    m = read_c3d(path)
    out = write_c3d(m, tmp_path / "same.c3d")
    assert out.read_bytes() == path.read_bytes()
    back = read_c3d(out)
    assert np.array_equal(back.values, m.values, equal_nan=True)
    assert np.array_equal(back.valid, m.valid)


@pytest.mark.shared_data
@pytest.mark.parametrize("parts", PIG)
def test_pig_replaced_cell_round_trip(parts: tuple[str, str], tmp_path: Path) -> None:
    path = shared_file(*parts)
    m = read_c3d(path)
    ankle = next(j for j, n in enumerate(m.joint_names) if n.startswith("RAnkleAngles"))
    hip = next(j for j, n in enumerate(m.joint_names) if n.startswith("LHipAngles"))
    fa = np.flatnonzero(m.valid[:, ankle])[[3, 40]]
    fh = np.flatnonzero(m.valid[:, hip])[[7]]
    frames = np.concatenate([fa, fh])
    joints = np.array([ankle, ankle, hip])
    new = Q.multiply(
        m.quaternions[frames, joints], Q.from_euler("YXZ", [[6.0, -4.0, 9.0]] * 3, degrees=True)
    )
    changed = m.replace_rotations(frames, joints, new)
    out = write_c3d(changed, tmp_path / "fixed.c3d")
    a, b = raw_c3d(path), raw_c3d(out)
    scale = float(a["parameters"]["POINT"]["SCALE"]["value"][0])
    # Float files store float32; integer files int16 counts of POINT:SCALE (rounded to a count).
    tol = 1e-4 if scale < 0 else abs(scale) / 2 + 1e-9
    back = read_c3d(out)
    cols = changed.rotation_columns[joints]
    got = back.values[frames[:, None], cols]
    want = changed.values[frames[:, None], cols]
    assert np.abs(got - want).max() <= tol
    if scale > 0:  # the written value is the nearest count
        assert np.array_equal(got, np.rint(want / scale) * scale)
    else:
        assert same_rotation(back.quaternions[frames, joints], new).max() < 1e-6
    # Every other value, marker points and analogs included, is bitwise the input's.
    keep = np.ones(m.values.shape, dtype=bool)
    for f, j in zip(frames, joints, strict=True):
        keep[f, 3 * j : 3 * j + 3] = False
    assert np.array_equal(back.values[keep], m.values[keep], equal_nan=True)
    assert np.array_equal(back.valid, m.valid)
    pa, pb = a["data"]["points"], b["data"]["points"]
    point = np.asarray(m.raw["point_index"])[joints]
    cell = np.zeros(pa.shape[1:], dtype=bool)  # (P, F)
    cell[point, frames] = True
    assert np.array_equal(pa[:, ~cell], pb[:, ~cell], equal_nan=True)
    assert np.array_equal(pa[3, cell], pb[3, cell])
    assert np.array_equal(a["data"]["analogs"], b["data"]["analogs"], equal_nan=True)
    assert flat_params(a) == flat_params(b)
    # Byte level: only the x, y, z words of the changed points differ (offsets from the header).
    diff = differing_bytes(path, out)
    base, stride, word = point_layout(path)
    expect = np.concatenate(
        [
            base
            + f * stride
            + word * (4 * p + np.arange(3 * word) // word)
            + np.arange(3 * word) % word
            for f, p in zip(frames, point, strict=True)
        ]
    )
    assert diff.size and np.isin(diff, expect).all()


@pytest.mark.shared_data
def test_pig_filled_gap_gets_a_residual(tmp_path: Path) -> None:
    path = shared_file(*PIG[1])  # integer format, POINT:SCALE ≈ 0.0966
    m = read_c3d(path)
    knee = m.joint_names.index("LKneeAngles")
    f = int(np.flatnonzero(~m.valid[:, knee])[0])
    new = Q.from_euler("YXZ", [[40.0, 2.0, -3.0]], degrees=True)
    out = write_c3d(m.replace_rotations([f], [knee], new), tmp_path / "f.c3d")
    back = read_c3d(out)
    assert back.valid[f, knee]
    scale = float(raw_c3d(path)["parameters"]["POINT"]["SCALE"]["value"][0])
    assert np.abs(back.values[f, 3 * knee : 3 * knee + 3] - [40.0, 2.0, -3.0]).max() <= scale / 2
    # The residual word (was negative) is now 0; only this point's four words changed.
    base, stride, word = point_layout(path)
    p = int(m.raw["point_index"][knee])
    at = base + f * stride + word * 4 * p
    data, written = path.read_bytes(), out.read_bytes()
    assert int.from_bytes(data[at + 3 * word : at + 4 * word], "little", signed=True) < 0
    assert int.from_bytes(written[at + 3 * word : at + 4 * word], "little", signed=True) == 0
    diff = differing_bytes(path, out)
    assert diff.size and ((diff >= at) & (diff < at + 4 * word)).all()
    assert np.array_equal(np.delete(back.valid, [f], axis=0), np.delete(m.valid, [f], axis=0))


@pytest.mark.shared_data
def test_unsupported_storage_is_refused(tmp_path: Path) -> None:
    m = read_c3d(shared_file(*PIG[0]))
    changed = m.replace_rotations([5], [0], Q.identity((1,)))
    info = c3d_mod.check_c3d_structure(m.path)
    out = bytearray(m.path.read_bytes())
    for proc, is_float in [(85, True), (86, True), (86, False)]:
        with pytest.raises(MocapError, match="cannot write changed angles") as err:
            c3d_mod._patch_angles(
                changed, {**info, "processor": proc, "float": is_float}, out, tmp_path / "x.c3d"
            )
        assert "x.c3d" in str(err.value)
    assert out == m.path.read_bytes()


@pytest.mark.shared_data
def test_pig_order_overrides() -> None:
    path = shared_file(*PIG[1])
    m = read_c3d(path, orders={"LAnkleAngles": "YXZ", "LHipAngles": ("ZXY", "YXZ")})
    j = m.joint_names.index("LAnkleAngles")
    ok = m.valid[:, j]
    e = m.values[ok, 3 * j : 3 * j + 3]
    expect = Rotation.from_euler("YXZ", e, degrees=True).as_quat(scalar_first=True)
    assert same_rotation(m.quaternions[ok, j], expect).max() < 1e-12
    h = m.joint_names.index("LHipAngles")
    assert m.rotation_orders[h] == "ZXY"
    assert m.rotation_columns[h].tolist() == [3 * h + 2, 3 * h + 1, 3 * h]
    with pytest.raises(ConfigError, match="'LElbowAngles'"):
        read_c3d(path, orders={"LElbowAngles": "YXZ"})
    with pytest.raises(ConfigError, match="three distinct"):
        read_c3d(path, orders={"LHipAngles": "yxz"})
    with pytest.raises(ConfigError, match="pair"):
        read_c3d(path, orders={"LHipAngles": ("YXZ",)})


def test_angle_conventions() -> None:
    assert angle_convention("LAnkleAngles") == ("YZX", "YXZ")
    assert angle_convention("RAnkleAnglesV") == ("YZX", "YXZ")
    assert angle_convention("LAbsAnkleAngleV") == ("YXZ", "YXZ")
    assert angle_convention("RWristAngles") == ("XYZ", "XYZ")
    assert angle_convention("LHipAngles") == ("YXZ", "YXZ")


# ----------------------------------------------------------------------------- errors
@pytest.mark.shared_data
def test_markers_only_says_what_it_has() -> None:
    path = shared_file(*MARKERS)
    with pytest.raises(ParseError) as err:
        read_c3d(path)
    msg = str(err.value)
    assert str(path) in msg and "39 marker points" in msg and "no ROTATION group" in msg


@pytest.mark.shared_data
def test_kind_mismatches() -> None:
    pig = shared_file(*PIG[0])
    with pytest.raises(ParseError, match="no ROTATION data"):
        read_c3d(pig, kind="rotations")
    with pytest.raises(ConfigError, match="unknown C3D kind"):
        read_c3d(pig, kind="quaternions")
    theia = shared_file(*THEIA)
    with pytest.raises(ParseError, match="no joint angle points"):
        read_c3d(theia, kind="angles")


@pytest.mark.shared_data
@pytest.mark.parametrize("fraction", [0.0, 0.0005, 0.002, 0.003, 0.01, 0.5, 0.9995])
@pytest.mark.parametrize("parts", [THEIA, PIG[0], PIG[1]])
def test_truncated_file_is_parse_error(
    parts: tuple[str, str], fraction: float, tmp_path: Path
) -> None:
    data = shared_file(*parts).read_bytes()
    cut = tmp_path / "cut.c3d"
    n = int(len(data) * fraction)
    if fraction > 0.9:
        n = len(data) - 600  # inside the data, past any final padding
    cut.write_bytes(data[:n])
    with pytest.raises(ParseError) as err:
        read_motion(cut)
    assert str(cut) in str(err.value)


def test_not_a_c3d(tmp_path: Path) -> None:
    p = tmp_path / "text.c3d"
    p.write_bytes(b"this is not a c3d file\n" * 100)
    with pytest.raises(ParseError, match="not a C3D"):
        read_c3d(p)
    p.write_bytes(bytes([2, 0x50]) + bytes(510) + bytes([1, 0x50, 3, 99]) + bytes(2000))
    with pytest.raises(ParseError, match="processor type"):
        read_c3d(p)


def _record_offset(data: bytes, group: str, name: str) -> int:
    """Byte offset of a parameter record's name in a C3D (Intel, as the test files are)."""
    pos = (data[0] - 1) * 512 + 4
    groups: dict[int, str] = {}
    while True:
        nlen = abs(int.from_bytes(data[pos : pos + 1], "little", signed=True))
        gid = int.from_bytes(data[pos + 1 : pos + 2], "little", signed=True)
        rec = data[pos + 2 : pos + 2 + nlen].decode("latin-1")
        if gid < 0:
            groups[-gid] = rec
        elif groups.get(gid) == group and rec == name:
            return pos + 2
        link = int.from_bytes(data[pos + 2 + nlen : pos + 4 + nlen], "little", signed=True)
        assert link != 0 and nlen != 0, f"{group}:{name} not found"
        pos = pos + 2 + nlen + link


@pytest.mark.shared_data
@pytest.mark.parametrize(
    ("parts", "group", "name", "edit", "needle"),
    [
        # Each of these made ezc3d segfault or raise an IndexError before the structure check.
        (THEIA, "MANUFACTURER", "COMPANY", "dims", "dimensions"),
        (PIG[0], "ANALOG", "SCALE", "rename", "ANALOG:SCALE"),
        (PIG[0], "ANALOG", "OFFSET", "rename", "ANALOG:OFFSET"),
        (PIG[0], "POINT", "USED", "rename", "POINT:LABELS"),
    ],
)
def test_corrupt_parameters_are_parse_errors(
    parts: tuple[str, str], group: str, name: str, edit: str, needle: str, tmp_path: Path
) -> None:
    data = bytearray(shared_file(*parts).read_bytes())
    at = _record_offset(bytes(data), group, name)
    if edit == "rename":
        data[at] = ord("%")
    else:  # the number-of-dimensions byte after the name, the link and the type
        data[at + len(name) + 3] = 153
    bad = tmp_path / "bad.c3d"
    bad.write_bytes(bytes(data))
    with pytest.raises(ParseError, match=needle) as err:
        read_c3d(bad)
    assert str(bad) in str(err.value)


@pytest.mark.shared_data
@pytest.mark.parametrize("parts", [THEIA, PIG[0], PIG[1]])
def test_byte_flips_in_the_parameter_section(parts: tuple[str, str], tmp_path: Path) -> None:
    """Random damage to the parameters gives a ParseError or a readable file, nothing else."""
    data = shared_file(*parts).read_bytes()
    end = (data[0] - 1) * 512 + data[(data[0] - 1) * 512 + 2] * 512
    rng = np.random.default_rng(7)
    bad = tmp_path / "flip.c3d"
    for _ in range(15):
        b = bytearray(data)
        for i in rng.integers(512, end, size=3):
            b[i] = int(rng.integers(256))
        bad.write_bytes(bytes(b))
        try:
            read_c3d(bad)
        except MocapError as exc:
            assert str(bad) in str(exc)


@pytest.mark.shared_data
@pytest.mark.parametrize("parts", PIG)
def test_present_cell_keeps_its_residual_word(parts: tuple[str, str], tmp_path: Path) -> None:
    """A changed cell that was present keeps its residual/camera word (the real files store 0)."""
    path = shared_file(*parts)
    m = read_c3d(path)
    hip = next(j for j, n in enumerate(m.joint_names) if n.startswith("LHipAngles"))
    f = int(np.flatnonzero(m.valid[:, hip])[5])
    base, stride, word = point_layout(path)
    at = base + f * stride + word * (4 * int(m.raw["point_index"][hip]) + 3)
    data = bytearray(path.read_bytes())
    # Camera bits 0b101 and residual count 7, in the file's own word format.
    data[at : at + word] = np.array([0x0507], dtype="<f4" if word == 4 else "<i2").tobytes()
    src = tmp_path / "in.c3d"
    src.write_bytes(bytes(data))
    m = read_c3d(src)
    new = Q.multiply(m.quaternions[[f], hip], Q.from_euler("YXZ", [[0.0, 5.0, 0.0]], degrees=True))
    out = write_c3d(m.replace_rotations([f], [hip], new), tmp_path / "out.c3d")
    written = out.read_bytes()
    assert written[at : at + word] == bytes(data[at : at + word])
    diff = differing_bytes(src, out)
    assert diff.size and ((diff >= at - 3 * word) & (diff < at)).all()
