"""Skeleton (names, parents, offsets) and forward kinematics."""
from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Skeleton:
    """A joint tree in parent-before-child order.

    names: J joint names; parents: (J,) int, -1 for the root; offsets: (J, 3) rest translation from the parent,
    in the file's length unit. end_sites maps a joint index to the offset of its BVH End Site (kept for writing
    and drawing). channels: per joint, the BVH channel names in file order (kept so a written file matches the
    read one); None for skeletons from other formats. unit_cm: centimetres per length unit (CMU BVH: 5.644).
    """

    names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    end_sites: dict[int, np.ndarray] = field(default_factory=dict)
    channels: list[list[str]] | None = None
    unit_cm: float = 1.0
    offsets_known: bool = True  # False for AMASS without a body model: rotations only, no positions

    def __post_init__(self):
        self.parents = np.asarray(self.parents, dtype=np.int64)
        self.offsets = np.asarray(self.offsets, dtype=np.float64).reshape(-1, 3)
        j = len(self.names)
        if self.parents.shape != (j,) or self.offsets.shape != (j, 3):
            raise ValueError(f"skeleton: {j} names, parents {self.parents.shape}, offsets {self.offsets.shape}")
        if self.parents[0] != -1 or any(p >= i for i, p in enumerate(self.parents) if i > 0):
            raise ValueError("skeleton: joints must be ordered parent before child with the root first")

    @property
    def n_joints(self) -> int:
        return len(self.names)

    def index(self, names) -> list[int]:
        """Indices of joint names; a clear error names what is missing."""
        missing = [n for n in names if n not in self.names]
        if missing:
            raise KeyError(f"joints not in skeleton: {missing}; skeleton has {self.names}")
        return [self.names.index(n) for n in names]

    def children(self, j: int) -> list[int]:
        return [i for i, p in enumerate(self.parents) if p == j]

    def bones(self) -> list[tuple[int, int]]:
        """(parent, child) index pairs, for drawing."""
        return [(int(p), i) for i, p in enumerate(self.parents) if p >= 0]

    def matches(self, other: "Skeleton") -> bool:
        return self.names == other.names and np.array_equal(self.parents, other.parents)

    def signature(self) -> dict:
        """Names and parents as plain values: what a trained model records of the skeleton it fits."""
        return {"names": list(self.names), "parents": [int(p) for p in self.parents]}


# (pattern, replacement), first match wins: CMU (LeftArm, LHipJoint, LThumb), SMPL (left_knee), Blender (Arm.L).
_SWAPS = [(r"Left", "Right"), (r"Right", "Left"), (r"left", "right"), (r"right", "left"),
          (r"^L(?=[A-Z_])", "R"), (r"^R(?=[A-Z_])", "L"), (r"^l_", "r_"), (r"^r_", "l_"), (r"_L$", "_R"),
          (r"_R$", "_L"), (r"_l$", "_r"), (r"_r$", "_l"), (r"\.L$", ".R"), (r"\.R$", ".L")]


def mirror_permutation(names: list[str]) -> list[int] | None:
    """Index of each joint's left/right twin (itself for centre joints); None if the names do not pair up."""
    perm = []
    for n in names:
        twin = next((re.sub(pat, rep, n, count=1) for pat, rep in _SWAPS if re.search(pat, n)), n)
        if twin not in names:
            return None
        perm.append(names.index(twin))
    if sorted(perm) != list(range(len(names))) or all(p == i for i, p in enumerate(perm)):
        return None
    return perm


def lateral_axis(offsets: np.ndarray, perm: list[int]) -> int:
    """The skeleton's left-right axis: along it twin joints' rest offsets differ most."""
    pairs = [(i, p) for i, p in enumerate(perm) if p != i]
    d = np.abs(np.stack([offsets[i] - offsets[p] for i, p in pairs])).sum(0)
    return int(np.argmax(d))


def forward_kinematics(skeleton: Skeleton, lrot: np.ndarray, root_pos: np.ndarray,
                       joint_trans: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Local rotations to global ones and global joint positions.

    lrot: (T, J, 3, 3) local rotations; root_pos: (T, 3); joint_trans: optional (T, J, 3) per-frame local
    translations (BVH files with position channels on every joint), replacing the offsets.
    Returns grot (T, J, 3, 3), gpos (T, J, 3).
    """
    if not skeleton.offsets_known:
        raise ValueError("this skeleton has no joint offsets (an AMASS file read without an SMPL-H body model): "
                         "joint positions need them; pass body_model= to the AMASS reader")
    lrot = np.asarray(lrot)
    t, j = lrot.shape[:2]
    grot = np.empty_like(lrot)
    gpos = np.empty((t, j, 3), dtype=lrot.dtype)
    lpos = joint_trans if joint_trans is not None else np.broadcast_to(skeleton.offsets, (t, j, 3))
    for i, p in enumerate(skeleton.parents):
        if p < 0:
            grot[:, i] = lrot[:, i]
            gpos[:, i] = root_pos if joint_trans is None else joint_trans[:, i]
        else:
            grot[:, i] = grot[:, p] @ lrot[:, i]
            gpos[:, i] = gpos[:, p] + np.einsum("tab,tb->ta", grot[:, p], lpos[:, i])
    return grot, gpos


def forward_kinematics_torch(parents, offsets, lrot, root_pos):
    """Torch twin of `forward_kinematics` for losses: lrot (..., J, 3, 3), root_pos (..., 3), offsets (J, 3)."""
    import torch

    grot, gpos = [], []
    for i, p in enumerate(parents):
        if p < 0:
            grot.append(lrot[..., i, :, :])
            gpos.append(root_pos)
        else:
            grot.append(grot[p] @ lrot[..., i, :, :])
            gpos.append(gpos[p] + (grot[p] @ offsets[i].unsqueeze(-1)).squeeze(-1))
    return torch.stack(grot, dim=-3), torch.stack(gpos, dim=-2)
