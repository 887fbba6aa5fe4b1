"""The Motion data model: construction checks, selection, replacing rotations, skeleton checks."""

from __future__ import annotations

import numpy as np
import pytest

from mocap_clean import MocapError, Motion, SkeletonMismatchError
from mocap_clean.motion import mirror_pairs
from rigidmap import quaternion as Q


def euler_motion(frames: int = 50, seed: int = 0) -> Motion:
    """Three joints in a chain with unwrapped ZXY angles beyond ±180°."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, frames)[:, None]
    angles = np.concatenate(
        [400 * t + rng.normal(0, 1, (frames, 3)) for _ in range(3)], axis=1
    )  # (F, 9), drifting past 360°
    angles[:, [1, 4, 7]] = np.clip(angles[:, [1, 4, 7]], -80, 80)
    cols = np.arange(9).reshape(3, 3)
    quats = Q.make_continuous(Q.from_euler("ZXY", angles.reshape(frames, 3, 3), degrees=True))
    return Motion(
        joint_names=["hip", "knee", "ankle"],
        parents=[-1, 0, 1],
        quaternions=quats,
        frame_time=1 / 120,
        rotation_orders=["ZXY"] * 3,
        values=angles,
        rotation_columns=cols,
        format="test",
    )


def test_shapes_are_checked():
    with pytest.raises(ValueError, match=r"shape \(frames, 2, 4\)"):
        Motion(
            joint_names=["a", "b"], parents=[-1, 0], quaternions=np.zeros((5, 3, 4)), frame_time=0.1
        )
    with pytest.raises(ValueError, match=r"`parents` to have shape \(2,\)"):
        Motion(
            joint_names=["a", "b"], parents=[-1], quaternions=np.zeros((5, 2, 4)), frame_time=0.1
        )


def test_valid_defaults_to_finite_rows():
    q = Q.identity((4, 2))
    q[1, 0] = np.nan
    m = Motion(joint_names=["a", "b"], parents=[-1, 0], quaternions=q, frame_time=0.1)
    assert m.valid.tolist() == [[True, True], [False, True], [True, True], [True, True]]


def test_replace_rotations_keeps_unwrapped_angles_and_marks_cells():
    m = euler_motion()
    frames = np.array([10, 30, 49])
    joints = np.array([0, 2, 1])
    delta = Q.exp_map(np.tile([0.0, 0.05, 0.0], (3, 1)))
    new = Q.multiply(m.quaternions[frames, joints], delta)
    out = m.replace_rotations(frames, joints, new)
    # the original is untouched (functions return new objects)
    assert not m.changed.any()
    assert out.changed.sum() == 3 and out.changed[frames, joints].all()
    cols = m.rotation_columns[joints]
    new_angles = out.values[frames[:, None], cols]
    old_angles = m.values[frames[:, None], cols]
    # nearest triple: a 2.9° change moves angles by a few degrees, never by ±180 or 360
    assert np.abs(new_angles - old_angles).max() < 5.0
    np.testing.assert_array_less(1e-12, np.abs(new_angles - old_angles).max())
    back = Q.from_euler("ZXY", new_angles, degrees=True)
    assert np.all(Q.angle(back, new) < 1e-9)
    # everything else is bitwise the same
    mask = np.ones_like(m.values, dtype=bool)
    mask[frames[:, None], cols] = False
    assert np.array_equal(out.values[mask], m.values[mask])
    # sign continuity is kept at the replaced cells
    assert np.all(np.sum(out.quaternions[frames, joints] * m.quaternions[frames, joints], -1) > 0)


def test_replace_rotations_errors():
    m = euler_motion()
    with pytest.raises(ValueError, match="one length"):
        m.replace_rotations([1, 2], [0], Q.identity(2))
    with pytest.raises(ValueError, match="frame index out of range"):
        m.replace_rotations([500], [0], Q.identity(1))
    with pytest.raises(ValueError, match="zero norm"):
        m.replace_rotations([1], [0], np.zeros((1, 4)))


def test_select_frames_and_joints():
    m = euler_motion()
    sub = m.select_frames(slice(10, 20))
    assert sub.n_frames == 10
    assert np.array_equal(sub.quaternions, m.quaternions[10:20])
    assert np.array_equal(sub.raw["frame_index"], np.arange(10, 20))
    j = m.select_joints(["hip", "ankle"])
    assert j.joint_names == ["hip", "ankle"]
    assert j.parents.tolist() == [-1, 0]  # ankle's nearest selected ancestor is hip
    with pytest.raises(MocapError, match="no joint named 'toe'"):
        m.select_joints(["toe"])


def test_check_skeleton_lists_differences():
    m = euler_motion()
    m.check_skeleton(["hip", "knee", "ankle"], [-1, 0, 1])
    with pytest.raises(SkeletonMismatchError, match="missing toe; not in the model ankle"):
        m.check_skeleton(["hip", "knee", "toe"])
    with pytest.raises(SkeletonMismatchError, match=r"different parents ankle"):
        m.check_skeleton(["hip", "knee", "ankle"], [-1, 0, 0])


def test_error_message_format():
    e = MocapError("bad value 'x'", file="a.bvh", line=12)
    assert str(e) == "a.bvh:12: bad value 'x'"
    e = MocapError("zero-norm quaternion", file="t.csv", frame=3, joint="knee")
    assert str(e) == "t.csv: frame 3, joint 'knee': zero-norm quaternion"
    assert isinstance(e, ValueError)


def test_mirror_pairs_name_styles() -> None:
    names = [
        "Hips", "LeftUpLeg", "RightUpLeg",  # CMU
        "l_thigh", "r_thigh",  # Theia
        "hip_flexion_r", "hip_flexion_l",  # OpenSim coordinates (right first)
        "LKneeAngles", "RKneeAngles",  # Plug-in-Gait
        "LThumb", "RThumb", "LowerBack", "Root",  # L/R before upper case; not "Lower", "Root"
        "thigh_L", "thigh_R", "lHip", "rHip",  # suffixes; GAMES-105 lower-case prefix
        "upper_left_arm", "upper_right_arm", "LEFT_FOOT", "RIGHT_FOOT",
        "LeftOnly", "L_toe", "R_toe", "knee_r",
    ]  # fmt: skip
    got = {(names[a], names[b]) for a, b in mirror_pairs(names)}
    assert got == {
        ("LeftUpLeg", "RightUpLeg"), ("l_thigh", "r_thigh"), ("hip_flexion_l", "hip_flexion_r"),
        ("LKneeAngles", "RKneeAngles"), ("LThumb", "RThumb"), ("thigh_L", "thigh_R"),
        ("lHip", "rHip"), ("upper_left_arm", "upper_right_arm"), ("LEFT_FOOT", "RIGHT_FOOT"),
        ("L_toe", "R_toe"),
    }  # fmt: skip
    pairs = mirror_pairs(names)
    assert pairs == sorted(pairs)
    flat = [i for p in pairs for i in p]
    assert len(flat) == len(set(flat))
    opensim = ["pelvis", "hip_r", "knee_r", "ankle_r", "hip_l", "knee_l", "ankle_l", "lumbar"]
    assert mirror_pairs(opensim) == [(4, 1), (5, 2), (6, 3)]
    assert mirror_pairs(["Spine", "Neck"]) == []
