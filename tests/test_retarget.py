"""humangen.retarget: one shared body for CMU, Bandai Namco and SMPL skeletons, and back.

Bandai files are read from data/bandai-walk-1 (shipped, CC BY-NC 4.0). CMU comes from data/cmu-walk, SMPL is a synthetic motion on the built-in template skeleton.
"""
from dataclasses import replace

import numpy as np
import pytest

from conftest import ROOT, shipped
from humangen import retarget as rt
from humangen import rotations as rot
from humangen.io.bvh import read_bvh
from humangen.motion import Motion
from humangen.skeleton import Skeleton

CMU_FILE = ROOT / "data" / "cmu-walk" / "08" / "08_01.bvh"
BANDAI_WALK = "data/bandai-walk-1/dataset-1_walk_normal_001.bvh"
BANDAI_SIDE = "data/bandai-walk-1/dataset-1_walk-left_normal_001.bvh"


@pytest.fixture(scope="module")
def cmu():
    return read_bvh(CMU_FILE, unit_cm=5.644)[1:241]  # 2 s; frame 0 is CMU's added T-pose


def _bandai(name):
    return read_bvh(shipped(name), unit_cm=1.0)


@pytest.fixture(scope="module")
def bandai():
    return _bandai(BANDAI_WALK)


def smpl_skeleton(unit_cm=100.0, offsets_known=True):
    from humangen.io.amass import SMPL_BODY_JOINTS, SMPL_BODY_PARENTS

    offs = np.array([rt.SMPL_MAP.template[n] for n in SMPL_BODY_JOINTS]) * (100.0 / unit_cm)
    return Skeleton(names=list(SMPL_BODY_JOINTS), parents=np.array(SMPL_BODY_PARENTS),
                    offsets=offs if offsets_known else np.zeros_like(offs), unit_cm=unit_cm,
                    offsets_known=offsets_known)


def smpl_motion(collars=False, offsets_known=True):
    """A smooth synthetic AMASS-like motion: Z-up world (the root turns the Y-up body upright), metres."""
    sk = smpl_skeleton(offsets_known=offsets_known)
    t = np.arange(60) / 30.0
    rng = np.random.default_rng(0)
    amp, phase = rng.uniform(0.1, 0.5, (sk.n_joints, 3)), rng.uniform(0, 6.3, (sk.n_joints, 3))
    aa = amp * np.sin(2 * np.pi * t[:, None, None] + phase)
    if not collars:
        aa[:, [sk.names.index("left_collar"), sk.names.index("right_collar")]] = 0.0
    lrot = rot.axis_angle_to_matrix(aa)
    lrot[:, 0] = rt.up_to_y(2).T @ lrot[:, 0]  # the body's Y up onto the world's Z
    root = np.stack([0.3 * t, 1.2 * t, 0.95 + 0.02 * np.sin(4 * np.pi * t)], -1)
    return Motion(lrot=lrot, root_pos=root, fps=30.0, skeleton=sk, up_axis=2)


def mapped(m):
    smap = rt.source_of(m.skeleton)
    return smap, [m.skeleton.names.index(n) for n in smap.joints]


def z_up_twin(m: Motion) -> Motion:
    """The same motion in a Z-up world: everything turned by the rotation taking Y up to Z up."""
    w = rt.up_to_y(2).T
    lrot = m.lrot.copy()
    lrot[:, 0] = w @ lrot[:, 0]
    return replace(m, lrot=lrot, root_pos=m.root_pos @ w.T, up_axis=2, source=dict(m.source))


# --- which map -----------------------------------------------------------------------------------------------------


def test_source_of_chooses_the_map_from_joint_names(cmu):
    assert rt.source_of(cmu.skeleton).name == "cmu"
    assert rt.source_of(smpl_skeleton()).name == "smpl"
    assert rt.source_of(rt.shared_body()).name == "shared"


def test_source_of_bandai(bandai):
    assert rt.source_of(bandai.skeleton).name == "bandai"


def test_unknown_skeleton_error_lists_supported_and_how_to_train():
    sk = Skeleton(names=["root", "thigh_l", "shin_l"], parents=np.array([-1, 0, 1]), offsets=np.zeros((3, 3)))
    with pytest.raises(rt.RetargetError) as e:
        rt.source_of(sk)
    msg = str(e.value)
    for word in ("root, thigh_l, shin_l", "cmu", "bandai", "smpl", "bvh-folder", "register_source", "LeftUpLeg"):
        assert word in msg, word


def test_register_source_checks_the_map():
    with pytest.raises(rt.RetargetError, match="not shared-body joints"):
        rt.register_source("bad", {"a": "Pelvis"})
    with pytest.raises(rt.RetargetError, match="must cover"):
        rt.register_source("bad", {"a": "Hips"})


# --- identity and round trips ---------------------------------------------------------------------------------------


def test_retarget_onto_itself_is_identity(cmu):
    out = rt.retarget(cmu, cmu.skeleton)
    assert np.abs(out.lrot - cmu.lrot).max() < 1e-6
    assert np.abs(out.root_pos - cmu.root_pos).max() < 1e-6
    assert out.up_axis == cmu.up_axis and out.fps == cmu.fps
    sh = rt.retarget(cmu)
    again = rt.retarget(sh, rt.shared_body())
    assert np.abs(again.lrot - sh.lrot).max() < 1e-6 and np.abs(again.root_pos - sh.root_pos).max() < 1e-6


def test_cmu_round_trip_reproduces_positions(cmu):
    # Every CMU joint the shared body lacks is a zero-length helper with a constant identity rotation
    # (LHipJoint, RHipJoint, LeftShoulder, RightShoulder) or a leaf of the hands, so the mapped joints come back
    # exactly: only float error. Tolerance 1e-6 cm.
    back = rt.retarget(rt.retarget(cmu), cmu.skeleton)
    _, idx = mapped(cmu)
    err_cm = np.abs(back.positions()[:, idx] - cmu.positions()[:, idx]).max() * 5.644
    assert err_cm < 1e-6


def test_bandai_round_trip_reproduces_positions(bandai):
    # The shared body has no clavicles, so Bandai's Shoulder_L/_R come back at their rest rotation: the arm
    # joints they carry move by the clavicle's 5.35 cm length times its deviation from rest (measured: 0.48 cm
    # at most on this walk), tolerance 1 cm. Every other mapped joint's global rotation and position comes back
    # exactly (the root through the leg-length ratio and its inverse) up to the file's own rounding: Bandai
    # animates a translation on every joint, constant but printed to 6 digits, while the result uses the
    # skeleton's OFFSETs (measured 1.4e-5 cm), tolerance 1e-4 cm.
    back = rt.retarget(rt.retarget(bandai), bandai.skeleton)
    smap, idx = mapped(bandai)
    err = np.linalg.norm(back.positions()[:, idx] - bandai.positions()[:, idx], axis=-1).max(0)
    arms = np.array(["Arm" in n or "Hand" in n for n in smap.joints])
    assert err[~arms].max() < 1e-4
    assert err[arms].max() < 1.0
    g0, g1 = bandai.global_()[0][:, idx], back.global_()[0][:, idx]
    assert np.degrees(rot.geodesic_angle(g0, g1)).max() < 1e-4


def test_smpl_round_trip_reproduces_positions():
    # Collars held at rest: everything mapped comes back to float error (1e-9 m). With moving collars the arms
    # move by the collar length (0.14 m) times the collar's angle (up to 0.5 rad here): bounded by 0.1 m.
    m = smpl_motion()
    sh = rt.retarget(m)
    assert sh.up_axis == 1 and sh.skeleton.unit_cm == 1.0
    back = rt.retarget(sh, m.skeleton)
    assert back.up_axis == 2  # SMPL's own up axis by default
    _, idx = mapped(m)
    assert np.abs(back.positions()[:, idx] - m.positions()[:, idx]).max() < 1e-9
    m2 = smpl_motion(collars=True)
    back2 = rt.retarget(rt.retarget(m2), m2.skeleton)
    assert np.abs(back2.positions()[:, idx] - m2.positions()[:, idx]).max() < 0.1


def test_amass_without_body_model_retargets_rotations():
    # No offsets: the template gives the rest alignment and leg length; rotations are the same as with offsets.
    with_offsets, without = smpl_motion(), smpl_motion(offsets_known=False)
    a, b = rt.retarget(with_offsets), rt.retarget(without)
    assert np.abs(a.lrot - b.lrot).max() < 1e-9
    assert np.abs(a.root_pos - b.root_pos).max() < 1e-6


def test_cross_source_keeps_mapped_global_rotations(cmu, bandai):
    # CMU -> Bandai directly equals CMU -> shared -> Bandai: the shared body is the hub
    direct = rt.retarget(cmu, bandai.skeleton)
    hub = rt.retarget(rt.retarget(cmu), bandai.skeleton)
    assert np.abs(direct.lrot - hub.lrot).max() < 1e-9
    assert np.abs(direct.root_pos - hub.root_pos).max() < 1e-6


# --- up axis, units, rest alignment ---------------------------------------------------------------------------------


@pytest.mark.parametrize("which", ["cmu", "bandai"])
def test_z_up_twin_gives_the_same_shared_motion(which, cmu, request):
    m = cmu if which == "cmu" else request.getfixturevalue("bandai")
    a, b = rt.retarget(m), rt.retarget(z_up_twin(m))
    assert np.abs(a.lrot - b.lrot).max() < 1e-9
    assert np.abs(a.root_pos - b.root_pos).max() < 1e-6
    # and back to a Z-up world on the source skeleton: the twin itself
    back = rt.retarget(a, m.skeleton, up_axis=2)
    twin = z_up_twin(m)
    _, idx = mapped(m)
    tol = 1e-6 if which == "cmu" else 1.0  # Bandai: the clavicles, as in the round trip
    assert np.abs(back.positions()[:, idx] - twin.positions()[:, idx]).max() < tol


def test_units_come_out_in_centimetres(cmu, bandai):
    # Both walkers' hips stand about 93 cm high on the shared body (CMU in CMU units, Bandai in cm on input)
    for m in (cmu, bandai):
        sh = rt.retarget(m)
        assert sh.skeleton.unit_cm == 1.0
        assert 85.0 < sh.root_pos[:, 1].mean() < 100.0
    assert rt.leg_length(cmu.skeleton) * 5.644 == pytest.approx(80.0, abs=6.0)
    assert rt.leg_length(rt.shared_body()) == pytest.approx(83.1)


def test_bandai_rest_alignment_is_the_shared_t_pose(bandai):
    # In its rest alignment the Bandai skeleton's mapped bones point as the shared body's do: within 1 degree for
    # single-child joints (smallest rotation, exact up to the seed rounding), a few degrees where a best fit
    # balances several children (hips, chest), and the feet keep their own pitch (35 degrees down against 14).
    sk, sh = bandai.skeleton, rt.shared_body()
    smap = rt.source_of(sk)
    pos = rt._positions(sk, sk.offsets, rt.rest_alignment(sk))
    spos = rt._positions(sh, sh.offsets, rt.rest_alignment(sh))
    pairs = [("UpperLeg_L", "LowerLeg_L"), ("LowerLeg_L", "Foot_L"), ("UpperArm_R", "LowerArm_R"),
             ("LowerArm_R", "Hand_R"), ("Neck", "Head"), ("Spine", "Chest")]
    for a, b in pairs:
        v = pos[sk.names.index(b)] - pos[sk.names.index(a)]
        w = spos[sh.names.index(smap.joints[b])] - spos[sh.names.index(smap.joints[a])]
        ang = np.degrees(np.arccos(v @ w / np.linalg.norm(v) / np.linalg.norm(w)))
        assert ang < 5.0, (a, b, ang)
    foot = pos[sk.names.index("Toes_L")] - pos[sk.names.index("Foot_L")]
    assert foot[0] == pytest.approx(0.0, abs=0.5) and foot[2] > 0  # heading +Z, the shared body's
    assert 25 < np.degrees(np.arctan2(-foot[1], foot[2])) < 45


def test_bandai_seed_is_its_mean_walking_pose(bandai):
    seed = rt.standing_seed(bandai, "Hips")
    for n, q in rt.BANDAI_MAP.seed.items():
        if n != "joint_Root":  # the world frame by choice
            assert np.abs(np.array(seed[n]) - np.array(q)).max() < 2e-4, n


# --- foot contacts -------------------------------------------------------------------------------------------------


def contacts(m: Motion, feet: list[str], height_cm: float, speed_cm_s: float) -> np.ndarray:
    """(T-1, F) contact labels: the foot joint within height_cm of its lowest height in the clip and slower than
    speed_cm_s horizontally."""
    up = m.up_axis
    p = m.positions()[:, m.skeleton.index(feet)] * m.skeleton.unit_cm
    h = p[..., up] - p[..., up].min(0)
    horiz = np.delete(p, up, axis=-1)
    v = np.linalg.norm(np.diff(horiz, axis=0), axis=-1) * m.fps
    return (h[1:] < height_cm) & (v < speed_cm_s)


@pytest.mark.parametrize("which", ["cmu", "bandai", "bandai-side"])
def test_foot_contacts_are_kept(which, cmu, request):
    # Labels by a simple threshold (within 4 cm of the foot's lowest point, slower than 30 cm/s), before and after;
    # the speed threshold is scaled by the leg-length ratio, since the trajectory is. Agreement must be >= 90% of
    # frames per foot joint and at least one contact phase must exist (measured: 95-100%).
    m = {"cmu": lambda: cmu, "bandai": lambda: request.getfixturevalue("bandai"),
         "bandai-side": lambda: _bandai(BANDAI_SIDE)}[which]()
    smap = rt.source_of(m.skeleton)
    inv = {t: s for s, t in smap.joints.items()}
    sh = rt.retarget(m)
    ratio = sh.source["retarget"]["leg_ratio"] * sh.skeleton.unit_cm / m.skeleton.unit_cm
    before = contacts(m, [inv[f] for f in rt.SHARED_FEET], 4.0, 30.0)
    after = contacts(sh, rt.SHARED_FEET, 4.0, 30.0 * ratio)
    assert before.any(0).all()
    agree = (before == after).mean(0)
    assert agree.min() >= 0.9, agree


# --- figure --------------------------------------------------------------------------------------------------------


def test_side_by_side_figure(tmp_path, cmu, bandai):
    import imageio.v3 as iio

    path = rt.figure_side_by_side({"Bandai walk": bandai, "CMU walk": cmu}, tmp_path / "walks.png",
                                  backend="matplotlib", panel_size=(120, 150))
    img = iio.imread(path)
    assert img.ndim == 3 and img.shape[1] == 5 * 120 and img.shape[0] > 2 * 150  # two rows of five panels


def test_shared_body_is_the_cmu_model_joint_set():
    # The models already see these joints on cmu-walk: a walk-mix dataset on the shared body needs no new joint set
    from humangen.datasets import CMU_BODY_JOINTS

    sh = rt.shared_body()
    assert sh.names == CMU_BODY_JOINTS
    assert np.allclose(rt.rest_alignment(sh), np.eye(3))
    twin = [sh.names.index(n.replace("Left", "@").replace("Right", "Left").replace("@", "Right")) for n in sh.names]
    assert np.allclose(sh.offsets * [-1, 1, 1], sh.offsets[twin])  # left/right symmetric
