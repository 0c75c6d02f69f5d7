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
import math
import os
import re
import stat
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
# Caps far above any real file (CMU frame lines are ~1 KB, headers ~4 KB; the largest shipped value is ~900), so
# only what no body or exporter produces is refused: a line or header without end, offsets, positions, angles or a
# frame time of 1e30 (a 1e30 bone would be scaled into every retargeted root position).
_MAX_LINE = 4 << 20  # characters per line
_MAX_HEADER = 16 << 20  # characters from the file's start to Frame Time
_MAX_VALUE = 1e6  # |OFFSET|, |channel value| (file units or degrees), Frame Time (seconds)


class BVHError(ValueError):
    """A BVH file that cannot be read; the message names the file and, where known, the line."""


def _err(path, line, msg):
    where = f"{path}:{line}" if line else str(path)
    return BVHError(f"{where}: {msg}")


class _Lines:
    """A text stream's lines (newlines already translated to '\\n'), counting them and the characters read.

    Every line is read with a length cap, so a stream without line breaks (/dev/zero, a 1.5 GB single line) is an
    error after _MAX_LINE characters instead of a string that grows until memory runs out; `cap` bounds the
    characters read in all while it is set (the header)."""

    def __init__(self, f, path):
        self.f, self.path, self.n, self.chars = f, path, 0, 0
        self.cap: int | None = _MAX_HEADER

    def next(self) -> str | None:
        line = self._line()
        if not line:
            return None
        self.chars += len(line)
        if self.cap is not None and self.chars > self.cap:
            raise _err(self.path, self.n, f"the header (HIERARCHY to Frame Time) is over {self.cap} characters; "
                                          "not a BVH file?")
        return line

    def _line(self) -> str:
        line = self.f.readline(_MAX_LINE + 1)
        if line:
            self.n += 1
            if len(line) > _MAX_LINE:
                raise _err(self.path, self.n, f"line longer than {_MAX_LINE} characters (no line breaks: not a "
                                              "BVH file?)")
        return line

    def next_tokens(self) -> list[str] | None:
        """Tokens of the next non-blank line; None at the end of the stream."""
        while (line := self.next()) is not None:
            if toks := line.split():
                return toks
        return None

    def take(self, k: int) -> list[str]:
        lines = []
        while len(lines) < k and (line := self._line()):
            lines.append(line)
        return lines


# --- HIERARCHY ---------------------------------------------------------------------------------------------------


def _floats3(toks, path, ln, what: str) -> list[float]:
    if len(toks) != 4:
        raise _err(path, ln, f"OFFSET needs exactly three values, got {len(toks) - 1}")
    try:
        off = [float(v) for v in toks[1:]]
    except ValueError:
        raise _err(path, ln, f"bad OFFSET values {toks[1:]}") from None
    if not all(map(math.isfinite, off)):
        raise _err(path, ln, f"non-finite OFFSET {toks[1:]}")
    if max(map(abs, off)) > _MAX_VALUE:
        raise _err(path, ln, f"OFFSET {' '.join(toks[1:])} of {what} is beyond {_MAX_VALUE:g} units, far beyond "
                             "a body's scale")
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
        end = self.stack[-1] == _END
        j = self.stack[-2] if end else self.stack[-1]
        what = f"the End Site of joint '{self.names[j]}'" if end else f"joint '{self.names[j]}'"
        off = _floats3(toks, self.path, ln, what)
        if end:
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
    if frame_time > _MAX_VALUE:  # resampling such a motion to a model's rate would ask for ~1e300 frames
        raise _err(path, src.n, f"Frame Time {m.group(1)} s is over {_MAX_VALUE:g} s per frame; not a motion's "
                                "frame time")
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
    labels = [f"joint '{h['names'][j]}' {c}" for j, cj in enumerate(h["channels"]) for c in cj]
    return dict(groups=groups, root_pos=root_pos, joint_pos=joint_pos, no_rot=_as_index(no_rot), n_ch=col,
                labels=labels)


def _as_index(idx: list[int]):
    """A slice where the joints are consecutive (assigning through one is a plain copy), else the list."""
    if idx and idx == list(range(idx[0], idx[-1] + 1)):
        return slice(idx[0], idx[-1] + 1)
    return idx


def _nonblank(lines: list[str]):
    """(line index, row index) of the lines that hold values, as numpy counts rows."""
    return ((k, r) for r, k in enumerate(k for k, ln in enumerate(lines) if ln.strip()))


def _chunk_values(lines: list[str], plan: dict, path, first_line: int, first_frame: int) -> np.ndarray:
    """(k, n_ch) finite values of k frames, none beyond _MAX_VALUE; a bad row is named by its line and frame."""
    n_ch = plan["n_ch"]
    if not any(ln.strip() for ln in lines):
        return np.empty((0, n_ch))
    try:
        data = np.loadtxt(lines, dtype=np.float64, ndmin=2, comments=None)
    except ValueError:
        data = None
    if data is None or data.shape[1] != n_ch:
        _locate_bad_row(lines, n_ch, path, first_line, first_frame)
    with np.errstate(invalid="ignore"):
        ok = np.abs(data) <= _MAX_VALUE  # False for nan too: one pass finds both
    if not ok.all():
        r, c = (int(i) for i in np.argwhere(~ok)[0])
        k = next((k for k, rr in _nonblank(lines) if rr == r), 0)
        if not np.isfinite(data[r, c]):
            raise _err(path, first_line + k, f"frame {first_frame + r} has a non-finite value (nan, inf or out of "
                                             "float range)")
        raise _err(path, first_line + k, f"frame {first_frame + r}: {plan['labels'][c]} is {data[r, c]:g}, beyond "
                                         f"{_MAX_VALUE:g} (units or degrees), far beyond a body's scale")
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
    src = _Lines(f, path)
    h = _parse_hierarchy(src, path)
    n_frames, fps, frames_line = _parse_motion_header(src, path)
    src.cap = None  # frames are bounded by the file's size and Frames: N instead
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
        data = _chunk_values(lines, plan, path, first, done)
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
        if stat.S_ISFIFO(mode := os.stat(path).st_mode) or stat.S_ISSOCK(mode):  # open() would wait for a writer
            raise _err(path, None, "is a pipe or socket, not a BVH file; save the stream to a file first")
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


def _layout(motion: Motion) -> list[list[str]]:
    """The skeleton's own channels; else the default, with positions on every joint when the motion animates
    joint translations (a rotation-only layout would drop them)."""
    sk = motion.skeleton
    if sk.channels:
        return sk.channels
    joint = _DEFAULT_ROOT if motion.joint_trans is not None else _DEFAULT_JOINT
    return [_DEFAULT_ROOT if p < 0 else joint for p in sk.parents]


def _blocks(motion: Motion, chans: list[list[str]], frames=slice(None)) -> list[np.ndarray]:
    """Per joint, the (T, C_j) values of its channels at `frames`, in its own channel order (Euler angles in the
    principal branch). The root is the joint without a parent, wherever it is numbered."""
    sk = motion.skeleton
    lrot, root = motion.lrot[frames], motion.root_pos[frames]
    trans = motion.joint_trans[frames] if motion.joint_trans is not None else None
    t = lrot.shape[0]
    out = []
    for j, cj in enumerate(chans):
        block = np.zeros((t, len(cj)))
        rk = [k for k, c in enumerate(cj) if c in _ROT]
        if rk:
            order = "".join(_ROT[cj[k]] for k in rk)
            block[:, rk] = rot.matrix_to_euler(lrot[:, j], order)
        for k, c in enumerate(cj):
            if c in _POS:
                src = root if sk.parents[j] < 0 else (trans[:, j] if trans is not None else
                                                      np.broadcast_to(sk.offsets[j], (t, 3)))
                block[:, k] = src[:, _POS[c]]
        out.append(block)
    return out


def motion_to_channels(motion: Motion) -> tuple[list[list[str]], np.ndarray]:
    """The channel layout (the skeleton's own where known) and the (T, C) channel values, joints in index order
    (a written file orders them depth first: see write_bvh)."""
    chans = _layout(motion)
    return chans, np.concatenate(_blocks(motion, chans), axis=1)


def _tree(sk: Skeleton, path) -> tuple[list[list[int]], list[int]]:
    """Each joint's children, and the joints depth first from the root: the order a BVH file lists them in, which
    is the order read_bvh numbers them in. Any numbering is taken, a child before its parent included (Skeleton()
    refuses that order, but code that sets a skeleton's fields can make it); parents that are no tree (a second
    root, a cycle, which would be left out of the file, or an index out of range) are refused."""
    parents, n = [int(p) for p in sk.parents], sk.n_joints

    def no_tree(why):
        return _err(path, None, f"cannot write: the joint parents are no tree ({why})")

    bad = next((j for j, p in enumerate(parents) if not -1 <= p < n), None)
    if bad is not None:
        raise no_tree(f"parent index {parents[bad]} of joint {sk.names[bad]!r}")
    roots = [j for j, p in enumerate(parents) if p < 0]
    if len(roots) != 1:
        raise no_tree(f"{len(roots)} roots: {', '.join(repr(sk.names[j]) for j in roots)}" if roots else "no root")
    kids: list[list[int]] = [[] for _ in range(n)]
    for j, p in enumerate(parents):
        if p >= 0:
            kids[p].append(j)
    order, stack = [], list(roots)
    while stack:  # each joint is pushed once, by its one parent, so this ends even on a cycle
        j = stack.pop()
        order.append(j)
        stack.extend(reversed(kids[j]))
    if len(order) < n:
        missed = [sk.names[j] for j in sorted(set(range(n)) - set(order))]
        raise no_tree(f"joint(s) {missed[:10]} are not reached from the root: a cycle")
    return kids, order


def _continuous(blocks: list[np.ndarray], chans: list[list[str]]) -> None:
    """Make each joint's Euler angles, in place, continuous from frame to frame: frame t takes the equivalent
    triple nearest frame t-1, as _nearest_branch picks it, so a motion through +-180 degrees, or past a middle
    angle of 90, is written without the 360- or 180-degree jumps of the principal branch; each frame keeps its
    rotation (one of its two Tait-Bryan solutions plus whole turns). No per-frame loop: which solution follows
    which is a two-state chain, solved with cumulative sums, and the turns come from an unwrap."""
    rk = [(j, k) for j, k in ((j, [k for k, c in enumerate(cj) if c in _ROT]) for j, cj in enumerate(chans)) if k]
    if not rk or blocks[0].shape[0] < 2:
        return
    e = np.stack([blocks[j][:, k] for j, k in rk], axis=1)  # (T, n, 3); one branch identity serves every order
    t, n = e.shape[:2]

    def wrap(x):
        return (x + 180.0) % 360.0 - 180.0

    sol = np.stack([e, e * [1.0, -1.0, 1.0] + 180.0])  # (2, T, n, 3)
    # d[i, j]: the step from solution i at t-1 to solution j at t, whole turns aside; after i, take 1 where nearer
    d = np.abs(wrap(sol[None, :, 1:] - sol[:, None, :-1])).sum(-1)  # (2, 2, T-1, n)
    after = d[:, 1] < d[:, 0] - 1e-9  # (2, T-1, n): the solution at t after solution 0 or 1 at t-1
    fixed = np.concatenate([np.ones((1, n), bool), after[0] == after[1]])  # both lead to the same solution
    flips = np.concatenate([np.zeros((1, n), int), after[0] & ~after[1]]).cumsum(0)  # 0 -> 1 and 1 -> 0
    last = np.maximum.accumulate(np.where(fixed, np.arange(t)[:, None], 0), axis=0)  # (T, n)
    cols = np.arange(n)
    start = np.concatenate([np.zeros((1, n), bool), after[0]])[last, cols]
    pick = start ^ ((flips - flips[last, cols]) % 2 == 1)  # (T, n) solution per frame, frame 0 the principal
    x = np.where(pick[..., None], sol[1], sol[0])
    smooth = x[0] + np.concatenate([np.zeros((1, n, 3)), wrap(np.diff(x, axis=0)).cumsum(0)])
    x = x + 360.0 * np.round((smooth - x) / 360.0)  # whole turns only, so each frame's rotation stays exact
    # a spin of ~2,800 turns would pass the bound read_bvh takes: fold those angles back by whole turns
    x = np.where(np.abs(x) > _MAX_VALUE, wrap(x), x)
    for i, (j, k) in enumerate(rk):
        blocks[j][:, k] = x[:, i]


def _check_writable(motion: Motion, data: np.ndarray, path) -> None:
    """Refuse what read_bvh would refuse, before anything is written."""
    sk = motion.skeleton
    if motion.n_frames == 0:
        raise _err(path, None, "cannot write a motion with no frames")
    if not sk.offsets_known:  # zeros would be written as if they were the bones, every joint at the root
        raise _err(path, None, "cannot write a skeleton without joint offsets (an AMASS file read without a body "
                               "model): pass body_model= to read_amass, or retarget it onto a skeleton first")
    seen = set()
    for name in sk.names:
        if " ".join(name.split()) != name or name in seen:
            raise _err(path, None, f"joint name {name!r} is empty, repeated or has whitespace that would not "
                                   "read back")
        seen.add(name)
    ends = list(sk.end_sites.values())
    if not (np.isfinite(data).all() and np.isfinite(sk.offsets).all() and np.isfinite(ends).all()):
        raise _err(path, None, "cannot write non-finite values (nan or inf) in the motion or offsets")
    big = max(np.abs(data).max(initial=0.0), np.abs(sk.offsets).max(initial=0.0), np.abs(ends).max(initial=0.0))
    if big > _MAX_VALUE:
        raise _err(path, None, f"cannot write a value of {big:g}: beyond the {_MAX_VALUE:g} read_bvh accepts for "
                               "offsets and channel values")
    if not 1.0 / motion.fps <= _MAX_VALUE:
        raise _err(path, None, f"cannot write {motion.fps:g} fps: a frame time over {_MAX_VALUE:g} s")


def _frame_time(fps: float) -> str:
    """Eight decimals, as before, where they read back as the same rate; else the exact float (8 decimals turn a
    frame time below 5e-9 s into 0, which no reader takes)."""
    text = f"{1.0 / fps:.8f}"
    if float(text) == 0.0:
        return repr(1.0 / fps)
    back = 1.0 / float(text)
    if abs(back - round(back)) < 1e-3 * back:  # as _parse_motion_header rounds it
        back = float(round(back))
    return text if abs(back - fps) <= 1e-6 * fps else repr(1.0 / fps)


def _hierarchy_text(sk: Skeleton, chans: list[list[str]], fmt, kids: list[list[int]], root: int) -> list[str]:
    """HIERARCHY lines, depth first with an explicit stack (a 1,500-joint chain would exhaust recursion)."""
    out = ["HIERARCHY\n"]
    stack = [(root, 0, True)]  # (joint, depth, opening the block?)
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
    """Write a Motion as BVH (atomically: a failed write leaves any existing file untouched).

    The file lists joints depth first from the root, and its data columns follow the same order: a skeleton
    numbered otherwise (SMPL's, from read_amass, or any order with a child before its parent) is read back
    renumbered depth first, each joint with its own values. Euler angles are continuous from frame to frame (see
    _continuous), not in the principal branch."""
    path = Path(path)
    kids, order = _tree(motion.skeleton, path)
    chans = _layout(motion)
    blocks = _blocks(motion, chans)
    _continuous(blocks, chans)
    data = np.concatenate([blocks[j] for j in order], axis=1)
    _check_writable(motion, data, path)

    def fmt(v):
        return " ".join(f"{x:.{precision}f}" for x in v)

    out = io.StringIO()
    out.writelines(_hierarchy_text(motion.skeleton, chans, fmt, kids, order[0]))
    out.write(f"MOTION\nFrames: {motion.n_frames}\nFrame Time: {_frame_time(motion.fps)}\n")
    np.savetxt(out, data, fmt=f"%.{precision}f", delimiter=" ")
    with atomic_path(path) as tmp:
        tmp.write_text(out.getvalue())
    return path


# --- writing a filled copy of a file --------------------------------------------------------------------------------


def _nearest_branch(e: np.ndarray, prev: np.ndarray) -> np.ndarray:
    """Euler triples e (n, 3), degrees, as the equivalent angles nearest prev (n, 3): of the two Tait-Bryan
    solutions (a, b, c) and (a + 180, 180 - b, c + 180), each angle moved by whole turns towards prev, the one
    closer to prev. A file that runs past +-180 degrees or in the other branch then continues as it ran."""
    best, cost = None, None
    for cand in (e, e * [1.0, -1.0, 1.0] + [180.0, 180.0, 180.0]):
        c = prev + (cand - prev + 180.0) % 360.0 - 180.0
        d = np.abs(c - prev).sum(axis=1)
        if best is None:
            best, cost = c, d
        else:
            pick = d < cost - 1e-9
            best[pick] = c[pick]
    return best


def _file_lines(path: Path) -> list[str]:
    """The file's lines as written (line ends and any byte-order mark kept), split where read_bvh splits them."""
    lines = []
    with open(path, encoding="utf-8", newline="") as f:  # newline="": \r\n, \r and \n split, none translated
        src = _Lines(f, path)
        src.cap = None
        while line := src._line():
            lines.append(line)
    return lines


def filled_text(motion: Motion, original: str | os.PathLike, frames, precision: int = 6) -> str:
    """The text of a copy of the BVH file `original` in which only the rows of `frames` hold `motion`'s values:
    the header and every other line are the original's own text, byte for byte (its numbers, Euler branches and
    line ends), so known frames come back exactly as they were. In a new row each joint's Euler angles take the
    solution nearest the row before (see _nearest_branch), so no channel jumps by 360 degrees where the file did
    not. The motion must have the original's skeleton, channels and frame count."""
    original = Path(original)
    try:
        lines = _file_lines(original)
    except FileNotFoundError:
        raise FileNotFoundError(f"{original}: no such BVH file") from None
    except UnicodeDecodeError as e:
        raise _err(original, None, f"not a UTF-8 text file ({e.reason})") from None
    src = _Lines(io.StringIO("".join(lines).removeprefix("\ufeff"), newline=None), original)
    h = _parse_hierarchy(src, original)
    n_frames = _parse_motion_header(src, original)[0]
    rows = [k for k in range(src.n, len(lines)) if lines[k].strip()]  # line index of each frame
    sk = motion.skeleton
    if sk.names != h["names"] or (sk.channels or h["channels"]) != h["channels"] or len(rows) != n_frames \
            or motion.n_frames != n_frames:
        raise _err(original, None, f"the motion ({motion.n_frames} frames of {sk.n_joints} joints) is not a copy "
                                   f"of this file ({n_frames} frames of {len(h['names'])} joints, its own channels)")
    frames = sorted({int(f) for f in frames})
    chans = h["channels"]
    cols = np.cumsum([0] + [len(c) for c in chans])
    rot_cols = np.array([[cols[j] + k for k, c in enumerate(cj) if c in _ROT] for j, cj in enumerate(chans)
                         if any(c in _ROT for c in cj)]).reshape(-1, 3)
    new = np.concatenate(_blocks(motion, chans, frames), axis=1) if frames else np.zeros((0, cols[-1]))
    _check_writable(motion, new, original)
    prev_frame, prev = None, None
    for i, f in enumerate(frames):
        if prev_frame is None or f != prev_frame + 1:  # a run starts: continue from the known frame before it
            prev = np.array(lines[rows[f - 1]].split(), dtype=np.float64) if f > 0 else None
        if prev is not None and rot_cols.size:
            new[i, rot_cols] = _nearest_branch(new[i, rot_cols], prev[rot_cols])
        prev, prev_frame = new[i], f
    if rot_cols.size:  # a file at the value bound: one turn back inside it, so the copy reads back
        r = new[:, rot_cols]
        new[:, rot_cols] = r - 360.0 * np.sign(r) * (np.abs(r) > _MAX_VALUE)
    for i, f in enumerate(frames):
        line = lines[rows[f]]
        end = line[len(line.rstrip("\r\n")):]
        lines[rows[f]] = " ".join(f"{x:.{precision}f}" for x in new[i]) + end
    return "".join(lines)


def write_bvh_filled(motion: Motion, path: str | os.PathLike, original: str | os.PathLike, frames,
                     precision: int = 6) -> Path:
    """filled_text written to `path` atomically (the original may be the path itself)."""
    path = Path(path)
    text = filled_text(motion, original, frames, precision)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8", newline="")  # newline="": the original's line ends, untranslated
    return path
