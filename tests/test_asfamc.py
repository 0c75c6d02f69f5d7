"""ASF/AMC reader: the real CMU trial 35_01 for a plausible body, hand-written files for rotations and errors.

No BVH of 35_01 ships with the project, so nothing here compares against the BVH conversion.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from humangen import paths
from humangen.io.asfamc import ASFAMCError, read_asfamc
from humangen.skeleton import forward_kinematics

ASF = paths.DATA / "cmu-asfamc" / "35" / "35.asf"
AMC = paths.DATA / "cmu-asfamc" / "35" / "35_01.amc"
FEET = ["lfoot", "ltoes", "rfoot", "rtoes"]


@pytest.fixture(scope="module")
def walk():
    return read_asfamc(ASF, AMC, source={"trial": "35_01"})


def test_real_trial_shape_and_names(walk):
    assert walk.n_frames == 358
    assert walk.fps == 120.0
    assert walk.name == "35_01"
    sk = walk.skeleton
    assert sk.names == [
        "root", "lhipjoint", "lfemur", "ltibia", "lfoot", "ltoes", "rhipjoint", "rfemur", "rtibia", "rfoot", "rtoes",
        "lowerback", "upperback", "thorax", "lowerneck", "upperneck", "head", "lclavicle", "lhumerus", "lradius",
        "lwrist", "lhand", "lfingers", "lthumb", "rclavicle", "rhumerus", "rradius", "rwrist", "rhand", "rfingers",
        "rthumb",
    ]
    assert sk.parents[sk.names.index("lfemur")] == sk.names.index("lhipjoint")
    assert sk.parents[sk.names.index("lclavicle")] == sk.names.index("thorax")
    assert set(sk.end_sites) == set(sk.index(["ltoes", "rtoes", "head", "lfingers", "lthumb", "rfingers", "rthumb"]))
    assert sk.unit_cm == pytest.approx(2.54 / 0.45)  # 5.644 cm per unit
    # lfemur starts where lhipjoint ends: direction * length of lhipjoint
    np.testing.assert_allclose(sk.offsets[2], 2.63917 * np.array([0.673618, -0.716094, 0.182886]))
    np.testing.assert_allclose(walk.root_pos[0], [4.40047, 17.8934, -21.0986])
    np.testing.assert_allclose(np.linalg.det(walk.lrot), 1.0, atol=1e-9)


def _height_cm(sk, grot, gpos):
    """Top of the head (head joint plus its end site) above the lowest foot joint, in cm: (T,)."""
    h = sk.names.index("head")
    top = gpos[:, h] + grot[:, h] @ sk.end_sites[h]
    feet = gpos[:, sk.index(FEET), 1].min(axis=1)
    return (top[:, 1] - feet) * sk.unit_cm


def test_real_trial_plausible_height(walk):
    sk = walk.skeleton
    rest = np.broadcast_to(np.eye(3), (1, sk.n_joints, 3, 3))
    standing = _height_cm(sk, *forward_kinematics(sk, rest, np.zeros((1, 3))))[0]
    assert 150 < standing < 190
    frame0 = _height_cm(sk, *walk[0:1].global_())[0]
    assert 150 < frame0 < 190
    assert abs(frame0 - standing) < 10  # walking upright


def test_real_trial_feet_touch_the_floor(walk):
    sk = walk.skeleton
    y = walk.positions()[..., 1] * sk.unit_cm  # y is up in CMU files; (T, J)
    feet = y[:, sk.index(FEET)].min(axis=1)
    others = np.delete(y, sk.index(FEET), axis=1)
    assert y.min() == pytest.approx(feet.min())
    assert np.ptp(feet) < 10  # some foot is on the floor in every frame of a walk
    assert others.min() > feet.max() + 20


def test_real_trial_walks_forward(walk):
    travel = (walk.root_pos[-1] - walk.root_pos[0]) * walk.skeleton.unit_cm / 100
    speed = np.linalg.norm(travel[[0, 2]]) / walk.duration  # m/s on the floor plane
    assert 0.5 < speed < 2.5


def _bend_forward(pos, a, b, c, forward):
    """Along `forward`, how far point c sits from where a straight a-b-c limb would put it: (T,)."""
    ab, bc = pos[:, b] - pos[:, a], pos[:, c] - pos[:, b]
    straight = pos[:, b] + ab * (np.linalg.norm(bc, axis=1) / np.linalg.norm(ab, axis=1))[:, None]
    cos = (ab * bc).sum(1) / np.linalg.norm(ab, axis=1) / np.linalg.norm(bc, axis=1)
    return (pos[:, c] - straight) @ forward, np.degrees(np.arccos(np.clip(cos, -1, 1)))


def test_real_trial_joints_bend_the_human_way(walk):
    """A wrong C M C^-1 convention still gives constant bone lengths; it would not give knees that bend back."""
    sk = walk.skeleton
    pos = walk.positions()
    forward = pos[-1, 0] - pos[0, 0]
    forward[1] = 0.0
    forward /= np.linalg.norm(forward)
    left = np.cross([0.0, 1.0, 0.0], forward)  # y up, right-handed
    assert ((pos[:, sk.names.index("lfemur")] - pos[:, sk.names.index("rfemur")]) @ left > 0).all()
    for s in "lr":
        hip, knee, ankle, toes, shoulder, elbow, wrist = sk.index(
            [s + "femur", s + "tibia", s + "foot", s + "toes", s + "humerus", s + "radius", s + "wrist"])
        off, angle = _bend_forward(pos, hip, knee, ankle, forward)
        assert angle.max() > 45 and (off[angle > 30] < 0).all()  # the shin swings back
        off, angle = _bend_forward(pos, shoulder, elbow, wrist, forward)
        assert angle.max() > 20 and (off[angle > 20] > 0).all()  # the forearm swings forward
        assert (((pos[:, toes] - pos[:, ankle]) @ forward) > 0).mean() > 0.9


def test_real_trial_knees_and_elbows_are_hinges_across_the_limb(walk):
    """The 1-dof knee and elbow must turn about an axis square to both bones, so the plane of the two bones keeps
    one orientation in the upper bone's frame. C M C^-1 gives that; the transposed C^-1 M C tilts the knee axis by
    2 x 20 degrees and the plane wobbles by ~14 degrees over the walk."""
    sk = walk.skeleton
    grot, pos = walk.global_()
    for upper, lower, end in [("lfemur", "ltibia", "lfoot"), ("rfemur", "rtibia", "rfoot"),
                              ("lhumerus", "lradius", "lwrist"), ("rhumerus", "rradius", "rwrist")]:
        a, b, c = sk.index([upper, lower, end])
        normal = np.cross(pos[:, b] - pos[:, a], pos[:, c] - pos[:, b])  # (T, 3)
        keep = np.linalg.norm(normal, axis=1) > 1e-3 * np.linalg.norm(pos[:, b] - pos[:, a], axis=1) ** 2
        normal = normal[keep] / np.linalg.norm(normal[keep], axis=1, keepdims=True)
        local = np.einsum("tba,tb->ta", grot[keep, a], normal)  # in the upper bone's frame
        assert keep.sum() > 300
        np.testing.assert_allclose(np.abs(local @ local[0]), 1.0, atol=1e-6)


def test_real_trial_bone_lengths_constant(walk):
    sk = walk.skeleton
    pos = walk.positions()
    for j in range(1, sk.n_joints):
        d = np.linalg.norm(pos[:, j] - pos[:, sk.parents[j]], axis=-1)
        np.testing.assert_allclose(d, np.linalg.norm(sk.offsets[j]), atol=1e-9)


def test_fps_and_unit_parameters():
    m = read_asfamc(ASF, AMC, fps=60, unit_cm=1.0)
    assert m.fps == 60.0 and m.duration == pytest.approx(358 / 60)
    assert m.skeleton.unit_cm == 1.0
    assert m.source["format"] == "asf/amc" and m.source["asf"] == str(ASF)


# --- hand-written files ------------------------------------------------------------------------------------------

TINY_ASF = """\
# a root, an upper arm and a lower arm
:version 1.10
:name TINY
:units
  mass 1.0
  length {length}
  angle {angle}
:documentation
  made up for the tests
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name upper
     direction 0 1 0
     length 2
     axis {axis}
     dof {dof}
     limits (-180 180)
            (-180 180)
            (-180 180)
  end
  begin
     id 2
     name lower
     direction 1 0 0
     length 3
     axis 0 0 0 XYZ
     dof rx
     limits (-10 170)
  end
:hierarchy
  begin
    root upper
    upper lower
  end
"""


def _tiny(tmp_path, frames, length="1.0", angle="deg", axis="10 20 30 XYZ", dof="rx ry rz", header=":DEGREES"):
    asf = tmp_path / "tiny.asf"
    amc = tmp_path / "tiny.amc"
    asf.write_text(TINY_ASF.format(length=length, angle=angle, axis=axis, dof=dof))
    lines = ["# made up", ":FULLY-SPECIFIED"] + ([header] if header else [])
    for i, f in enumerate(frames, 1):
        lines.append(str(i))
        lines += [f"{k} {' '.join(str(v) for v in vals)}".strip() for k, vals in f.items()]
    amc.write_text("\r\n".join(lines) + "\r\n")  # CMU files have DOS line ends
    return asf, amc


def _frame(root=(1, 2, 3, 0, 0, 0), upper=(0, 0, 0), lower=(0,)):
    return {"root": root, "upper": upper, "lower": lower}


def test_single_bone_rotation_matches_independent_formula(tmp_path):
    upper = (15.0, -40.0, 70.0)
    root = (1.0, 2.0, 3.0, 5.0, -25.0, 60.0)
    asf, amc = _tiny(tmp_path, [_frame(root=root, upper=upper, lower=(30.0,))])
    m = read_asfamc(asf, amc)
    # scipy lower-case = rotations about fixed axes, applied in the order written
    c = Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_matrix()
    mm = Rotation.from_euler("xyz", upper, degrees=True).as_matrix()
    np.testing.assert_allclose(m.lrot[0, 1], c @ mm @ c.T, atol=1e-12)
    r_root = Rotation.from_euler("xyz", root[3:], degrees=True).as_matrix()
    np.testing.assert_allclose(m.lrot[0, 0], r_root, atol=1e-12)
    r_lower = Rotation.from_euler("x", 30, degrees=True).as_matrix()  # axis 0 0 0: C = I
    np.testing.assert_allclose(m.lrot[0, 2], r_lower, atol=1e-12)
    # the lower arm starts at the end of the upper arm (0, 2, 0), rotated by root and upper arm
    pos = m.positions()[0]
    np.testing.assert_allclose(pos[0], root[:3])
    np.testing.assert_allclose(pos[2], root[:3] + r_root @ (c @ mm @ c.T) @ [0, 2, 0], atol=1e-12)
    assert set(m.skeleton.end_sites) == {2}
    np.testing.assert_allclose(m.skeleton.end_sites[2], [3, 0, 0])


def test_dof_subset_in_file_order(tmp_path):
    asf, amc = _tiny(tmp_path, [_frame(upper=(50.0, -20.0))], axis="-90 0 45 ZXY", dof="rz rx")
    m = read_asfamc(asf, amc)
    c = Rotation.from_euler("zxy", [45, -90, 0], degrees=True).as_matrix()
    mm = Rotation.from_euler("zx", [50, -20], degrees=True).as_matrix()
    np.testing.assert_allclose(m.lrot[0, 1], c @ mm @ c.T, atol=1e-12)


def test_radians_and_length_unit(tmp_path):
    upper = (0.3, -0.2, 1.1)
    asf, amc = _tiny(tmp_path, [_frame(upper=upper)] * 2, length="0.5", angle="rad", axis="0 0 0 XYZ",
                     header=None)
    m = read_asfamc(asf, amc)
    np.testing.assert_allclose(m.lrot[1, 1], Rotation.from_euler("xyz", upper).as_matrix(), atol=1e-12)
    assert m.skeleton.unit_cm == pytest.approx(2.54 / 0.5)
    assert m.n_frames == 2


def test_vectorised_over_frames(tmp_path):
    rng = np.random.default_rng(0)
    ups = rng.uniform(-90, 90, (6, 3))
    asf, amc = _tiny(tmp_path, [_frame(upper=tuple(u)) for u in ups])
    m = read_asfamc(asf, amc)
    c = Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_matrix()
    want = c @ Rotation.from_euler("xyz", ups, degrees=True).as_matrix() @ c.T
    np.testing.assert_allclose(m.lrot[:, 1], want, atol=1e-12)


# --- errors ------------------------------------------------------------------------------------------------------


def test_missing_files(tmp_path):
    asf, amc = _tiny(tmp_path, [_frame()])
    with pytest.raises(ASFAMCError, match=r"nope\.asf: no such ASF file"):
        read_asfamc(tmp_path / "nope.asf", amc)
    with pytest.raises(ASFAMCError, match=r"nope\.amc: no such AMC file"):
        read_asfamc(asf, tmp_path / "nope.amc")


def test_unknown_bone_names_file_and_line(tmp_path):
    f = _frame()
    f["tail"] = (1.0,)
    asf, amc = _tiny(tmp_path, [f])
    with pytest.raises(ASFAMCError, match=r"tiny\.amc:8: unknown bone 'tail'"):
        read_asfamc(asf, amc)


def test_wrong_value_count_names_file_and_line(tmp_path):
    asf, amc = _tiny(tmp_path, [_frame(), _frame(upper=(1.0, 2.0))])
    with pytest.raises(ASFAMCError, match=r"tiny\.amc:10: bone 'upper' has 3 dof\(s\) in the ASF but 2 value"):
        read_asfamc(asf, amc)


def test_bad_number_names_line(tmp_path):
    asf, amc = _tiny(tmp_path, [_frame(), _frame(lower=("x1",))])
    with pytest.raises(ASFAMCError, match=r"tiny\.amc:11: bone 'lower': bad value"):
        read_asfamc(asf, amc)


def test_missing_and_repeated_bone_in_frame(tmp_path):
    f = _frame()
    del f["lower"]
    asf, amc = _tiny(tmp_path, [_frame(), f, _frame()])
    with pytest.raises(ASFAMCError, match=r"tiny\.amc:\d+: frame 2 has no values for bone 'lower'"):
        read_asfamc(asf, amc)
    amc.write_text("1\nroot 0 0 0 0 0 0\nupper 0 0 0\nlower 0\nlower 1\n")
    with pytest.raises(ASFAMCError, match=r"tiny\.amc:5: bone 'lower' given twice in frame 1"):
        read_asfamc(asf, amc)


def test_amc_structure_errors(tmp_path):
    asf, amc = _tiny(tmp_path, [_frame()])
    amc.write_text(":FULLY-SPECIFIED\n:DEGREES\n")
    with pytest.raises(ASFAMCError, match="no frames"):
        read_asfamc(asf, amc)
    amc.write_text("root 0 0 0 0 0 0\n1\n")
    with pytest.raises(ASFAMCError, match=r"tiny\.amc:1: bone values before the first frame"):
        read_asfamc(asf, amc)
    amc.write_text("1\nroot 0 0 0 0 0 0\nupper 0 0 0\nlower 0\n3\n")
    with pytest.raises(ASFAMCError, match=r"tiny\.amc:5: frame number 3 follows 1"):
        read_asfamc(asf, amc)


def test_asf_errors(tmp_path):
    asf, amc = _tiny(tmp_path, [_frame()])
    text = TINY_ASF.format(length="1.0", angle="deg", axis="0 0 0 XYZ", dof="rx ry rz")
    asf.write_text(text.replace("    upper lower\n", "    upper lower hand\n"))
    with pytest.raises(ASFAMCError, match=r"tiny\.asf:\d+: hierarchy names bone 'hand'"):
        read_asfamc(asf, amc)
    asf.write_text(text.replace("    upper lower\n", ""))
    with pytest.raises(ASFAMCError, match=r"\['lower'\] are not reachable"):
        read_asfamc(asf, amc)
    asf.write_text(text.replace("dof rx ry rz", "dof rx ry tz"))
    with pytest.raises(ASFAMCError, match=r"tiny\.asf:\d+: bone 'upper': translation/length dof\(s\) \['tz'\]"):
        read_asfamc(asf, amc)
    asf.write_text(text.replace("     length 3\n", ""))
    with pytest.raises(ASFAMCError, match=r"tiny\.asf:\d+: bone block has no 'length'"):
        read_asfamc(asf, amc)
    asf.write_text(text.replace("direction 0 1 0", "direction 0 1"))
    with pytest.raises(ASFAMCError, match=r"tiny\.asf:\d+: direction needs 3 value"):
        read_asfamc(asf, amc)
    asf.write_text(text.replace("0 0 0 XYZ", "0 0 0 XXY", 1))
    with pytest.raises(ASFAMCError, match=r"axis order must be a permutation of XYZ"):
        read_asfamc(asf, amc)


# --- found by tests/test_fuzz.py ---------------------------------------------------------------------------------


@pytest.mark.parametrize("old,new", [("direction 0 1 0", "direction 0 nan 0"), ("length 3", "length inf"),
                                     ("axis 0 0 0 XYZ", "axis 0 nan 0 XYZ"), ("position 0 0 0", "position 0 0 -inf")])
def test_non_finite_asf_values_name_the_line(tmp_path, old, new):
    asf, amc = _tiny(tmp_path, [_frame()])
    text = TINY_ASF.format(length="1.0", angle="deg", axis="0 0 0 XYZ", dof="rx ry rz")
    assert old in text
    asf.write_text(text.replace(old, new, 1))
    line = text.split("\n").index(next(ln for ln in text.split("\n") if old in ln)) + 1
    with pytest.raises(ASFAMCError, match=rf"tiny\.asf:{line}: non-finite"):
        read_asfamc(asf, amc)


def test_non_finite_amc_value_names_the_line(tmp_path):
    asf, amc = _tiny(tmp_path, [_frame(), _frame(upper=(0, "nan", 0))])
    with pytest.raises(ASFAMCError, match=r"tiny\.amc:10: bone 'upper': non-finite value"):
        read_asfamc(asf, amc)


def test_unicode_digit_is_not_a_frame_number(tmp_path):
    asf, amc = _tiny(tmp_path, [_frame()])
    amc.write_text("1\nroot 0 0 0 0 0 0\nupper 0 0 0\nlower 0\n\u00b2\n")  # str.isdigit() is true for it
    with pytest.raises(ASFAMCError, match=r"tiny\.amc:5: unknown bone '\u00b2'"):
        read_asfamc(asf, amc)


def test_bone_vector_overflow_names_the_bone(tmp_path):
    asf, amc = _tiny(tmp_path, [_frame()])
    text = TINY_ASF.format(length="1.0", angle="deg", axis="0 0 0 XYZ", dof="rx ry rz")
    asf.write_text(text.replace("direction 1 0 0", "direction 1e308 0 0"))  # times length 3: inf
    with pytest.raises(ASFAMCError, match=r"tiny\.asf:\d+: bone 'lower': direction \* length overflows"):
        read_asfamc(asf, amc)


def test_tiny_length_unit_is_refused(tmp_path):
    asf, amc = _tiny(tmp_path, [_frame()], length="1e-320")  # 2.54 / 1e-320 cm per unit: inf
    with pytest.raises(ASFAMCError, match=r"tiny\.asf:\d+: length unit must be positive \(and not tiny\)"):
        read_asfamc(asf, amc)
