"""One body for every skeleton: retarget CMU (Hahne's BVH), Bandai Namco and AMASS/SMPL motions onto a shared body
skeleton and back.

The shared body (`shared_body()`) is the 21 CMU joints the models already see (`datasets.CMU_BODY_JOINTS`), in
the CMU hierarchy without the helper joints that never move in the shipped files (LHipJoint, RHipJoint,
LeftShoulder, RightShoulder: zero length, constant rotation) and the noisy hand detail, with bone lengths the mean of
the seven shipped CMU subjects in centimetres, made left/right symmetric, and a clean rest pose: its zero pose is
a T-pose standing on +Y, facing +Z, left hand on +X, legs vertical (as CMU's own added T-pose frame has them),
every joint frame aligned with the world. So a shared-body rotation reads the same on every source, mirroring is
exact, and CMU data needs no new joint set downstream.

How a motion moves from one skeleton to another is the method of animation tools that retarget through an
auxiliary pose both skeletons share (e.g. the three.js retargeters and MotionBuilder's characterisation): put
each skeleton once into the shared body's rest pose, giving per joint a global rest rotation B, then per frame and
per mapped joint

    G_target = W_target^T  W_source  G_source  B_source^T  B_target

(W: the rotation that takes a world's up axis to +Y), and back to local rotations down the target's hierarchy.
B_target is the identity on the shared body. A source's B comes from `rest_alignment`: start from a seed pose in
which the skeleton stands roughly upright facing +Z (the zero pose for CMU and SMPL, whose zero poses are
T-poses; Bandai's zero pose folds every bone onto its local X axis, so its seed is its mean walking pose, stored
below), then per mapped joint turn the bone(s) towards the shared body's: the smallest rotation for a joint with
one mapped child (the twist about the bone stays the seed's), the best-fit rotation of all child directions for
the hips and the chest (legs and spine, neck and shoulders), so their twist comes from the skeleton itself.
Bandai's feet keep the seed's pitch (its ankle joint sits higher above the sole than CMU's), else toes would
sink through the floor.

Joints the shared body lacks are dropped (Bandai's clavicles and its joint_Root, SMPL's collars, CMU's fingers);
target joints without a source keep their rest pose relative to their parent: the identity on the shared body
(LowerBack and Neck from Bandai, Neck from SMPL), and, when going back to a source skeleton, the local rotation
of that skeleton's rest alignment (so Bandai's clavicles come back still, and the arms they carry sit where a
still clavicle puts them). The root trajectory (the
joint mapped to the shared Hips) is scaled by the ratio of leg lengths (hip to knee to ankle, in each skeleton's
own units, so the unit change is part of the ratio) about the world origin, which keeps the floor at height 0.

`source_of(skeleton)` picks the joint map from the joint names; `register_source` adds one for your own data.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from . import rotations as rot
from .motion import Motion
from .skeleton import Skeleton, forward_kinematics

# Bump when a map, the shared body or the method changes what a retargeted motion holds (dataset cache keys).
VERSION = 1

# --- the shared body ----------------------------------------------------------------------------------------------

SHARED_JOINTS = [
    "Hips",
    "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase",
    "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase",
    "LowerBack", "Spine", "Spine1", "Neck", "Neck1", "Head",
    "LeftArm", "LeftForeArm", "LeftHand",
    "RightArm", "RightForeArm", "RightHand",
]
_SHARED_PARENT = {
    "LeftUpLeg": "Hips", "LeftLeg": "LeftUpLeg", "LeftFoot": "LeftLeg", "LeftToeBase": "LeftFoot",
    "RightUpLeg": "Hips", "RightLeg": "RightUpLeg", "RightFoot": "RightLeg", "RightToeBase": "RightFoot",
    "LowerBack": "Hips", "Spine": "LowerBack", "Spine1": "Spine", "Neck": "Spine1", "Neck1": "Neck",
    "Head": "Neck1",
    "LeftArm": "Spine1", "LeftForeArm": "LeftArm", "LeftHand": "LeftForeArm",
    "RightArm": "Spine1", "RightForeArm": "RightArm", "RightHand": "RightForeArm",
}
# Left side and centre, centimetres, parent to joint in the T-pose; the right side mirrors x. Lengths: the mean of
# the first trial of each shipped CMU subject (02 03 05 06 07 08 09), left and right averaged; directions made
# axis-aligned (legs vertical, arms along x, spine and neck along y, toes forward and 2.8 cm down).
_SHARED_OFFSETS_CM = {
    "Hips": (0.0, 0.0, 0.0),
    "LeftUpLeg": (9.4, -10.0, 0.0), "LeftLeg": (0.0, -40.2, 0.0), "LeftFoot": (0.0, -42.9, 0.0),
    "LeftToeBase": (0.0, -2.8, 11.6),
    "LowerBack": (0.0, 0.0, 0.0), "Spine": (0.0, 11.7, 0.0), "Spine1": (0.0, 11.7, 0.0),
    "Neck": (0.0, 0.0, 0.0), "Neck1": (0.0, 9.3, 0.0), "Head": (0.0, 9.1, 0.0),
    "LeftArm": (18.4, 5.9, 0.0), "LeftForeArm": (29.7, 0.0, 0.0), "LeftHand": (18.2, 0.0, 0.0),
}
SHARED_FEET = ["LeftFoot", "LeftToeBase", "RightFoot", "RightToeBase"]
SHARED_UP_AXIS = 1
SHARED_FORWARD_AXIS = 2
SHARED_ROOT = "Hips"
_LEGS = (("LeftUpLeg", "LeftLeg", "LeftFoot"), ("RightUpLeg", "RightLeg", "RightFoot"))


def _shared_offset(name: str) -> tuple[float, float, float]:
    if name in _SHARED_OFFSETS_CM:
        return _SHARED_OFFSETS_CM[name]
    x, y, z = _SHARED_OFFSETS_CM[name.replace("Right", "Left")]
    return (-x, y, z)


def shared_body(unit_cm: float = 1.0) -> Skeleton:
    """The shared body skeleton (the 21 joints of SHARED_JOINTS) in `unit_cm` centimetres per unit (default cm).

    Its zero pose is the T-pose described in the module docstring, Y up, facing +Z."""
    parents = [-1] + [SHARED_JOINTS.index(_SHARED_PARENT[n]) for n in SHARED_JOINTS[1:]]
    offsets = np.array([_shared_offset(n) for n in SHARED_JOINTS]) / unit_cm
    return Skeleton(names=list(SHARED_JOINTS), parents=np.array(parents), offsets=offsets, unit_cm=unit_cm)


# --- joint maps -----------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SourceMap:
    """How one family of skeletons maps onto the shared body.

    joints: source joint name -> shared joint name (one to one; the source joint mapped to "Hips" carries the
    trajectory). up_axis: the up axis its files usually come with (what a retarget back to this skeleton writes
    unless told otherwise). seed: global rotations (w, x, y, z) in a Y-up world facing +Z of a pose in which the
    skeleton stands roughly upright, per joint name, for skeletons whose zero pose is not such a pose (joints not
    listed: their zero-pose rotation relative to the parent). keep_pitch: source joints whose bone is turned towards
    the shared body's heading only, keeping the seed's angle to the floor (a foot whose rig puts the ankle higher
    above the sole, so that its neutral pitch differs). template: offsets per joint, in
    template_unit_cm, used when a skeleton has none (AMASS read without a body model)."""

    name: str
    joints: dict
    up_axis: int = 1
    description: str = ""
    seed: dict | None = None
    template: dict | None = None
    template_unit_cm: float = 1.0
    keep_pitch: tuple = ()

    def __hash__(self):
        return hash(self.name)


_SHARED_MAP = SourceMap("shared", {n: n for n in SHARED_JOINTS}, SHARED_UP_AXIS, "the shared body itself")

CMU_MAP = SourceMap(
    "cmu", {n: n for n in SHARED_JOINTS}, 1,
    "CMU mocap as B. Hahne's BVH conversion (Hips, LHipJoint, LeftUpLeg, ..., LowerBack, Spine1, Neck1): "
    "the shared body's joints by name; LHipJoint, RHipJoint, the shoulders and the hand detail are dropped")

BANDAI_MAP = SourceMap(
    "bandai", {
        "Hips": "Hips", "Spine": "Spine", "Chest": "Spine1", "Neck": "Neck1", "Head": "Head",
        "UpperLeg_L": "LeftUpLeg", "LowerLeg_L": "LeftLeg", "Foot_L": "LeftFoot", "Toes_L": "LeftToeBase",
        "UpperLeg_R": "RightUpLeg", "LowerLeg_R": "RightLeg", "Foot_R": "RightFoot", "Toes_R": "RightToeBase",
        "UpperArm_L": "LeftArm", "LowerArm_L": "LeftForeArm", "Hand_L": "LeftHand",
        "UpperArm_R": "RightArm", "LowerArm_R": "RightForeArm", "Hand_R": "RightHand",
    }, 1,
    "Bandai Namco Research Motion Dataset 1/2 BVH (joint_Root, Hips, Spine, Chest, UpperLeg_L, Shoulder_L, ...), "
    "centimetres; joint_Root and the clavicles Shoulder_L/_R are dropped",
    # The mean walking pose of dataset-1_walk_normal_001.bvh, each frame turned to face +Z by its Hips (local +Z
    # forward), made by `standing_seed` (tests/test_retarget.py recomputes it); 4 decimals; joint_Root, which never
    # moves, is the world frame.
    seed={
        "joint_Root": (1.0, 0.0, 0.0, 0.0),  # the world frame: the root is never posed
        "Hips": (0.7081, 0.0042, -0.0042, 0.7061),
        "Spine": (0.4903, 0.5132, 0.4906, 0.5054),
        "Chest": (0.5092, 0.4985, 0.5135, 0.478),
        "Neck": (0.5485, 0.4674, 0.5289, 0.4482),
        "Head": (0.5465, 0.4783, 0.4835, 0.4886),
        "Shoulder_L": (0.9994, -0.0265, -0.0161, -0.0178),
        "UpperArm_L": (0.7799, -0.1114, 0.1112, -0.6058),
        "LowerArm_L": (0.7984, -0.1343, -0.0476, -0.585),
        "Hand_L": (0.9071, -0.1058, -0.033, -0.4061),
        "Shoulder_R": (0.0304, 0.9975, 0.0262, -0.0582),
        "UpperArm_R": (0.0692, 0.7903, 0.5984, 0.1116),
        "LowerArm_R": (0.0981, 0.7991, 0.5931, -0.0062),
        "Hand_R": (0.0782, 0.9148, 0.3941, -0.0425),
        "UpperLeg_L": (0.6906, -0.0806, -0.0898, -0.7131),
        "LowerLeg_L": (0.6892, 0.1169, 0.103, -0.7076),
        "Foot_L": (0.6761, -0.2045, -0.2475, -0.6632),
        "Toes_L": (0.6156, -0.3377, -0.3734, -0.6062),
        "UpperLeg_R": (0.1008, 0.68, 0.7239, -0.0586),
        "LowerLeg_R": (0.0934, -0.6718, -0.7246, -0.1225),
        "Foot_R": (0.2783, 0.7303, 0.6056, -0.1497),
        "Toes_R": (0.4, 0.6863, 0.5352, -0.2873),
    },
    # Bandai's ankle joint sits about 12 cm above the sole (CMU's about 5): its neutral foot points 35 degrees down
    # where the shared body's points 14, so the feet keep the seed's pitch (and take the shared heading)
    keep_pitch=("Foot_L", "Foot_R"))

# An approximate SMPL neutral rest skeleton (metres, Y-up body frame, T-pose facing +Z), for AMASS motions read
# without a body model: rough adult proportions, used only for the rest alignment's bone directions and the leg
# length. Pass a body model to the AMASS reader for a subject's own skeleton.
_SMPL_TEMPLATE_M = {
    "pelvis": (0.0, 0.0, 0.0),
    "left_hip": (0.06, -0.09, 0.0), "right_hip": (-0.06, -0.09, 0.0),
    "spine1": (0.0, 0.11, -0.02),
    "left_knee": (0.04, -0.38, 0.0), "right_knee": (-0.04, -0.38, 0.0),
    "spine2": (0.0, 0.13, 0.01),
    "left_ankle": (-0.01, -0.40, -0.04), "right_ankle": (0.01, -0.40, -0.04),
    "spine3": (0.0, 0.05, 0.0),
    "left_foot": (0.04, -0.06, 0.12), "right_foot": (-0.04, -0.06, 0.12),
    "neck": (0.0, 0.21, -0.03),
    "left_collar": (0.07, 0.12, -0.01), "right_collar": (-0.07, 0.12, -0.01),
    "head": (0.01, 0.09, 0.05),
    "left_shoulder": (0.12, 0.04, -0.01), "right_shoulder": (-0.12, 0.04, -0.01),
    "left_elbow": (0.26, -0.01, -0.02), "right_elbow": (-0.26, -0.01, -0.02),
    "left_wrist": (0.25, 0.01, 0.0), "right_wrist": (-0.25, 0.01, 0.0),
}

SMPL_MAP = SourceMap(
    "smpl", {
        "pelvis": "Hips", "spine1": "LowerBack", "spine2": "Spine", "spine3": "Spine1", "neck": "Neck1",
        "head": "Head",
        "left_hip": "LeftUpLeg", "left_knee": "LeftLeg", "left_ankle": "LeftFoot", "left_foot": "LeftToeBase",
        "right_hip": "RightUpLeg", "right_knee": "RightLeg", "right_ankle": "RightFoot", "right_foot": "RightToeBase",
        "left_shoulder": "LeftArm", "left_elbow": "LeftForeArm", "left_wrist": "LeftHand",
        "right_shoulder": "RightArm", "right_elbow": "RightForeArm", "right_wrist": "RightHand",
    }, 2,
    "AMASS / SMPL-family body joints as humangen.io.amass names them (pelvis, left_hip, ..., right_wrist), "
    "Z-up metres; the collars are dropped",
    template=_SMPL_TEMPLATE_M, template_unit_cm=100.0)

_SOURCES: dict[str, SourceMap] = {m.name: m for m in (CMU_MAP, BANDAI_MAP, SMPL_MAP)}


class RetargetError(ValueError):
    pass


class HierarchyMismatch(RetargetError):
    """The joint names fit a map but the skeleton is not built as the map expects (the message says where)."""


def register_source(name: str, joints: dict, up_axis: int = 1, description: str = "", seed: dict | None = None,
                    template: dict | None = None, template_unit_cm: float = 1.0, keep_pitch=()) -> SourceMap:
    """Add a joint map for your own skeleton: `joints` maps your joint names onto SHARED_JOINTS (one joint must
    map to "Hips"; at least both legs' hip, knee and ankle for the leg-length scaling). Your skeleton's zero pose
    should stand upright facing +Z (else pass `seed`, e.g. from `standing_seed`)."""
    bad = sorted(set(joints.values()) - set(SHARED_JOINTS))
    if bad:
        raise RetargetError(f"source {name!r}: {bad} are not shared-body joints; those are {SHARED_JOINTS}")
    if len(set(joints.values())) != len(joints):
        raise RetargetError(f"source {name!r}: two joints map onto the same shared joint")
    need = {SHARED_ROOT, *[j for leg in _LEGS for j in leg]}
    if not need <= set(joints.values()):
        raise RetargetError(f"source {name!r}: the map must cover {sorted(need)}")
    m = SourceMap(name, dict(joints), up_axis, description, seed, template, template_unit_cm, tuple(keep_pitch))
    _SOURCES[name] = m
    return m


def supported_sources() -> str:
    return "\n".join(f"  - {m.name}: {m.description}" for m in _SOURCES.values())


def _hierarchy_problem(sk: Skeleton, smap: SourceMap) -> str | None:
    """Why the skeleton is not the one smap's names promise, or None. Names alone would take CMU's names on another
    tree (every joint a child of Hips, one leg's labels swapped) as CMU and retarget nonsense, so each mapped
    joint's nearest mapped ancestor must be the joint mapped onto its shared joint's nearest mapped ancestor
    (joints a map drops, like CMU's LHipJoint or Bandai's clavicles, may sit between); and the rest pose must not be
    the mirror image of the body (every left and right label swapped: same tree, other handedness)."""
    mapped = {s: t for s, t in smap.joints.items() if s in sk.names}
    src_of = {t: s for s, t in mapped.items()}
    wrong = []
    for s, t in mapped.items():
        a = _SHARED_PARENT.get(t)
        while a is not None and a not in src_of:
            a = _SHARED_PARENT.get(a)
        want = src_of.get(a)
        p = int(sk.parents[sk.names.index(s)])
        while p >= 0 and sk.names[p] not in mapped:
            p = int(sk.parents[p])
        got = sk.names[p] if p >= 0 else None
        if got != want:
            wrong.append(f"joint '{s}' hangs under {repr(got) if got else 'no mapped joint'}, where the {smap.name} "
                         f"map has it under {repr(want) if want else 'no mapped joint (it is the top)'}")
    if wrong:
        more = f" (and {len(wrong) - 1} more)" if len(wrong) > 1 else ""
        return f"{wrong[0]}{more}"
    if _handedness(sk, smap) < -0.3:
        return ("its rest pose is the mirror image of the body the names describe (left and right labels "
                "swapped?): in it the left hip, the head and the toes make a left-handed frame")
    return None


def _handedness(sk: Skeleton, smap: SourceMap) -> float:
    """cos of the angle between (left hip - right hip) x (head - hips) and the toes' direction in the seed pose:
    near +1 for a body (0.95 on CMU, 0.56 on Bandai, 0.9 on the SMPL template), negative for its mirror image;
    0 where the joints are not all mapped or the pose is degenerate (zero offsets), so nothing is refused then."""
    need = ["Hips", "Head", "LeftUpLeg", "RightUpLeg", "LeftFoot", "RightFoot", "LeftToeBase", "RightToeBase"]
    src_of = {t: s for s, t in smap.joints.items() if s in sk.names}
    if smap is _SHARED_MAP or not set(need) <= set(src_of) or (not sk.offsets_known and smap.template is None):
        return 0.0
    seed = np.broadcast_to(np.eye(3), (sk.n_joints, 3, 3)).copy()
    for n, q in (smap.seed or {}).items():
        if n in sk.names:
            seed[sk.names.index(n)] = rot.quat_to_matrix(np.asarray(q, dtype=np.float64))
    g = np.empty_like(seed)  # the seed pose as _rest_alignment starts from it
    for i, p in enumerate(sk.parents):
        g[i] = seed[i] if p < 0 else g[p] @ seed[p].T @ seed[i]
    pos = _positions(sk, _offsets(sk, smap), g)
    at = {n: pos[sk.names.index(src_of[n])] for n in need}
    c = np.cross(at["LeftUpLeg"] - at["RightUpLeg"], at["Head"] - at["Hips"])
    f = at["LeftToeBase"] - at["LeftFoot"] + at["RightToeBase"] - at["RightFoot"]
    n = np.linalg.norm(c) * np.linalg.norm(f)
    return float(c @ f / n) if n > 1e-12 else 0.0


_CHECKED: dict = {}


def _checked(sk: Skeleton, smap: SourceMap) -> str | None:
    """_hierarchy_problem, once per skeleton and map (a dataset retargets hundreds of motions of one skeleton)."""
    key = _key(sk, smap)
    if key not in _CHECKED:
        _CHECKED[key] = _hierarchy_problem(sk, smap)
    return _CHECKED[key]


def source_of(skeleton: Skeleton) -> SourceMap:
    """The joint map that fits a skeleton, chosen from its joint names and checked against its hierarchy (the
    shared body itself maps to itself); a skeleton whose names fit a map but whose tree or handedness does not is
    a HierarchyMismatch saying which joint hangs where."""
    names = list(skeleton.names)
    if names == SHARED_JOINTS:
        problem = _checked(skeleton, _SHARED_MAP)
        if problem:
            raise HierarchyMismatch(f"the joint names are the shared body's, but {problem}")
        return _SHARED_MAP
    fits = [m for m in _SOURCES.values() if set(m.joints) <= set(names)]
    if not fits:
        raise RetargetError(
            f"no joint map fits this skeleton ({len(names)} joints: {', '.join(names[:10])}"
            f"{', ...' if len(names) > 10 else ''}). Supported skeletons:\n{supported_sources()}\n"
            "To use your own data: train on its own skeleton with the 'bvh-folder' dataset (no retargeting), or map "
            "it onto the shared body with humangen.retarget.register_source(name, {your_joint: shared_joint, ...}, "
            f"up_axis=...), the shared joints being {SHARED_JOINTS}.")
    fits.sort(key=lambda m: len(m.joints), reverse=True)  # the most specific map first, as before the check
    problems = [(m, _checked(skeleton, m)) for m in fits]
    for m, problem in problems:
        if problem is None:
            return m
    m, problem = problems[0]
    raise HierarchyMismatch(f"the joint names fit the {m.name} map, but {problem}; a skeleton built otherwise needs "
                            "a map of its own (humangen.retarget.register_source)")


# --- rotations helpers --------------------------------------------------------------------------------------------


def up_to_y(up_axis: int) -> np.ndarray:
    """The proper rotation taking world axis `up_axis` to +Y: identity for Y-up, -90 degrees about X for Z-up
    (x, y, z) -> (x, z, -y), +90 degrees about Z for X-up (x, y, z) -> (-y, x, z)."""
    if up_axis == 1:
        return np.eye(3)
    if up_axis == 2:
        return np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])
    if up_axis == 0:
        return np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
    raise RetargetError(f"up_axis must be 0, 1 or 2, got {up_axis!r}")


def _min_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector a onto unit vector b."""
    v, c = np.cross(a, b), float(a @ b)
    if c < -1.0 + 1e-9:  # opposite: half a turn about any axis perpendicular to a
        axis = np.cross(a, np.eye(3)[int(np.argmin(np.abs(a)))])
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k / (1.0 + c)


def _align(src: list[np.ndarray], dst: list[np.ndarray]) -> np.ndarray:
    """Rotation R with R src_i ~ dst_i for unit vectors: the smallest rotation for one pair, the least-squares
    fit (Kabsch) for several."""
    if len(src) == 1:
        return _min_rotation(src[0], dst[0])
    h = sum(np.outer(d, s) for s, d in zip(src, dst))
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    return u @ np.diag([1.0, 1.0, d]) @ vt


def _global_rotations(sk: Skeleton, lrot: np.ndarray) -> np.ndarray:
    g = np.empty_like(lrot)
    for i, p in enumerate(sk.parents):
        g[..., i, :, :] = lrot[..., i, :, :] if p < 0 else g[..., p, :, :] @ lrot[..., i, :, :]
    return g


def _local_rotations(sk: Skeleton, grot: np.ndarray) -> np.ndarray:
    lr = np.empty_like(grot)
    for i, p in enumerate(sk.parents):
        lr[..., i, :, :] = grot[..., i, :, :] if p < 0 else np.swapaxes(grot[..., p, :, :], -1, -2) @ grot[..., i, :, :]
    return lr


def _offsets(sk: Skeleton, smap: SourceMap) -> np.ndarray:
    """The skeleton's offsets, or the map's template where the skeleton has none (AMASS without a body model),
    converted to the skeleton's units."""
    if sk.offsets_known:
        return sk.offsets
    if smap.template is None:
        raise RetargetError(f"skeleton without joint offsets and source {smap.name!r} has no template skeleton")
    scale = smap.template_unit_cm / sk.unit_cm
    return np.array([smap.template[n] for n in sk.names], dtype=np.float64) * scale


def _positions(sk: Skeleton, offsets: np.ndarray, grot: np.ndarray) -> np.ndarray:
    """One pose's joint positions (J, 3) from global rotations, root at the origin."""
    pos = np.zeros((sk.n_joints, 3))
    for i, p in enumerate(sk.parents):
        if p >= 0:
            pos[i] = pos[p] + grot[p] @ offsets[i]
    return pos


# --- rest alignment -----------------------------------------------------------------------------------------------


def _key(sk: Skeleton, smap: SourceMap):
    return (smap.name, tuple(sk.names), tuple(sk.parents.tolist()), sk.offsets.tobytes(), sk.offsets_known,
            float(sk.unit_cm))


_CACHE: dict = {}


def rest_alignment(sk: Skeleton, smap: SourceMap | None = None) -> np.ndarray:
    """(J, 3, 3) global rotations that put the skeleton into the shared body's rest pose (Y up, facing +Z): the
    B of the module docstring. The identity for the shared body itself."""
    smap = smap or source_of(sk)
    key = _key(sk, smap)
    if key in _CACHE:
        return _CACHE[key]
    if smap is _SHARED_MAP:
        b = np.broadcast_to(np.eye(3), (sk.n_joints, 3, 3)).copy()
    else:
        b = _rest_alignment(sk, smap)
    b.setflags(write=False)
    _CACHE[key] = b
    return b


def _rest_alignment(sk: Skeleton, smap: SourceMap) -> np.ndarray:
    j_n = sk.n_joints
    offs = _offsets(sk, smap)
    seed = np.broadcast_to(np.eye(3), (j_n, 3, 3)).copy()
    if smap.seed:
        for n, q in smap.seed.items():
            if n in sk.names:
                seed[sk.names.index(n)] = rot.quat_to_matrix(np.asarray(q, dtype=np.float64))
    target = shared_body()
    tpos = _positions(target, target.offsets, np.broadcast_to(np.eye(3), (target.n_joints, 3, 3)))
    src_of = {t: sk.names.index(s) for s, t in smap.joints.items() if s in sk.names}  # shared name -> source idx

    def mapped_kids(t: str) -> list[str]:  # shared joints whose nearest mapped ancestor is t
        out = []
        for c in SHARED_JOINTS:
            a = _SHARED_PARENT.get(c)
            while a is not None and a not in src_of:
                a = _SHARED_PARENT.get(a)
            if a == t and c in src_of:
                out.append(c)
        return out

    shared_of = {i: t for t, i in src_of.items()}
    b = np.empty((j_n, 3, 3))
    for j in range(j_n):
        p = sk.parents[j]
        g0 = seed[j] if p < 0 else b[p] @ seed[p].T @ seed[j]
        t = shared_of.get(j)
        kids = mapped_kids(t) if t is not None else []
        if not kids:
            b[j] = g0
            continue
        # provisional pose: joints fixed so far at b, j at g0, the rest of the skeleton as in the seed
        g = b.copy()
        g[j] = g0
        for k in range(j + 1, j_n):
            g[k] = g[sk.parents[k]] @ seed[sk.parents[k]].T @ seed[k]
        pos = _positions(sk, offs, g)
        src_v, dst_v = [], []
        todo = list(kids)
        while todo:
            c = todo.pop(0)
            vs = pos[src_of[c]] - pos[j]
            vt = tpos[SHARED_JOINTS.index(c)] - tpos[SHARED_JOINTS.index(t)]
            if np.linalg.norm(vs) < 1e-6 * max(1.0, np.abs(offs).max()) or np.linalg.norm(vt) < 1e-6:
                todo.extend(mapped_kids(c))  # a zero-length bone: look past it
                continue
            vs, vt = vs / np.linalg.norm(vs), vt / np.linalg.norm(vt)
            if sk.names[j] in smap.keep_pitch:  # the shared heading at the seed's angle to the floor
                h = vt * [1.0, 0.0, 1.0]
                vt = h / np.linalg.norm(h) * np.sqrt(max(0.0, 1.0 - vs[1] ** 2)) + [0.0, vs[1], 0.0]
            src_v.append(vs)
            dst_v.append(vt)
        b[j] = (_align(src_v, dst_v) if src_v else np.eye(3)) @ g0
    return b


def standing_seed(motion: Motion, anchor: str, forward_axis: int = 2) -> dict:
    """A seed for `SourceMap.seed` from a walking motion: per joint, the mean global rotation over the frames
    after turning each frame to face +Z in a Y-up world (by the `anchor` joint's local `forward_axis`), as
    (w, x, y, z) quaternions rounded to 4 decimals."""
    grot = _global_rotations(motion.skeleton, motion.lrot)
    w = up_to_y(motion.up_axis)
    grot = w @ grot
    a = motion.skeleton.names.index(anchor)
    face = rot.facing_rotation(grot[:, a], rot.CANONICAL_UP, forward_axis)  # (T, 3, 3) world -> facing +Z
    mean = rot.nearest_rotation((face[:, None] @ grot).mean(0))
    q = rot.matrix_to_quat(mean)
    return {n: tuple(float(round(v, 4)) for v in q[i]) for i, n in enumerate(motion.skeleton.names)}


# --- retargeting ----------------------------------------------------------------------------------------------------


def leg_length(sk: Skeleton, smap: SourceMap | None = None) -> float:
    """Hip-to-knee plus knee-to-ankle, the mean of both legs, in the skeleton's own units."""
    smap = smap or source_of(sk)
    offs = _offsets(sk, smap)
    inv = {t: s for s, t in smap.joints.items()}
    pos = _positions(sk, offs, rest_alignment(sk, smap))
    total = 0.0
    for hip, knee, ankle in _LEGS:
        h, k, a = (pos[sk.names.index(inv[n])] for n in (hip, knee, ankle))
        total += np.linalg.norm(k - h) + np.linalg.norm(a - k)
    return total / 2.0


def _pairs(src: Skeleton, smap: SourceMap, dst: Skeleton, dmap: SourceMap) -> dict[int, int]:
    """target joint index -> source joint index."""
    if smap.name == dmap.name:  # the same family of skeletons: every joint by name
        return {dst.names.index(n): src.names.index(n) for n in dst.names if n in src.names}
    s_of = {t: src.names.index(s) for s, t in smap.joints.items() if s in src.names}
    return {dst.names.index(d): s_of[t] for d, t in dmap.joints.items() if t in s_of and d in dst.names}


def anchor(sk: Skeleton, smap: SourceMap | None = None) -> int:
    """The index in sk of the joint that maps to the shared body's root (the one the trajectory is scaled on);
    smap: sk's joint map, default the one its joint names choose (source_of)."""
    smap = smap or source_of(sk)
    inv = {t: s for s, t in smap.joints.items()}
    return sk.names.index(inv[SHARED_ROOT])


def retarget(motion: Motion, target: Skeleton | None = None, up_axis: int | None = None,
             unmapped: np.ndarray | None = None) -> Motion:
    """The motion on another skeleton: the shared body by default (Y-up, centimetres), or any skeleton a joint map
    fits (a CMU, Bandai or SMPL skeleton, for the way back). up_axis: the result's up axis; default Y for the
    shared body, else the target family's usual one (Z for SMPL); the input's is motion.up_axis (set from the
    dataset spec on loading). Lengths: the result is in the target skeleton's units (the shared body: cm); the
    source's units enter through its skeleton (read a BVH with the dataset's unit_cm). Per-joint animated
    translations (Bandai's constant ones) are not carried: the result uses the target's offsets, its root
    translation carrying the trajectory. Frame rate and `source` are kept; source["retarget"] records the maps
    and the leg-length ratio. unmapped (T, J_target, 3, 3): local rotations for the target joints no source joint
    maps onto (the way back to a CMU skeleton's fingers, say); default their rest pose."""
    target = target if target is not None else shared_body()
    src = motion.skeleton
    smap, dmap = source_of(src), source_of(target)
    out_up = (SHARED_UP_AXIS if dmap is _SHARED_MAP else dmap.up_axis) if up_axis is None else up_axis
    b_src, b_dst = rest_alignment(src, smap), rest_alignment(target, dmap)
    pairs = _pairs(src, smap, target, dmap)
    m = up_to_y(out_up).T @ up_to_y(motion.up_axis)  # source world -> target world
    gs = _global_rotations(src, motion.lrot)
    t_n = motion.n_frames
    gt = np.empty((t_n, target.n_joints, 3, 3))
    for k, p in enumerate(target.parents):
        if k in pairs:
            s = pairs[k]
            gt[:, k] = m @ gs[:, s] @ (b_src[s].T @ b_dst[k])
        elif unmapped is not None:  # no source: the rotation the caller keeps for it
            gt[:, k] = (gt[:, p] if p >= 0 else np.eye(3)) @ unmapped[:, k]
        else:  # no source: the rest pose relative to the parent
            gt[:, k] = (m if p < 0 else gt[:, p]) @ ((np.eye(3) if p < 0 else b_dst[p].T) @ b_dst[k])
    lrot = _local_rotations(target, gt)

    # root trajectory: the joint on the shared Hips, scaled by the leg-length ratio about the world origin
    a_s, a_t = anchor(src, smap), anchor(target, dmap)
    if a_s == 0:
        ps = motion.root_pos
    elif src.offsets_known:
        ps = motion.positions()[:, a_s]
    else:
        raise RetargetError("the source skeleton has no offsets and its trajectory joint is not the root")
    legs = leg_length(src, smap)
    if not (np.isfinite(legs) and legs > 1e-9 * max(1.0, float(np.abs(_offsets(src, smap)).max(initial=0.0)))):
        raise RetargetError("the skeleton's legs have no length (hip, knee and ankle joints at one point: are its "
                            "OFFSETs all zero?), so its trajectory cannot be scaled to another body")
    ratio = leg_length(target, dmap) / legs
    pt = (ps @ m.T) * ratio
    if a_t == 0:
        root = pt
    else:
        t_offs = _offsets(target, dmap)
        _, q = forward_kinematics(replace(target, offsets=t_offs, offsets_known=True), lrot, np.zeros((t_n, 3)))
        root = pt - q[:, a_t]
    source = dict(motion.source)
    source["retarget"] = {"from": smap.name, "to": dmap.name, "leg_ratio": float(ratio)}
    return Motion(lrot=lrot, root_pos=root, fps=motion.fps, skeleton=target, source=source, up_axis=out_up)


def to_shared(motion: Motion) -> Motion:
    """retarget(motion) onto the shared body."""
    return retarget(motion)


# --- figure -------------------------------------------------------------------------------------------------------


def figure_side_by_side(motions: dict, path, seconds: float = 1.0, panels: int = 5, fps: float = 30.0,
                        backend: str = "auto", panel_size: tuple[int, int] = (400, 480)):
    """A PNG of walks on the shared body, one row per walk (`motions` maps a label to a Motion), each retargeted,
    resampled to `fps`, turned to face +Z at its first frame and started at the origin, so the rows compare like
    with like: `panels` poses evenly over the first `seconds`, the same camera in every row. Returns the path."""
    import tempfile
    from pathlib import Path

    import imageio.v3 as iio

    from .atomic import atomic_path
    from .motion import resample
    from .viz.poses import Layer, pose_strip

    colors = ["model", "slerp", "sample", "reference"]
    step = seconds * fps / max(panels - 1, 1)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, (label, mo) in enumerate(motions.items()):
            sh = retarget(resample(mo, fps))
            face = rot.facing_rotation(sh.lrot[0, 0], SHARED_UP_AXIS, SHARED_FORWARD_AXIS)  # first frame faces +Z
            gpos = (sh.positions() - sh.root_pos[0] * [1.0, 0.0, 1.0]) @ face.T
            frames = [min(int(round(k * step)), sh.n_frames - 1) for k in range(panels)]
            title = f"{label}: every {step / fps:.2f} s, {fps:g} fps, shared body"
            f = pose_strip(Layer(gpos, sh.skeleton.bones(), colors[i % len(colors)], label), frames,
                           Path(tmp) / f"row{i}.png", cols=panels, up="y", unit_cm=1.0, title=title,
                           backend=backend, panel_size=panel_size, heading=np.array([0.0, 0.0, 1.0]))
            rows.append(iio.imread(f)[..., :3])
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0)), constant_values=255) for r in rows]
    path = Path(path)
    with atomic_path(path) as out:
        iio.imwrite(out, np.concatenate(rows, axis=0), extension=".png")
    return path
