"""BVH reader and writer.

Handles any per-joint channel order, position channels on any joint (the Bandai Namco files give every joint six),
End Sites and the frame time. The motion block is parsed with numpy's C parser in chunks of frames that are
converted as they arrive, so reading peaks near the size of the Motion it returns, not of the whole text; Euler
angles are converted per group of joints that share a channel order, so there is no per-frame Python loop.

What real exporters write is accepted: a UTF-8 byte-order mark, blank lines before HIERARCHY, CRLF or CR line
ends, any whitespace between `Frame` and `Time:`. Anything else that does not describe one well-formed skeleton
and its frames is refused with a BVHError that names the file and the line.
"""
from __future__ import annotations

import io
import itertools
import math
import os
import re
from pathlib import Path

import numpy as np

from .. import rotations as rot
from ..atomic import atomic_path
from ..motion import Motion
from ..skeleton import Skeleton

_ROT = {"Xrotation": "X", "Yrotation": "Y", "Zrotation": "Z"}
_POS = {"Xposition": 0, "Yposition": 1, "Zposition": 2}
_END = -2  # stack entry of an End Site block
_CHUNK_VALUES = 1 << 15  # values per parsed chunk: its temporaries stay ~3 MB, and the arrays stay in cache
_FRAMES_RE = re.compile(r"Frames:\s*([0-9]+)")
_TIME_RE = re.compile(r"Frame\s+Time:\s*(\S+)")


class BVHError(ValueError):
    """A BVH file that cannot be read; the message names the file and, where known, the line."""


def _err(path, line, msg):
    where = f"{path}:{line}" if line else str(path)
    return BVHError(f"{where}: {msg}")


class _Lines:
    """A text stream's lines (newlines already translated to '\\n'), counting them and the characters read."""

    def __init__(self, f):
        self.f, self.n, self.chars = f, 0, 0

    def next(self) -> str | None:
        line = self.f.readline()
        if not line:
            return None
        self.n += 1
        self.chars += len(line)
        return line

    def next_tokens(self) -> list[str] | None:
        """Tokens of the next non-blank line; None at the end of the stream."""
        while (line := self.next()) is not None:
            if toks := line.split():
                return toks
        return None

    def take(self, k: int) -> list[str]:
        lines = list(itertools.islice(self.f, k))
        self.n += len(lines)
        return lines


# --- HIERARCHY ---------------------------------------------------------------------------------------------------


def _floats3(toks, path, ln) -> list[float]:
    if len(toks) != 4:
        raise _err(path, ln, f"OFFSET needs exactly three values, got {len(toks) - 1}")
    try:
        off = [float(v) for v in toks[1:]]
    except ValueError:
        raise _err(path, ln, f"bad OFFSET values {toks[1:]}") from None
    if not all(map(math.isfinite, off)):
        raise _err(path, ln, f"non-finite OFFSET {toks[1:]}")
    return off


class _Hierarchy:
    """The HIERARCHY block, one keyword line at a time; every line is checked, nothing is skipped."""

    def __init__(self, path):
        self.path = path
        self.names, self.parents, self.offsets, self.channels, self.chan_lines = [], [], [], [], []
        self.end_sites: dict[int, list[float]] = {}
        self.first_line: dict[str, int] = {}
        self.stack: list[int] = []  # open blocks: joint indices, _END for an End Site
        self.has_offset: list[bool] = []  # per open block
        self.pending = None  # (block, line) whose '{' must come next
        self.done = False  # the root's '}' has closed
        self.handlers = {"ROOT": self.joint, "JOINT": self.joint, "End": self.end_site, "{": self.open,
                         "}": self.close, "OFFSET": self.offset, "CHANNELS": self.channel_list}

    def feed(self, toks: list[str], ln: int) -> None:
        key = toks[0]
        if self.pending is not None and key != "{":
            raise _err(self.path, ln, f"expected '{{' after line {self.pending[1]}, got '{' '.join(toks)}'")
        if not self.stack and key in ("}", "OFFSET", "CHANNELS"):
            raise _err(self.path, ln, f"'{key}' before the ROOT joint")
        handler = self.handlers.get(key)
        if key == "MOTION":
            raise _err(self.path, ln, "MOTION before the root's closing '}' (truncated HIERARCHY?)")
        if handler is None:
            raise _err(self.path, ln, f"unexpected keyword '{key}' in HIERARCHY")
        handler(toks, ln)

    def joint(self, toks, ln):
        if (toks[0] == "ROOT") != (not self.stack) or len(toks) < 2:
            raise _err(self.path, ln, f"unexpected '{' '.join(toks)}'")
        if self.stack[-1:] == [_END]:
            raise _err(self.path, ln, "JOINT inside an End Site (an End Site ends a chain)")
        name = " ".join(toks[1:])
        if name in self.first_line:
            raise _err(self.path, ln, f"joint name '{name}' used twice (first on line {self.first_line[name]})")
        self.first_line[name] = ln
        self.names.append(name)
        self.parents.append(self.stack[-1] if self.stack else -1)
        self.offsets.append(None)
        self.channels.append([])
        self.chan_lines.append(None)
        self.pending = (len(self.names) - 1, ln)

    def end_site(self, toks, ln):
        if toks != ["End", "Site"]:
            raise _err(self.path, ln, f"expected 'End Site', got '{' '.join(toks)}'")
        if not self.stack or self.stack[-1] == _END:
            raise _err(self.path, ln, "End Site outside a joint")
        self.pending = (_END, ln)

    def open(self, toks, ln):
        if self.pending is None or len(toks) > 1:
            raise _err(self.path, ln, "'{' must stand alone on the line after ROOT, JOINT or End Site")
        self.stack.append(self.pending[0])
        self.has_offset.append(False)
        self.pending = None

    def close(self, toks, ln):
        if len(toks) > 1:
            raise _err(self.path, ln, f"unexpected '{' '.join(toks)}' ('}}' must stand alone)")
        b = self.stack.pop()
        if not self.has_offset.pop():
            raise _err(self.path, ln, f"{'End Site' if b == _END else repr(self.names[b])} block has no OFFSET")
        self.done = not self.stack

    def offset(self, toks, ln):
        if self.has_offset[-1]:
            raise _err(self.path, ln, "second OFFSET in one block")
        self.has_offset[-1] = True
        off = _floats3(toks, self.path, ln)
        if self.stack[-1] == _END:
            self.end_sites[self.stack[-2]] = off
        else:
            self.offsets[self.stack[-1]] = off

    def channel_list(self, toks, ln):
        j = self.stack[-1]
        if j == _END:
            raise _err(self.path, ln, "CHANNELS inside an End Site")
        if self.chan_lines[j] is not None:
            raise _err(self.path, ln, f"second CHANNELS for joint '{self.names[j]}' (first on line "
                                      f"{self.chan_lines[j]})")
        try:
            n = int(toks[1])
        except (IndexError, ValueError):
            raise _err(self.path, ln, "CHANNELS needs a count") from None
        chans = toks[2:]
        if len(chans) != n:
            raise _err(self.path, ln, f"CHANNELS says {n} but lists {len(chans)}")
        bad = [c for c in chans if c not in _ROT and c not in _POS]
        if bad:
            raise _err(self.path, ln, f"unknown channel name(s) {bad}")
        if len(set(chans)) != n:
            raise _err(self.path, ln, f"a channel is listed twice in {chans}")
        self.channels[j], self.chan_lines[j] = chans, ln

    def result(self) -> dict:
        return dict(names=self.names, parents=self.parents, offsets=np.array(self.offsets),  # (J, 3)
                    channels=self.channels, chan_lines=self.chan_lines,
                    end_sites={j: np.array(v) for j, v in self.end_sites.items()})


def _parse_hierarchy(src: _Lines, path) -> dict:
    """Joints from HIERARCHY up to the root's closing '}'."""
    if src.next_tokens() != ["HIERARCHY"]:
        raise _err(path, src.n or 1, "expected 'HIERARCHY' on the first line (not a BVH file?)")
    h = _Hierarchy(path)
    while not h.done:
        toks = src.next_tokens()
        if toks is None:
            raise _err(path, src.n, "file ends inside HIERARCHY, before the root's closing '}' (truncated file?)")
        h.feed(toks, src.n)
    return h.result()


def _parse_motion_header(src: _Lines, path) -> tuple[int, float, int]:
    """MOTION, Frames: N, Frame Time: s -> (N, fps, line of Frames)."""
    toks = src.next_tokens()
    if toks is None:
        raise _err(path, src.n, "no MOTION section (truncated file?)")
    if toks != ["MOTION"]:
        raise _err(path, src.n, f"expected MOTION after the root's closing '}}', got '{' '.join(toks)}' "
                                "(one ROOT per file)")
    toks = src.next_tokens()
    m = _FRAMES_RE.fullmatch(" ".join(toks or []))
    if not m:
        raise _err(path, src.n, f"expected 'Frames: N', got '{' '.join(toks or [])}'")
    n_frames, frames_line = int(m.group(1)), src.n
    if n_frames == 0:
        raise _err(path, frames_line, "the motion has no frames (Frames: 0)")
    toks = src.next_tokens()
    m = _TIME_RE.fullmatch(" ".join(toks or []))
    try:
        frame_time = float(m.group(1)) if m else math.nan
        fps = 1.0 / frame_time
    except (ValueError, ZeroDivisionError):
        fps = math.nan
    if not (math.isfinite(fps) and fps > 0):
        raise _err(path, src.n, f"expected 'Frame Time: seconds' (positive), got '{' '.join(toks or [])}'")
    if abs(fps - round(fps)) < 1e-3 * fps:  # "0.0083333" means 120 fps, not 120.0005
        fps = float(round(fps))
    return n_frames, fps, frames_line


# --- MOTION ------------------------------------------------------------------------------------------------------


def _plan(h: dict, path) -> dict:
    """Where each channel goes: rotation columns grouped by Euler order, root and joint position columns."""
    by_order: dict[str, tuple[list[int], list[list[int]]]] = {}
    root_pos, joint_pos, no_rot = [], [], []
    col = 0
    for j, cj in enumerate(h["channels"]):
        rcols = [col + k for k, c in enumerate(cj) if c in _ROT]
        if rcols:
            order = "".join(_ROT[cj[c - col]] for c in rcols)
            if len(order) != 3:
                raise _err(path, h["chan_lines"][j], f"joint '{h['names'][j]}' has rotation channels {order}; "
                                                     "need all of X, Y, Z")
            idx, cols = by_order.setdefault(order, ([], []))
            idx.append(j)
            cols.append(rcols)
        else:
            no_rot.append(j)
        for k, c in enumerate(cj):
            if c in _POS:
                (root_pos if j == 0 else joint_pos).append((j, col + k, _POS[c]))
        col += len(cj)
    groups = [(order, _as_index(idx), np.array(cols)) for order, (idx, cols) in by_order.items()]
    return dict(groups=groups, root_pos=root_pos, joint_pos=joint_pos, no_rot=_as_index(no_rot), n_ch=col)


def _as_index(idx: list[int]):
    """A slice where the joints are consecutive (assigning through one is a plain copy), else the list."""
    if idx and idx == list(range(idx[0], idx[-1] + 1)):
        return slice(idx[0], idx[-1] + 1)
    return idx


def _nonblank(lines: list[str]):
    """(line index, row index) of the lines that hold values, as numpy counts rows."""
    return ((k, r) for r, k in enumerate(k for k, ln in enumerate(lines) if ln.strip()))


def _chunk_values(lines: list[str], n_ch: int, path, first_line: int, first_frame: int) -> np.ndarray:
    """(k, n_ch) finite values of k frames; a bad row is named by its line and frame."""
    if not any(ln.strip() for ln in lines):
        return np.empty((0, n_ch))
    try:
        data = np.loadtxt(lines, dtype=np.float64, ndmin=2, comments=None)
    except ValueError:
        data = None
    if data is None or data.shape[1] != n_ch:
        _locate_bad_row(lines, n_ch, path, first_line, first_frame)
    if not np.isfinite(data).all():
        r = int(np.argwhere(~np.isfinite(data))[0, 0])
        k = next((k for k, rr in _nonblank(lines) if rr == r), 0)
        raise _err(path, first_line + k, f"frame {first_frame + r} has a non-finite value (nan, inf or out of "
                                         "float range)")
    return data


def _locate_bad_row(lines, n_ch, path, first_line, first_frame):
    for k, r in _nonblank(lines):
        vals = lines[k].split()
        if len(vals) != n_ch:
            raise _err(path, first_line + k, f"frame {first_frame + r} has {len(vals)} values, expected {n_ch} "
                                             "(one per channel)")
        try:
            np.loadtxt([lines[k]], dtype=np.float64, ndmin=2, comments=None)
        except ValueError:
            raise _err(path, first_line + k, f"frame {first_frame + r} has a non-numeric value") from None
    raise _err(path, first_line, f"unreadable motion values in lines {first_line}-{first_line + len(lines) - 1}")


def _read(f, path, size: int, unit_cm: float, source: dict | None) -> Motion:
    src = _Lines(f)
    h = _parse_hierarchy(src, path)
    n_frames, fps, frames_line = _parse_motion_header(src, path)
    plan = _plan(h, path)
    n_ch = plan["n_ch"]
    if n_ch == 0:
        raise _err(path, None, "no joint has CHANNELS, so there are no motion values")
    # A frame takes at least 2 characters per value; a larger count would allocate for data the file cannot hold.
    room = size - src.chars
    if n_frames * 2 * n_ch - 1 > room:
        raise _err(path, frames_line, f"the header says Frames: {n_frames} of {n_ch} values, but the rest of the "
                                      f"file ({room} bytes) cannot hold them (truncated file?)")
    lrot, root_pos, trans = _read_frames(src, path, plan, n_frames, h["offsets"])
    skel = Skeleton(names=h["names"], parents=np.array(h["parents"]), offsets=h["offsets"],
                    end_sites=h["end_sites"], channels=h["channels"], unit_cm=unit_cm)
    meta = {"path": str(path), "format": "bvh"}
    meta.update(source or {})
    return Motion(lrot=lrot, root_pos=root_pos, fps=fps, skeleton=skel, joint_trans=trans, source=meta)


def _read_frames(src: _Lines, path, plan: dict, n_frames: int, offsets: np.ndarray):
    """lrot (T, J, 3, 3), root_pos (T, 3), joint_trans (T, J, 3) or None, filled chunk by chunk as read."""
    j_count = offsets.shape[0]
    lrot = np.empty((n_frames, j_count, 3, 3))
    root_pos = np.zeros((n_frames, 3))
    trans = np.empty((n_frames, j_count, 3)) if plan["joint_pos"] else None
    rows = max(64, _CHUNK_VALUES // plan["n_ch"])
    done = 0
    while done < n_frames:
        first = src.n + 1
        lines = src.take(rows)
        if not lines:
            raise _err(path, src.n, f"file ends after {done} frames but the header says Frames: {n_frames} "
                                    "(truncated file?)")
        data = _chunk_values(lines, plan["n_ch"], path, first, done)
        k = min(data.shape[0], n_frames - done)
        if k < data.shape[0]:
            extra = next((kk for kk, r in _nonblank(lines) if r == k), 0)
            raise _err(path, first + extra, f"more frames of data than the header's Frames: {n_frames}")
        _fill(plan, data, slice(done, done + k), lrot, root_pos, trans, offsets)
        done += k
    for line in iter(src.next, None):
        if line.strip():
            raise _err(path, src.n, f"more frames of data than the header's Frames: {n_frames}")
    return lrot, root_pos, trans


def _fill(plan, data, s, lrot, root_pos, trans, offsets):
    """Convert one chunk of frames, data (k, C), into rows s of the output arrays."""
    for order, idx, cols in plan["groups"]:
        lrot[s, idx] = rot.euler_to_matrix(data[:, cols], order)  # (k, n, 3, 3)
    if plan["no_rot"]:
        lrot[s, plan["no_rot"]] = np.eye(3)
    for _, c, axis in plan["root_pos"]:
        root_pos[s, axis] = data[:, c]
    if trans is not None:
        trans[s] = offsets
        for j, c, axis in plan["joint_pos"]:
            trans[s, j, axis] = data[:, c]
        trans[s, 0] = root_pos[s]


def read_bvh(path: str | os.PathLike, unit_cm: float = 1.0, source: dict | None = None) -> Motion:
    """Read a BVH file into a Motion (rotations as matrices, float64)."""
    path = Path(path)
    try:
        # utf-8-sig drops a byte-order mark; newline=None reads CRLF and CR line ends as '\n'
        with open(path, encoding="utf-8-sig", newline=None) as f:
            return _read(f, path, os.fstat(f.fileno()).st_size, unit_cm, source)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: no such BVH file") from None
    except IsADirectoryError:
        raise _err(path, None, "is a folder, not a BVH file") from None
    except UnicodeDecodeError as e:
        raise _err(path, None, f"not a UTF-8 text file ({e.reason})") from None


def parse_bvh(text: str, path="<string>", unit_cm: float = 1.0, source: dict | None = None) -> Motion:
    """Read BVH text (as read_bvh reads a file); `path` names it in errors."""
    text = text.removeprefix("\ufeff")
    return _read(io.StringIO(text, newline=None), path, len(text), unit_cm, source)


# --- writer ------------------------------------------------------------------------------------------------------

_DEFAULT_ROOT = ["Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"]
_DEFAULT_JOINT = ["Zrotation", "Yrotation", "Xrotation"]


def motion_to_channels(motion: Motion) -> tuple[list[list[str]], np.ndarray]:
    """The channel layout (the skeleton's own where known) and the (T, C) channel values."""
    sk = motion.skeleton
    chans = sk.channels or [_DEFAULT_ROOT if i == 0 else _DEFAULT_JOINT for i in range(sk.n_joints)]
    t = motion.n_frames
    trans = motion._trans()
    cols = []
    for j, cj in enumerate(chans):
        block = np.zeros((t, len(cj)))
        rk = [k for k, c in enumerate(cj) if c in _ROT]
        if rk:
            order = "".join(_ROT[cj[k]] for k in rk)
            block[:, rk] = rot.matrix_to_euler(motion.lrot[:, j], order)
        for k, c in enumerate(cj):
            if c in _POS:
                src = motion.root_pos if j == 0 else (trans[:, j] if trans is not None else
                                                      np.broadcast_to(sk.offsets[j], (t, 3)))
                block[:, k] = src[:, _POS[c]]
        cols.append(block)
    return chans, np.concatenate(cols, axis=1)


def _check_writable(motion: Motion, data: np.ndarray, path) -> None:
    """Refuse what read_bvh would refuse, before anything is written."""
    sk = motion.skeleton
    if motion.n_frames == 0:
        raise _err(path, None, "cannot write a motion with no frames")
    seen = set()
    for name in sk.names:
        if " ".join(name.split()) != name or name in seen:
            raise _err(path, None, f"joint name {name!r} is empty, repeated or has whitespace that would not "
                                   "read back")
        seen.add(name)
    ends = list(sk.end_sites.values())
    if not (np.isfinite(data).all() and np.isfinite(sk.offsets).all() and np.isfinite(ends).all()):
        raise _err(path, None, "cannot write non-finite values (nan or inf) in the motion or offsets")


def _hierarchy_text(sk: Skeleton, chans: list[list[str]], fmt) -> list[str]:
    """HIERARCHY lines, depth first with an explicit stack (a 1,500-joint chain would exhaust recursion)."""
    kids: list[list[int]] = [[] for _ in sk.names]
    for j, p in enumerate(sk.parents):
        if p >= 0:
            kids[p].append(j)
    out = ["HIERARCHY\n"]
    stack = [(0, 0, True)]  # (joint, depth, opening the block?)
    while stack:
        j, depth, opening = stack.pop()
        pad = "\t" * depth
        if opening:
            kind = "ROOT" if sk.parents[j] < 0 else "JOINT"
            out.append(f"{pad}{kind} {sk.names[j]}\n{pad}{{\n{pad}\tOFFSET {fmt(sk.offsets[j])}\n"
                       f"{pad}\tCHANNELS {len(chans[j])} {' '.join(chans[j])}\n")
            stack.append((j, depth, False))
            stack.extend((c, depth + 1, True) for c in reversed(kids[j]))
        else:
            if j in sk.end_sites or not kids[j]:
                end = sk.end_sites.get(j, np.zeros(3))
                out.append(f"{pad}\tEnd Site\n{pad}\t{{\n{pad}\t\tOFFSET {fmt(end)}\n{pad}\t}}\n")
            out.append(f"{pad}}}\n")
    return out


def write_bvh(motion: Motion, path: str | os.PathLike, precision: int = 6) -> Path:
    """Write a Motion as BVH (atomically: a failed write leaves any existing file untouched)."""
    path = Path(path)
    chans, data = motion_to_channels(motion)
    _check_writable(motion, data, path)

    def fmt(v):
        return " ".join(f"{x:.{precision}f}" for x in v)

    out = io.StringIO()
    out.writelines(_hierarchy_text(motion.skeleton, chans, fmt))
    out.write(f"MOTION\nFrames: {motion.n_frames}\nFrame Time: {1.0 / motion.fps:.8f}\n")
    np.savetxt(out, data, fmt=f"%.{precision}f", delimiter=" ")
    with atomic_path(path) as tmp:
        tmp.write_text(out.getvalue())
    return path
