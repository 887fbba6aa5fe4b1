"""The glitch catalogue (``lab.glitches``): shares, masks, sizes, placement rules, resampling."""

from __future__ import annotations

import functools
from fractions import Fraction

import numpy as np
import pytest
from conftest import shared_file
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from lab import glitches as G
from mocap_clean import Motion, read_motion
from rigidmap import quaternion as Q

NAMES = ["Hips", "Spine", "LeftUpLeg", "LeftLeg", "RightUpLeg", "RightLeg", "Fixed", "Head"]
PARENTS = [-1, 0, 0, 2, 0, 4, 1, 1]
OFFSETS = [[0, 0, 0], [0, 10, 0], [2, 0, 0], [0, -20, 0], [-2, 0, 0], [0, -20, 0], [0, 5, 0],
           [0, 8, 0]]  # fmt: skip
ORDERS = ["ZXY", "ZXY", "ZYX", "XYZ", "ZYX", "YXZ", None, None]
GAPS = {3: slice(500, 521), 4: slice(1500, 1503), 7: slice(900, 901)}
ELIGIBLE = [1, 2, 3, 4, 5, 7]  # no root, no constant "Fixed"
RATE = 120.0


def synthetic(frames: int = 2400, seed: int = 0, gaps: bool = True) -> Motion:
    """Eight joints, smooth motion at 120 Hz, a constant joint and a few gaps."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames)[:, None, None] / RATE
    freq = rng.uniform(0.3, 1.5, (1, 8, 3))
    phase = rng.uniform(0, 2 * np.pi, (1, 8, 3))
    amp = rng.uniform(0.2, 0.7, (1, 8, 3))
    rv = amp * np.sin(2 * np.pi * freq * t + phase) + rng.uniform(-1, 1, (1, 8, 3))
    rv[:, 6] = 0.0  # "Fixed": identity throughout
    q = Q.make_continuous(Q.exp_map(rv))
    if gaps:
        for j, sl in GAPS.items():
            q[sl, j] = np.nan
    return Motion(
        NAMES, PARENTS, q, 1 / RATE, offsets=np.array(OFFSETS, dtype=float),
        rotation_orders=list(ORDERS),
        end_sites={3: np.array([0.0, -18.0, 0.0]), 5: np.array([0.0, -18.0, 0.0])},
        format="test",
    )  # fmt: skip


@functools.cache
def _cmu() -> Motion:
    return read_motion(shared_file("bvh", "cmu_01_01.bvh"))


def cmu() -> Motion:
    return _cmu()


def same_rotations(a: np.ndarray, b: np.ndarray) -> bool:
    """Bitwise equal up to each quaternion's sign (NaN equal to NaN)."""
    sign = np.where(np.nansum(a * b, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    return bool(np.array_equal(a * sign, b, equal_nan=True))


def deg(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    return np.degrees(Q.angle(p, q))


def frames_range(
    motion: Motion, kind: str, duration_s: tuple[float, float] | None = None
) -> tuple[int, int]:
    lo_s, hi_s = duration_s or G.KINDS[kind].duration_s
    lo = max(1, round(lo_s * motion.frame_rate))
    return lo, max(lo, round(hi_s * motion.frame_rate))


def check_corruption(
    orig: Motion,
    res: G.Corruption,
    share: float,
    tol: float,
    duration_s: tuple[float, float] | None = None,
) -> None:
    """Everything every kind must satisfy."""
    bad, mask = res.motion, res.mask
    assert bad is not orig
    assert mask.shape == (orig.n_frames, orig.n_joints) and mask.dtype == bool
    # Outside the mask: bitwise unchanged; validity unchanged.
    same = ~mask
    assert np.array_equal(bad.quaternions[same], orig.quaternions[same], equal_nan=True)
    assert np.array_equal(bad.valid, orig.valid)
    if orig.values is not None:
        touched = np.zeros(orig.values.shape, dtype=bool)
        for j in np.flatnonzero(mask.any(axis=0)):
            cols = orig.rotation_columns[j]
            touched[np.ix_(mask[:, j], cols[cols >= 0])] = True
        assert np.array_equal(bad.values[~touched], orig.values[~touched])
    # Only present cells of the eligible columns; about `share` of them.
    cols = list(res.columns)
    assert not mask[:, [j for j in range(orig.n_joints) if j not in cols]].any()
    assert not mask[~orig.valid].any()
    assert abs(res.share - share) <= tol, res.share
    assert res.share == pytest.approx(mask[:, cols].sum() / orig.valid[:, cols].sum())
    # Every corrupted cell differs (beyond rounding) unless a swap exchanged near-equal rotations.
    fr, jo = np.nonzero(mask)
    if res.kind != "swap":
        assert (deg(bad.quaternions[fr, jo], orig.quaternions[fr, jo]) > 1.0).all()
    # The glitches make up the mask exactly, apart, with a clean frame around each, no gaps near.
    lo, hi = frames_range(orig, res.kind, duration_s)
    rebuilt = np.zeros_like(mask)
    n = orig.n_frames
    for g in res.glitches:
        assert g.kind == res.kind
        assert all(type(i) is int for i in g.joints)
        j = list(g.joints)
        assert not rebuilt[g.start : g.start + g.length, j].any(), "overlap"
        rebuilt[g.start : g.start + g.length, j] = True
        assert g.length >= lo and g.length <= hi
        assert g.start >= 1 and g.start + g.length <= n - 1, "touches the take's edge"
        # The window start-2 .. end+1 is present: no gap in or next to the glitch or its margin.
        assert orig.valid[max(0, g.start - 2) : g.start + g.length + 2, j].all()
    assert np.array_equal(rebuilt, mask)
    for g in res.glitches:
        j = list(g.joints)
        assert not mask[g.start - 1, j].any() and not mask[g.start + g.length, j].any()


# ------------------------------------------------------------------------- every kind, synthetic


@pytest.mark.parametrize("kind", list(G.KINDS))
def test_each_kind_on_synthetic_take(kind: str) -> None:
    m = synthetic()
    before = m.quaternions.copy()
    res = G.corrupt(m, kind, seed=3)
    assert np.array_equal(m.quaternions, before, equal_nan=True)  # the input is left alone
    assert not m.changed.any()
    assert res.columns == tuple(ELIGIBLE)
    assert len(res.glitches) >= 1
    check_corruption(m, res, 0.02, 0.002)
    assert res.motion.changed.sum() == res.mask.sum()


@pytest.mark.parametrize("kind", list(G.KINDS))
def test_seeded_repeatable(kind: str) -> None:
    m = synthetic()
    a, b = G.corrupt(m, kind, seed=7), G.corrupt(m, kind, seed=7)
    assert np.array_equal(a.mask, b.mask)
    assert np.array_equal(a.motion.quaternions, b.motion.quaternions, equal_nan=True)
    assert [(g.joints, g.start, g.length, g.size_deg) for g in a.glitches] == [
        (g.joints, g.start, g.length, g.size_deg) for g in b.glitches
    ]
    gen = G.corrupt(m, kind, seed=np.random.default_rng(7))
    assert np.array_equal(gen.mask, a.mask)
    assert not np.array_equal(G.corrupt(m, kind, seed=8).mask, a.mask)


@pytest.mark.parametrize("kind", ["pop", "offset", "small", "twist"])
def test_local_offsets_have_the_drawn_size(kind: str) -> None:
    m = synthetic()
    res = G.corrupt(m, kind, seed=1)
    lo, hi = G.KINDS[kind].size_deg
    for g in res.glitches:
        (j,) = g.joints
        fr = g.frames
        assert lo - 1e-9 <= g.size_deg <= hi + 1e-9
        got = deg(res.motion.quaternions[fr, j], m.quaternions[fr, j])
        np.testing.assert_allclose(got, g.size_deg, atol=1e-6)
        # Applied in the joint's local frame: q·r with the recorded r, on every frame.
        expect = Q.multiply(m.quaternions[fr, j], np.array(g.rotation))
        np.testing.assert_allclose(deg(res.motion.quaternions[fr, j], expect), 0.0, atol=1e-6)
    if kind == "pop":
        assert {g.length for g in res.glitches} == {1}


def test_twist_flips_about_the_bone_axis() -> None:
    m = synthetic()
    res = G.corrupt(m, "twist", seed=2, share=0.05)
    seen = set()
    for g in res.glitches:
        (j,) = g.joints
        seen.add(j)
        axis = Q.log_map(np.array(g.rotation))
        assert np.linalg.norm(axis) == pytest.approx(np.pi)
        child = {1: 6, 2: 3, 4: 5}.get(j)  # Spine's first child with an offset is "Fixed"
        bone = np.array(OFFSETS[child], float) if child is not None else m.end_sites.get(j, None)
        if bone is None:  # Head: no child, no End Site — a random axis
            continue
        bone = bone / np.linalg.norm(bone)
        assert abs(abs(axis @ bone) / np.pi - 1.0) < 1e-9
        # A twist moves no child: the bone keeps its direction in the parent's frame.
        fr = g.frames
        np.testing.assert_allclose(
            Q.rotate(res.motion.quaternions[fr, j], bone), Q.rotate(m.quaternions[fr, j], bone),
            atol=1e-9,
        )  # fmt: skip
    assert seen - {7}, "no twist on a joint with a bone"


def test_hold_is_the_frame_before_times_an_offset() -> None:
    m = synthetic()
    res = G.corrupt(m, "hold", seed=4, share=0.05)
    for g in res.glitches:
        (j,) = g.joints
        run = res.motion.quaternions[g.frames, j]
        assert 30.0 <= g.size_deg <= 90.0
        np.testing.assert_allclose(deg(run, run[:1]), 0.0, atol=1e-6)  # held constant
        np.testing.assert_allclose(
            deg(run, m.quaternions[g.start - 1, j][None]), g.size_deg, atol=1e-6
        )
        lo, hi = frames_range(m, "hold")
        assert lo <= g.length <= hi


def _one_channel_changed(e0: np.ndarray, e1: np.ndarray, channel: int, delta: float) -> bool:
    """Whether the Euler triples differ by ``delta`` in ``channel`` alone (modulo 360°),
    comparing ``e1`` or its equivalent triple ``(a+180, 180-b, c+180)`` (Tait–Bryan)."""
    alt = e1 + np.array([180.0, 0.0, 180.0])
    alt[..., 1] = 180.0 - e1[..., 1]
    want = np.zeros(3)
    want[channel] = delta
    ok = []
    for cand in (e1, alt):
        d = (cand - e0 - want + 180.0) % 360.0 - 180.0
        ok.append(np.all(np.abs(d) < 1e-6, axis=-1))
    return bool(np.all(ok[0] | ok[1]))


def check_euler(m: Motion, res: G.Corruption) -> None:
    channels = set()
    for g in res.glitches:
        (j,) = g.joints
        order = m.rotation_orders[j] or "ZXY"
        assert g.order == order
        assert 90.0 <= abs(g.delta_deg) <= 180.0 and g.size_deg == abs(g.delta_deg)
        channels.add(g.channel)
        fr = g.frames
        # scipy, independently: upper-case sequences are intrinsic, as BVH channels are.
        r0 = Rotation.from_quat(m.quaternions[fr, j], scalar_first=True)
        r1 = Rotation.from_quat(res.motion.quaternions[fr, j], scalar_first=True)
        e0 = r0.as_euler(order, degrees=True)
        e1 = r1.as_euler(order, degrees=True)
        assert _one_channel_changed(e0, e1, g.channel, g.delta_deg)
        e0[:, g.channel] += g.delta_deg
        expect = Rotation.from_euler(order, e0, degrees=True)
        np.testing.assert_allclose(np.degrees((expect.inv() * r1).magnitude()), 0.0, atol=1e-6)
        # One channel jumping by δ rotates the joint by |δ|.
        np.testing.assert_allclose(
            np.degrees((r0.inv() * r1).magnitude()), abs(g.delta_deg), atol=1e-6
        )
    assert channels == {0, 1, 2}


def test_euler_changes_one_channel_of_the_joints_order() -> None:
    m = synthetic()
    res = G.corrupt(m, "euler", seed=5, share=0.05)
    check_euler(m, res)
    assert {g.order for g in res.glitches} >= {"ZXY", "ZYX", "XYZ", "YXZ"}
    lo, hi = frames_range(m, "euler")
    assert (lo, hi) == (1, 8)
    assert {g.length for g in res.glitches} == set(range(1, 9))


def test_swap_exchanges_the_two_rotations() -> None:
    m = synthetic()
    res = G.corrupt(m, "swap", seed=6)
    pairs = {g.joints for g in res.glitches}
    assert pairs <= {(2, 4), (3, 5)}
    for g in res.glitches:
        a, b = g.joints
        fr = g.frames
        for x, y in ((a, b), (b, a)):
            got, want = res.motion.quaternions[fr, x], m.quaternions[fr, y]
            sign = np.sign(np.sum(got * want, axis=-1))[:, None]
            np.testing.assert_allclose(got, sign * want, rtol=0, atol=4e-16)
        assert g.size_deg == pytest.approx(
            float(np.median(deg(m.quaternions[fr, a], m.quaternions[fr, b])))
        )
        assert res.mask[fr][:, [a, b]].all()


def test_share_overrides_and_ranges() -> None:
    m = synthetic()
    res = G.corrupt(m, "offset", seed=0, share=0.1, duration_s=(0.1, 0.2), size_deg=60.0)
    check_corruption(m, res, 0.1, 0.002, (0.1, 0.2))
    assert {round(g.size_deg, 9) for g in res.glitches} == {60.0}
    assert all(12 <= g.length <= 24 for g in res.glitches)
    none = G.corrupt(m, "pop", seed=0, share=0.0)
    assert not none.mask.any() and none.glitches == ()
    assert np.array_equal(none.motion.quaternions, m.quaternions, equal_nan=True)
    only = G.corrupt(m, "pop", seed=0, columns=["LeftLeg", 5])
    assert only.columns == (3, 5)
    assert set(np.flatnonzero(only.mask.any(axis=0))) == {3, 5}
    table = res.table()
    assert list(table.columns) == ["kind", "joint", "joints", "start", "length", "start_s",
                                   "duration_s", "size_deg", "channel", "delta_deg"]  # fmt: skip
    assert table["length"].sum() == res.mask.sum()
    assert set(table["joint"]) <= {NAMES[j] for j in ELIGIBLE}


def test_errors() -> None:
    m = synthetic()
    with pytest.raises(ValueError, match="Unknown glitch kind"):
        G.corrupt(m, "spike", seed=0)
    with pytest.raises(ValueError, match="share"):
        G.corrupt(m, "pop", seed=0, share=1.0)
    with pytest.raises(ValueError, match="mirror pairs"):
        G.corrupt(m, "swap", seed=0, columns=["Spine", "LeftLeg"])
    roots = Motion(["LKnee", "RKnee"], [-1, -1], m.quaternions[:, 2:4], m.frame_time)
    with pytest.raises(ValueError, match="columns="):  # every joint a root (Plug-in-Gait)
        G.corrupt(roots, "pop", seed=0)
    assert G.corrupt(roots, "swap", seed=0, columns=[0, 1]).glitches


@pytest.mark.parametrize("kind", ["pop", "small", "swap", "hold"])
def test_rules_hold_on_a_gappy_take(kind: str) -> None:
    m = synthetic(gaps=False)
    q = m.quaternions.copy()
    holes = np.random.default_rng(1).random(q.shape[:2]) < 0.03
    holes[:, [0, 6]] = False
    q[holes] = np.nan
    gappy = Motion(NAMES, PARENTS, q, m.frame_time, offsets=m.offsets, rotation_orders=ORDERS)
    res = G.corrupt(gappy, kind, seed=0, share=0.1, duration_s=(0.0, 0.05))
    assert len(res.glitches) > 10
    check_corruption(gappy, res, 0.1, 0.1, (0.0, 0.05))  # the rules, whatever share fitted


def test_edges_only_when_asked() -> None:
    q = Q.make_continuous(Q.exp_map(np.linspace(0, 2, 20)[:, None, None] * [[[0, 0, 1]]]))
    m = Motion(["root", "arm"], [-1, 0], np.concatenate([q, q], axis=1), 1 / RATE)
    starts, ends = set(), set()
    for seed in range(20):
        for edges in (False, True):
            res = G.corrupt(m, "pop", seed=seed, share=0.3, edges=edges)
            s = {g.start for g in res.glitches}
            if not edges:
                assert 0 not in s and 19 not in s
            else:
                starts |= s
                ends |= {g.start + g.length - 1 for g in res.glitches}
    assert 0 in starts and 19 in ends
    hold = G.corrupt(m, "hold", seed=0, share=0.5, duration_s=(1 / RATE, 3 / RATE), edges=True)
    for g in hold.glitches:  # from frame 0 the first frame's own pose is held
        before = m.quaternions[max(g.start - 1, 0), 1]
        np.testing.assert_allclose(deg(hold.motion.quaternions[g.frames, 1], before[None]),
                                   g.size_deg, atol=1e-6)  # fmt: skip


def test_default_columns_skip_roots_and_constant_tracks() -> None:
    m = synthetic()
    assert G.default_columns(m) == ELIGIBLE
    q = m.quaternions.copy()
    q[:, 7] = np.nan  # a joint never present
    m2 = Motion(NAMES, PARENTS, q, m.frame_time)
    assert 7 not in G.default_columns(m2)


# ------------------------------------------------------------------------------ resampling


def test_resample_same_rate_is_identity() -> None:
    m = synthetic()
    r = G.resample(m, RATE)
    assert r.n_frames == m.n_frames and r.frame_time == m.frame_time
    assert np.array_equal(r.quaternions, m.quaternions, equal_nan=True)
    assert np.array_equal(r.valid, m.valid)
    assert r is not m and r.quaternions is not m.quaternions


def test_resample_down_keeps_every_fourth_frame() -> None:
    m = synthetic()
    r = G.resample(m, 30.0)
    assert r.n_frames == (m.n_frames - 1) // 4 + 1
    assert r.frame_rate == pytest.approx(30.0)
    assert np.array_equal(r.quaternions, m.quaternions[::4], equal_nan=True)
    assert np.array_equal(r.valid, m.valid[::4])


def test_resample_between_frames_and_gaps() -> None:
    m = synthetic()
    r = G.resample(m, 80.0)  # 3 new frames per 2 old: on, 2/3 and 1/3 past a frame
    k = np.arange(r.n_frames)
    i0 = (k * 3) // 2
    w = ((k * 3) % 2) / 2.0
    i1 = np.minimum(i0 + 1, m.n_frames - 1)
    both = m.valid[i0] & m.valid[i1]
    expect_valid = np.where((w == 0)[:, None], m.valid[i0], both)
    assert np.array_equal(r.valid, expect_valid)
    mid = (w > 0)[:, None] & r.valid
    fr, jo = np.nonzero(mid)
    expect = Q.slerp(m.quaternions[i0[fr], jo], m.quaternions[i1[fr], jo], w[fr])
    np.testing.assert_allclose(deg(r.quaternions[fr, jo], expect), 0.0, atol=1e-6)
    assert np.isnan(r.quaternions[~r.valid]).all()


def test_retime_identity_and_speed() -> None:
    m = synthetic()
    same = G.retime(m, 1.0)
    assert np.array_equal(same.quaternions, m.quaternions, equal_nan=True)
    assert same.frame_time == m.frame_time
    fast = G.retime(m, 2.0)
    assert fast.frame_time == m.frame_time and fast.n_frames == (m.n_frames - 1) // 2 + 1
    assert np.array_equal(fast.quaternions, m.quaternions[::2], equal_nan=True)
    slow = G.retime(m, 0.5)
    assert slow.n_frames == 2 * m.n_frames - 1
    assert np.array_equal(slow.quaternions[::2], m.quaternions, equal_nan=True)
    with pytest.raises(ValueError):
        G.retime(m, 0.0)
    with pytest.raises(ValueError):
        G.resample(m, -1.0)


def random_motion(frames: int, joints: int, seed: int, gap_rate: float) -> Motion:
    rng = np.random.default_rng(seed)
    rv = np.cumsum(rng.normal(0, 0.3, (frames, joints, 3)), axis=0)
    q = Q.make_continuous(Q.exp_map(rv))
    q[rng.random((frames, joints)) < gap_rate] = np.nan
    return Motion([f"j{i}" for i in range(joints)], [-1, *range(joints - 1)], q, 1 / 120)


motions = st.builds(
    random_motion,
    frames=st.integers(2, 60),
    joints=st.integers(1, 3),
    seed=st.integers(0, 2**16),
    gap_rate=st.sampled_from([0.0, 0.1, 0.3]),
)


@settings(max_examples=60, deadline=None)
@given(m=motions, step=st.integers(1, 5))
def test_resample_by_whole_steps_keeps_frames(m: Motion, step: int) -> None:
    down = G.resample(m, RATE / step)
    # The kept frames exactly; a sign may flip to keep the (sparser) track sign-continuous.
    assert same_rotations(down.quaternions, m.quaternions[::step])
    assert np.array_equal(down.valid, m.valid[::step])
    up = G.resample(m, RATE * step)
    assert up.n_frames == (m.n_frames - 1) * step + 1
    back = G.resample(up, RATE)
    assert np.array_equal(back.quaternions, m.quaternions, equal_nan=True)
    assert np.array_equal(back.valid, m.valid)


@settings(max_examples=60, deadline=None)
@given(
    m=motions,
    factor=st.one_of(
        st.builds(Fraction, st.integers(1, 12), st.integers(1, 8)),
        st.sampled_from([Fraction(1.2345678), Fraction(0.3141593)]),
    ),
)
def test_retime_samples_the_arc_between_neighbours(m: Motion, factor: Fraction) -> None:
    out = G.retime(m, float(factor))
    n = m.n_frames
    assert out.n_frames == int((n - 1) / factor) + 1
    u = np.arange(out.n_frames) * float(factor)
    i0 = np.minimum(np.floor(u + 1e-9).astype(int), n - 1)
    w = np.clip(u - i0, 0.0, 1.0)
    w[np.abs(w) < 1e-9] = 0.0
    i1 = np.minimum(i0 + 1, n - 1)
    on = w == 0
    assert np.array_equal(out.valid, np.where(on[:, None], m.valid[i0], m.valid[i0] & m.valid[i1]))
    # Kept frames are the same rotations (the sign may flip: the output is sign-continuous).
    assert same_rotations(out.quaternions[on], m.quaternions[i0[on]])
    fr, jo = np.nonzero(out.valid & ~on[:, None])
    if fr.size:
        a, b, x = m.quaternions[i0[fr], jo], m.quaternions[i1[fr], jo], out.quaternions[fr, jo]
        whole = Q.angle(a, b)
        np.testing.assert_allclose(Q.angle(a, x), w[fr] * whole, atol=1e-7)
        np.testing.assert_allclose(Q.angle(x, b), (1 - w[fr]) * whole, atol=1e-7)
    # Sign-continuous along time, as every Motion is.
    d = np.sum(out.quaternions[1:] * out.quaternions[:-1], axis=-1)
    assert not (d < 0).any()


# ---------------------------------------------------------------------------------- jitter


def test_jitter_is_small_noise_on_eligible_cells() -> None:
    m = synthetic()
    j = G.jitter(m, 1.0, seed=0)
    cols = ELIGIBLE
    others = [i for i in range(m.n_joints) if i not in cols]
    assert np.array_equal(j.quaternions[:, others], m.quaternions[:, others], equal_nan=True)
    assert np.array_equal(j.valid, m.valid)
    present = m.valid[:, cols]
    a = deg(j.quaternions[:, cols][present], m.quaternions[:, cols][present])
    assert np.sqrt(np.mean(a**2)) == pytest.approx(1.0, rel=0.05)
    assert a.max() < 5.0
    again = G.jitter(m, 1.0, seed=0)
    assert np.array_equal(again.quaternions, j.quaternions, equal_nan=True)
    assert np.isnan(j.quaternions[~m.valid]).all()


# ------------------------------------------------------------------------------ a real take


@pytest.mark.shared_data
@pytest.mark.parametrize("kind", list(G.KINDS))
def test_each_kind_on_cmu(kind: str) -> None:
    m = cmu()
    res = G.corrupt(m, kind, seed=0)
    assert len(res.columns) == 26  # 31 joints less the root and 4 constant tracks
    check_corruption(m, res, 0.02, 0.002)
    # The channel table follows the rotations (writers rewrite the corrupted cells).
    fr, jo = np.nonzero(res.mask)
    for j in np.unique(jo):
        rows = fr[jo == j]
        vals = res.motion.values[np.ix_(rows, m.rotation_columns[j])]
        q = Q.from_euler(m.rotation_orders[j], vals, degrees=True)
        np.testing.assert_allclose(deg(q, res.motion.quaternions[rows, j]), 0.0, atol=1e-6)
    if kind == "euler":
        check_euler(m, res)
        assert {g.order for g in res.glitches} == {"ZYX"}


@pytest.mark.shared_data
def test_resample_cmu() -> None:
    m = cmu()  # 0.0083333 s frames: 120.00048 Hz
    assert np.array_equal(G.resample(m, 120.0).quaternions, m.quaternions)
    assert np.array_equal(G.retime(m, 1.0).values, m.values)
    r = G.resample(m, 30.0)
    assert np.array_equal(r.quaternions, m.quaternions[::4])
    assert np.array_equal(r.values, m.values[::4])  # root translations too
    assert r.frame_time == m.frame_time * 4
    up = G.resample(m, 240.0)
    # Root translations linearly, Euler angles from the slerped rotations.
    np.testing.assert_allclose(up.values[1::2, :3], (m.values[:-1, :3] + m.values[1:, :3]) / 2)
    for j in range(m.n_joints):
        q = Q.from_euler(m.rotation_orders[j], up.values[:, m.rotation_columns[j]], degrees=True)
        np.testing.assert_allclose(deg(q, up.quaternions[:, j]), 0.0, atol=1e-6)
    assert np.array_equal(G.resample(up, 120.0).quaternions, m.quaternions)
