"""Metrics against independent computations: hand loops, scipy Rotation chains and cases with known answers."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from humangen import summaries as S
from humangen import metrics as M
from humangen.motion import Motion
from humangen.rotations import axis_angle_to_matrix
from humangen.skeleton import Skeleton

L, UNIT = 3.0, 2.0  # bone length (skeleton units), cm per unit


def chain(unit_cm=UNIT) -> Skeleton:
    """root -> a -> b along +X, L apart."""
    return Skeleton(["root", "a", "b"], [-1, 0, 1], [[0, 0, 0], [L, 0, 0], [L, 0, 0]], unit_cm=unit_cm)


def tree() -> Skeleton:
    """A branching 5-joint skeleton for the random-motion comparisons."""
    return Skeleton(["root", "a", "b", "c", "d"], [-1, 0, 1, 0, 3],
                    [[0, 0, 0], [1, 2, 0], [0, 1.5, 0.5], [-1, 0, 0.3], [0, -2, 1]], unit_cm=UNIT)


def still(sk: Skeleton, t: int = 10, fps: float = 30.0) -> Motion:
    return Motion(np.tile(np.eye(3), (t, sk.n_joints, 1, 1)), np.zeros((t, 3)), fps, sk)


def random_motion(sk: Skeleton, t: int = 12, seed: int = 0, fps: float = 30.0) -> Motion:
    rng = np.random.default_rng(seed)
    lrot = Rotation.random(t * sk.n_joints, random_state=seed).as_matrix().reshape(t, sk.n_joints, 3, 3)
    return Motion(lrot, rng.normal(size=(t, 3)) * 5, fps, sk)


def rotate_joint(m: Motion, j: int, axis, deg: float) -> Motion:
    out = m.copy()
    out.lrot[:, j] = Rotation.from_rotvec(np.deg2rad(deg) * np.asarray(axis, float)).as_matrix() @ out.lrot[:, j]
    return out


def scipy_global(m: Motion):
    """Independent FK with scipy Rotation objects: global Rotations per joint (list of (T,)), positions (T, J, 3)."""
    g, p = [], []
    for i, par in enumerate(m.skeleton.parents):
        r = Rotation.from_matrix(m.lrot[:, i])
        if par < 0:
            g.append(r)
            p.append(m.root_pos.copy())
        else:
            g.append(g[par] * r)
            p.append(p[par] + g[par].apply(m.skeleton.offsets[i]))
    return g, np.stack(p, axis=1)


# --- report_mse --------------------------------------------------------------------------------------------------


def test_report_mse_matches_hand_loop():
    sk = tree()
    pred, ref = random_motion(sk, seed=1), random_motion(sk, seed=2)
    joints, frames = [0, 2, 3], [1, 4, 5, 9]
    total, count = 0.0, 0
    for t in frames:
        for j in joints:
            a, b = np.eye(4), np.eye(4)
            a[:3, :3], b[:3, :3] = pred.lrot[t, j], ref.lrot[t, j]
            a[:3, 3] = pred.root_pos[t] if j == 0 else sk.offsets[j]
            b[:3, 3] = ref.root_pos[t] if j == 0 else sk.offsets[j]
            total += ((a - b) ** 2).sum()
            count += 16
    assert M.report_mse(pred, ref, joints, frames) == pytest.approx(total / count, rel=1e-12)


def test_report_mse_known_root_shift_and_defaults():
    sk = chain()
    ref = still(sk)
    pred = ref.copy()
    pred.root_pos[:, 2] += 4.0  # raw units: squared error 16 in one of 16 entries of the root
    assert M.report_mse(pred, ref, [0]) == pytest.approx(1.0)
    assert M.report_mse(pred, ref, [0, 1]) == pytest.approx(0.5)  # the unchanged joint halves the mean
    assert M.report_mse(pred, ref, ["root"]) == pytest.approx(1.0)  # names work too
    assert M.report_mse(ref, ref, [0, 1, 2]) == 0.0
    assert M.report_mse_per_frame(pred, ref, [0]).shape == (ref.n_frames,)


def test_report_mse_uses_joint_trans_when_animated():
    sk = chain()
    ref = still(sk)
    ref.joint_trans = np.broadcast_to(sk.offsets, (ref.n_frames, 3, 3)).copy()
    pred = ref.copy()
    pred.joint_trans[:, 1, 0] += 2.0
    assert M.report_mse(pred, ref, [1]) == pytest.approx(4.0 / 16)


# --- positions and rotations -------------------------------------------------------------------------------------


def test_position_error_of_a_90_degree_joint_rotation():
    ref = still(chain())
    pred = rotate_joint(ref, 1, [0, 0, 1], 90)  # b swings from (2L, 0, 0) to (L, L, 0); root and a stay
    assert M.joint_position_error_cm(pred, ref, joints=["b"]) == pytest.approx(np.sqrt(2) * L * UNIT)
    assert M.joint_position_error_cm(pred, ref) == pytest.approx(np.sqrt(2) * L * UNIT / 3)
    assert M.joint_position_error_cm(pred, ref, joints=[0, 1]) == pytest.approx(0.0, abs=1e-12)


def test_position_error_counts_root_trajectory():
    ref = still(chain())
    pred = ref.copy()
    pred.root_pos[:, 1] += 1.5
    assert M.joint_position_error_cm(pred, ref) == pytest.approx(1.5 * UNIT)


def test_position_error_matches_scipy_fk():
    sk = tree()
    pred, ref = random_motion(sk, seed=3), random_motion(sk, seed=4)
    d = np.linalg.norm(scipy_global(pred)[1] - scipy_global(ref)[1], axis=-1) * UNIT  # (T, J)
    frames = np.array([0, 3, 7])
    np.testing.assert_allclose(M.joint_position_error_cm_per_frame(pred, ref, frames), d[frames].mean(1), rtol=1e-10)
    assert M.joint_position_error_cm(pred, ref) == pytest.approx(d.mean(), rel=1e-10)
    assert M.joint_position_error_cm(pred, ref) == pytest.approx(M.joint_position_error_cm(ref, pred))


def test_rotation_error_of_a_90_degree_joint_rotation():
    ref = still(chain())
    pred = rotate_joint(ref, 1, [0, 0, 1], 90)  # a and b turn globally by 90 degrees, root does not
    assert M.global_rotation_error_deg(pred, ref) == pytest.approx(60.0)
    assert M.global_rotation_error_deg(pred, ref, joints=[1, 2]) == pytest.approx(90.0)


def test_rotation_error_matches_scipy():
    sk = tree()
    pred, ref = random_motion(sk, seed=5), random_motion(sk, seed=6)
    gp, gr = scipy_global(pred)[0], scipy_global(ref)[0]
    ang = np.stack([np.rad2deg((gp[j].inv() * gr[j]).magnitude()) for j in range(sk.n_joints)], axis=1)
    np.testing.assert_allclose(M.global_rotation_error_deg_per_frame(pred, ref), ang.mean(1), atol=1e-6)


# --- L2Q ---------------------------------------------------------------------------------------------------------


def test_l2q_matches_scipy_quaternions_with_sign_alignment():
    sk = tree()
    pred, ref = random_motion(sk, seed=7), random_motion(sk, seed=8)
    gp, gr = scipy_global(pred)[0], scipy_global(ref)[0]
    per_frame = []
    for t in range(ref.n_frames):
        s = 0.0
        for j in range(sk.n_joints):
            a, b = gp[j][t].as_quat(), gr[j][t].as_quat()  # any sign: the nearer of +-a counts
            s += min(((a - b) ** 2).sum(), ((a + b) ** 2).sum())
        per_frame.append(np.sqrt(s))
    np.testing.assert_allclose(M.l2q_per_frame(pred, ref), per_frame, rtol=1e-10)
    assert M.l2q(pred, ref) == pytest.approx(np.mean(per_frame), rel=1e-10)
    assert M.l2q(pred, ref) == pytest.approx(M.l2q(ref, pred), rel=1e-10)


def test_l2q_known_angle_and_zero():
    ref = random_motion(chain(), seed=9)
    pred = rotate_joint(ref, 2, [1, 0, 0], 250)  # only b's global rotation changes, by 110 degrees
    # |q1 - q2| on one hemisphere = 2 sin(theta / 4) for a relative rotation theta
    assert M.l2q(pred, ref) == pytest.approx(2 * np.sin(np.deg2rad(110) / 4))
    assert M.l2q(ref, ref) == 0.0


def test_l2q_aligns_signs_near_180_degrees():
    ref = still(chain())
    ref.lrot[:, 1] = Rotation.from_rotvec([np.deg2rad(179.9), 0, 0]).as_matrix()
    pred = ref.copy()
    pred.lrot[:, 1] = Rotation.from_rotvec([np.deg2rad(180.1), 0, 0]).as_matrix()
    # matrix_to_quat puts w >= 0, so the two quaternions come out nearly opposite; aligned, 0.2 degrees apart
    # for a and for b: sqrt(2) * 2 sin(0.2 deg / 4).
    assert M.l2q(pred, ref) == pytest.approx(np.sqrt(2) * 2 * np.sin(np.deg2rad(0.2) / 4), rel=1e-6)


# --- L2P and position statistics ---------------------------------------------------------------------------------


def yaw(m: Motion, deg: float, shift=(0.0, 0.0, 0.0)) -> Motion:
    """The whole motion turned about the vertical (Y) axis and moved: every canonical quantity is unchanged."""
    r = Rotation.from_euler("y", deg, degrees=True).as_matrix()
    out = m.copy()
    out.lrot[:, 0] = r @ out.lrot[:, 0]
    out.root_pos = out.root_pos @ r.T + np.asarray(shift)
    return out


def walker(t: int = 40, fps: float = 30.0, seed: int = 0) -> Motion:
    """Root heading +Z (its local forward axis) with small wobbles, limbs moving."""
    rng = np.random.default_rng(seed)
    sk = tree()
    aa = rng.normal(scale=0.3, size=(t, sk.n_joints, 3))
    aa[:, 0] = [0.0, 0.2, 0.0] + rng.normal(scale=0.05, size=(t, 3))
    pos = np.stack([rng.normal(scale=0.1, size=t), 1 + rng.normal(scale=0.1, size=t), np.arange(t) * 0.5], 1)
    return Motion(axis_angle_to_matrix(aa), pos, fps, sk)


def test_l2p_with_unit_stats_is_plain_position_distance():
    ref = walker()
    pred = ref.copy()
    pred.root_pos[10:20] += [0.3, -0.2, 0.6]  # every joint moves by the same vector, |v| = 0.7
    k = ref.skeleton.n_joints
    stats = (np.zeros(3 * k), np.ones(3 * k))  # isotropic: the canonical rotation cannot matter
    gap = np.arange(10, 20)
    assert M.l2p(pred, ref, gap, stats) == pytest.approx(np.sqrt(k) * 0.7 * UNIT)
    assert M.l2p(ref, ref, gap, stats) == 0.0


def test_l2p_matches_hand_canonicalisation():
    ref = walker(seed=1)
    pred = walker(seed=2)
    k = ref.skeleton.n_joints
    rng = np.random.default_rng(3)
    stats = (rng.normal(size=3 * k), rng.uniform(0.5, 5.0, size=3 * k))  # anisotropic: the facing matters
    gap = np.arange(12, 25)
    # Independent: yaw of the reference root's local Z at frame 11 (gap start - 1), turned onto +X.
    fwd = ref.lrot[11, 0][:, 2]
    heading = np.arctan2(fwd[0], fwd[2])  # angle from +Z towards +X about +Y
    r = Rotation.from_rotvec([0.0, np.pi / 2 - heading, 0.0])
    assert r.apply(np.array([fwd[0], 0, fwd[2]]) / np.hypot(fwd[0], fwd[2])) == pytest.approx([1, 0, 0])
    pp, pr = scipy_global(pred)[1] * UNIT, scipy_global(ref)[1] * UNIT
    want = [np.linalg.norm((r.apply(pp[t]) - r.apply(pr[t])).ravel() / stats[1]) for t in gap]
    np.testing.assert_allclose(M.l2p_per_frame(pred, ref, gap, stats), want, rtol=1e-10)


def test_l2p_and_stats_are_invariant_to_heading_and_place():
    train = [walker(60, seed=s) for s in range(3)]
    moved = [yaw(m, 37 * (i + 1), (5.0 * i, 0.0, -3.0)) for i, m in enumerate(train)]
    s0 = M.position_stats(train, window=20, offset=7, key_frame=4)
    s1 = M.position_stats(moved, window=20, offset=7, key_frame=4)
    np.testing.assert_allclose(s0[0], s1[0], atol=1e-9)
    np.testing.assert_allclose(s0[1], s1[1], atol=1e-9)
    ref, pred = walker(seed=4), walker(seed=5)
    gap = np.arange(8, 30)
    a = M.l2p(pred, ref, gap, s0)
    b = M.l2p(yaw(pred, -80, (2, 0, 9)), yaw(ref, -80, (2, 0, 9)), gap, s0)
    assert a > 0 and a == pytest.approx(b, rel=1e-10)


@pytest.mark.parametrize("fps, window", [(30.0, 50), (120.0, 200)])
def test_position_stats_of_a_straight_walk(fps, window):
    """Root alone walking +Z at 1 unit/frame: canonical x = centred time ramp, y constant, z 0."""
    sk = Skeleton(["root"], [-1], [[0, 0, 0]], unit_cm=UNIT)
    t = window + 1  # exactly one window: i + window < T only for i = 0 (LaFAN1's strict test)
    m = Motion(np.tile(np.eye(3), (t, 1, 1, 1)), np.stack([np.zeros(t), np.full(t, 4.0), np.arange(t)], 1), fps, sk)
    mean, std = M.position_stats([m])  # defaults: LaFAN1's 50 frames at 30 fps, scaled to fps
    np.testing.assert_allclose(mean, [0.0, 4.0 * UNIT, 0.0], atol=1e-9)
    np.testing.assert_allclose(std, [np.arange(window).std() * UNIT, 0.0, 0.0], atol=1e-9)


def test_l2p_rejects_bad_stats():
    ref = walker()
    k = ref.skeleton.n_joints
    with pytest.raises(ValueError, match="stats"):
        M.l2p(ref, ref, None, (np.zeros(3 * k - 1), np.ones(3 * k - 1)))
    with pytest.raises(ValueError, match="zero"):
        M.l2p(ref, ref, None, (np.zeros(3 * k), np.zeros(3 * k)))
    with pytest.raises(ValueError, match="longer"):
        M.position_stats([ref], window=ref.n_frames)


# --- NPSS --------------------------------------------------------------------------------------------------------


def npss_loop(pred, ref):
    """Power as the squared real part of an explicit DFT, EMD of cumulative spectra, power-weighted mean."""
    t = ref.shape[0]
    c = np.cos(2 * np.pi * np.outer(np.arange(t), np.arange(t)) / t)  # Re of the DFT matrix
    num = den = 0.0
    for d in range(ref.shape[1]):
        pp, pr = (c @ pred[:, d]) ** 2, (c @ ref[:, d]) ** 2
        emd = np.abs(np.cumsum(pp / pp.sum()) - np.cumsum(pr / pr.sum())).sum()
        num, den = num + emd * pr.sum(), den + pr.sum()
    return num / den


def test_npss_from_features_matches_dft_loop_and_pools_batches():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(2, 24, 5)) + 1.0
    assert M.npss_from_features(a, b) == pytest.approx(npss_loop(a, b), rel=1e-10)
    assert M.npss_from_features(b, b) == 0.0
    # A batch pools the EMDs with the reference's power as weights (LaFAN1's np.average), not a mean of values.
    c, d = rng.normal(size=(2, 24, 5)) * 3.0
    pooled = M.npss_from_features(np.stack([a, c]), np.stack([b, d]))
    wb, wd = ((np.real(np.fft.fft(x, axis=0)) ** 2).sum() for x in (b, d))
    assert pooled == pytest.approx((npss_loop(a, b) * wb + npss_loop(c, d) * wd) / (wb + wd), rel=1e-10)


def test_npss_from_features_edge_cases():
    with pytest.raises(ValueError, match="shape"):
        M.npss_from_features(np.zeros((10, 3)), np.zeros((10, 4)))
    with pytest.raises(ValueError, match="power"):
        M.npss_from_features(np.ones((10, 2)), np.zeros((10, 2)))
    ref = np.stack([np.ones(10), np.zeros(10)], 1)  # a silent feature weighs nothing
    assert M.npss_from_features(ref, ref) == 0.0


def swinging(phase: float, t: int = 60) -> Motion:
    sk = Skeleton(["root", "a"], [-1, 0], [[0, 0, 0], [1, 0, 0]], unit_cm=UNIT)
    s = np.arange(t)
    aa = np.zeros((t, 2, 3))
    aa[:, 0, 1] = 0.8 * np.sin(2 * np.pi * s / 30 + phase)
    aa[:, 1, 2] = 0.5 * np.cos(2 * np.pi * s / 20 + phase)
    return Motion(axis_angle_to_matrix(aa), np.zeros((t, 3)), 30.0, sk)


def test_npss_is_zero_for_identical_and_grows_with_phase_shift():
    ref = swinging(0.0)
    assert M.npss(ref, ref) == 0.0
    values = [M.npss(swinging(p), ref) for p in (0.1, 0.2, 0.4, 0.8, 1.6)]
    assert all(np.diff(values) > 0) and values[0] > 0


def test_npss_features_are_continuous_and_heading_free():
    ref = swinging(0.0)
    f = np.arange(5, 50)
    q = M.npss_features(ref, f)  # continuous over time
    assert np.all((q[1:].reshape(-1, 2, 4) * q[:-1].reshape(-1, 2, 4)).sum(-1) > 0)
    pred = swinging(0.3)
    # Whole-motion turn and move: both go into the reference's canonical frame, so NPSS is unchanged.
    assert M.npss(yaw(pred, 70, (3, 0, 1)), yaw(ref, 70, (3, 0, 1)), f) == pytest.approx(M.npss(pred, ref, f))


# --- foot skate --------------------------------------------------------------------------------------------------


def feet_motion(speed_cm_s: float, lift_cm: float = 0.0, fps: float = 60.0, t: int = 30, up_axis: int = 1):
    """Root sliding along a horizontal axis; foot 'lf' right below it, foot 'rf' lifted by lift_cm (offset)."""
    down = np.zeros(3)
    down[up_axis] = -10.0
    lifted = down.copy()
    lifted[up_axis] += lift_cm / UNIT
    sk = Skeleton(["root", "lf", "rf"], [-1, 0, 0], [np.zeros(3), down, lifted], unit_cm=UNIT)
    horiz = [a for a in range(3) if a != up_axis][0]
    pos = np.zeros((t, 3))
    pos[:, horiz] = np.arange(t) * speed_cm_s / fps / UNIT
    return Motion(np.tile(np.eye(3), (t, 3, 1, 1)), pos, fps, sk)


@pytest.mark.parametrize("up_axis", [1, 2])
def test_foot_sliding_at_known_speed(up_axis):
    m = feet_motion(12.0, up_axis=up_axis)
    assert M.foot_skate(m, ["lf"], up_axis=up_axis) == pytest.approx(12.0)
    assert M.foot_skate(m, ["lf", "rf"], up_axis=up_axis) == pytest.approx(12.0)  # both on the ground
    assert M.foot_skate(still(m.skeleton), ["lf"], up_axis=up_axis) == 0.0


def test_foot_skate_contact_threshold_floor_and_weighting():
    m = feet_motion(12.0, lift_cm=5.0)
    # Own floor: each foot joint is measured from its own lowest point, so both count as in contact.
    assert M.foot_skate(m, ["rf"]) == pytest.approx(12.0)
    # The common floor of the planted foot: rf is 5 cm up, out of contact, so nothing is scored.
    floor = M.foot_floor(m, ["lf"])
    assert np.isnan(M.foot_skate(m, ["rf"], floor=floor))
    assert M.foot_skate(m, ["rf"], floor=floor, height_threshold=6.0) == pytest.approx(12.0)
    # Zhang et al. 2018 weight 2 - 2^(h/H): 1 on the floor, 2 - sqrt(2) at half the threshold, 0 above it.
    assert M.foot_skate(m, ["lf"], weighting="zhang") == pytest.approx(12.0)
    assert M.foot_skate(m, ["rf"], floor=floor, height_threshold=10.0, weighting="zhang") == pytest.approx(
        12.0 * (2 - np.sqrt(2)))
    assert M.foot_skate(m, ["lf", "rf"], floor=floor, weighting="zhang") == pytest.approx(6.0)
    with pytest.raises(ValueError, match="weighting"):
        M.foot_skate(m, ["lf"], weighting="bogus")


def test_foot_skate_on_selected_frames_only():
    m = feet_motion(0.0)
    m.root_pos[20:, 0] += np.arange(10) * 0.5  # slides from frame 19 to 20 onwards: 0.5 units/frame
    v = 0.5 * UNIT * m.fps
    assert M.foot_skate(m, ["lf"], frames=np.arange(0, 19)) == 0.0
    assert M.foot_skate(m, ["lf"], frames=np.arange(20, 30)) == pytest.approx(v)


# --- pop ---------------------------------------------------------------------------------------------------------


def test_pop_of_a_displaced_gap():
    ref = feet_motion(30.0, t=40)  # constant velocity: no velocity change anywhere
    assert M.boundary_jumps(ref, 10, 20) == pytest.approx((0.0, 0.0), abs=1e-9)
    pred = ref.copy()
    pred.root_pos[10:20, 1] += 0.25  # the gap frames sit 0.25 units higher: the velocity jumps in and out
    jump = 0.25 * UNIT * ref.fps
    assert M.boundary_jumps(pred, 10, 20) == pytest.approx((jump, jump))
    assert M.pop(pred, ref, 10, 20) == pytest.approx(jump)
    assert M.pop(ref, pred, 10, 20) == pytest.approx(-jump)
    assert M.pop(ref, ref, 10, 20) == 0.0


def test_pop_subtracts_the_reference_acceleration():
    ref = feet_motion(0.0, t=40)
    ref.root_pos[:, 0] = 0.01 * np.arange(40) ** 2  # constant acceleration: second difference 0.02 everywhere
    assert M.boundary_jumps(ref, 5, 30) == pytest.approx((0.02 * UNIT * ref.fps,) * 2)
    assert M.pop(ref.copy(), ref, 5, 30) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("gap", [(1, 10), (5, 39), (12, 12), (20, 10)])
def test_pop_needs_known_frames_around_the_gap(gap):
    ref = feet_motion(1.0, t=40)
    with pytest.raises(ValueError, match="gap"):
        M.pop(ref, ref, *gap)


# --- shapes and frame selections ---------------------------------------------------------------------------------


def test_frames_mask_equals_indices():
    sk = tree()
    pred, ref = random_motion(sk, seed=10), random_motion(sk, seed=11)
    idx = np.array([2, 3, 4, 8])
    mask = np.zeros(ref.n_frames, bool)
    mask[idx] = True
    for fn in (M.joint_position_error_cm, M.global_rotation_error_deg, M.l2q):
        assert fn(pred, ref, mask) == pytest.approx(fn(pred, ref, idx))
        assert fn(pred, ref, slice(2, 5)) == pytest.approx(fn(pred, ref, [2, 3, 4]))
    assert M.report_mse(pred, ref, [0, 1], mask) == pytest.approx(M.report_mse(pred, ref, [0, 1], idx))


@pytest.mark.parametrize("frames", [np.zeros(5, bool), np.array([0, 12]), np.array([-1]), [], np.array([[1]]),
                                    np.array([0.5])])
def test_bad_frames_raise(frames):
    ref = random_motion(tree())
    with pytest.raises(ValueError):
        M.joint_position_error_cm(ref, ref, frames)


def test_mismatched_motions_raise():
    ref = random_motion(tree(), t=12)
    with pytest.raises(ValueError, match="frames"):
        M.l2q(random_motion(tree(), t=11), ref)
    with pytest.raises(ValueError, match="skeleton"):
        M.joint_position_error_cm(random_motion(chain()), ref)
    with pytest.raises(ValueError, match="fps"):
        M.npss(random_motion(tree(), fps=60.0), ref)
    with pytest.raises(ValueError, match="joint"):
        M.global_rotation_error_deg(ref, ref, joints=[7])
    with pytest.raises(TypeError):
        M.report_mse(ref.lrot, ref, [0])


# --- aggregate ---------------------------------------------------------------------------------------------------


def test_aggregate_is_deterministic_and_brackets_the_mean():
    x = np.random.default_rng(1).normal(2.0, 1.0, size=40)
    a, b = S.mean_ci(x, seed=3), S.mean_ci(x, seed=3)
    assert a == b
    assert S.mean_ci(x, seed=4)["lo"] != a["lo"]
    assert a["mean"] == pytest.approx(x.mean()) and a["n"] == 40
    assert a["lo"] < a["mean"] < a["hi"]
    one = S.mean_ci([5.0])
    assert one["lo"] == one["mean"] == one["hi"] == 5.0
    assert S.mean_ci([1.0, np.nan, 3.0])["n"] == 2  # NaN (foot_skate without contact) is left out


def test_aggregate_coverage_of_a_known_mean():
    rng = np.random.default_rng(0)
    hits = 0
    for i in range(200):
        r = S.mean_ci(rng.normal(10.0, 3.0, size=40), n_boot=400, seed=i)
        hits += r["lo"] <= 10.0 <= r["hi"]
    assert 0.88 <= hits / 200 <= 0.99  # nominal 95%; the percentile bootstrap runs a little short at n = 40


def _disagreeing_trials(n_trials=8, per=20, seed=0):
    """Rows of SLERP and a method 0.6x SLERP on half the trials and 1.0x on the others (a little noise)."""
    import pandas as pd

    rng = np.random.default_rng(seed)
    rows = []
    for t in range(n_trials):
        for a in range(per):
            base = rng.uniform(5, 15)
            f = (0.6 if t % 2 else 1.0) * rng.uniform(0.98, 1.02)
            rows += [{"method": "SLERP", "trial": f"t{t}", "gap": 30, "a": a, "pos_cm": base},
                     {"method": "m", "trial": f"t{t}", "gap": 30, "a": a, "pos_cm": f * base}]
    return pd.DataFrame(rows)


def test_ratio_intervals_resample_trials_not_placements():
    """The placements of a trial are not independent draws: when the trials disagree, the interval must show it.
    Resampling 160 placements one by one would call this method clearly below 0.85x; over 8 trials it is not."""
    df = _disagreeing_trials()
    r = S.ratio_to(df, n_boot=1000, seed=0).set_index("method").loc["m"]
    v = df[df.method == "m"].pos_cm.to_numpy()
    b = df[df.method == "SLERP"].pos_cm.to_numpy()
    lo_p, hi_p = S._interval((v, b), S._ratio_of_means, 1000, 0, 0.95)  # the placement bootstrap, for contrast
    assert r["ratio"] == pytest.approx(v.mean() / b.mean()) and r["trials"] == 8 and r["n"] == 160
    assert hi_p < 0.85 < r["hi"] and r["lo"] < lo_p and r["hi"] - r["lo"] > 3 * (hi_p - lo_p)
    assert 0.6 < r["lo"] < r["ratio"] < r["hi"] < 1.0
    # the same rows in another order: the same interval (trials' sums; float sums to rounding)
    again = S.ratio_to(df.sample(frac=1, random_state=2), n_boot=1000, seed=0).set_index("method").loc["m"]
    assert (again["lo"], again["hi"]) == pytest.approx((r["lo"], r["hi"]), abs=1e-12)
    # one trial: nothing to resample between, so its placements are (and the verdict rules say too few)
    one = df[df.trial == "t1"]
    r1 = S.ratio_to(one, n_boot=500, seed=0).set_index("method").loc["m"]
    v1, b1 = one[one.method == "m"].pos_cm.to_numpy(), one[one.method == "SLERP"].pos_cm.to_numpy()
    assert (r1["lo"], r1["hi"]) == pytest.approx(S._interval((v1, b1), S._ratio_of_means, 500, 0, 0.95), abs=1e-12)
    assert r1["trials"] == 1


def test_one_placement_per_trial_is_the_placement_bootstrap():
    rng = np.random.default_rng(5)
    b = rng.uniform(5, 15, 30)
    v = b * rng.uniform(0.5, 1.0, 30)
    got = S.trial_interval((v, b), np.arange(30), S._ratio_of_sums, 500, 3)
    # at the level expanded for 30 trials (30 placements one by one would be resampled at the same level)
    assert got == pytest.approx(S._interval((v, b), S._ratio_of_means, 500, 3, S.expanded_level(30)), abs=1e-12)
    assert 0.95 < S.expanded_level(30) < S.expanded_level(5) < 1 and S.expanded_level(10 ** 6) == pytest.approx(0.95)


def test_trial_intervals_cover_a_known_ratio_once_there_are_enough_trials():
    """Trials that differ (each its own ratio, lognormal around 0.7) with 3 to 11 placements each: how often the
    95% interval holds the population's ratio. A plain percentile bootstrap over clusters runs short with few of
    them (about 0.8 at five trials, measured when this was written); expanded for the number of trials it comes
    near its level, and a cell still needs summaries.MIN_TRIALS trials before it decides anything."""
    rng = np.random.default_rng(0)
    true = np.exp(np.log(0.7) + 0.25 ** 2 / 2)  # E[v] / E[b]: the trials' ratios' mean (b does not depend on them)

    def coverage(k, reps=300):
        hits = 0
        for i in range(reps):
            eff = rng.lognormal(np.log(0.7), 0.25, k)
            t = np.repeat(np.arange(k), rng.integers(3, 12, k))
            b = rng.uniform(5, 15, t.size)
            v = b * eff[t] * rng.uniform(0.9, 1.1, t.size)
            lo, hi = S.trial_interval((v, b), t, S._ratio_of_sums, 1000, i)
            hits += lo <= true <= hi
        return hits / reps

    at_min, at_15 = coverage(S.MIN_TRIALS), coverage(15)
    assert 0.85 <= at_min <= 0.99 and 0.85 <= at_15 <= 0.99
    # the placement bootstrap on the same kind of data: far too narrow
    hits = 0
    for i in range(100):
        eff = rng.lognormal(np.log(0.7), 0.25, 15)
        t = np.repeat(np.arange(15), rng.integers(3, 12, 15))
        b = rng.uniform(5, 15, t.size)
        v = b * eff[t] * rng.uniform(0.9, 1.1, t.size)
        lo, hi = S._interval((v, b), S._ratio_of_means, 300, i, 0.95)
        hits += lo <= true <= hi
    assert hits / 100 < min(at_min, at_15) - 0.2


def test_means_resample_trials_too():
    df = _disagreeing_trials()
    m = df[df.method == "m"]
    by_trial = S.mean_ci(m.pos_cm, seed=1, trials=m.trial)
    alone = S.mean_ci(m.pos_cm, seed=1)
    assert by_trial["mean"] == alone["mean"] and by_trial["n"] == alone["n"] == 160
    assert by_trial["hi"] - by_trial["lo"] > alone["hi"] - alone["lo"]
    s = S.summarize(df, n_boot=200, seed=1).set_index("method")
    assert (s.loc["m", "lo"], s.loc["m", "hi"]) == pytest.approx(
        tuple(S.mean_ci(m.pos_cm, n_boot=200, seed=1, trials=m.trial)[k] for k in ("lo", "hi")))
    with pytest.raises(ValueError, match="3 trials for 2 values"):
        S.mean_ci([1.0, 2.0], trials=["a", "b", "c"])
    # a NaN's trial leaves with it: "b" holds no value, so two trials are resampled, as without it
    with_nan = S.mean_ci([1.0, np.nan, 3.0, 5.0], seed=2, trials=["a", "b", "c", "c"])
    without = S.mean_ci([1.0, 3.0, 5.0], seed=2, trials=["a", "c", "c"])
    assert with_nan == without and with_nan["n"] == 3


@pytest.mark.parametrize("kw", [dict(values=[]), dict(values=[np.nan]), dict(values=[1.0, np.inf]),
                                dict(values=[1.0], ci=1.0), dict(values=[1.0], n_boot=0)])
def test_aggregate_rejects_bad_input(kw):
    with pytest.raises(ValueError):
        S.mean_ci(**kw)


# --- one real motion ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cmu():
    from humangen.datasets import load_dataset

    try:
        return load_dataset("cmu-walk", progress=False)
    except Exception as e:  # the embedded data is missing: the synthetic tests still run
        pytest.skip(f"cmu-walk not available: {e}")


def test_real_motion_sanity(cmu):
    ref = cmu.motions[cmu.spec.table_motion]
    gs, ge = 100, 160
    gap = np.arange(gs, ge)
    pred = ref.copy()  # a frozen pose over the gap: wrong, and a pop at both ends
    pred.lrot[gs:ge] = ref.lrot[gs - 1]
    pred.root_pos[gs:ge] = ref.root_pos[gs - 1]
    stats = M.position_stats([cmu.motions[t] for t in cmu.train_ids[:4]], joints=cmu.joints)
    j = cmu.joints
    for fn, args in ((M.joint_position_error_cm, (gap, j)), (M.global_rotation_error_deg, (gap, j)),
                     (M.l2q, (gap, j)), (M.npss, (gap, j)), (M.l2p, (gap, stats, j))):
        assert fn(ref, ref, *args) == pytest.approx(0.0, abs=1e-5)  # arccos near 1: ~1e-6 degrees of noise
        assert fn(pred, ref, *args) > 0
    assert M.report_mse(pred, ref, cmu.joint_idx(ref)) > 0
    # Walking at ~1.3 m/s: freezing is tens of cm off and pops well beyond the real motion's velocity changes.
    assert 5 < M.joint_position_error_cm(pred, ref, gap) < 200
    assert M.pop(pred, ref, gs, ge) > 20
    real = M.foot_skate(ref, cmu.spec.feet, weighting="zhang")
    assert 0 < real < 20  # cm/s: real stance feet barely slide
    floor = M.foot_floor(ref, cmu.spec.feet)
    assert M.foot_skate(pred, cmu.spec.feet, gap[:-1], floor=floor) == 0.0  # frozen: no slide inside the gap
    assert M.foot_skate(pred, cmu.spec.feet, gap, floor=floor) > 20  # frame ge - 1 holds the step back to ge
