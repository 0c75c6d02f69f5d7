"""Motion matching for long gaps: fill a gap with a real stretch of walking from a database of training motion,
bent to meet both keyframes, and blend it with the in-betweener.

Why (issue 19, Table 24): at 4 s the in-betweener takes fewer than half the reference's steps, since a regressor
averages over the step phase. A stretch copied from real walking takes whole steps; matching its start pose, end
pose, the root's displacement and turn over the gap picks one whose step count and phase fit both ends.

- MotionDatabase: motions on one body (the shared body of humangen.retarget, at one frame rate), and their
  mirror images, as per-frame descriptors in each frame's own heading: joint positions about the root (cm) and
  their velocities (cm per frame).
- MatchFill: per gap, the k candidates (start, length) with the lowest cost, over lengths of the gap x WARPS
  (time-warped, then resampled to the gap); cost = start-pose + end-pose distance (+ start velocity when the frame
  before the keyframe is known) + root displacement and turn mismatch + a warp penalty. Each candidate is turned
  and moved onto keyframe a, its rotations corrected by a rotation that SLERPs from (keyframe a x candidate start
  inverse) to (keyframe b x candidate end inverse), its root path by the end's offset, linearly; the k
  candidates' rotations are averaged (chordal mean, nearest rotation), their roots too. The cost weights were set
  once by hand, before any validation score was seen; only k, the blend and root weights and the pieces are
  chosen on validation.
- BlendFill: per gap, SLERP from the first fill's rotations to the second's by a weight interpolated in log gap
  length from a table chosen on validation (0: the first fill alone), roots lerped; then, by a second table chosen
  on validation after the first, the root's horizontal path lerped toward the keyframes' straight line.
- SplitFill: coarse to fine, a third stage chosen on validation: a fill's frames at evenly spaced points inside a
  long gap become keyframes, and the same fill fills the shorter pieces between them.

Nothing here trains; the database is data. `save`/`load` keep a database with its chosen k and tables in one
.npz (no pickle), which `humangen inpaint` uses beside its default model.
"""
from __future__ import annotations

import hashlib
import json
import zipfile
from pathlib import Path

import numpy as np

from . import rotations as rot
from .atomic import atomic_path
from .fills import check_gaps, gap_frames
from .motion import Motion, mirror_motion
from .skeleton import Skeleton, forward_kinematics, lateral_axis, mirror_permutation

WARPS = (0.8, 0.9, 1.0, 1.1, 1.25)  # candidate lengths / the gap's
# cost weights (set by hand, see the module docstring): pose terms are mean squared cm over the joints' coordinates
W_VEL = 30.0  # start velocity, per (cm per frame)^2
W_TURN = 100.0  # per rad^2 of turn mismatch
W_WARP = 50.0  # per log(warp)^2
FORMAT = "humangen-match-1"


def _heading_descriptors(sk: Skeleton, lrot: np.ndarray, root: np.ndarray, up: int, fwd: int):
    """H (T, 3, 3) world -> heading frame, rel (T, J*3) joint positions about the root in the heading frame (cm),
    gpos (T, J, 3) world positions (skeleton units)."""
    _, gpos = forward_kinematics(sk, lrot, root, None)
    H = rot.facing_rotation(lrot[:, 0], up, fwd)
    rel = np.einsum("tij,tkj->tki", H, gpos - root[:, None]) * sk.unit_cm
    return H, rel.reshape(len(rel), -1), gpos


def _yaw(R: np.ndarray) -> np.ndarray:
    """Turn angle about the canonical up (Y) of heading-to-heading rotations (..., 3, 3)."""
    return np.arctan2(R[..., 0, 2] - R[..., 2, 0], R[..., 0, 0] + R[..., 2, 2])


class MotionDatabase:
    """Training motion on one skeleton and frame rate, concatenated: lrot (N, J, 3, 3), root (N, 3), clip (N,)
    and the descriptors H (N, 3, 3), rel (N, J*3), vel (N, J*3); `mirror` adds every motion's mirror image."""

    def __init__(self, motions: list[Motion], forward_axis: int, mirror: bool = True, names: list[str] | None = None):
        if not motions:
            raise ValueError("motion matching needs at least one motion in its database")
        m0 = motions[0]
        names = list(names or [m.name for m in motions])
        if len(names) != len(motions):
            raise ValueError(f"motion matching: {len(names)} names for {len(motions)} motions")
        for name, m in zip(names, motions):
            if m.skeleton.signature() != m0.skeleton.signature():
                raise ValueError(f"motion matching: {name} is on another skeleton than {names[0]} (retarget "
                                 "every motion onto one body first)")
            if abs(m.fps - m0.fps) > 1e-6 or m.up_axis != m0.up_axis:
                raise ValueError(f"motion matching: {name} is at {m.fps:g} fps / up axis {m.up_axis}, the database "
                                 f"at {m0.fps:g} fps / up axis {m0.up_axis}")
            if not (np.isfinite(m.lrot).all() and np.isfinite(m.root_pos).all()):
                raise ValueError(f"motion matching: {name} has non-finite frames")
        # kept as float32 quaternions and roots (save's file), so a database read back is this one bit for bit
        originals = [(rot.matrix_to_quat(m.lrot).astype(np.float32), m.root_pos.astype(np.float32)) for m in motions]
        self._setup(m0.skeleton, m0.fps, m0.up_axis, forward_axis, originals, mirror, names)

    @classmethod
    def from_arrays(cls, skeleton: Skeleton, fps: float, up: int, forward_axis: int, originals, mirror: bool,
                    names: list[str]) -> "MotionDatabase":
        """originals: per motion (quaternions (T, J, 4) float32, roots (T, 3) float32), as save writes them."""
        db = cls.__new__(cls)
        db._setup(skeleton, fps, up, forward_axis, originals, mirror, names)
        return db

    def _setup(self, skeleton, fps, up, fwd, originals, mirror, names) -> None:
        self.skeleton, self.fps, self.up, self.fwd = skeleton, float(fps), int(up), int(fwd)
        self.names = list(names)
        perm = mirror_permutation(skeleton.names) if mirror else None
        self.mirror = perm is not None  # joint names with no left/right pairs: no mirror images, and it says so
        lat = lateral_axis(skeleton.offsets, perm) if perm is not None else None
        world_axis = lat if lat not in (None, self.up) else next(a for a in range(3) if a != self.up)
        quats, roots = [], []
        for q, r in originals:
            quats.append(q)
            roots.append(r)
            if perm is not None:
                l2, r2, _ = mirror_motion(rot.quat_to_matrix(q.astype(np.float64)), r.astype(np.float64), None, perm,
                                          lat, world_axis)
                quats.append(rot.matrix_to_quat(l2).astype(np.float32))
                roots.append(r2.astype(np.float32))
        self.quat = np.concatenate(quats)
        self.lrot = rot.quat_to_matrix(self.quat.astype(np.float64))
        self.root = np.concatenate(roots).astype(np.float64)
        self.clip = np.concatenate([np.full(len(q), i) for i, q in enumerate(quats)])
        self.H, self.rel, gpos = _heading_descriptors(self.skeleton, self.lrot, self.root, self.up, self.fwd)
        vel = np.zeros_like(gpos)
        vel[1:] = np.einsum("tij,tkj->tki", self.H[1:], gpos[1:] - gpos[:-1]) * self.skeleton.unit_cm
        first = np.r_[True, self.clip[1:] != self.clip[:-1]]
        vel[first] = vel[np.minimum(np.flatnonzero(first) + 1, len(vel) - 1)]  # a clip's first frame: its second's
        self.vel = vel.reshape(len(vel), -1)
        self._starts: dict[int, np.ndarray] = {}

    @property
    def n_frames(self) -> int:
        return len(self.lrot)

    def digest(self) -> str:
        h = hashlib.blake2b(digest_size=10)
        for a in (self.lrot, self.root, self.clip):
            h.update(np.ascontiguousarray(a).tobytes())
        h.update(json.dumps([self.skeleton.signature(), self.fps, self.up, self.fwd], default=str).encode())
        h.update(np.ascontiguousarray(self.skeleton.offsets, dtype=np.float64).tobytes())
        return h.hexdigest()

    def starts(self, length: int) -> np.ndarray:
        """Frames s where s .. s + length lie in one clip."""
        if length not in self._starts:
            n = self.n_frames - length
            s = np.arange(max(n, 0))
            self._starts[length] = s[self.clip[s] == self.clip[s + length]]
        return self._starts[length]


class MatchFill:
    """`fill(motion, gaps, root="lerp") -> Motion` by motion matching (module docstring); the motion must be on the
    database's skeleton (wrap in fills.RetargetedFill for another), at any frame rate."""

    name = "motion matching"

    def __init__(self, db: MotionDatabase, k: int = 8, warps=WARPS):
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
            raise ValueError(f"k must be an integer >= 1, got {k!r}")
        self.db, self.k, self.warps = db, int(k), tuple(float(w) for w in warps)

    def key(self) -> dict:
        return {"db": self.db.digest(), "k": self.k, "warps": list(self.warps),
                "weights": [W_VEL, W_TURN, W_WARP]}

    def candidates(self, qa, qb, va, disp, turn, length: float) -> list[tuple[int, int]]:
        """The k best (start, candidate length in database frames) for a gap of `length` database frames."""
        db = self.db
        costs, starts, lens = [], [], []
        # the pose and velocity terms depend on one frame each: computed once over the database (F,), then read at
        # every candidate length's starts and ends (the same numbers as per length, a fifth of the work)
        pose_a, pose_b = ((db.rel - qa) ** 2).mean(1), ((db.rel - qb) ** 2).mean(1)
        vel = W_VEL * ((db.vel - va) ** 2).mean(1) if va is not None else None
        # each candidate length once: short gaps round several warps to one length, which would repeat candidates
        for lc in sorted({max(2, int(round(length * w))) for w in self.warps}):
            s = db.starts(lc)
            if not s.size:
                continue
            e = s + lc
            c = pose_a[s] + pose_b[e]
            if vel is not None:
                c += vel[s]
            hs, he = db.H[s], db.H[e]
            d = np.einsum("sij,sj->si", hs, db.root[e] - db.root[s]) * db.skeleton.unit_cm
            d[:, rot.CANONICAL_UP] = 0.0
            c += ((d - disp) ** 2).sum(1) / max(length, 1.0)

            def dot(i, k):  # entry (i, k) of H[e] H[s]^T: _yaw reads four of the nine, each the same three-term sum
                return np.einsum("sj,sj->s", he[:, i], hs[:, k])

            dy = np.arctan2(dot(0, 2) - dot(2, 0), dot(0, 0) + dot(2, 2)) - turn
            c += W_TURN * np.angle(np.exp(1j * dy)) ** 2 + W_WARP * np.log(lc / length) ** 2
            costs.append(c)
            starts.append(s)
            lens.append(np.full(s.size, lc))
        if not costs:
            raise ValueError(f"motion matching: no database clip holds {int(round(length * min(self.warps)))} frames "
                             f"(the gap at the database's {db.fps:g} fps)")
        c, s, lc = np.concatenate(costs), np.concatenate(starts), np.concatenate(lens)
        # the k lowest, ties by position: a stable sort of all the costs, read from the few at or below the k-th
        idx = np.flatnonzero(c <= np.partition(c, self.k - 1)[self.k - 1]) if c.size > self.k else np.arange(c.size)
        best = idx[np.argsort(c[idx], kind="stable")][:self.k]
        return [(int(s[i]), int(lc[i])) for i in best]

    def _segment(self, s: int, lc: int, n: int):
        """Database frames s .. s + lc resampled to n + 1 frames: lrot (n+1, J, 3, 3), root (n+1, 3)."""
        db = self.db
        u = np.arange(n + 1) * (lc / n)
        i0 = np.minimum(np.floor(u).astype(int), lc - 1)
        f = u - i0
        j = db.lrot.shape[1]
        lr = rot.slerp_pairs(db.lrot[s + i0].reshape(-1, 3, 3), db.lrot[s + i0 + 1].reshape(-1, 3, 3),
                             np.repeat(f, j)).reshape(n + 1, j, 3, 3)
        root = (1 - f)[:, None] * db.root[s + i0] + f[:, None] * db.root[s + i0 + 1]
        return lr, root

    def __call__(self, motion: Motion, gaps, root: str = "lerp") -> Motion:
        check_gaps(motion.n_frames, gaps)
        if root != "lerp":  # the root's path is matching's own, between the keyframes' positions
            raise ValueError(f"motion matching fills the root's path itself: root must be 'lerp', got {root!r}")
        db = self.db
        if motion.skeleton.signature() != db.skeleton.signature():
            raise ValueError("motion matching: the motion is not on the database's skeleton (wrap the fill in "
                             "fills.RetargetedFill)")
        out = motion.copy()
        missing = np.zeros(motion.n_frames, dtype=bool)
        for a, b in gaps:
            missing[a + 1:b] = True
        for a, b in gaps:
            for f in (a, b):
                if not (np.isfinite(motion.lrot[f]).all() and np.isfinite(motion.root_pos[f]).all()):
                    raise ValueError(f"motion matching: keyframe {f} of {motion.name} is not known (NaN)")
            if b - a >= 2:
                self._fill(motion, out, a, b, missing)
        return out

    def _fill(self, motion: Motion, out: Motion, a: int, b: int, missing: np.ndarray) -> None:
        db = self.db
        sk, up, unit = motion.skeleton, motion.up_axis, motion.skeleton.unit_cm
        rate = db.fps / motion.fps  # database frames per motion frame
        n = b - a
        H, rel, _ = _heading_descriptors(sk, motion.lrot[[a, b]], motion.root_pos[[a, b]], up, db.fwd)
        va = None  # the start velocity, from frame a - 1 when the caller knows it (not hidden, not in a gap)
        if a >= 1 and not missing[a - 1] and np.isfinite(motion.lrot[a - 1]).all() \
                and np.isfinite(motion.root_pos[a - 1]).all():
            Hp, _, gp = _heading_descriptors(sk, motion.lrot[[a - 1, a]], motion.root_pos[[a - 1, a]], up, db.fwd)
            va = (np.einsum("ij,kj->ki", Hp[1], gp[1] - gp[0]) * unit).reshape(-1) / rate
        disp = H[0] @ (motion.root_pos[b] - motion.root_pos[a]) * unit
        disp[rot.CANONICAL_UP] = 0.0
        turn = _yaw(H[1] @ H[0].T)
        tt = np.arange(n + 1) / n
        j = motion.lrot.shape[1]

        def along(r0, r1, t):  # (..., 3, 3) x2 -> (len(t), ..., 3, 3): SLERP from r0 to r1
            shape = (len(t),) + r0.shape
            return rot.slerp_pairs(np.broadcast_to(r0, shape).reshape(-1, 3, 3),
                                   np.broadcast_to(r1, shape).reshape(-1, 3, 3),
                                   np.repeat(t, r0.size // 9)).reshape(shape)

        mats, roots = [], []
        for s, lc in self.candidates(rel[0], rel[1], va, disp, turn, n * rate):
            lr, croot = self._segment(s, lc, n)
            # joints below the root: their local rotations corrected on the left, from the mismatch at a to b's
            da = motion.lrot[a, 1:] @ np.swapaxes(lr[0, 1:], -1, -2)
            dbb = motion.lrot[b, 1:] @ np.swapaxes(lr[-1, 1:], -1, -2)
            new = lr.copy()
            new[:, 1:] = along(da, dbb, tt) @ lr[:, 1:]
            # the root: the candidate turned about up onto the motion's heading (at a, and at b: the turn between
            # them SLERPed, so the path turns with the body), the pose's remaining tilt corrected on the right
            ya, yb = H[0].T @ db.H[s], H[1].T @ db.H[s + lc]
            y = along(ya, yb, tt)  # (n+1, 3, 3)
            ra = (ya @ lr[0, 0]).T @ motion.lrot[a, 0]
            rb = (yb @ lr[-1, 0]).T @ motion.lrot[b, 0]
            new[:, 0] = y @ lr[:, 0] @ along(ra, rb, tt)
            mats.append(new)
            # the path: the candidate's steps, each turned by the turn at its middle, then its end moved onto b
            mid = along(ya, yb, (np.arange(n) + 0.5) / n)
            steps = np.einsum("tij,tj->ti", mid, np.diff(croot, axis=0))
            p = motion.root_pos[a] + np.concatenate([np.zeros((1, 3)), np.cumsum(steps, axis=0)])
            roots.append(p + tt[:, None] * (motion.root_pos[b] - p[-1]))
        lr = mats[0] if len(mats) == 1 else rot.nearest_rotation(np.mean(mats, axis=0))
        out.lrot[a + 1:b] = lr[1:-1]
        out.root_pos[a + 1:b] = np.mean(roots, axis=0)[1:-1]
        if out.joint_trans is not None:  # per-joint translations: lerped, as SLERP's
            out.joint_trans[a + 1:b] = ((1 - tt[1:-1, None, None]) * motion.joint_trans[a]
                                        + tt[1:-1, None, None] * motion.joint_trans[b])


def _check_table(table, what: str) -> list[tuple[float, float]]:
    """[(gap seconds, weight)] sorted by gap; anything else (not pairs, a gap not finite and > 0, a weight outside
    [0, 1], one gap twice) is an error naming the table."""
    try:
        table = sorted((float(g), float(w)) for g, w in table)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must hold (gap seconds, weight) pairs, got {table!r}") from None
    gaps = [g for g, _ in table]
    if any(not (np.isfinite(g) and g > 0) or not 0.0 <= w <= 1.0 for g, w in table) or len(set(gaps)) < len(gaps):
        raise ValueError(f"{what} must hold (gap seconds > 0, weight in [0, 1]) pairs, one per gap, got {table!r}")
    return table


def _interp_log(table, gap_s: float) -> float:
    g, w = zip(*table)
    return float(np.interp(np.log(gap_s), np.log(g), w))


class BlendFill:
    """Per gap, `second`'s rotations SLERPed onto `first`'s by a weight from `table` ([(gap seconds, weight)], a gap's
    seconds being its missing frames over the frame rate as in the evaluation's gap_s,
    interpolated in log gap length, clamped at its ends; 0 = first alone, 1 = second alone), roots lerped. Both
    fills see the same motion; the result keeps every known frame.

    root_table ([(gap seconds, weight)] the same way; empty: none): with root="lerp", the blended root's horizontal
    path is then lerped toward the straight line between the keyframes by that weight; its height (the bob of the
    steps the fills take) stays. Why (issue 19): Table 24 measures how much of a long gap's error is the root's
    horizontal path; the weight per gap is chosen on validation (pipeline.longgaps.root_choice).
    """

    def __init__(self, first, second, table, name: str | None = None, root_table=()):
        table = _check_table(table, "blend table")
        if not table:
            raise ValueError("blend table must hold at least one (gap seconds, weight) pair")
        self.first, self.second, self.table = first, second, table
        self.root_table = _check_table(root_table, "root table")
        self.name = name or "blend"
        if hasattr(first, "context"):
            self.context = first.context

    def weight(self, gap_s: float) -> float:
        return _interp_log(self.table, gap_s)

    def root_weight(self, gap_s: float) -> float:
        return _interp_log(self.root_table, gap_s) if self.root_table else 0.0

    def __call__(self, motion: Motion, gaps, root: str = "lerp") -> Motion:
        check_gaps(motion.n_frames, gaps)
        secs = [max(b - a - 1, 1) / motion.fps for a, b in gaps]  # missing frames, as gap_s counts
        ws = [self.weight(s) for s in secs]
        rs = [self.root_weight(s) if root == "lerp" else 0.0 for s in secs]  # root="true": the reference's
        one = self.first(motion, gaps, root)
        if not any(w > 0 for w in ws) and not any(r > 0 for r in rs):
            return one
        two = self.second(motion, gaps, root) if any(w > 0 for w in ws) else None
        out = one.copy()
        j = motion.skeleton.n_joints
        for (a, b), w, r in zip(gaps, ws, rs):
            if b - a < 2:
                continue
            f = slice(a + 1, b)
            n = b - a - 1
            if w > 0:
                out.lrot[f] = rot.slerp_pairs(one.lrot[f].reshape(-1, 3, 3), two.lrot[f].reshape(-1, 3, 3),
                                              np.full(n * j, w)).reshape(n, j, 3, 3)
                out.root_pos[f] = (1 - w) * one.root_pos[f] + w * two.root_pos[f]
                if out.joint_trans is not None:
                    out.joint_trans[f] = (1 - w) * one.joint_trans[f] + w * two.joint_trans[f]
            if r > 0:
                idx, ka, kb, t = gap_frames([(a, b)])
                straight = (1 - t[:, None]) * motion.root_pos[ka] + t[:, None] * motion.root_pos[kb]  # (n, 3)
                h = [k for k in range(3) if k != motion.up_axis]
                out.root_pos[np.ix_(idx, h)] = (1 - r) * out.root_pos[np.ix_(idx, h)] + r * straight[:, h]
        return out


def _check_pieces(table, what: str = "split table") -> list[tuple[float, int]]:
    """[(gap seconds, pieces)] sorted by gap; pieces an integer >= 1 (anything else is an error naming the table)."""
    def bad():
        return ValueError(f"{what} must hold (gap seconds > 0, pieces an integer >= 1) pairs, one per gap, got "
                          f"{table!r}")

    try:
        pairs = [(g, p) for g, p in table]
    except (TypeError, ValueError):
        raise bad() from None
    out = []
    for g, p in pairs:
        if isinstance(g, (bool, str)) or isinstance(p, (bool, str)):
            raise bad()
        try:
            g, p = float(g), float(p)
        except (TypeError, ValueError):
            raise bad() from None
        if not (np.isfinite(g) and g > 0 and p.is_integer() and p >= 1):
            raise bad()
        out.append((g, int(p)))
    if len({g for g, _ in out}) < len(out):
        raise bad()
    return sorted(out)


class SplitFill:
    """Coarse to fine: `fill` fills every gap; then, for a gap the table splits into p > 1 pieces, fill's frames at
    p - 1 evenly spaced points inside it are taken as keyframes and `fill` fills the p shorter gaps between them
    (each with what it does at that shorter length). Why (issue 19): the blend places whole steps over a long gap
    but averages them; the in-betweener is at its best on gaps a fraction as long, once both ends of one are known.

    table: [(gap seconds, pieces)], chosen on validation (pipeline.longgaps.split_choice); a gap shorter than its
    first entry is not split, any other takes the pieces of the entry nearest in log gap length; a gap is never cut
    into pieces with no frame of their own to fill. fps: the frame rate `fill` works at (an in-betweener resamples
    a motion to its model's): each cut snaps to the nearest frame that lies on a frame of that rate too (several
    may snap to one; none inside the gap: it stays whole); None: the motion's own.
    """

    def __init__(self, fill, table, name: str | None = None, fps: float | None = None):
        self.fill, self.table = fill, _check_pieces(table)
        if fps is not None and not (isinstance(fps, (int, float)) and not isinstance(fps, bool)
                                    and np.isfinite(fps) and fps > 0):
            raise ValueError(f"SplitFill: fps must be a positive number or None, got {fps!r}")
        self.fps = None if fps is None else float(fps)
        self.name = name or getattr(fill, "name", "split")
        if hasattr(fill, "context"):
            self.context = fill.context

    def pieces(self, gap_s: float) -> int:
        if not self.table or gap_s < self.table[0][0] * (1 - 1e-9):
            return 1
        g = np.log([g for g, _ in self.table])
        return self.table[int(np.argmin(np.abs(g - np.log(gap_s))))][1]

    def cuts(self, a: int, b: int, fps: float) -> list[int]:
        """Gap (a, b)'s ends and cut frames, in order (only a and b: not cut)."""
        n = b - a - 1  # missing frames, as gap_s counts them
        p = min(self.pieces(max(n, 1) / fps), (n + 1) // 2)  # each piece keeps a frame of its own to fill
        if p < 2:
            return [a, b]
        inner = np.arange(a + 2, b - 1)  # a cut leaves a frame to fill on either side
        if self.fps is not None and not np.isclose(self.fps, fps):
            on = inner * (self.fps / fps)
            inner = inner[np.abs(on - np.round(on)) < 1e-6]  # a frame of the fill's rate as well
        want = a + np.arange(1, p) * ((b - a) / p)
        if not inner.size:
            return [a, b]
        return [a, *sorted({int(inner[np.argmin(np.abs(inner - w))]) for w in want}), b]

    def __call__(self, motion: Motion, gaps, root: str = "lerp") -> Motion:
        check_gaps(motion.n_frames, gaps)
        one = self.fill(motion, gaps, root)
        sub = []
        for a, b in gaps:
            c = self.cuts(a, b, motion.fps)
            sub += list(zip(c[:-1], c[1:]))
        if len(sub) == len(gaps):
            return one
        # one call over every gap's pieces, so each piece's fill still sees the other gaps' frames as unknown; `one`
        # holds the coarse frames at the cuts
        return self.fill(one, sub, root)


class Memo:
    """A fill that remembers its last KEEP answers: the evaluation hands every method the same motion object, so
    blends of one fill at several weights compute it once. KEEP 4: longgaps.split_grid's three SplitFills each ask
    for one more motion (their cut one) between the calls on the original."""

    KEEP = 4

    def __init__(self, fill):
        self.inner = fill
        self._last: list = []  # [(motion, key, answer)], oldest first
        if hasattr(fill, "context"):
            self.context = fill.context

    def __call__(self, motion: Motion, gaps, root: str = "lerp") -> Motion:
        key = (tuple(map(tuple, gaps)), root)
        for m, k, answer in self._last:
            if m is motion and k == key:
                return answer.copy()
        answer = self.inner(motion, gaps, root)
        self._last = (self._last + [(motion, key, answer)])[-self.KEEP:]  # holds the motion: its id stays its own
        return answer.copy()


# --- one file: the database, its k and the blend table -----------------------------------------------------------


def model_digest(state_dict) -> str:
    """A digest of a model's weights: the file records the model its blend weights were chosen for."""
    h = hashlib.blake2b(digest_size=10)
    for k, v in sorted(state_dict.items()):
        h.update(k.encode())
        h.update(np.ascontiguousarray(v.detach().cpu().numpy() if hasattr(v, "detach") else v).tobytes())
    return h.hexdigest()


def save(path, db: MotionDatabase, k: int, table, meta: dict | None = None, root_table=(), split_table=()) -> Path:
    """Write db (its motions as stored, mirror images rebuilt on load), k, the blend table, the root table (see
    BlendFill), the split table (see SplitFill) and `meta` (under its own key: e.g. the model the tables were chosen
    for) to one .npz, atomically."""
    per = 2 if db.mirror else 1
    keep = db.clip % per == 0
    info = {"format": FORMAT, "skeleton": db.skeleton.signature(), "fps": db.fps, "up": db.up, "fwd": db.fwd,
            "mirror": db.mirror, "names": db.names, "k": int(k), "table": [list(map(float, r)) for r in table],
            "root_table": [list(map(float, r)) for r in root_table],
            "split_table": [[float(g), int(p)] for g, p in _check_pieces(split_table)],
            "frames": int(keep.sum()), "meta": dict(meta or {})}
    path = Path(path)
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as fh:  # numpy dates every member 1980: the same database, the same bytes (tested)
            np.savez_compressed(fh, quat=db.quat[keep], root=db.root[keep].astype(np.float32),
                                clip=db.clip[keep] // per,
                                info=np.frombuffer(json.dumps(info, default=str).encode(), dtype=np.uint8))
    return path


def load(path, skeleton: Skeleton) -> tuple[MotionDatabase, int, list, dict]:
    """(database, k, blend table, info) from save's file; skeleton: the body it was built on (its signature is
    checked); info["root_table"]: BlendFill's root table, info["split_table"]: SplitFill's table (each empty in a
    file written before it existed). A missing,
    damaged or inconsistent file is an error naming it and what is wrong."""
    import zlib

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: motion-matching database not found")
    try:
        with np.load(path, allow_pickle=False) as z:
            info = json.loads(bytes(z["info"]).decode())
            quat, root, clip = z["quat"], z["root"], z["clip"]
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, zlib.error, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: not a readable motion-matching database ({type(e).__name__}: {e})") from None

    def bad(what):
        return ValueError(f"{path}: not a motion-matching database of this body: {what}")

    if not isinstance(info, dict) or info.get("format") != FORMAT:
        raise bad(f"format {info.get('format') if isinstance(info, dict) else None!r}, expected {FORMAT!r}")
    need = ("skeleton", "fps", "up", "fwd", "mirror", "names", "k", "table", "frames")
    if missing := [key for key in need if key not in info]:
        raise bad(f"its header lacks {missing}")
    if json.dumps(info["skeleton"], default=str) != json.dumps(skeleton.signature(), default=str):
        raise bad("built on another skeleton than the one given")
    names, j = info["names"], skeleton.n_joints
    if quat.dtype != np.float32 or quat.ndim != 3 or quat.shape[1:] != (j, 4) or root.shape != (len(quat), 3) \
            or clip.shape != (len(quat),) or len(quat) != info["frames"]:
        raise bad(f"arrays quat {quat.shape}, root {root.shape}, clip {clip.shape} for {info['frames']} frames of "
                  f"{j} joints")
    if not (np.isfinite(quat).all() and np.isfinite(root).all()):
        raise bad("non-finite values")
    if not isinstance(names, list) or not names or sorted(set(clip.tolist())) != list(range(len(names))):
        raise bad(f"{len(names) if isinstance(names, list) else 0} names for clips {sorted(set(clip.tolist()))[:5]}...")
    if not (isinstance(info["fps"], (int, float)) and info["fps"] > 0) or info["up"] not in (0, 1, 2) \
            or info["fwd"] not in (0, 1, 2) or info["fwd"] == info["up"]:
        raise bad(f"fps {info['fps']!r}, up axis {info['up']!r}, forward axis {info['fwd']!r}")
    if isinstance(info["k"], bool) or not isinstance(info["k"], int) or info["k"] < 1:
        raise bad(f"k {info['k']!r}")
    try:
        table = [(float(g), float(w)) for g, w in info["table"]]
        BlendFill(None, None, table)  # its checks
    except (TypeError, ValueError) as e:
        raise bad(f"blend table {info['table']!r} ({e})") from None
    try:
        info["root_table"] = _check_table(info.get("root_table", []), "root table")
        info["split_table"] = _check_pieces(info.get("split_table", []))
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None
    originals = [(quat[clip == i], root[clip == i]) for i in range(len(names))]
    db = MotionDatabase.from_arrays(skeleton, float(info["fps"]), int(info["up"]), int(info["fwd"]), originals,
                                    bool(info["mirror"]), names)
    return db, int(info["k"]), table, info
