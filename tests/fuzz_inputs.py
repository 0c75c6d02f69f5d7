"""Inputs and mutations for tests/test_fuzz.py: real files, cut small, and the ways files get broken.

A mutation is a list of ops drawn by hypothesis; each op carries raw integers that pick positions and
replacements modulo the current input, so any op applies to any input and shrinks towards the first position.
"""
from __future__ import annotations

import io
import re
import warnings
from pathlib import Path

import numpy as np
from hypothesis import strategies as st

from humangen.paths import DATA

CMU_BVH = DATA / "cmu-walk" / "08" / "08_01.bvh"
ASF = DATA / "cmu-asfamc" / "35" / "35.asf"
AMC = DATA / "cmu-asfamc" / "35" / "35_01.amc"

# Two branches, End Sites, position channels on three joints, channel orders that differ per joint.
SMALL_BVH = """HIERARCHY
ROOT hips
{
\tOFFSET 0 0 0
\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
\tJOINT spine
\t{
\t\tOFFSET 0 10 0
\t\tCHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation
\t\tJOINT head
\t\t{
\t\t\tOFFSET 0 8 0.5
\t\t\tCHANNELS 3 Yrotation Xrotation Zrotation
\t\t\tEnd Site
\t\t\t{
\t\t\t\tOFFSET 0 4 0
\t\t\t}
\t\t}
\t}
\tJOINT leg
\t{
\t\tOFFSET 3 -2 0
\t\tCHANNELS 4 Zrotation Xposition Yrotation Xrotation
\t\tEnd Site
\t\t{
\t\t\tOFFSET 0 -9 0
\t\t}
\t}
}
MOTION
Frames: 3
Frame Time: 0.0333333
1 90 -4 10 20 30 0 10 0 5 6 7 1 2 3 3 4 5 6
1 91 -3 11 21 31 0 10.5 0 5 6 7 1 2 3 3.5 4 5 6
1.5 92 -2 12 22 32 0 11 0 5 6 7 1 2 3 4 4 5 6
"""


def cmu_head(n_frames: int = 20) -> bytes:
    """The CMU file's hierarchy and its first n frames: real layout, milliseconds to parse."""
    head, body = CMU_BVH.read_text().split("\nMOTION\n")
    rows = [r for r in body.split("\n")[2:] if r.strip()][:n_frames]
    return (head + f"\nMOTION\nFrames: {n_frames}\nFrame Time: 0.008333\n" + "\n".join(rows) + "\n").encode()


def amc_head(n_frames: int = 12) -> bytes:
    """The AMC file's header and its first n frames."""
    lines = AMC.read_bytes().split(b"\n")
    starts = [i for i, ln in enumerate(lines) if ln.strip().isdigit()]
    return b"\n".join(lines[: starts[n_frames]]) + b"\n"


# --- text mutations ----------------------------------------------------------------------------------------------

TOKENS = [b"{", b"}", b"ROOT x", b"JOINT j", b"JOINT spine", b"End Site", b"OFFSET", b"OFFSET 0 0 0", b"CHANNELS",
          b"CHANNELS 3 Xrotation Yrotation Zrotation", b"Xposition", b"Zrotation", b"MOTION", b"Frames:",
          b"Frame Time:", b"HIERARCHY", b"nan", b"inf", b"-inf", b"1e309", b"-1e308", b"1e-320", b"0x10", b"1_0",
          b"#", b"\n", b"\r\n", b"\r", b"\t", b" ", b"\xef\xbb\xbf", b"\x00", b"\xff", b"\xc3\xa9", b"begin", b"end",
          b"root", b"dof rx ry rz", b"dof tx", b":bonedata", b":hierarchy", b":DEGREES", b"axis 0 0 0 XYZ",
          b"length 0", b"direction 0 0 0", b"lfemur", b"1", b"999999999999", b"(", b")", b","]
NUMBERS = [b"nan", b"NaN", b"inf", b"-inf", b"1e309", b"1e308", b"-1e308", b"1e-320", b"0", b"-0", b"1e300",
           b"99999999999999999999", b"", b"1.2.3", b"--1", b"0x1f", b"1e", b".", b"+", b"1d3"]
COUNTS = [b"0", b"1", b"2", b"4", b"7", b"19", b"21", b"-1", b"100000000000", b"999999999999999999999", b"01"]
_NUM = re.compile(rb"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
_COUNT = re.compile(rb"((?:Frames:|CHANNELS|dof|length)\s*)([-+]?\d+)")
GOOD_NUMBERS = [b"0", b"-0", b"1e300", b"-1e300", b"1e-320", b"360", b"-720.5", b"123456789", b"+.5", b"7."]
SPACES = [b" ", b"\t", b"   ", b"\r\n", b"\n\n", b"\r", b"\x0c"]
# Listed twice: the ops that often leave a valid file, so that loaded Motions get checked too.
KINDS = ["truncate", "flip", "insert", "delete_token", "delete_line", "dup_line", "swap_lines", "number", "count",
         "space", "space", "good_number", "good_number"]


def text_ops(max_ops: int = 4):
    op = st.tuples(st.sampled_from(KINDS), st.integers(0, 1 << 20), st.integers(0, 1 << 16))
    return st.lists(op, min_size=1, max_size=max_ops)


def apply_text_ops(data: bytes, ops) -> bytes:
    for kind, a, b in ops:
        data = _TEXT_OPS[kind](data, a, b)
    return data


def _truncate(d, a, b):
    return d[: a % (len(d) + 1)]


def _flip(d, a, b):
    if not d:
        return d
    i = a % len(d)
    return d[:i] + bytes([d[i] ^ (b % 255 + 1)]) + d[i + 1:]


def _insert(d, a, b):
    i = a % (len(d) + 1)
    return d[:i] + TOKENS[b % len(TOKENS)] + d[i:]


def _delete_token(d, a, b):
    parts = re.split(rb"(\s+)", d)
    if len(parts) < 2:
        return d
    del parts[a % len(parts)]
    return b"".join(parts)


def _lines(d):
    return d.split(b"\n")


def _delete_line(d, a, b):
    ls = _lines(d)
    del ls[a % len(ls)]
    return b"\n".join(ls)


def _dup_line(d, a, b):
    ls = _lines(d)
    i = a % len(ls)
    ls.insert(i, ls[i])
    return b"\n".join(ls)


def _swap_lines(d, a, b):
    ls = _lines(d)
    i, j = a % len(ls), b % len(ls)
    ls[i], ls[j] = ls[j], ls[i]
    return b"\n".join(ls)


def _with_number(pool):
    """A mutation that replaces one number of the file by one of `pool`."""
    def mutate(d, a, b):
        found = list(_NUM.finditer(d))
        if not found:
            return d
        m = found[a % len(found)]
        return d[: m.start()] + pool[b % len(pool)] + d[m.end():]

    return mutate


def _count(d, a, b):
    found = list(_COUNT.finditer(d))
    if not found:
        return d
    m = found[a % len(found)]
    n = int(m.group(2))
    new = COUNTS[b % len(COUNTS)] if b % 2 else str(n + (b // 2) % 5 - 2).encode()  # absolute or off by -2..2
    return d[: m.start(2)] + new + d[m.end(2):]


def _space(d, a, b):
    found = list(re.finditer(rb"\s+", d))
    if not found:
        return d
    i = found[a % len(found)].start()
    return d[:i] + SPACES[b % len(SPACES)] + d[i:]


_TEXT_OPS = {"truncate": _truncate, "flip": _flip, "insert": _insert, "delete_token": _delete_token,
             "delete_line": _delete_line, "dup_line": _dup_line, "swap_lines": _swap_lines, "number": _with_number(NUMBERS),
             "count": _count, "space": _space, "good_number": _with_number(GOOD_NUMBERS)}


# --- npz mutations -----------------------------------------------------------------------------------------------

AMASS_KEYS = ["poses", "trans", "mocap_framerate", "gender", "betas"]
GENDER_VALUES = ["male", "female", "neutral", "Male", "../male", "/etc", "", "male\x00", "nøn", "female/../male"]
SPECIALS = [np.nan, np.inf, -np.inf, 1e308, -1e308, 1e300, 0.0, 5e-324]


def amass_arrays(n_frames: int = 4, seed: int = 0) -> dict[str, np.ndarray]:
    """An AMASS-style motion: poses (T, 156), trans (T, 3), frame rate, gender, betas (16,)."""
    rng = np.random.default_rng(seed)
    return {"poses": rng.normal(0, 0.5, (n_frames, 156)), "trans": rng.normal(0, 1, (n_frames, 3)),
            "mocap_framerate": np.array(120.0), "gender": np.array("female"), "betas": rng.normal(0, 1, 16)}


ARRAY_KINDS = ["drop", "dtype", "shape", "value", "gender", "rename", "object"]
DTYPES = [np.float32, np.float16, np.int64, np.uint8, np.complex128, np.bool_, "U4", "S3", np.dtype([("a", "<f8")])]


def array_ops(max_ops: int = 3):
    op = st.tuples(st.sampled_from(ARRAY_KINDS), st.integers(0, 1 << 16), st.integers(0, 1 << 16))
    return st.lists(op, max_size=max_ops)


def apply_array_ops(d: dict, ops) -> dict:
    d = dict(d)
    for kind, a, b in ops:
        if not d:
            break
        key = sorted(d)[a % len(d)]
        x = d[key]
        if kind == "drop":
            del d[key]
        elif kind == "dtype":
            d[key] = _astype(x, DTYPES[b % len(DTYPES)])
        elif kind == "shape":
            d[key] = _reshape(x, b)
        elif kind == "value" and x.size and x.dtype.kind == "f":
            x = x.copy()
            x.reshape(-1)[b % x.size] = SPECIALS[(b // 7) % len(SPECIALS)]
            d[key] = x
        elif kind == "gender":
            d["gender"] = np.array(GENDER_VALUES[b % len(GENDER_VALUES)])
        elif kind == "rename":
            d[key + "_"] = d.pop(key)
        elif kind == "object":
            d[key] = np.array([[1, 2], "x"], dtype=object)  # pickled by np.savez; the reader must refuse it
    return d


def _astype(x, dtype):
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")  # lossy casts warn (complex to real, inf to int); the loss is the point
        try:
            return x.astype(dtype)
        except (TypeError, ValueError):
            return x


def _reshape(x, b):
    v = b % 6
    if v == 0:
        return x.reshape(-1)
    if v == 1:
        return x[None]
    if v == 2:
        return x[: max(0, (x.shape[0] if x.ndim else 1) - 1 - b % 3)] if x.ndim else x.reshape(1)
    if v == 3:
        return x.T
    if v == 4:
        return np.concatenate([x, x]) if x.ndim else x
    return np.zeros((0,) + x.shape[1:], x.dtype) if x.ndim else x


def npz_bytes(d: dict, compressed: bool) -> bytes:
    buf = io.BytesIO()
    (np.savez_compressed if compressed else np.savez)(buf, **d)
    return buf.getvalue()


BYTE_KINDS = ["truncate", "flip", "insert_bytes"]


def byte_ops(max_ops: int = 2):
    op = st.tuples(st.sampled_from(BYTE_KINDS), st.integers(0, 1 << 20), st.integers(0, 1 << 16))
    return st.lists(op, max_size=max_ops)


def apply_byte_ops(data: bytes, ops) -> bytes:
    for kind, a, b in ops:
        if kind == "insert_bytes":
            i = a % (len(data) + 1)
            data = data[:i] + bytes([b % 256]) * (1 + b % 5) + data[i:]
        else:
            data = _TEXT_OPS[kind](data, a, b)
    return data


# --- what every loaded Motion must satisfy ----------------------------------------------------------------------


def assert_valid_motion(m) -> None:
    """Consistent shapes, finite values, rotations that are rotations."""
    sk = m.skeleton
    t, j = m.n_frames, sk.n_joints
    assert t >= 1 and j >= 1
    assert m.lrot.shape == (t, j, 3, 3) and m.root_pos.shape == (t, 3)
    assert np.isfinite(m.lrot).all() and np.isfinite(m.root_pos).all()
    eye = np.einsum("tjab,tjcb->tjac", m.lrot, m.lrot)
    assert np.abs(eye - np.eye(3)).max() < 1e-6
    assert sk.offsets.shape == (j, 3) and np.isfinite(sk.offsets).all()
    assert len(sk.names) == j == len(set(sk.names))
    assert sk.parents[0] == -1 and all(0 <= p < i for i, p in enumerate(sk.parents) if i)
    assert all(0 <= k < j and np.shape(v) == (3,) and np.isfinite(v).all() for k, v in sk.end_sites.items())
    if m.joint_trans is not None:
        assert m.joint_trans.shape == (t, j, 3) and np.isfinite(m.joint_trans).all()
    if sk.channels is not None:
        assert len(sk.channels) == j
    assert np.isfinite(m.fps) and m.fps > 0 and np.isfinite(sk.unit_cm) and sk.unit_cm > 0


def write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def body_model_arrays() -> dict[str, np.ndarray]:
    """A tiny SMPL-like model: 24 vertices, vertex i (i < 22) at body joint i, two shape directions."""
    from humangen.io.amass import SMPL_BODY_PARENTS

    rng = np.random.default_rng(3)
    v = rng.normal(0, 0.3, (24, 3))
    shapedirs = rng.normal(0, 0.01, (24, 3, 2))
    reg = np.zeros((22, 24))
    reg[np.arange(22), np.arange(22)] = 1.0
    kt = np.array([[4294967295] + SMPL_BODY_PARENTS[1:], list(range(22))], dtype=np.int64)
    return {"v_template": v, "shapedirs": shapedirs, "J_regressor": reg, "kintree_table": kt}
