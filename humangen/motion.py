"""Motion: the array form every reader produces and every later stage consumes."""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import hashlib

import numpy as np

from . import rotations as rot
from .skeleton import Skeleton, forward_kinematics


@dataclass
class Motion:
    """lrot (T, J, 3, 3) local rotations (root: global orientation); root_pos (T, 3) in skeleton units;
    joint_trans: optional (T, J, 3) per-frame local translations for files that animate every joint's position;
    source: where it came from (path, trial id, subject, ...); up_axis: the world's up axis (0 x, 1 y, 2 z), set
    from the dataset spec when loaded, so every consumer of a motion alone (metrics, fills, drawing) knows it."""

    lrot: np.ndarray
    root_pos: np.ndarray
    fps: float
    skeleton: Skeleton
    joint_trans: np.ndarray | None = None
    source: dict = field(default_factory=dict)
    up_axis: int = 1

    def __post_init__(self):
        t, j = self.lrot.shape[:2]
        if self.lrot.shape != (t, j, 3, 3) or j != self.skeleton.n_joints:
            raise ValueError(f"motion: lrot {self.lrot.shape} does not fit a skeleton of {self.skeleton.n_joints}")
        if self.root_pos.shape != (t, 3):
            raise ValueError(f"motion: root_pos {self.root_pos.shape}, expected ({t}, 3)")
        if self.up_axis not in (0, 1, 2):
            raise ValueError(f"motion: up_axis must be 0, 1 or 2, got {self.up_axis!r}")

    @property
    def n_frames(self) -> int:
        return self.lrot.shape[0]

    @property
    def duration(self) -> float:
        return self.n_frames / self.fps

    @property
    def name(self) -> str:
        return str(self.source.get("trial", self.source.get("path", "motion")))

    def __getitem__(self, frames) -> "Motion":
        """Slice frames: motion[10:50]."""
        if not isinstance(frames, slice):
            raise TypeError("Motion supports slicing by frames only, e.g. motion[10:50]")
        jt = None if self.joint_trans is None else self.joint_trans[frames]
        return replace(self, lrot=self.lrot[frames], root_pos=self.root_pos[frames], joint_trans=jt)

    def copy(self) -> "Motion":
        jt = None if self.joint_trans is None else self.joint_trans.copy()
        return replace(self, lrot=self.lrot.copy(), root_pos=self.root_pos.copy(), joint_trans=jt,
                       source=dict(self.source))

    def global_(self) -> tuple[np.ndarray, np.ndarray]:
        """grot (T, J, 3, 3), gpos (T, J, 3) by forward kinematics, read-only.

        Memoised on the arrays' contents: the evaluation asks for the same crop's FK about a dozen times (one per
        metric), and a content key stays right if someone edits the arrays in place afterwards.
        """
        h = hashlib.blake2b(self.lrot.tobytes(), digest_size=16)
        h.update(self.root_pos.tobytes())
        if self.joint_trans is not None:
            h.update(self.joint_trans.tobytes())
        key = (h.digest(), id(self.skeleton), self.skeleton.offsets.tobytes())
        cached = self.__dict__.get("_fk")
        if cached is not None and cached[0] == key:
            return cached[1]
        grot, gpos = forward_kinematics(self.skeleton, self.lrot, self.root_pos, self._trans())
        grot.setflags(write=False)
        gpos.setflags(write=False)
        self.__dict__["_fk"] = (key, (grot, gpos))
        return grot, gpos

    def positions(self) -> np.ndarray:
        """Global joint positions (T, J, 3) in skeleton units."""
        return self.global_()[1]

    def _trans(self):
        if self.joint_trans is None:
            return None
        jt = self.joint_trans.copy()
        jt[:, 0] = self.root_pos
        return jt


def resample(motion: Motion, fps: float) -> Motion:
    """The motion at another frame rate, over the same time span: frame k of the result is time k / fps, SLERP of
    the local rotations and lerp of the translations between the two nearest frames (exact where times meet)."""
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"resample: fps must be a positive number, got {fps!r}")
    if np.isclose(fps, motion.fps):
        return motion.copy()
    lr, rp, tr = time_warp(motion.lrot, motion.root_pos, motion.joint_trans, motion.fps / fps)
    return replace(motion, lrot=lr, root_pos=rp, joint_trans=tr, fps=float(fps), source=dict(motion.source))


def splice(ref: Motion, filled: Motion, gaps) -> Motion:
    """The reference with only the frames strictly inside each gap (a, b) taken from `filled`."""
    out = ref.copy()
    for a, b in gaps:
        sl = slice(a + 1, b)
        out.lrot[sl] = filled.lrot[sl]
        out.root_pos[sl] = filled.root_pos[sl]
        if out.joint_trans is not None:
            out.joint_trans[sl] = filled.joint_trans[sl]
    return out


# --- array transforms (training augmentation) ----------------------------------------------------------------------


def mirror_motion(lrot, root, trans, perm, lat: int, world_axis: int):
    """Reflect a motion left/right: L'_j = M L_twin(j) M in the joints' frames, the root's also reflected in the
    world (M_w). Joint offsets stay (the rest skeletons here are nearly symmetric)."""
    m_l = np.diag([-1.0 if a == lat else 1.0 for a in range(3)])
    m_w = np.diag([-1.0 if a == world_axis else 1.0 for a in range(3)])
    out = m_l @ lrot[:, perm] @ m_l  # (T, J, 3, 3)
    out[:, 0] = m_w @ lrot[:, 0] @ m_l
    r = root @ m_w
    tr = None
    if trans is not None:
        tr = trans[:, perm] @ m_l
        tr[:, 0] = trans[:, 0] @ m_w
    return out, r, tr


def known_frames(motion: Motion) -> np.ndarray:
    """(T,) True where a frame's rotations and translations are all finite (an unseen frame is NaN)."""
    ok = np.isfinite(motion.lrot).all(axis=(1, 2, 3)) & np.isfinite(motion.root_pos).all(axis=1)
    if motion.joint_trans is not None:
        ok &= np.isfinite(motion.joint_trans).all(axis=(1, 2))
    return ok


def bridge_unknown(motion: Motion) -> Motion:
    """The motion with every unknown (non-finite) frame SLERPed (translations lerped) between the nearest known
    frames, held beyond the first and last: for code that cannot take NaN (resampling, retargeting), reading only
    what is known. A motion with no known frame is an error."""
    ok = known_frames(motion)
    if ok.all():
        return motion
    k = np.flatnonzero(ok)
    if not k.size:
        raise ValueError(f"{motion.name}: no known frame (every frame has NaN)")
    t = np.flatnonzero(~ok)
    j = np.searchsorted(k, t)
    k0, k1 = k[np.clip(j - 1, 0, k.size - 1)], k[np.clip(j, 0, k.size - 1)]
    u = np.where(k1 > k0, (t - k0) / np.maximum(k1 - k0, 1), 0.0)
    out = motion.copy()
    out.lrot[t] = rot.slerp_pairs(motion.lrot[k0], motion.lrot[k1], u)
    out.root_pos[t] = (1 - u[:, None]) * motion.root_pos[k0] + u[:, None] * motion.root_pos[k1]
    if out.joint_trans is not None:
        out.joint_trans[t] = ((1 - u[:, None, None]) * motion.joint_trans[k0]
                              + u[:, None, None] * motion.joint_trans[k1])
    return out


def time_warp(lrot, root, trans, speed: float):
    """Resample a motion `speed` times faster (same fps): SLERP between the two nearest frames, lerp for
    translations. Walking faster is not only walking in fast-forward, but cadence is what a gap must guess."""
    if speed == 1.0:
        return lrot, root, trans
    t = np.arange(0.0, len(lrot) - 1 + 1e-9, speed)
    # snap times within float noise of a frame onto it, so an exact ratio reproduces the frames exactly
    t = np.where(np.abs(t - np.rint(t)) < 1e-9, np.rint(t), t)
    i0 = np.clip(np.floor(t).astype(int), 0, max(len(lrot) - 2, 0))
    u = t - i0
    lr = rot.slerp_pairs(lrot[i0], lrot[i0 + 1], u)
    rp = (1 - u[:, None]) * root[i0] + u[:, None] * root[i0 + 1]
    tr = None if trans is None else (1 - u[:, None, None]) * trans[i0] + u[:, None, None] * trans[i0 + 1]
    return lr, rp, tr
