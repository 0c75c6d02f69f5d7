"""Issue 20, second sweep: the inpaint output keeps the input's own lines, write_bvh keeps any joint order and
channel layout, values beyond a body's scale, lines without end, frame times that do not read back, CMU names on
another tree, and the misleading messages."""
from __future__ import annotations

import errno
import os
import re
from dataclasses import replace

import numpy as np
import pytest

from humangen import cli
from humangen import retarget as rt
from humangen import rotations as rot
from humangen.io import bvh
from humangen.io.amass import AMASSError, read_amass
from humangen.io.asfamc import read_asfamc
from humangen.io.bvh import BVHError, parse_bvh, read_bvh, write_bvh
from humangen.motion import Motion, resample
from humangen.paths import DATA
from humangen.skeleton import Skeleton

from test_amass import _body_model, _motion_npz
from test_bvh import MIXED, SIX
from test_cli import _one_error_line

CMU_0912 = DATA / "cmu-walk" / "09" / "09_12.bvh"
CMU_0201 = DATA / "cmu-walk" / "02" / "02_01.bvh"
ASF, AMC = DATA / "cmu-asfamc" / "35" / "35.asf", DATA / "cmu-asfamc" / "35" / "35_01.amc"


def _frame_lines(path) -> tuple[list[str], list[str]]:
    """(header lines, frame lines) as bytes decode them, line ends kept: the text compared byte for byte."""
    lines = path.read_bytes().decode().splitlines(keepends=True)
    k = next(i for i, ln in enumerate(lines) if ln.startswith("Frame Time")) + 1
    return lines[:k], [ln for ln in lines[k:] if ln.strip()]


def _values(frames: list[str]) -> np.ndarray:
    return np.array([ln.split() for ln in frames], dtype=np.float64)


# --- 2: known frames are the input's own text, the gap continues the file's Euler branch ---------------------------


def _wrapping_file(path, n=40, bom=False):
    """Two joints turning steadily: the root's Yrotation runs from 150 to 247 degrees (past 180, as CMU's run past
    -180), the child's Euler angles stay in the second branch (middle angle over 90). CRLF line ends, and the
    numbers are written with odd widths, so only a copy of the input's own text compares equal."""
    head = ("HIERARCHY\r\nROOT r\r\n{\r\n  OFFSET 0 0 0\r\n  CHANNELS 6 Xposition Yposition Zposition Zrotation "
            "Yrotation Xrotation\r\n  JOINT c\r\n  {\r\n    OFFSET 0 10 0\r\n    CHANNELS 3 Zrotation Xrotation "
            "Yrotation\r\n    End Site\r\n    {\r\n      OFFSET 0 5 0\r\n    }\r\n  }\r\n}\r\nMOTION\r\n"
            f"Frames: {n}\r\nFrame Time: 0.0333333\r\n")
    rows = []
    for i in range(n):
        vals = [0.1 * i, 90.0, 0.0, 5.0, 150.0 + 2.5 * i, -3.0, 170.0 + i, 100.0 + 0.5 * i, -160.0 - i]
        rows.append(" ".join(f"{v:.4f}" if k % 2 else f"{v:g}" for k, v in enumerate(vals)) + "\r\n")
    path.write_bytes((b"\xef\xbb\xbf" if bom else b"") + (head + "".join(rows)).encode())
    return path


@pytest.mark.parametrize("bom", [False, True])
def test_inpaint_writes_the_inputs_own_lines_outside_the_gaps(tmp_path, bom):
    src, out = _wrapping_file(tmp_path / "wrap.bvh", bom=bom), tmp_path / "o.bvh"
    assert cli.main(["inpaint", str(src), "--frames", "10:20,30:33", "--method", "slerp", "-o", str(out)]) == 0
    (h_in, f_in), (h_out, f_out) = _frame_lines(src), _frame_lines(out)
    assert h_out == h_in and len(f_out) == len(f_in)  # a byte-order mark included
    gap = set(range(10, 20)) | set(range(30, 33))
    for i, (a, b) in enumerate(zip(f_in, f_out)):
        if i not in gap:
            assert a == b, i  # byte for byte, line end included
        else:
            assert b.endswith("\r\n") and a != b
    v_in, v_out = _values(f_in), _values(f_out)
    # the filled frames continue the file's own branch (past 180, middle angle over 90): steps near the input's
    # 2.5 degrees at most, no 360- or 180-degree jump
    assert np.abs(np.diff(v_out, axis=0)).max() < 2 * np.abs(np.diff(v_in, axis=0)).max()
    np.testing.assert_allclose(v_out[sorted(gap)], v_in[sorted(gap)], atol=1.0)  # SLERP of a steady turn
    known = [i for i in range(len(f_in)) if i not in gap]
    np.testing.assert_allclose(read_bvh(out).lrot[known], read_bvh(src).lrot[known], atol=1e-12)


def test_inpaint_of_a_cmu_file_changes_only_the_gap_lines(tmp_path):
    """The report's case: 09_12 with frame 100 missing rewrote ~3,000 values outside the gap by 360 degrees."""
    out = tmp_path / "o.bvh"
    assert cli.main(["inpaint", str(CMU_0912), "--frames", "100:101", "--method", "slerp", "-o", str(out)]) == 0
    (h_in, f_in), (h_out, f_out) = _frame_lines(CMU_0912), _frame_lines(out)
    assert h_out == h_in
    assert [i for i, (a, b) in enumerate(zip(f_in, f_out)) if a != b] == [100]
    v_in, v_out = _values(f_in), _values(f_out)
    jumps = lambda v: int((np.abs(np.diff(v, axis=0)) > 180).sum())  # noqa: E731
    assert jumps(v_out) == jumps(v_in)
    assert np.abs(v_out[100] - (v_in[99] + v_in[101]) / 2).max() < 1.0


@pytest.mark.parametrize("order", ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"])
def test_nearest_branch_is_the_same_rotation_nearest_the_previous_frame(order):
    rng = np.random.default_rng(0)
    e = rot.matrix_to_euler(rot.euler_to_matrix(rng.uniform(-180, 180, (200, 3)), order), order)
    prev = rng.uniform(-900, 900, (200, 3))
    got = bvh._nearest_branch(e, prev)
    np.testing.assert_allclose(rot.euler_to_matrix(got, order), rot.euler_to_matrix(e, order), atol=1e-9)
    for cand in (e, e * [1, -1, 1] + 180.0):  # no equivalent triple of either branch is nearer
        for shift in np.array(np.meshgrid(*[[-360, 0, 360]] * 3)).reshape(3, -1).T:
            c = prev + (cand - prev + 180.0) % 360.0 - 180.0 + shift
            assert (np.abs(got - prev).sum(1) <= np.abs(c - prev).sum(1) + 1e-9).all()


# --- 3: write_bvh keeps any joint order and channel layout ---------------------------------------------------------


def _reorder(m: Motion, rng) -> Motion:
    """The motion on the same skeleton numbered in a random parent-before-child order (not depth first)."""
    sk = m.skeleton
    order, placed = [0], {0}
    while len(order) < sk.n_joints:
        ready = [j for j in range(sk.n_joints) if j not in placed and sk.parents[j] in placed]
        j = int(rng.choice(ready))
        order.append(j)
        placed.add(j)
    new_of = {old: new for new, old in enumerate(order)}
    parents = [-1] + [new_of[int(sk.parents[j])] for j in order[1:]]
    sk2 = Skeleton(names=[sk.names[j] for j in order], parents=parents, offsets=sk.offsets[order],
                   end_sites={new_of[j]: v for j, v in sk.end_sites.items()},
                   channels=[sk.channels[j] for j in order] if sk.channels else None, unit_cm=sk.unit_cm,
                   offsets_known=sk.offsets_known)
    jt = None if m.joint_trans is None else m.joint_trans[:, order]
    return replace(m, lrot=m.lrot[:, order], joint_trans=jt, skeleton=sk2)


def _random_layout(m: Motion, rng) -> Motion:
    """Random channel lists: any rotation order per joint, channels shuffled, positions on some non-root joints
    (animated there, so a dropped or misplaced column shows)."""
    sk = m.skeleton
    chans, moves = [], np.zeros(sk.n_joints, bool)  # moves: a non-root joint given position channels
    for j in range(sk.n_joints):
        c = [f"{a}rotation" for a in rng.permutation(list("XYZ"))]
        if j == 0 or rng.random() < 0.3:
            c += ["Xposition", "Yposition", "Zposition"]
            moves[j] = j > 0
        chans.append([c[k] for k in rng.permutation(len(c))])
    # a joint without position channels has its offset (a file's own translations there could not be written)
    jt = np.broadcast_to(sk.offsets, (m.n_frames, sk.n_joints, 3)).copy()
    if m.joint_trans is not None:
        jt[:, moves] = m.joint_trans[:, moves]
    jt[:, moves] += rng.normal(0, 0.5, (m.n_frames, int(moves.sum()), 3))
    jt[:, 0] = m.root_pos
    return replace(m, skeleton=replace(sk, channels=chans), joint_trans=jt)


def _same_by_name(a: Motion, b: Motion, atol=1e-6):
    idx = [b.skeleton.names.index(n) for n in a.skeleton.names]
    np.testing.assert_allclose(b.lrot[:, idx], a.lrot, atol=atol)
    np.testing.assert_allclose(b.positions()[:, idx], a.positions(), atol=1e-4)
    np.testing.assert_allclose(b.skeleton.offsets[idx], a.skeleton.offsets, atol=1e-6)


def _readers(tmp_path):
    """A motion from every reader: BVH (CMU, Bandai-like six channels, mixed orders), AMASS with a body model,
    ASF/AMC."""
    p = tmp_path / "m_poses.npz"
    _motion_npz(p)
    return {"cmu": read_bvh(CMU_0201)[:30], "six": parse_bvh(SIX), "mixed": parse_bvh(MIXED),
            "amass": read_amass(p, body_model=_body_model(tmp_path / "model.npz")),
            "asfamc": read_asfamc(ASF, AMC)[:20]}


@pytest.mark.filterwarnings("ignore:Gimbal lock detected:UserWarning")
def test_write_read_keeps_every_readers_joints_in_any_order_and_layout(tmp_path):
    rng = np.random.default_rng(1)
    for what, m in _readers(tmp_path).items():
        for trial in range(3):
            variants = {"as read": m, "reordered": _reorder(m, rng), "layout": _random_layout(m, rng),
                        "both": _random_layout(_reorder(m, rng), rng)}
            for how, v in variants.items():
                out = write_bvh(v, tmp_path / f"{what}-{trial}.bvh")
                back = read_bvh(out)
                assert sorted(back.skeleton.names) == sorted(v.skeleton.names), (what, how)
                _same_by_name(v, back)
                assert back.fps == pytest.approx(v.fps)


def test_smpl_order_is_not_depth_first_and_now_round_trips(tmp_path):
    p = tmp_path / "m_poses.npz"
    _motion_npz(p)
    m = read_amass(p, body_model=_body_model(tmp_path / "model.npz"))
    back = read_bvh(write_bvh(m, tmp_path / "smpl.bvh"))
    assert back.skeleton.names != m.skeleton.names  # renumbered depth first ...
    _same_by_name(m, back)  # ... each joint with its own rotations


def test_a_skeleton_without_offsets_is_not_written_as_zeros(tmp_path):
    p = tmp_path / "m_poses.npz"
    _motion_npz(p)
    m = read_amass(p)  # no body model: rotations only
    with pytest.raises(BVHError, match=r"o\.bvh: cannot write a skeleton without joint offsets .*body_model="):
        write_bvh(m, tmp_path / "o.bvh")
    assert list(tmp_path.glob("*.bvh")) == []


# --- 5: values beyond a body's scale -------------------------------------------------------------------------------


def _line_of(text, needle):
    return next(i for i, ln in enumerate(text.split("\n"), 1) if needle in ln)


@pytest.mark.parametrize("old,new,needle,msg", [
    ("OFFSET 15 0 0", "OFFSET 1e30 0 0", "OFFSET 1e30", r"OFFSET 1e30 0 0 of joint 'Spine' is beyond 1e\+06"),
    ("OFFSET 0 10 0", "OFFSET 0 -2e6 0", "-2e6", r"OFFSET 0 -2e6 0 of the End Site of joint 'Spine' is beyond"),
    ("0 0 1 0 0 0 1 91", "0 0 1e30 0 0 0 1 91", "1e30", r"frame 1: joint 'joint_Root' Zposition is 1e\+30, beyond"),
    ("1 92 -2 12 22 32", "1 92 -2 12 22 3e7", "3e7", r"frame 2: joint 'Hips' Yrotation is 3e\+07, beyond"),
])
def test_values_beyond_a_bodys_scale_name_the_line_and_joint(tmp_path, old, new, needle, msg):
    text = SIX.replace(old, new, 1)
    p = tmp_path / "b.bvh"
    p.write_text(text)
    with pytest.raises(BVHError, match=rf"b\.bvh:{_line_of(text, needle)}: {msg}"):
        read_bvh(p)


def test_large_but_real_values_still_read():
    m = parse_bvh(SIX.replace("OFFSET 15 0 0", "OFFSET 999999 0 0").replace("0 0 1 0 0 0 1 91", "0 0 -9e5 0 0 0 1 91"))
    assert m.skeleton.offsets[2, 0] == 999999 and m.root_pos[1, 2] == -9e5


def test_inpaint_refuses_a_huge_bone_in_one_line(tmp_path, capsys):
    p = tmp_path / "big.bvh"
    p.write_text(SIX.replace("OFFSET 15 0 0", "OFFSET 1e30 0 0"))
    assert cli.main(["inpaint", str(p), "--frames", "1:2", "--method", "slerp", "-o", str(tmp_path / "o.bvh")]) == 2
    line = _one_error_line(capsys)
    assert str(p) in line and "'Spine'" in line and not (tmp_path / "o.bvh").exists()


def test_writer_refuses_what_the_bound_refuses(tmp_path):
    m = parse_bvh(SIX)
    m.root_pos[1, 0] = 1e30
    with pytest.raises(BVHError, match="beyond the 1e\\+06"):
        write_bvh(m, tmp_path / "o.bvh")


def test_amass_translation_and_rest_joints_beyond_a_bodys_scale(tmp_path):
    p = tmp_path / "m_poses.npz"
    trans = np.zeros((7, 3))
    trans[4, 1] = 1e30
    _motion_npz(p, trans=trans)
    with pytest.raises(AMASSError, match=r"m_poses\.npz: key 'trans' is 1e\+30 m at frame 4"):
        read_amass(p)
    _motion_npz(p, betas=np.full(16, 1e31))  # shape direction 0 lifts the left ankle 0.1 m per unit
    with pytest.raises(AMASSError, match=r"model\.npz: body model and betas give rest joints .* beyond"):
        read_amass(p, body_model=_body_model(tmp_path / "model.npz"))


# --- 7: input without line breaks ----------------------------------------------------------------------------------


def test_a_stream_without_line_breaks_is_refused_after_the_line_cap():
    with pytest.raises(BVHError, match=r"/dev/zero:1: line longer than 4194304 characters"):
        read_bvh("/dev/zero")


def test_long_lines_and_headers_are_refused_in_header_and_frames(tmp_path, monkeypatch):
    monkeypatch.setattr(bvh, "_MAX_LINE", 200)
    p = tmp_path / "b.bvh"
    p.write_text(SIX.replace("0 0 1 0 0 0", "0 0 1" + " 0" * 150 + " 0 0 0"))
    with pytest.raises(BVHError, match=rf"b\.bvh:{_line_of(SIX, '0 0 1 0 0 0')}: line longer than 200"):
        read_bvh(p)
    p.write_text("HIERARCHY\nROOT " + "x" * 300 + "\n")
    with pytest.raises(BVHError, match=r"b\.bvh:2: line longer than 200"):
        read_bvh(p)
    monkeypatch.setattr(bvh, "_MAX_LINE", 4 << 20)
    cap = SIX.index("0 0 0 0 0 0 1 90")  # SIX's header, up to its first frame, fits; its frames take it over
    monkeypatch.setattr(bvh, "_MAX_HEADER", cap)
    p.write_text(SIX)
    assert read_bvh(p).n_frames == 3  # frames do not count towards the header
    p.write_text("\n" * (2 * cap) + SIX)  # e.g. a stream of blank lines
    with pytest.raises(BVHError, match=rf"b\.bvh:{cap + 1}: the header .* is over {cap} characters"):
        read_bvh(p)


# --- 13: frame times that read back ---------------------------------------------------------------------------------


@pytest.mark.parametrize("fps,text", [(120.0, "0.00833333"), (30.0, "0.03333333"), (29.97, "0.03336670"),
                                      (1e9, "1e-09"), (3e5, None), (1e-5, "100000.00000000")])
def test_frame_time_is_written_so_it_reads_back(tmp_path, fps, text):
    m = replace(parse_bvh(MIXED), fps=fps)
    out = write_bvh(m, tmp_path / "f.bvh")
    line = next(ln for ln in out.read_text().splitlines() if ln.startswith("Frame Time"))
    if text:
        assert line == f"Frame Time: {text}"  # ordinary rates: the eight decimals they always had
    assert read_bvh(out).fps == pytest.approx(fps, rel=1e-6)


def test_an_absurd_frame_time_is_a_clear_error(tmp_path):
    p = tmp_path / "b.bvh"
    p.write_text(MIXED.replace("Frame Time: 0.01", "Frame Time: 1e300"))
    with pytest.raises(BVHError, match=r"b\.bvh:18: Frame Time 1e300 s is over 1e\+06 s"):
        read_bvh(p)
    slow = replace(parse_bvh(MIXED), fps=1e-3)  # readable, but 1,000 s a frame against a 30 fps model
    with pytest.raises(ValueError, match=r"0\.001 fps is over 1000 times below the model's 30 fps; check its Frame"):
        cli._at_edge(slow, [(0, 1)], 30.0)


# --- 4: CMU names on another tree ----------------------------------------------------------------------------------


def test_cmu_names_on_another_hierarchy_are_refused_with_the_joint():
    flat = CMU_0201.read_text()
    m = parse_bvh(flat)
    # every joint a child of Hips
    sk = replace(m.skeleton, parents=np.array([-1] + [0] * (m.skeleton.n_joints - 1)))
    with pytest.raises(rt.HierarchyMismatch, match=r"fit the cmu map, but joint 'LeftLeg' hangs under 'Hips', where "
                                                  r"the cmu map has it under 'LeftUpLeg' \(and \d+ more\)"):
        rt.source_of(sk)
    # one leg's labels swapped: LeftLeg now hangs under RightUpLeg
    swapped = re.sub(r"JOINT (Left|Right)UpLeg", lambda g: "JOINT " + {"Left": "Right", "Right": "Left"}[g.group(1)]
                     + "UpLeg", flat)
    with pytest.raises(rt.HierarchyMismatch, match=r"joint 'LeftLeg' hangs under 'RightUpLeg'"):
        rt.source_of(parse_bvh(swapped).skeleton)
    # every left and right label swapped: the same tree, in a mirror
    mirror = flat.replace("Left", "@").replace("Right", "Left").replace("@", "Right")
    with pytest.raises(rt.HierarchyMismatch, match="mirror image"):
        rt.source_of(parse_bvh(mirror).skeleton)


def test_the_shipped_skeletons_and_smpls_still_map(tmp_path):
    bandai = next(DATA.glob("bandai-walk-1/*.bvh"))
    assert rt.source_of(read_bvh(CMU_0201).skeleton).name == "cmu"
    assert rt.source_of(read_bvh(bandai).skeleton).name == "bandai"
    assert rt.source_of(rt.shared_body()).name == "shared"
    p = tmp_path / "m_poses.npz"
    _motion_npz(p)
    assert rt.source_of(read_amass(p).skeleton).name == "smpl"  # the template's handedness
    sk = read_amass(p).skeleton  # with a body's offsets (the template's: test_amass's model is random joints)
    sk = replace(sk, offsets=rt._offsets(sk, rt.SMPL_MAP), offsets_known=True)
    assert rt.source_of(sk).name == "smpl"


def test_inpaint_says_which_joint_hangs_where(tmp_path, capsys):
    m = read_bvh(CMU_0201)[:200]
    sk = replace(m.skeleton, parents=np.array([-1] + [0] * (m.skeleton.n_joints - 1)))
    p = write_bvh(replace(m, skeleton=sk), tmp_path / "flat.bvh")
    with pytest.raises(rt.HierarchyMismatch):
        cli._source(read_bvh(p).skeleton)  # not turned into "no joint map fits"
    if not cli.DEFAULT_MODEL.exists():
        pytest.skip(f"{cli.DEFAULT_MODEL} is written by the paper profile's notebook 42")
    assert cli.main(["inpaint", str(p), "--frames", "100:110", "-o", str(tmp_path / "o.bvh")]) == 2
    line = _one_error_line(capsys)
    assert str(p) in line and "hangs under 'Hips'" in line


# --- 11: misleading texts --------------------------------------------------------------------------------------------


def test_zero_offsets_say_so_and_name_the_file_once(tmp_path, capsys):
    m = read_bvh(CMU_0201)[:200]
    zero = replace(m, skeleton=replace(m.skeleton, offsets=np.zeros_like(m.skeleton.offsets)))
    with pytest.raises(rt.RetargetError, match="legs have no length .* OFFSETs all zero"):
        rt.retarget(zero)
    assert cli._about("a.bvh", ValueError("a.bvh: no known frame")) == "a.bvh: no known frame"
    assert cli._about("a.bvh", ValueError("bad gap")) == "a.bvh: bad gap"
    if not cli.DEFAULT_MODEL.exists():
        pytest.skip(f"{cli.DEFAULT_MODEL} is written by the paper profile's notebook 42")
    p = write_bvh(zero, tmp_path / "zero.bvh")
    assert cli.main(["inpaint", str(p), "--frames", "100:110", "-o", str(tmp_path / "o.bvh")]) == 2
    line = _one_error_line(capsys)
    assert line.count(str(p)) == 1 and "OFFSETs all zero" in line


def test_a_gap_ending_near_the_last_frame_gets_a_keyframe_at_the_models_rate():
    """3:341 of 344 frames at 120 fps: at 30 fps STOP (341) maps to model frame 86, input frame 344, one past the
    end; the motion is carried on by a frame at the last frames' velocity."""
    m = read_bvh(CMU_0201)[:344]
    gaps = cli.parse_frames(["3:341"], 344)
    ext = cli._at_edge(m, gaps, 30.0)
    assert ext.n_frames == 345
    np.testing.assert_array_equal(ext.lrot[:344], m.lrot)
    step = np.swapaxes(m.lrot[342], -1, -2) @ m.lrot[343]
    np.testing.assert_allclose(ext.lrot[344], m.lrot[343] @ step, atol=1e-12)
    assert resample(ext, 30.0).n_frames - 1 >= 86
    assert cli._at_edge(m, cli.parse_frames(["3:300"], 344), 30.0) is m  # no gap near the end: untouched
    assert cli._at_edge(m, gaps, 120.0) is m


def test_inpaint_fills_a_gap_ending_near_the_last_frame(tmp_path):
    if not cli.DEFAULT_MODEL.exists():
        pytest.skip(f"{cli.DEFAULT_MODEL} is written by the paper profile's notebook 42")
    src = tmp_path / "c344.bvh"
    head, body = CMU_0201.read_text().split("MOTION\n")
    rows = [r for r in body.split("\n")[2:] if r.strip()][:344]
    src.write_text(head + "MOTION\nFrames: 344\nFrame Time: 0.00833333\n" + "\n".join(rows) + "\n")
    out = tmp_path / "o.bvh"
    assert cli.main(["inpaint", str(src), "--frames", "3:341", "-o", str(out)]) == 0
    (_, f_in), (_, f_out) = _frame_lines(src), _frame_lines(out)
    assert f_out[:3] == f_in[:3] and f_out[341:] == f_in[341:] and len(f_out) == 344


@pytest.mark.parametrize("fail", ["read-only folder", "full disk"])
def test_write_failures_name_the_output_not_the_temporary_file(tmp_path, capsys, monkeypatch, fail):
    """As root a read-only folder is writable, so the two failures are raised where the system raises them."""
    import pathlib
    import tempfile

    out = tmp_path / "out" / "o.bvh"
    if fail == "read-only folder":
        def mkstemp(dir, prefix, suffix):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), os.path.join(dir, prefix + "x" + suffix))

        monkeypatch.setattr(tempfile, "mkstemp", mkstemp)
    else:
        def write_text(self, *a, **k):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

        monkeypatch.setattr(pathlib.Path, "write_text", write_text)
    assert cli.main(["inpaint", str(CMU_0201), "--frames", "100:110", "--method", "slerp", "-o", str(out)]) == 2
    line = _one_error_line(capsys)
    assert f"-o {out}: cannot write it: " in line and ".tmp" not in line and "Errno" not in line
    assert ("Permission denied" if fail == "read-only folder" else "No space left on device") in line
    assert not out.exists() and [p.name for p in out.parent.iterdir()] == []
