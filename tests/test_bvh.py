import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from humangen.io.bvh import BVHError, parse_bvh, read_bvh, write_bvh
from humangen.paths import DATA

from conftest import shipped

CMU_FILE = DATA / "cmu-walk" / "08" / "08_01.bvh"

# Bandai-Namco layout: every joint has six channels, order Z X Y, centimetres.
SIX = """HIERARCHY
ROOT joint_Root
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Hips
  {
    OFFSET 1 90 -4
    CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
    JOINT Spine
    {
      OFFSET 15 0 0
      CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 10 0
      }
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.0333333
0 0 0 0 0 0 1 90 -4 10 20 30 15 0 0 5 0 0
0 0 1 0 0 0 1 91 -3 11 21 31 15 0 0 6 0 0
0 0 2 0 0 0 1 92 -2 12 22 32 15.5 0 0 7 0 0
"""

MIXED = """HIERARCHY
ROOT root
{
\tOFFSET 0 0 0
\tCHANNELS 6 Zrotation Xposition Yrotation Yposition Xrotation Zposition
\tJOINT a
\t{
\t\tOFFSET 0 1 0
\t\tCHANNELS 3 Xrotation Zrotation Yrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 1 0
\t\t}
\t}
}
MOTION
Frames: 2
Frame Time: 0.01
10 1 20 2 30 3 40 50 60
0 0 0 0 0 0 0 0 90
"""


def test_reads_cmu_file():
    m = read_bvh(CMU_FILE)
    assert m.fps == 120.0
    assert m.skeleton.n_joints == 31 and m.skeleton.names[0] == "Hips"
    assert m.lrot.shape == (m.n_frames, 31, 3, 3)
    assert 5 in m.skeleton.end_sites  # LeftToeBase carries an End Site
    # frame 1, joint LeftUpLeg: rotation equals the Z Y X Euler channels, intrinsic
    lines = CMU_FILE.read_text().split("MOTION")[1].split("\n")[3:]
    vals = np.array(lines[1].split(), dtype=float)
    np.testing.assert_allclose(m.lrot[1, 2], Rotation.from_euler("ZYX", vals[9:12], degrees=True).as_matrix(),
                               atol=1e-12)
    np.testing.assert_allclose(m.root_pos[1], vals[:3])


def test_channel_order_per_joint_and_positions():
    m = parse_bvh(MIXED)
    np.testing.assert_allclose(m.root_pos[0], [1, 2, 3])
    np.testing.assert_allclose(m.lrot[0, 0], Rotation.from_euler("ZYX", [10, 20, 30], degrees=True).as_matrix(),
                               atol=1e-12)
    np.testing.assert_allclose(m.lrot[0, 1], Rotation.from_euler("XZY", [40, 50, 60], degrees=True).as_matrix(),
                               atol=1e-12)
    assert m.fps == 100.0


def test_six_channels_on_every_joint():
    m = parse_bvh(SIX)
    assert m.joint_trans is not None and m.joint_trans.shape == (3, 3, 3)
    np.testing.assert_allclose(m.joint_trans[:, 1], [[1, 90, -4], [1, 91, -3], [1, 92, -2]])
    assert m.fps == 30.0
    np.testing.assert_allclose(m.lrot[0, 1], Rotation.from_euler("ZXY", [10, 20, 30], degrees=True).as_matrix(),
                               atol=1e-12)
    # FK uses the animated translations: the spine's length changes in frame 2
    pos = m.positions()
    assert np.linalg.norm(pos[2, 2] - pos[2, 1]) == pytest.approx(15.5)


@pytest.mark.parametrize("text", [SIX, MIXED])
def test_write_read_round_trip(tmp_path, text):
    m = parse_bvh(text)
    write_bvh(m, tmp_path / "x.bvh")
    m2 = read_bvh(tmp_path / "x.bvh")
    assert m2.skeleton.names == m.skeleton.names and m2.skeleton.channels == m.skeleton.channels
    np.testing.assert_allclose(m2.lrot, m.lrot, atol=1e-6)
    np.testing.assert_allclose(m2.positions(), m.positions(), atol=1e-5)
    assert m2.fps == m.fps


def test_round_trip_real_file(tmp_path):
    m = read_bvh(CMU_FILE)
    write_bvh(m, tmp_path / "r.bvh")
    m2 = read_bvh(tmp_path / "r.bvh")
    np.testing.assert_allclose(m2.lrot, m.lrot, atol=1e-6)
    np.testing.assert_allclose(m2.root_pos, m.root_pos, atol=1e-6)
    assert m2.skeleton.end_sites.keys() == m.skeleton.end_sites.keys()


def test_reads_bandai_file_when_present():
    folder = shipped("data/bandai-walk-1")
    m = read_bvh(folder / "dataset-1_walk_normal_001.bvh")
    assert m.fps == 30.0 and m.skeleton.n_joints == 22 and m.joint_trans is not None


def _broken(text, tmp_path, name="b.bvh"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_truncated_file(tmp_path):
    p = _broken(SIX[: SIX.index("0 0 2 0")], tmp_path)
    with pytest.raises(BVHError, match=r"b\.bvh.*truncated"):
        read_bvh(p)
    p = _broken(SIX[:200], tmp_path, "c.bvh")
    with pytest.raises(BVHError, match=r"c\.bvh"):
        read_bvh(p)


def test_frame_with_wrong_number_of_values(tmp_path):
    lines = SIX.split("\n")
    lines[-3] = lines[-3] + " 7"  # frame 1 gets 19 values
    p = _broken("\n".join(lines), tmp_path)
    with pytest.raises(BVHError, match=r"b\.bvh:\d+: frame 1 has 19 values, expected 18"):
        read_bvh(p)


def test_non_numeric_value(tmp_path):
    p = _broken(SIX.replace("0 0 1 0 0 0", "0 0 x 0 0 0"), tmp_path)
    with pytest.raises(BVHError, match=r"b\.bvh:\d+: frame 1 has a non-numeric value"):
        read_bvh(p)


def test_unknown_channel(tmp_path):
    p = _broken(MIXED.replace("Xrotation Zrotation Yrotation", "Xrotation Zrotation Wrotation"), tmp_path)
    with pytest.raises(BVHError, match=r"b\.bvh:\d+: unknown channel name\(s\) \['Wrotation'\]"):
        read_bvh(p)


def test_missing_file_and_not_bvh(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.bvh"):
        read_bvh(tmp_path / "nope.bvh")
    with pytest.raises(BVHError, match="HIERARCHY"):
        read_bvh(_broken("hello\n", tmp_path))


def test_failed_write_keeps_existing_file(tmp_path):
    m = parse_bvh(MIXED)
    out = tmp_path / "keep.bvh"
    out.write_text("precious")
    bad = m.copy()
    bad.lrot = bad.lrot[:, :1]  # shape no longer fits the skeleton: writing fails midway
    with pytest.raises(Exception):
        write_bvh(bad, out)
    assert out.read_text() == "precious"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.bvh"]


# --- hardening (issue 9) ----------------------------------------------------------------------------------------


def test_zero_frames_is_a_clear_error(tmp_path):
    text = MIXED.replace("Frames: 2", "Frames: 0").split("Frame Time: 0.01\n")[0] + "Frame Time: 0.01\n"
    with pytest.raises(BVHError, match=r"b\.bvh:\d+: the motion has no frames \(Frames: 0\)"):
        read_bvh(_broken(text, tmp_path))


def _chain(n):
    """A chain of n joints, each one unit above its parent, rotated a little per frame."""
    from humangen.motion import Motion
    from humangen.skeleton import Skeleton

    offsets = np.zeros((n, 3))
    offsets[1:, 1] = 1.0
    sk = Skeleton(names=[f"j{i}" for i in range(n)], parents=np.arange(n) - 1, offsets=offsets)
    lrot = Rotation.from_euler("z", np.linspace(0, 3, 2 * n)[:, None], degrees=True).as_matrix().reshape(2, n, 3, 3)
    return Motion(lrot=lrot, root_pos=np.zeros((2, 3)), fps=30.0, skeleton=sk)


def test_write_and_read_deep_chain(tmp_path):
    m = _chain(1500)  # deeper than Python's recursion limit
    write_bvh(m, tmp_path / "deep.bvh")
    m2 = read_bvh(tmp_path / "deep.bvh")
    assert m2.skeleton.names == m.skeleton.names
    np.testing.assert_array_equal(m2.skeleton.parents, m.skeleton.parents)
    np.testing.assert_allclose(m2.lrot, m.lrot, atol=1e-6)
    assert list(m2.skeleton.end_sites) == [1499]


def _line_of(text, needle):
    return text.split("\n").index(next(ln for ln in text.split("\n") if needle in ln)) + 1


END_SITE = "      End Site\n      {\n        OFFSET 0 10 0\n"
TIME = "Frame Time: 0.0333333"
ROW = "0 0 1 0 0 0 1 91"
# id: (text in SIX, its replacement, text on the line the error must name (None: any line), message)
MALFORMED = {
    "duplicate-name": ("JOINT Spine", "JOINT Hips", "    JOINT Hips",
                       r"joint name 'Hips' used twice \(first on line 6\)"),
    "joint-in-end-site": (END_SITE, END_SITE + "        JOINT Tip\n", "JOINT Tip", "JOINT inside an End Site"),
    "end-site-no-offset": (END_SITE, "      End Site\n      {\n", None, "End Site block has no OFFSET"),
    "nan-offset": ("OFFSET 15 0 0", "OFFSET 15 nan 0", "OFFSET 15 nan", "non-finite OFFSET"),
    "inf-offset": ("OFFSET 15 0 0", "OFFSET 15 inf 0", "OFFSET 15 inf", "non-finite OFFSET"),
    "offset-4-values": ("OFFSET 15 0 0", "OFFSET 15 0 0 7", "OFFSET 15 0 0 7",
                        "OFFSET needs exactly three values, got 4"),
    "offset-2-values": ("OFFSET 15 0 0", "OFFSET 15 0", "OFFSET 15 0", "OFFSET needs exactly three values, got 2"),
    "channel-twice": ("CHANNELS 6 Xposition Yposition", "CHANNELS 6 Xposition Xposition", "Xposition Xposition",
                      "a channel is listed twice"),
    "joint-after-root": ("}\nMOTION", "}\nJOINT Extra\nMOTION", "JOINT Extra", "expected MOTION after the root's"),
    "brace-after-root": ("}\nMOTION", "}\n}\nMOTION", None, "expected MOTION after the root's closing"),
    "nan-value": (ROW, ROW.replace("0 1", "0 nan"), "0 0 nan", "frame 1 has a non-finite value"),
    "overflow-value": (ROW, ROW.replace("0 1", "0 1e999"), "0 0 1e999", "frame 1 has a non-finite value"),
    "bad-frame-time": (TIME, "Frame Time: 1.2.3", "Frame Time", "expected 'Frame Time: seconds'"),
    "zero-frame-time": (TIME, "Frame Time: 0", "Frame Time", "expected 'Frame Time: seconds'"),
    "denormal-frame-time": (TIME, "Frame Time: 1e-320", "Frame Time", "expected 'Frame Time: seconds'"),  # fps inf
}


@pytest.mark.parametrize("old,new,needle,msg", MALFORMED.values(), ids=MALFORMED.keys())
def test_malformed_hierarchy_and_values_name_the_line(tmp_path, old, new, needle, msg):
    assert old in SIX
    text = SIX.replace(old, new, 1)
    where = rf":{_line_of(text, needle)}: " if needle else r":\d+: "
    with pytest.raises(BVHError, match=r"b\.bvh" + where + msg):
        read_bvh(_broken(text, tmp_path))


def test_huge_frame_count_is_refused_before_allocating(tmp_path):
    p = _broken(SIX.replace("Frames: 3", "Frames: 10000000000000"), tmp_path)
    with pytest.raises(BVHError, match=r"b\.bvh:\d+: the header says Frames: 10000000000000 .*truncated"):
        read_bvh(p)


def test_more_rows_than_frames(tmp_path):
    p = _broken(SIX.replace("Frames: 3", "Frames: 2"), tmp_path)
    with pytest.raises(BVHError, match=rf"b\.bvh:{_line_of(SIX, '0 0 2 0')}: more frames of data than"):
        read_bvh(p)


def test_accepts_what_exporters_write(tmp_path):
    """A byte-order mark, blank lines before HIERARCHY, a tab in 'Frame Time:', CRLF line ends."""
    want = parse_bvh(SIX)
    text = "\n\n" + SIX.replace("Frame Time:", "Frame\tTime:")
    variants = {
        "bom": "\ufeff" + SIX,
        "blank": text,
        "spaces": SIX.replace("Frame Time:", "Frame    Time:"),
        "crlf": SIX.replace("\n", "\r\n"),
        "all": "\ufeff" + text.replace("\n", "\r\n"),
    }
    for name, v in variants.items():
        p = tmp_path / f"{name}.bvh"
        p.write_bytes(v.encode("utf-8"))
        m = read_bvh(p)
        np.testing.assert_array_equal(m.lrot, want.lrot)
        np.testing.assert_array_equal(m.joint_trans, want.joint_trans)
        assert m.fps == want.fps and m.skeleton.names == want.skeleton.names
        m = parse_bvh(v)
        np.testing.assert_array_equal(m.lrot, want.lrot)


def test_blank_lines_among_frames_keep_line_numbers(tmp_path):
    text = SIX.replace("0 0 1 0 0 0", "\n\n0 0 x 0 0 0")
    with pytest.raises(BVHError, match=rf"b\.bvh:{_line_of(text, '0 0 x')}: frame 1 has a non-numeric value"):
        read_bvh(_broken(text, tmp_path))


def test_writer_refuses_what_the_reader_would(tmp_path):
    m = parse_bvh(MIXED)
    bad = m.copy()
    bad.root_pos[1, 0] = np.nan
    with pytest.raises(BVHError, match="non-finite"):
        write_bvh(bad, tmp_path / "nan.bvh")
    with pytest.raises(BVHError, match="no frames"):
        write_bvh(m[:0], tmp_path / "empty.bvh")
    assert list(tmp_path.iterdir()) == []


def _big_cmu(path, n_frames):
    head, body = CMU_FILE.read_text().split("\nMOTION\n")
    rows = [r for r in body.split("\n")[2:] if r.strip()]
    out = [rows[i % len(rows)] for i in range(n_frames)]
    path.write_text(head + f"\nMOTION\nFrames: {n_frames}\nFrame Time: 0.008333\n" + "\n".join(out) + "\n")
    return path


def test_reading_peaks_near_the_motion_it_returns(tmp_path):
    """The text is parsed in chunks as it is read: no whole-file string, no whole (T, C) table beside the Motion."""
    import tracemalloc

    p = _big_cmu(tmp_path / "big.bvh", 20000)
    tracemalloc.start()
    try:
        m = read_bvh(p)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    table = m.n_frames * 96 * 8  # the parsed float64 values, (T, C)
    out = m.lrot.nbytes + m.root_pos.nbytes
    assert peak - out < 0.5 * table, (peak, out, table)
