"""ASF/AMC reader: the Acclaim skeleton (.asf) and motion (.amc) files of the CMU mocap database.

Skeleton. One joint per bone, placed where the bone rotates, at its start (the end of its parent bone), as in the
CMU BVH conversions: `root` first, then the bones depth-first in the order `:hierarchy` lists them. ASF bone
directions are given in the world frame of the rest pose, and every frame built below coincides with the world
frame at rest, so a bone's vector direction*length serves directly as its children's offset; a leaf bone's own
vector becomes its end site. Children of the root start at the root (offset 0); the ASF root `position` is kept as
offsets[0] (forward kinematics places the root at root_pos instead).

Rotations, column vectors, as the ASF spec's L = C^-1 M C B for row vectors: a bone's local rotation is
C M C^-1, where C is the bone's `axis` frame and M the AMC values as rotations about that frame's axes. Both are
applied about fixed axes in the order written: `axis ax ay az XYZ` (the three angles are always about x, y, z;
the token orders them) is X first, so C = Rz Ry Rx, and `dof rx ry rz` likewise gives M = Rz Ry Rx, which is
what the CMU viewer computes (it assumes XYZ throughout, as every CMU file has). The root is handled the same
way, with `orientation` as its axis angles (zero in every CMU file) and the rotation channels of `order`.
Angles: the AMC's :DEGREES / :RADIANS, else the ASF `angle` unit.

Units. Lengths and root translations stay in the file's unit. The ASF `:units length L` is a scale: one file unit
is 1/L inch (CMU: L = 0.45, one unit = 5.644 cm), so unit_cm = 2.54 / L unless given. The inch is CMU's base
unit; the spec names none, so pass unit_cm= for files from elsewhere.

AMC files store no frame rate: `fps` defaults to CMU's 120.

Not supported: translation or length dofs (tx, ty, tz, l) on bones; the reader refuses them by name.

Limits, as the BVH reader's: a line over 1 MB, an ASF over 16 MB, an AMC of over a million frames, a value
beyond 1e6 (file units or degrees: a root position, axis, bone vector, AMC value) and a file that is not a regular
file (a FIFO, which would wait for a writer; /dev/zero) are ASFAMCErrors naming the file and, where known, the line.

Checks: there is no BVH of trial 35_01 in the project, so these readers cannot be cross-checked against the BVH
conversion; tests check one bone against an independent computation and the real trial for a plausible body.
"""
from __future__ import annotations

import os
import re
import stat
from pathlib import Path

import numpy as np

from .. import rotations as rot
from ..motion import Motion
from ..skeleton import Skeleton

INCH_CM = 2.54
_ROT_DOF = {"rx": "X", "ry": "Y", "rz": "Z"}
_TRANS_DOF = {"tx", "ty", "tz", "l"}
_ROOT_CH = {"TX", "TY", "TZ", "RX", "RY", "RZ"}
_FRAME_NUMBER = re.compile(r"[0-9]+")  # not str.isdigit, which takes digits int() cannot read ("²")
# Caps far above any real file, as io.bvh's (CMU lines are under 100 characters, its ASF files ~10 KB, its longest
# trials a few minutes at 120 fps, its largest values ~200), so only what no body or exporter produces is refused:
# a line or ASF without end, an AMC that would ask for more memory than a machine has, a 1e30 bone or angle.
_MAX_LINE = 1 << 20  # characters per line
_MAX_ASF = 16 << 20  # characters of an ASF file (io.bvh's header cap)
_MAX_FRAMES = 1_000_000  # AMC frames: 2.3 hours at 120 fps; a CMU skeleton's lrot alone is then 2.2 GB
_MAX_VALUE = 1e6  # |value| of a root position or translation, bone vector (file units) or angle (degrees or radians)


class ASFAMCError(ValueError):
    """An ASF or AMC file that cannot be read; the message names the file and, where known, the line."""


def _err(path, line, msg):
    where = f"{path}:{line}" if line else str(path)
    return ASFAMCError(f"{where}: {msg}")


def _lines(path: Path, what: str, cap: int | None = None):
    """(line number, line) of a text file, as str.splitlines numbers them, read one capped line at a time: a stream
    without line breaks is an error after _MAX_LINE characters, and `cap` bounds the characters of the whole file.
    A pipe, device or socket is refused before it is opened (opening a FIFO waits for a writer; /dev/zero never
    ends)."""
    try:
        if not stat.S_ISREG(os.stat(path).st_mode):
            if path.is_dir():
                raise _err(path, None, f"is a folder, not an {what} file")
            raise _err(path, None, f"not a regular file (a pipe, device or socket); save the {what} data to a file "
                                   "first")
        with open(path) as f:  # newline=None, as Path.read_text: CRLF and CR read as '\n'
            ln, chars = 0, 0
            while line := f.readline(_MAX_LINE + 1):
                if len(line.rstrip("\n")) > _MAX_LINE:
                    raise _err(path, ln + 1, f"line longer than {_MAX_LINE} characters (no line breaks: not an "
                                             f"{what} file?)")
                chars += len(line)
                if cap is not None and chars > cap:
                    raise _err(path, ln + 1, f"the {what} file is over {cap} characters; not an {what} file?")
                for piece in line.splitlines():  # and the other breaks str.splitlines knows (\f, \x85, ...)
                    ln += 1
                    yield ln, piece
    except FileNotFoundError:
        raise _err(path, None, f"no such {what} file") from None
    except UnicodeDecodeError as e:
        raise _err(path, None, f"not a text file ({e})") from None


def _floats(toks, n, path, ln, what, bounded=True):
    """n finite values; `bounded`: none beyond _MAX_VALUE (a bone's direction and length are bounded as their
    product, in _build)."""
    if len(toks) != n:
        raise _err(path, ln, f"{what} needs {n} value(s), got {len(toks)}")
    try:
        v = np.array([float(t) for t in toks])
    except ValueError:
        raise _err(path, ln, f"bad {what} values {toks}") from None
    if not np.isfinite(v).all():
        raise _err(path, ln, f"non-finite {what} values {toks}")
    if bounded and np.abs(v).max() > _MAX_VALUE:
        raise _err(path, ln, f"{what} value {v[np.abs(v).argmax()]:g} is beyond {_MAX_VALUE:g} (units or degrees), "
                             "far beyond a body's scale")
    return v


def _axis_order(tok, path, ln) -> str:
    order = tok.upper()
    if len(order) != 3 or set(order) != set("XYZ"):
        raise _err(path, ln, f"axis order must be a permutation of XYZ, got '{tok}'")
    return order


# --- ASF ---------------------------------------------------------------------------------------------------------


def _parse_asf(lines, path) -> dict:
    """The ASF file as plain values. One pass over its lines with the section state in locals: long, because
    splitting the keyword cases apart would only pass that state around."""
    units = {"length": 1.0, "angle": "deg"}
    root = {"order": ["TX", "TY", "TZ", "RX", "RY", "RZ"], "axis": "XYZ", "position": np.zeros(3),
            "orientation": np.zeros(3)}
    bones: dict[str, dict] = {}
    hierarchy: list[tuple[int, list[str]]] = []
    section, bone, in_block = None, None, False
    # the spec treats commas and parentheses as whitespace: limits read "(-160.0 20.0)"
    blank = str.maketrans(",()", "   ")
    for ln, raw in lines:
        toks = raw.translate(blank).split("#", 1)[0].split()
        if not toks:
            continue
        key = toks[0]
        if key.startswith(":"):
            if bone is not None:
                raise _err(path, ln, f"bone '{bone.get('name', '?')}' has no 'end' before {key}")
            section, in_block = key[1:].lower(), False
            continue
        if section == "units":
            if key == "length":
                v = _floats(toks[1:], 1, path, ln, "length unit")[0]
                if not INCH_CM / _MAX_VALUE <= v:  # unit_cm = 2.54 / v: a unit of over 1e6 cm is no body's
                    raise _err(path, ln, f"length unit must be positive (and not tiny), got {v}: one unit would "
                                         f"be over {_MAX_VALUE:g} cm")
                units["length"] = v
            elif key == "angle":
                a = toks[1].lower() if len(toks) > 1 else ""
                if a not in ("deg", "rad"):
                    raise _err(path, ln, f"angle unit must be 'deg' or 'rad', got '{a}'")
                units["angle"] = a
        elif section == "root":
            if key == "order":
                chans = [t.upper() for t in toks[1:]]
                bad = [c for c in chans if c not in _ROOT_CH]
                if bad or len(set(chans)) != len(chans):
                    raise _err(path, ln, f"root order {toks[1:]}: channels must be distinct TX TY TZ RX RY RZ")
                root["order"] = chans
            elif key == "axis":
                root["axis"] = _axis_order(toks[1] if len(toks) > 1 else "", path, ln)
            elif key in ("position", "orientation"):
                root[key] = _floats(toks[1:], 3, path, ln, f"root {key}")
        elif section == "bonedata":
            if key == "begin":
                if bone is not None:
                    raise _err(path, ln, "'begin' inside a bone (missing 'end'?)")
                bone = {"line": ln, "dof": [], "axis": np.zeros(3), "axis_order": "XYZ"}
            elif key == "end":
                if bone is None:
                    raise _err(path, ln, "'end' without 'begin'")
                for need in ("name", "direction", "length"):
                    if need not in bone:
                        raise _err(path, bone["line"], f"bone block has no '{need}'")
                if bone["name"] == "root":
                    raise _err(path, bone["line"], "bone name 'root' is reserved for the :root section")
                if bone["name"] in bones:
                    raise _err(path, bone["line"], f"bone name '{bone['name']}' used twice")
                bones[bone["name"]] = bone
                bone = None
            elif bone is None:
                raise _err(path, ln, f"'{key}' outside a begin/end bone block")
            elif key == "name":
                bone["name"] = " ".join(toks[1:])
            elif key == "direction":
                bone["direction"] = _floats(toks[1:], 3, path, ln, "direction", bounded=False)
            elif key == "length":
                bone["length"] = _floats(toks[1:], 1, path, ln, "length", bounded=False)[0]
            elif key == "axis":
                bone["axis"] = _floats(toks[1:4], 3, path, ln, "axis")
                bone["axis_order"] = _axis_order(toks[4] if len(toks) > 4 else "", path, ln)
            elif key == "dof":
                dof = [t.lower() for t in toks[1:]]
                trans = [d for d in dof if d in _TRANS_DOF]
                if trans:
                    raise _err(path, ln, f"bone '{bone.get('name', '?')}': translation/length dof(s) {trans} "
                                         "are not supported")
                bad = [d for d in dof if d not in _ROT_DOF]
                if bad or len(set(dof)) != len(dof):
                    raise _err(path, ln, f"dof {toks[1:]}: expected distinct rx, ry, rz")
                bone["dof"] = dof
            # id, limits (and their continuation lines), bodymass, cofmass: not needed for motion
        elif section == "hierarchy":
            if key == "begin":
                in_block = True
            elif key == "end":
                in_block = False
            elif in_block:
                hierarchy.append((ln, toks))
            else:
                raise _err(path, ln, f"'{key}' outside the hierarchy's begin/end")
    if bone is not None:
        raise _err(path, bone["line"], "bone block has no 'end' (truncated file?)")
    if not hierarchy:
        raise _err(path, None, "no :hierarchy section")
    return {"units": units, "root": root, "bones": bones, "hierarchy": hierarchy}


def _build(asf: dict, path, unit_cm: float | None) -> dict:
    bones, root = asf["bones"], asf["root"]
    children: dict[str, list[str]] = {}
    parent_line: dict[str, int] = {}
    for ln, toks in asf["hierarchy"]:
        par, kids = toks[0], toks[1:]
        for name in toks:
            if name != "root" and name not in bones:
                raise _err(path, ln, f"hierarchy names bone '{name}', which :bonedata does not define")
        for k in kids:
            if k == "root":
                raise _err(path, ln, "the root cannot be a child")
            if k in parent_line:
                raise _err(path, ln, f"bone '{k}' is given a parent twice (first on line {parent_line.get(k)})")
            parent_line[k] = ln
        children.setdefault(par, []).extend(kids)
    names, parents = ["root"], [-1]
    stack = [(k, 0) for k in reversed(children.get("root", []))]
    while stack:
        name, p = stack.pop()
        names.append(name)
        parents.append(p)
        stack.extend((k, len(names) - 1) for k in reversed(children.get(name, [])))
    reached = set(names)  # a set: an ASF of 10^5 bones would take hours against the list
    loose = [b for b in bones if b not in reached]
    if loose:
        raise _err(path, None, f"bone(s) {loose} are not reachable from the root in :hierarchy")

    deg = asf["units"]["angle"] == "deg"
    with np.errstate(over="ignore"):  # checked just below, with the bone named
        vec = {b: bones[b]["direction"] * bones[b]["length"] for b in bones}  # rest bone vectors, world frame
    for b, v in vec.items():
        if not np.isfinite(v).all():
            raise _err(path, bones[b]["line"], f"bone '{b}': direction * length overflows ({v.tolist()})")
        if np.abs(v).max() > _MAX_VALUE:  # it becomes an offset, scaled into every retargeted position
            raise _err(path, bones[b]["line"], f"bone '{b}': direction * length is {np.abs(v).max():g} units, beyond "
                                               f"{_MAX_VALUE:g}, far beyond a body's scale")
    offsets = np.zeros((len(names), 3))
    offsets[0] = root["position"]
    end_sites = {}
    axes = np.zeros((len(names), 3))
    orders = [root["axis"]]
    dofs = [[c[1].lower() for c in root["order"] if c.startswith("R")]]
    axes[0] = root["orientation"]
    for j in range(1, len(names)):
        b = bones[names[j]]
        if parents[j] > 0:
            offsets[j] = vec[names[parents[j]]]
        if not children.get(names[j]):
            end_sites[j] = vec[names[j]]
        axes[j] = b["axis"]
        orders.append(b["axis_order"])
        dofs.append([d[1] for d in b["dof"]])
    # axis values are always the x, y, z angles; the order token only says which is applied first
    c = np.stack([_ordered_rotation(axes[j][["XYZ".index(a) for a in orders[j]]], orders[j], deg)
                  for j in range(len(names))])  # (J, 3, 3)
    unit_cm = INCH_CM / asf["units"]["length"] if unit_cm is None else unit_cm
    skel = Skeleton(names=names, parents=np.array(parents), offsets=offsets, end_sites=end_sites, unit_cm=unit_cm)
    ndof = {"root": len(root["order"])}
    ndof.update({b: len(bones[b]["dof"]) for b in bones})
    return {"skeleton": skel, "C": c, "dofs": dofs, "ndof": ndof}


def _ordered_rotation(angles: np.ndarray, axes: str, degrees: bool) -> np.ndarray:
    """Rotations about fixed axes applied in the order given: (..., k) angles, axes e.g. "xz" -> (..., 3, 3).

    Applied-first-rightmost is the intrinsic product in reverse order; axes left out get a zero angle, which
    leaves the product unchanged whatever their place, so euler_to_matrix always sees all three.
    """
    angles = np.asarray(angles, dtype=np.float64)
    axes = axes.upper()
    missing = [a for a in "XYZ" if a not in axes]
    order = axes[::-1] + "".join(missing)
    full = np.concatenate([angles[..., ::-1], np.zeros(angles.shape[:-1] + (len(missing),))], axis=-1)
    return rot.euler_to_matrix(full, order, degrees=degrees)


# --- AMC ---------------------------------------------------------------------------------------------------------


def _parse_amc(lines, path, ndof: dict[str, int]) -> tuple[dict[str, np.ndarray], str | None, int]:
    """Values per bone, (T, ndof) each; the angle unit the header declares (or None); the frame count."""
    vals: dict[str, list[str]] = {}
    frames_of: dict[str, list[int]] = {}
    lines_of: dict[str, list[int]] = {}
    frame_nums: list[int] = []
    frame_lines: list[int] = []
    angle = None
    for ln, raw in lines:
        toks = raw.split()
        if not toks or toks[0].startswith("#"):
            continue
        key = toks[0]
        if key.startswith(":"):
            k = key.upper()
            if k == ":DEGREES":
                angle = "deg"
            elif k == ":RADIANS":
                angle = "rad"
            continue
        if len(toks) == 1 and _FRAME_NUMBER.fullmatch(key):
            if len(key.lstrip("0")) > 9:  # int() refuses over 4,300 digits in a message naming no file
                raise _err(path, ln, f"frame number {key[:10]}... has over 9 digits")
            if len(frame_nums) == _MAX_FRAMES:
                raise _err(path, ln, f"more than {_MAX_FRAMES} frames; not an AMC motion?")
            num = int(key)
            if frame_nums and num != frame_nums[-1] + 1:
                raise _err(path, ln, f"frame number {num} follows {frame_nums[-1]}; frames must be consecutive")
            frame_nums.append(num)
            frame_lines.append(ln)
            continue
        if key not in ndof:
            raise _err(path, ln, f"unknown bone '{key}' (not in the ASF skeleton)")
        if not frame_nums:
            raise _err(path, ln, "bone values before the first frame number")
        if len(toks) - 1 != ndof[key]:
            raise _err(path, ln, f"bone '{key}' has {ndof[key]} dof(s) in the ASF but {len(toks) - 1} value(s) "
                                 "on this line")
        vals.setdefault(key, []).extend(toks[1:])
        frames_of.setdefault(key, []).append(len(frame_nums) - 1)
        lines_of.setdefault(key, []).append(ln)
    t = len(frame_nums)
    if t == 0:
        raise _err(path, None, "no frames (expected frame numbers followed by 'bone values' lines)")
    out = {}
    for name, n in ndof.items():
        if n == 0:
            continue
        fr = np.asarray(frames_of.get(name, []))
        if fr.size != t or (fr != np.arange(t)).any():
            k = int(np.argmax(fr != np.arange(fr.size))) if (fr != np.arange(fr.size)).any() else fr.size
            if k < fr.size and fr[k] < k:  # the k-th occurrence belongs to an earlier frame: a repeat
                raise _err(path, lines_of[name][k], f"bone '{name}' given twice in frame {frame_nums[fr[k]]}")
            frame = min(k, t - 1)
            raise _err(path, frame_lines[frame], f"frame {frame_nums[frame]} has no values for bone '{name}'")
        try:
            out[name] = np.array(vals[name], dtype=np.float64).reshape(t, n)
        except ValueError:
            for ln, i in zip(lines_of[name], range(t)):
                chunk = vals[name][i * n:(i + 1) * n]
                try:
                    [float(v) for v in chunk]
                except ValueError:
                    raise _err(path, ln, f"bone '{name}': bad value(s) {chunk}") from None
            raise _err(path, None, f"bone '{name}': values that cannot be read as numbers") from None
        bad = ~np.isfinite(out[name])
        if bad.any():
            i = int(np.argwhere(bad)[0, 0])
            raise _err(path, lines_of[name][i], f"bone '{name}': non-finite value(s) {out[name][i].tolist()}")
        big = np.abs(out[name]) > _MAX_VALUE
        if big.any():
            i, k = (int(x) for x in np.argwhere(big)[0])
            raise _err(path, lines_of[name][i], f"bone '{name}': value {out[name][i, k]:g} is beyond {_MAX_VALUE:g} "
                                                "(units or degrees), far beyond a body's scale")
    return out, angle, t


# --- reader ------------------------------------------------------------------------------------------------------


def read_asfamc(asf_path: str | os.PathLike, amc_path: str | os.PathLike, source: dict | None = None,
                fps: float = 120.0, unit_cm: float | None = None) -> Motion:
    """Read an ASF skeleton and an AMC motion into a Motion (rotations float64, lengths in ASF units).

    fps: AMC files do not store it; CMU captured at 120. unit_cm: centimetres per file unit, by default
    2.54 / (the ASF's `length` unit).
    """
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    asf_path, amc_path = Path(asf_path), Path(amc_path)
    asf = _parse_asf(_lines(asf_path, "ASF", _MAX_ASF), asf_path)
    b = _build(asf, asf_path, unit_cm)
    values, amc_angle, t = _parse_amc(_lines(amc_path, "AMC"), amc_path, b["ndof"])
    degrees = (amc_angle or asf["units"]["angle"]) == "deg"
    skel = b["skeleton"]

    root_pos = np.zeros((t, 3))
    for k, ch in enumerate(asf["root"]["order"]):
        if ch.startswith("T"):
            root_pos[:, "XYZ".index(ch[1])] = values["root"][:, k]
    rcols = [k for k, ch in enumerate(asf["root"]["order"]) if ch.startswith("R")]

    m = np.broadcast_to(np.eye(3), (t, skel.n_joints, 3, 3)).copy()  # (T, J, 3, 3)
    # Group joints that share a dof pattern so each pattern converts in one call over all frames.
    groups: dict[str, list[int]] = {}
    for j, d in enumerate(b["dofs"]):
        if d:
            groups.setdefault("".join(d), []).append(j)
    for axes, idx in groups.items():
        a = np.stack([values["root"][:, rcols] if j == 0 else values[skel.names[j]] for j in idx], axis=1)
        m[:, idx] = _ordered_rotation(a, axes, degrees)  # a: (T, k, ndof)
    c = b["C"]  # (J, 3, 3)
    lrot = c @ m @ np.swapaxes(c, -1, -2)  # (T, J, 3, 3)

    src = {"path": str(amc_path), "asf": str(asf_path), "format": "asf/amc"}
    src.update(source or {})
    return Motion(lrot=lrot, root_pos=root_pos, fps=float(fps), skeleton=skel, source=src)
