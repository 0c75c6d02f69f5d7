"""Issue 20, third sweep: the ASF/AMC reader gets BVH's bounds (line length, file and frame counts, values beyond a
body's scale, pipes), write_bvh writes Euler angles continuous from frame to frame, and write_bvh takes any joint
numbering, a child before its parent included."""
from __future__ import annotations

import copy
import os
import threading
from contextlib import contextmanager
from dataclasses import replace

import numpy as np
import pytest

from humangen import rotations as rot
from humangen.io import asfamc, bvh
from humangen.io.asfamc import ASFAMCError, read_asfamc
from humangen.io.bvh import BVHError, parse_bvh, read_bvh, write_bvh
from humangen.motion import Motion
from humangen.skeleton import Skeleton

from test_asfamc import TINY_ASF, _frame, _tiny
from test_hardening2 import CMU_0912, _random_layout, _readers

TEXT = TINY_ASF.format(length="1.0", angle="deg", axis="0 0 0 XYZ", dof="rx ry rz")


def _line_of(text, needle):
    return next(i for i, ln in enumerate(text.split("\n"), 1) if needle in ln)


def _raises_one_line(cls, pattern, fn, *args):
    with pytest.raises(cls, match=pattern) as e:
        fn(*args)
    assert "\n" not in str(e.value)


# --- 1: ASF/AMC bounds ---------------------------------------------------------------------------------------------


def test_asf_and_amc_lines_without_end_are_refused_at_the_cap(tmp_path, monkeypatch):
    monkeypatch.setattr(asfamc, "_MAX_LINE", 200)
    asf, amc = _tiny(tmp_path, [_frame(), _frame()])
    assert read_asfamc(asf, amc).n_frames == 2  # real lines fit
    asf.write_text(TEXT.replace("made up for the tests", "x" * 300))
    _raises_one_line(ASFAMCError, rf"tiny\.asf:{_line_of(TEXT, 'made up')}: line longer than 200 characters",
                     read_asfamc, asf, amc)
    asf.write_text(TEXT)
    amc.write_text("1\nroot 0 0 0 0 0 0\nupper 0 0 " + "0" * 300 + "\nlower 0\n")
    _raises_one_line(ASFAMCError, r"tiny\.amc:3: line longer than 200 characters", read_asfamc, asf, amc)


def test_an_asf_over_its_cap_is_refused_at_the_line(tmp_path, monkeypatch):
    asf, amc = _tiny(tmp_path, [_frame()])
    monkeypatch.setattr(asfamc, "_MAX_ASF", len(TEXT))
    asf.write_text(TEXT)
    assert read_asfamc(asf, amc).n_frames == 1
    asf.write_text(TEXT + "\n" * 50)  # e.g. an endless stream of blank lines
    _raises_one_line(ASFAMCError, rf"tiny\.asf:{TEXT.count(chr(10)) + 1}: the ASF file is over {len(TEXT)} "
                                  "characters", read_asfamc, asf, amc)


def test_amc_frame_count_and_frame_numbers_are_bounded(tmp_path, monkeypatch):
    monkeypatch.setattr(asfamc, "_MAX_FRAMES", 2)
    asf, amc = _tiny(tmp_path, [_frame(), _frame()])
    assert read_asfamc(asf, amc).n_frames == 2
    amc.write_text("".join(f"{i}\nroot 0 0 0 0 0 0\nupper 0 0 0\nlower 0\n" for i in (1, 2, 3)))
    _raises_one_line(ASFAMCError, r"tiny\.amc:9: more than 2 frames", read_asfamc, asf, amc)
    # int() refuses over 4,300 digits with its own message, naming no file
    amc.write_text("1" + "0" * 5000 + "\nroot 0 0 0 0 0 0\nupper 0 0 0\nlower 0\n")
    _raises_one_line(ASFAMCError, r"tiny\.amc:1: frame number 1000000000\.\.\. has over 9 digits", read_asfamc,
                     asf, amc)
    amc.write_text("0000000000001\nroot 0 0 0 0 0 0\nupper 0 0 0\nlower 0\n")  # leading zeros are no size
    assert read_asfamc(asf, amc).n_frames == 1


@pytest.mark.parametrize("old,new,msg", [
    ("position 0 0 0", "position 0 2e6 0", r"root position value 2e\+06 is beyond 1e\+06"),
    ("orientation 0 0 0", "orientation 0 0 -1e30", r"root orientation value -1e\+30 is beyond 1e\+06"),
    ("axis 0 0 0 XYZ", "axis 0 3e7 0 XYZ", r"axis value 3e\+07 is beyond 1e\+06"),
    ("length 3", "length 1e30", r"bone 'lower': direction \* length is 1e\+30 units, beyond 1e\+06"),
    ("direction 1 0 0", "direction 5e6 0 0", r"bone 'lower': direction \* length is 1\.5e\+07 units, beyond"),
    ("length 1.0", "length 1e-7", r"length unit must be positive \(and not tiny\), got 1e-07: one unit would be "
                                  r"over 1e\+06"),
    ("length 1.0", "length 2e6", r"length unit value 2e\+06 is beyond 1e\+06"),
])
def test_asf_values_beyond_a_bodys_scale_name_the_line(tmp_path, old, new, msg):
    asf, amc = _tiny(tmp_path, [_frame()])
    assert old in TEXT
    asf.write_text(TEXT.replace(old, new, 1))
    # a bone vector is named at its bone's 'begin', three lines above its direction
    line = _line_of(TEXT, "direction 1 0 0") - 3 if "bone" in msg else _line_of(TEXT, old)
    _raises_one_line(ASFAMCError, rf"tiny\.asf:{line}: {msg}", read_asfamc, asf, amc)


def test_amc_values_beyond_a_bodys_scale_name_the_line_and_bone(tmp_path):
    asf, amc = _tiny(tmp_path, [_frame(), _frame(root=(1, 2e6, 3, 0, 0, 0))])
    _raises_one_line(ASFAMCError, r"tiny\.amc:9: bone 'root': value 2e\+06 is beyond 1e\+06", read_asfamc, asf, amc)
    asf, amc = _tiny(tmp_path, [_frame(), _frame(), _frame(upper=(0, -4e8, 0))])
    _raises_one_line(ASFAMCError, r"tiny\.amc:14: bone 'upper': value -4e\+08 is beyond", read_asfamc, asf, amc)


def test_large_but_real_asf_amc_values_still_read(tmp_path):
    asf, amc = _tiny(tmp_path, [_frame(root=(1, -9e5, 3, 0, 0, 0), upper=(999999, 0, 0))])
    asf.write_text(TEXT.replace("position 0 0 0", "position 0 999999 0").replace("length 3", "length 300000"))
    m = read_asfamc(asf, amc)
    assert m.root_pos[0, 1] == -9e5 and m.skeleton.offsets[0, 1] == 999999 and m.skeleton.end_sites[2][0] == 3e5


@contextmanager
def _fifo(path):
    """A FIFO with a writer that comes after a while: a reader that opens it waits for one, so a reader that does
    not refuse it fails the test instead of hanging it."""
    os.mkfifo(path)
    t = threading.Thread(target=lambda: open(path, "w").close(), daemon=True)
    t.start()
    try:
        yield path
    finally:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)  # the writer's open returns once a reader exists
        t.join(5)
        os.close(fd)


def test_pipes_are_refused_in_one_line(tmp_path):
    asf, amc = _tiny(tmp_path, [_frame()])
    with _fifo(tmp_path / "p.asf") as p:
        _raises_one_line(ASFAMCError, r"p\.asf: not a regular file \(a pipe, device or socket\)", read_asfamc, p, amc)
    with _fifo(tmp_path / "p.amc") as p:
        _raises_one_line(ASFAMCError, r"p\.amc: not a regular file", read_asfamc, asf, p)
    with _fifo(tmp_path / "p.bvh") as p:
        _raises_one_line(BVHError, r"p\.bvh: is a pipe or socket, not a BVH file", read_bvh, p)


def test_a_device_is_refused_before_reading(tmp_path):  # the old reader read /dev/zero until memory ran out
    asf, amc = _tiny(tmp_path, [_frame()])
    _raises_one_line(ASFAMCError, r"/dev/zero: not a regular file", read_asfamc, asf, "/dev/zero")


# --- 2: write_bvh writes continuous Euler angles -------------------------------------------------------------------


def _turning(n=240):
    """A smooth motion whose Euler angles leave the principal branch: the root's yaw runs 150 -> 510 degrees (past
    180 and a whole turn), joint a's middle angle runs 60 -> 120 (past 90, the second branch), joint b rolls -170
    -> -250; each joint in another rotation order, positions on the root."""
    t = np.linspace(0, 1, n)[:, None]
    chans = [["Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"],
             ["Xrotation", "Zrotation", "Yrotation"], ["Yrotation", "Xrotation", "Zrotation"]]
    angles = [np.hstack([20 * t, 150 + 360 * t, 10 - 5 * t]), np.hstack([30 + 0 * t, 60 + 60 * t, -20 * t]),
              np.hstack([5 * t, 40 + 0 * t, -170 - 80 * t])]
    orders = ["ZYX", "XZY", "YXZ"]
    lrot = np.stack([rot.euler_to_matrix(a, o) for a, o in zip(angles, orders)], axis=1)
    sk = Skeleton(names=["r", "a", "b"], parents=[-1, 0, 1], offsets=[[0, 0, 0], [0, 10, 0], [0, 5, 0]],
                  end_sites={2: np.array([0, 3, 0])}, channels=chans)
    return Motion(lrot=lrot, root_pos=np.hstack([t, 90 + 0 * t, 2 * t]), fps=30.0, skeleton=sk), angles


def _written_values(path) -> np.ndarray:
    lines = path.read_text().splitlines()
    k = next(i for i, ln in enumerate(lines) if ln.startswith("Frame Time")) + 1
    return np.array([ln.split() for ln in lines[k:] if ln.strip()], dtype=np.float64)


def test_written_euler_angles_are_continuous_and_the_same_rotations(tmp_path):
    m, angles = _turning()
    step = max(np.abs(np.diff(a, axis=0)).max() for a in angles)  # the motion's own largest step, 1.5 degrees
    v = _written_values(write_bvh(m, tmp_path / "t.bvh", precision=10))
    assert np.abs(np.diff(v, axis=0)).max() < 2 * step  # no 360- or 180-degree jump anywhere
    back = read_bvh(tmp_path / "t.bvh")
    np.testing.assert_allclose(back.lrot, m.lrot, atol=1e-9)
    np.testing.assert_allclose(back.root_pos, m.root_pos, atol=1e-9)
    back6 = read_bvh(write_bvh(m, tmp_path / "t6.bvh"))  # the default 6 decimals
    np.testing.assert_allclose(back6.lrot, m.lrot, atol=1e-6)


def test_a_cmu_file_is_written_without_its_360_degree_jumps(tmp_path):
    m = read_bvh(CMU_0912)
    src = _written_values(CMU_0912)
    assert (np.abs(np.diff(src, axis=0)) > 180).sum() > 0  # the file itself wraps at +-180
    v = _written_values(write_bvh(m, tmp_path / "c.bvh", precision=10))
    assert (np.abs(np.diff(v, axis=0)) > 180).sum() == 0
    np.testing.assert_allclose(read_bvh(tmp_path / "c.bvh").lrot, m.lrot, atol=1e-9)


# --- 3: any joint numbering, a child before its parent included -----------------------------------------------------


def _permuted(m: Motion, perm) -> Motion:
    """m with joint i of the result being joint perm[i] of m, in any order. Skeleton() refuses a child before its
    parent, so the fields are set after construction, as code that builds a skeleton by hand can."""
    sk, new_of = m.skeleton, np.argsort(perm)
    sk2 = copy.copy(sk)
    sk2.names = [sk.names[j] for j in perm]
    sk2.parents = np.array([-1 if sk.parents[j] < 0 else new_of[sk.parents[j]] for j in perm])
    sk2.offsets = sk.offsets[perm]
    sk2.end_sites = {int(new_of[j]): v for j, v in sk.end_sites.items()}
    sk2.channels = [sk.channels[j] for j in perm] if sk.channels else None
    jt = None if m.joint_trans is None else m.joint_trans[:, perm]
    return replace(m, lrot=m.lrot[:, perm], joint_trans=jt, skeleton=sk2)


def test_the_skeleton_constructor_refuses_a_child_before_its_parent():
    with pytest.raises(ValueError, match="parent before child"):
        Skeleton(names=["a", "r"], parents=[1, -1], offsets=np.zeros((2, 3)))


@pytest.mark.filterwarnings("ignore:Gimbal lock detected:UserWarning")
def test_write_read_round_trips_any_joint_permutation(tmp_path):
    rng = np.random.default_rng(3)
    child_first = root_moved = 0
    for what, m in _readers(tmp_path).items():
        for trial in range(4):
            base = _random_layout(m, rng) if trial % 2 else m  # positions on random joints, then permuted
            perm = rng.permutation(m.skeleton.n_joints)
            v = _permuted(base, perm)
            child_first += any(p > i for i, p in enumerate(v.skeleton.parents))
            root_moved += perm[0] != 0
            back = read_bvh(write_bvh(v, tmp_path / f"{what}-{trial}.bvh"))
            idx = [back.skeleton.names.index(n) for n in base.skeleton.names]
            np.testing.assert_allclose(back.lrot[:, idx], base.lrot, atol=1e-6, err_msg=what)
            np.testing.assert_allclose(back.root_pos, base.root_pos, atol=1e-5, err_msg=what)
            np.testing.assert_allclose(back.skeleton.offsets[idx], base.skeleton.offsets, atol=1e-6, err_msg=what)
            np.testing.assert_allclose(back.positions()[:, idx], base.positions(), atol=1e-4, err_msg=what)
            for j, end in base.skeleton.end_sites.items():  # (a leaf without one is written a zero End Site)
                np.testing.assert_allclose(back.skeleton.end_sites[idx[j]], end, atol=1e-6, err_msg=what)
    assert child_first > 10 and root_moved > 10


@pytest.mark.parametrize("parents,msg", [([-1, 0, -1], "2 roots"), ([-1, 2, 1], r"joint\(s\) \['a', 'b'\] are not "
                                         "reached from the root"), ([-1, 0, 7], "parent index 7 of joint 'b'"),
                                         ([0, 0, 1], "no root")], ids=["two roots", "cycle", "out of range", "no root"])
def test_joint_parents_that_are_no_tree_are_refused(tmp_path, parents, msg):
    m, _ = _turning(5)
    m.skeleton.parents = np.array(parents)
    _raises_one_line(BVHError, rf"o\.bvh: cannot write: the joint parents are no tree \({msg}", write_bvh, m,
                     tmp_path / "o.bvh")
    assert list(tmp_path.iterdir()) == []
