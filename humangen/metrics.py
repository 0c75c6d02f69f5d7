"""Evaluation metrics for generated and in-betweened motion.

Every metric compares a predicted Motion with a reference Motion of the same skeleton, length and frame rate, on the
frames to score (`frames`: None for all frames, an integer index array, or a boolean mask of length T; the
in-betweening evaluation passes the gap frames). Each returns a float; `*_per_frame` variants return one value per
scored frame, in the order given.

Units: positions are converted to centimetres with `skeleton.unit_cm` everywhere except `report_mse`, which keeps the
report's raw units on purpose.

The LaFAN1 metrics (`l2q`, `l2p`, `npss`) follow the benchmark code of Harvey et al. 2020, "Robust Motion
In-betweening", github.com/ubisoft/ubisoft-laforge-animation-dataset (lafan1/benchmarks.py, lafan1/extract.py,
lafan1/utils.py, evaluate.py; read at commit 610f065). Where that code works on batches of fixed windows and we
work on one Motion, the docstrings say exactly what was kept and what differs.
"""
from __future__ import annotations

import numpy as np

from . import rotations as rot
from .motion import Motion

# LaFAN1 durations at its 30 fps: 50-frame training windows every 20 frames, 10 context frames before a gap.
_LAFAN_FPS = 30.0
_LAFAN_WINDOW, _LAFAN_OFFSET, _LAFAN_PAST = 50, 20, 10


# --- argument checks ---------------------------------------------------------------------------------------------


def _check_motion(m, name: str = "motion") -> None:
    if not isinstance(m, Motion):
        raise TypeError(f"{name} must be a humangen Motion, got {type(m).__name__}")


def _check_pair(pred: Motion, ref: Motion) -> None:
    """Same skeleton, length, fps and unit, or a ValueError that says which differs."""
    _check_motion(pred, "pred")
    _check_motion(ref, "ref")
    if not pred.skeleton.matches(ref.skeleton):
        raise ValueError(f"pred and ref skeletons differ ({pred.skeleton.n_joints} vs {ref.skeleton.n_joints} joints "
                         "or different names/parents)")
    if pred.n_frames != ref.n_frames:
        raise ValueError(f"pred has {pred.n_frames} frames, ref {ref.n_frames}: metrics need equal lengths")
    if not np.isclose(pred.fps, ref.fps):
        raise ValueError(f"pred fps {pred.fps} != ref fps {ref.fps}")
    if not np.isclose(pred.skeleton.unit_cm, ref.skeleton.unit_cm):
        raise ValueError(f"pred unit_cm {pred.skeleton.unit_cm} != ref unit_cm {ref.skeleton.unit_cm}")


def _frames(frames, n: int) -> np.ndarray:
    """None | int indices | bool mask (n,) | slice -> int index array (F,), F >= 1, order kept."""
    if frames is None:
        return np.arange(n)
    if isinstance(frames, slice):
        idx = np.arange(n)[frames]
    else:
        f = np.asarray(frames)
        if f.dtype == bool:
            if f.shape != (n,):
                raise ValueError(f"boolean frame mask has shape {f.shape}, expected ({n},)")
            idx = np.flatnonzero(f)
        elif f.ndim == 1 and (f.size == 0 or np.issubdtype(f.dtype, np.integer)):
            idx = f.astype(np.int64)
            if idx.size and (idx.min() < 0 or idx.max() >= n):
                raise ValueError(f"frame indices must lie in [0, {n}), got range [{idx.min()}, {idx.max()}]")
        else:
            raise ValueError(f"frames must be None, a slice, a 1-D integer array or a boolean mask; got dtype "
                             f"{f.dtype}, shape {f.shape}")
    if idx.size == 0:
        raise ValueError("no frames selected to score")
    return idx


def _joints(skeleton, joints) -> np.ndarray:
    """None (all) | names | indices -> int index array (K,)."""
    if joints is None:
        return np.arange(skeleton.n_joints)
    joints = list(joints)
    if not joints:
        raise ValueError("no joints selected")
    if all(isinstance(j, str) for j in joints):
        return np.asarray(skeleton.index(joints), dtype=np.int64)
    idx = np.asarray(joints)
    if idx.ndim != 1 or not np.issubdtype(idx.dtype, np.integer):
        raise ValueError(f"joints must be names or integer indices, got {joints!r}")
    if idx.min() < 0 or idx.max() >= skeleton.n_joints:
        raise ValueError(f"joint indices must lie in [0, {skeleton.n_joints}), got {idx.tolist()}")
    return idx.astype(np.int64)


# --- the report's metric -----------------------------------------------------------------------------------------


def _local_transforms(m: Motion, joint_idx: np.ndarray) -> np.ndarray:
    """(T, K, 4, 4) local transforms: rotation block, translation = offset (root: root_pos), bottom row 0 0 0 1."""
    t = m.n_frames
    if m.joint_trans is not None:  # files that animate every joint's translation
        trans = m.joint_trans.astype(np.float64).copy()
    else:
        trans = np.broadcast_to(m.skeleton.offsets, (t, m.skeleton.n_joints, 3)).copy()
    trans[:, 0] = m.root_pos
    out = np.zeros((t, len(joint_idx), 4, 4))
    out[..., :3, :3] = m.lrot[:, joint_idx]
    out[..., :3, 3] = trans[:, joint_idx]
    out[..., 3, 3] = 1.0
    return out


def report_mse_per_frame(pred: Motion, ref: Motion, joint_idx, frames=None) -> np.ndarray:
    """(F,) mean squared error over the 16 entries of each selected joint's local 4x4 transform, per frame."""
    _check_pair(pred, ref)
    f = _frames(frames, ref.n_frames)
    j = _joints(ref.skeleton, joint_idx)
    d = _local_transforms(pred, j)[f] - _local_transforms(ref, j)[f]  # (F, K, 4, 4)
    return (d ** 2).mean(axis=(1, 2, 3))


def report_mse(pred: Motion, ref: Motion, joint_idx, frames=None) -> float:
    """The 2020 report's error: MSE over every entry of every selected joint's LOCAL 4x4 transform.

    Transform of joint j at frame t: [[lrot (3x3), translation (3,)], [0 0 0 1]] with translation the joint's offset
    (the per-frame local translation for motions with joint_trans), the root's being root_pos. Raw skeleton units,
    no normalisation; 16 entries per joint, so the constant bottom row and (for a shared skeleton) the constant
    offsets count in the denominator as they did in the report. Averaged over `frames` (the report used all frames
    of the motion: frames=None).
    """
    return float(report_mse_per_frame(pred, ref, joint_idx, frames).mean())


# --- positions and rotations -------------------------------------------------------------------------------------


def joint_position_error_cm_per_frame(pred: Motion, ref: Motion, frames=None, joints=None) -> np.ndarray:
    """(F,) mean over the selected joints of the Euclidean distance between global positions, cm."""
    _check_pair(pred, ref)
    f = _frames(frames, ref.n_frames)
    j = _joints(ref.skeleton, joints)
    d = pred.positions()[f][:, j] - ref.positions()[f][:, j]  # (F, K, 3), root trajectory included via FK
    return np.linalg.norm(d, axis=-1).mean(axis=1) * ref.skeleton.unit_cm


def joint_position_error_cm(pred: Motion, ref: Motion, frames=None, joints=None) -> float:
    """Mean Euclidean distance of global joint positions (forward kinematics from root_pos), in cm."""
    return float(joint_position_error_cm_per_frame(pred, ref, frames, joints).mean())


def global_rotation_error_deg_per_frame(pred: Motion, ref: Motion, frames=None, joints=None) -> np.ndarray:
    """(F,) mean over the selected joints of the geodesic angle between global rotations, degrees."""
    _check_pair(pred, ref)
    f = _frames(frames, ref.n_frames)
    j = _joints(ref.skeleton, joints)
    gp, gr = pred.global_()[0][f][:, j], ref.global_()[0][f][:, j]  # (F, K, 3, 3)
    return np.rad2deg(rot.geodesic_angle(gp, gr)).mean(axis=1)


def global_rotation_error_deg(pred: Motion, ref: Motion, frames=None, joints=None) -> float:
    """Mean geodesic angle (angle of R_pred^T R_ref) between global joint rotations, degrees."""
    return float(global_rotation_error_deg_per_frame(pred, ref, frames, joints).mean())


# --- LaFAN1 metrics ----------------------------------------------------------------------------------------------


def _hemisphere(q: np.ndarray, like: np.ndarray) -> np.ndarray:
    """Flip each quaternion of q (..., 4) onto the hemisphere of `like` (same shape): dot >= 0."""
    return np.where((q * like).sum(-1, keepdims=True) < 0, -q, q)


def _continuous(q: np.ndarray) -> np.ndarray:
    """(F, K, 4) -> signs flipped so consecutive frames have dot >= 0 (LaFAN1's remove_quat_discontinuities).

    Flipping frame t-1 flips the sign of its dot with frame t, so the sign of frame t is the running product of
    the raw consecutive dot signs.
    """
    if len(q) < 2:
        return q.copy()
    s = np.where((q[1:] * q[:-1]).sum(-1) < 0, -1.0, 1.0)  # (F-1, K)
    s = np.concatenate([np.ones((1,) + s.shape[1:]), np.cumprod(s, axis=0)])
    return q * s[..., None]


def _facing_rotation(root_rot: np.ndarray, up_axis: int, forward_axis: int) -> np.ndarray:
    """LaFAN1's rotate_at_frame takes the root's forward axis to global +X (here +Z when X is up); forward_axis is
    the root's local axis that points forward (CMU BVH Hips: Z; LaFAN1's hips: Y)."""
    return rot.facing_rotation(root_rot, up_axis, forward_axis, target_axis=0 if up_axis != 0 else 2)


def _global_cm(m: Motion) -> tuple[np.ndarray, np.ndarray]:
    """grot (T, J, 3, 3), gpos (T, J, 3) in cm."""
    grot, gpos = m.global_()
    return grot, gpos * m.skeleton.unit_cm


def _key_frame(f: np.ndarray, key_frame: int | None, n: int) -> int:
    """The frame whose root facing defines the canonical frame: LaFAN1 uses the last context frame before the gap."""
    if key_frame is None:
        return max(int(f.min()) - 1, 0)
    if not 0 <= key_frame < n:
        raise ValueError(f"key_frame {key_frame} outside [0, {n})")
    return int(key_frame)


def l2q_per_frame(pred: Motion, ref: Motion, frames=None, joints=None) -> np.ndarray:
    """(F,) L2 norm of the difference of the concatenated global quaternions of the selected joints."""
    _check_pair(pred, ref)
    f = _frames(frames, ref.n_frames)
    j = _joints(ref.skeleton, joints)
    qr = rot.matrix_to_quat(ref.global_()[0][f][:, j])  # (F, K, 4) (w, x, y, z)
    qp = _hemisphere(rot.matrix_to_quat(pred.global_()[0][f][:, j]), qr)
    return np.sqrt(((qp - qr) ** 2).sum(axis=(1, 2)))


def l2q(pred: Motion, ref: Motion, frames=None, joints=None) -> float:
    """LaFAN1's L2Q: mean over frames of || g_pred(t) - g_ref(t) ||_2, g = all joints' global quaternions concatenated.

    As benchmarks.py: np.mean(np.sqrt(np.sum((q_pred - q_gt) ** 2, axis=(joints, 4)))), unnormalised, over the
    transition frames (pass the gap as `frames`), all 22 joints there (`joints=None`: all joints here).
    Sign: LaFAN1 never aligns signs explicitly; its quaternions are made continuous in time on load and the
    baselines start from the ground truth, so prediction and truth share a hemisphere. Our Motions hold matrices,
    so each predicted quaternion is put on the hemisphere of the reference's (dot >= 0), per frame and joint. That is
    the LaFAN1 value whenever the two lie in one hemisphere, and otherwise the shorter of the two choices; a joint's
    term is then 2 sin(theta / 4) for a rotation difference theta. LaFAN1 also re-orients each window to a canonical
    facing first: left-multiplying both quaternions by one unit quaternion is an isometry of R^4, so L2Q does not
    depend on it and no re-orientation is done here.
    """
    return float(l2q_per_frame(pred, ref, frames, joints).mean())


def _up(m: Motion, up_axis: int | None) -> int:
    """An explicit up axis, else the motion's own (set from its dataset's spec)."""
    return m.up_axis if up_axis is None else int(up_axis)


def _centre(gpos: np.ndarray, up_axis: int) -> np.ndarray:
    """(3,) the window's mean horizontal root position (up component 0): LaFAN1's "sequences around XZ = 0"."""
    c = gpos[:, 0].mean(axis=0)
    c[up_axis] = 0.0
    return c


def _canonical(gpos: np.ndarray, centre: np.ndarray, facing: np.ndarray) -> np.ndarray:
    """(T, J, 3) positions moved by -centre, then rotated by `facing` (LaFAN1's get_lafan1_set + rotate_at_frame)."""
    return (gpos - centre) @ facing.T


def position_stats(motions, joints=None, window: int | None = None, offset: int | None = None,
                   key_frame: int | None = None, up_axis: int | None = None, forward_axis: int = 2
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std (each (K * 3,), joint-major x y z, cm) of canonical global positions over training windows.

    As LaFAN1's get_train_stats: sliding windows (start i = 0, offset, 2 offset, ... while i + window < T, the
    strict inequality of get_lafan1_set), each canonicalised (mean horizontal root position over the window removed,
    rotated about the up axis so the root faces +X at the window's key frame), then per-feature mean and population
    std over every frame of every window. LaFAN1 uses 50-frame windows every 20 frames and its key frame is the last
    of 10 context frames (index 9), at 30 fps; the defaults here (None) keep those durations at the motions' frame
    rate (at 120 fps: 200, 80, 39). Differences: positions in cm (LaFAN1's BVH units are cm), the root's forward axis
    is a parameter (CMU Hips: local Z; LaFAN1: local Y), and the up axis is the motions' own (both datasets: Y).
    motions: Motions (or a dict of them) sharing a skeleton and fps.
    """
    ms = list(motions.values()) if isinstance(motions, dict) else list(motions)
    if not ms:
        raise ValueError("position_stats needs at least one training motion")
    for m in ms:
        _check_motion(m)
    sk, fps = ms[0].skeleton, ms[0].fps
    if any(not m.skeleton.matches(sk) or not np.isclose(m.fps, fps) for m in ms):
        raise ValueError("position_stats: motions must share one skeleton and fps")
    scale = fps / _LAFAN_FPS
    window = int(round(_LAFAN_WINDOW * scale)) if window is None else int(window)
    offset = int(round(_LAFAN_OFFSET * scale)) if offset is None else int(offset)
    key_frame = int(round(_LAFAN_PAST * scale)) - 1 if key_frame is None else int(key_frame)
    if window < 1 or offset < 1 or not 0 <= key_frame < window:
        raise ValueError(f"need window >= 1, offset >= 1 and 0 <= key_frame < window; got {window}, {offset}, "
                         f"{key_frame}")
    j = _joints(sk, joints)
    up_axis = _up(ms[0], up_axis)
    rows = []
    for m in ms:
        grot, gpos = _global_cm(m)
        i = 0
        while i + window < m.n_frames:
            g, x = grot[i:i + window], gpos[i:i + window]
            x = _canonical(x, _centre(x, up_axis), _facing_rotation(g[key_frame, 0], up_axis, forward_axis))
            rows.append(x[:, j].reshape(window, -1))  # (window, K * 3)
            i += offset
    if not rows:
        raise ValueError(f"no motion is longer than the {window}-frame window")
    x = np.concatenate(rows)
    return x.mean(axis=0), x.std(axis=0)


def l2p_per_frame(pred: Motion, ref: Motion, frames, stats, joints=None, up_axis: int | None = None, forward_axis: int = 2,
                  key_frame: int | None = None) -> np.ndarray:
    """(F,) L2 norm of the difference of normalised canonical global positions, per frame."""
    _check_pair(pred, ref)
    f = _frames(frames, ref.n_frames)
    j = _joints(ref.skeleton, joints)
    mean, std = (np.asarray(s, dtype=np.float64) for s in stats)
    if mean.shape != (3 * len(j),) or std.shape != (3 * len(j),):
        raise ValueError(f"stats have shapes {mean.shape}, {std.shape}; {len(j)} joints need ({3 * len(j)},) each "
                         "(compute them with position_stats on the same joints)")
    if np.any(std <= 0):
        raise ValueError("stats std has zero entries: a position feature never varies in the training windows")
    key = _key_frame(f, key_frame, ref.n_frames)
    up_axis = _up(ref, up_axis)
    gr_ref, gp_ref = _global_cm(ref)
    # The reference's canonical frame for both, as LaFAN1 re-orients each window before splitting prediction and
    # truth; the centring is shared too (it cancels in the difference anyway).
    centre, facing = _centre(gp_ref, up_axis), _facing_rotation(gr_ref[key, 0], up_axis, forward_axis)
    xr, xp = _canonical(gp_ref, centre, facing), _canonical(_global_cm(pred)[1], centre, facing)
    nr = (xr[f][:, j].reshape(len(f), -1) - mean) / std  # (F, K * 3)
    np_ = (xp[f][:, j].reshape(len(f), -1) - mean) / std
    return np.linalg.norm(np_ - nr, axis=1)


def l2p(pred: Motion, ref: Motion, frames, stats, joints=None, up_axis: int | None = None, forward_axis: int = 2,
        key_frame: int | None = None) -> float:
    """LaFAN1's L2P: mean over frames of || p_pred(t) - p_ref(t) ||_2 on normalised global positions.

    As benchmarks.py: global positions by FK, all joints' x y z concatenated, normalised per feature by the training
    statistics, (p - x_mean) / x_std (stats = position_stats(train_motions), no epsilon), L2 norm per frame, mean
    over the transition frames. Positions are in LaFAN1's canonical frame: rotated about the up axis so the
    reference's root faces +X at the key frame (default: the frame before the first scored frame, LaFAN1's last
    context frame), the same rotation applied to the prediction, and the reference's mean horizontal root position
    removed (cancels in the difference). The rotation matters because the std differs per axis.
    Difference: LaFAN1 windows are 65 frames with the gap at 10..-10 and are centred over the window; here the
    centring runs over the Motion passed in, which changes nothing in the value.
    """
    return float(l2p_per_frame(pred, ref, frames, stats, joints, up_axis, forward_axis, key_frame).mean())


def npss_from_features(pred: np.ndarray, ref: np.ndarray) -> float:
    """NPSS of feature sequences (T, D) or batches (B, T, D), exactly LaFAN1's fast_npss(gt=ref, pred=pred).

    Per sequence and feature: "power" = Re(FFT over time)^2 (the real part only, all T bins, negative frequencies
    included, as fast_npss; not |FFT|^2, so a time shift changes it), normalised to sum 1, cumulative sum, EMD = L1
    distance between the two cumulative spectra; then the average of the EMDs weighted by the reference's total power
    per feature (pooled over the batch too, so a batch is not the mean of per-sequence values).
    Zero power, which makes fast_npss divide by zero: a feature whose reference has zero total power gets weight 0;
    a predicted feature with zero power gets an all-zero normalised spectrum (EMD = sum of the reference's cumulative
    spectrum).
    """
    p, r = np.asarray(pred, dtype=np.float64), np.asarray(ref, dtype=np.float64)
    if p.shape != r.shape or p.ndim not in (2, 3):
        raise ValueError(f"NPSS needs pred and ref of one shape, (T, D) or (B, T, D); got {p.shape} and {r.shape}")
    if p.ndim == 2:
        p, r = p[None], r[None]
    pp = np.real(np.fft.fft(p, axis=1)) ** 2  # (B, T, D)
    pr = np.real(np.fft.fft(r, axis=1)) ** 2
    tp, tr = pp.sum(axis=1), pr.sum(axis=1)  # (B, D)
    if not np.any(tr > 0):
        raise ValueError("NPSS: the reference has no power in any feature")
    cp = np.cumsum(pp / np.where(tp > 0, tp, 1.0)[:, None], axis=1)
    cr = np.cumsum(pr / np.where(tr > 0, tr, 1.0)[:, None], axis=1)
    emd = np.abs(cp - cr).sum(axis=1)  # (B, D)
    return float((emd * tr).sum() / tr.sum())


def npss_features(m: Motion, frames=None, joints=None, facing: np.ndarray | None = None,
                  like: np.ndarray | None = None) -> np.ndarray:
    """(F, K * 4) continuous global quaternions (w, x, y, z) of the selected joints on the scored frames.

    facing: optional (3, 3) rotation applied to every global rotation first (the canonical frame); like: optional
    (K, 4) quaternions whose hemisphere the first frame is put on (the reference's first frame).
    """
    f = _frames(frames, m.n_frames)
    j = _joints(m.skeleton, joints)
    g = m.global_()[0][f][:, j]  # (F, K, 3, 3)
    if facing is not None:
        g = facing @ g
    q = rot.matrix_to_quat(g)
    if like is not None:
        q[0] = _hemisphere(q[0], like)
    return _continuous(q).reshape(len(f), -1)


def npss(pred: Motion, ref: Motion, frames=None, joints=None, up_axis: int | None = None, forward_axis: int = 2,
         key_frame: int | None = None) -> float:
    """Normalized Power Spectrum Similarity (Gopalakrishnan et al. 2019) on global quaternions, as LaFAN1.

    LaFAN1 computes NPSS on the transition frames' global quaternions (all joints, 4 components each, flattened to
    features) in its canonical frame, with fast_npss (see npss_from_features for the spectrum details). Here:
    global rotations rotated into the reference's canonical facing at the key frame (as l2p), converted to
    quaternions, signs made continuous in time (LaFAN1 does this to local quaternions on load; its predictions start
    from the truth) with the prediction's first frame on the reference's hemisphere, then fast_npss over `frames`
    in the given order (pass a contiguous gap). One motion pair; for LaFAN1's pooled batch value stack
    npss_features of many pairs and call npss_from_features on the (B, T, D) arrays.
    """
    _check_pair(pred, ref)
    f = _frames(frames, ref.n_frames)
    key = _key_frame(f, key_frame, ref.n_frames)
    facing = _facing_rotation(ref.global_()[0][key, 0], _up(ref, up_axis), forward_axis)
    qr = npss_features(ref, f, joints, facing)
    k = qr.shape[1] // 4
    qp = npss_features(pred, f, joints, facing, like=qr[0].reshape(k, 4))
    return npss_from_features(qp, qr)


# --- physical plausibility ---------------------------------------------------------------------------------------


def foot_floor(motion: Motion, feet, up_axis: int | None = None) -> np.ndarray:
    """(n_feet,) each foot joint's lowest height over the whole motion, cm: the default contact reference."""
    _check_motion(motion)
    j = _joints(motion.skeleton, feet)
    return motion.positions()[:, j, _up(motion, up_axis)].min(axis=0) * motion.skeleton.unit_cm


def foot_skate(motion: Motion, feet, frames=None, height_threshold: float = 2.5, up_axis: int | None = None,
               weighting: str = "none", floor=None) -> float:
    """Horizontal speed of feet in contact with the ground, cm/s.

    feet: joint names or indices (CMU_FEET: ankles and toes). Height h of a foot joint at frame t = its up coordinate
    minus `floor` (default: that joint's own lowest height over the whole motion, since an ankle never gets as low
    as a toe; pass foot_floor(ref, feet) to measure a prediction against the reference's ground), in cm. Horizontal
    speed v at frame t = |horizontal (p[t+1] - p[t])| * fps in cm/s (forward difference; the last frame repeats the
    one before, as LaFAN1's contact labels do). So scoring a gap's frames gap_start .. gap_end - 1 includes the step
    out of the gap into the known frame gap_end but not the step into it; pass gap_start - 1 .. gap_end - 1 for both.
    weighting="none": mean of v over the scored (frame, foot joint) pairs with h < height_threshold; NaN when no foot
    is in contact on the scored frames.
    weighting="zhang": foot skating as in Zhang et al. 2018 (Mode-Adaptive Neural Networks) and later work: mean over
    ALL scored (frame, foot joint) pairs of v * (2 - 2 ** (h / H)) for h < H (weight 1 on the floor falling to 0 at
    H = height_threshold; weight clipped to 1 below the floor), 0 otherwise.
    """
    _check_motion(motion)
    if weighting not in ("none", "zhang"):
        raise ValueError(f"weighting must be 'none' or 'zhang', got {weighting!r}")
    if height_threshold <= 0:
        raise ValueError(f"height_threshold must be positive, got {height_threshold}")
    if motion.n_frames < 2:
        raise ValueError("foot_skate needs at least 2 frames for a velocity")
    f = _frames(frames, motion.n_frames)
    j = _joints(motion.skeleton, feet)
    p = motion.positions()[:, j] * motion.skeleton.unit_cm  # (T, n_feet, 3) cm
    up_axis = _up(motion, up_axis)
    floor = p[..., up_axis].min(axis=0) if floor is None else np.broadcast_to(np.asarray(floor, float), (len(j),))
    h = p[..., up_axis] - floor  # (T, n_feet)
    horiz = [a for a in range(3) if a != up_axis]
    v = np.linalg.norm(np.diff(p[..., horiz], axis=0), axis=-1) * motion.fps  # (T-1, n_feet)
    v = np.concatenate([v, v[-1:]])  # (T, n_feet)
    h, v = h[f], v[f]
    contact = h < height_threshold
    if weighting == "none":
        return float(v[contact].mean()) if contact.any() else float("nan")
    w = np.where(contact, np.clip(2.0 - 2.0 ** (h / height_threshold), 0.0, 1.0), 0.0)
    return float((v * w).mean())


def boundary_jumps(motion: Motion, gap_start: int, gap_end: int, joints=None) -> tuple[float, float]:
    """(entry, exit): mean over joints of |change of global joint velocity| at the two gap boundaries, cm/s.

    The gap is frames gap_start .. gap_end - 1 (the generated frames); v[t] = (p[t+1] - p[t]) * fps is the velocity
    of the step t -> t+1. entry = |v[s-1] - v[s-2]| at frame s-1 = gap_start - 1 (last known frame): the change
    from the last fully known step to the step into the gap. exit = |v[e] - v[e-1]| at frame e = gap_end (first
    known frame after the gap): the change from the step out of the gap to the first fully known step. Both are
    second differences |p[t+1] - 2 p[t] + p[t-1]| * fps, cm/s, averaged over the selected joints.
    """
    _check_motion(motion)
    n = motion.n_frames
    if not (2 <= gap_start < gap_end <= n - 2):
        raise ValueError(f"gap [{gap_start}, {gap_end}) needs two known frames before and after it in {n} frames "
                         "(2 <= gap_start < gap_end <= T - 2)")
    j = _joints(motion.skeleton, joints)
    p = motion.positions()[:, j] * motion.skeleton.unit_cm  # (T, K, 3)

    def jump(t):  # |second difference| at frame t, (K,) cm/s
        return np.linalg.norm(p[t + 1] - 2 * p[t] + p[t - 1], axis=-1) * motion.fps

    return float(jump(gap_start - 1).mean()), float(jump(gap_end).mean())


def pop(pred: Motion, ref: Motion, gap_start: int, gap_end: int, joints=None) -> float:
    """Velocity jump at the gap boundaries beyond the reference's own, cm/s.

    mean(entry, exit) of boundary_jumps(pred) minus the same for ref: 0 for a prediction that changes velocity at
    the boundaries exactly as much as the real motion does there, positive for a visible "pop" (e.g. a prediction
    displaced by d in the gap pops by d * fps on each side), negative when smoother than the real motion.
    """
    _check_pair(pred, ref)
    return float(np.mean(boundary_jumps(pred, gap_start, gap_end, joints))
                 - np.mean(boundary_jumps(ref, gap_start, gap_end, joints)))
