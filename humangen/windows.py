"""Gap windows as the sequence model sees them: canonical frame, interpolation baseline, per-token features.

Every window is canonicalised: the root's horizontal position and facing at frame a (the last known frame before
the gap) are removed (and put back by the fill). Per frame the network sees the pose interpolation gives (SLERP of
local rotations, lerp of the root) for gap frames and the real pose for known frames, positions and velocities of
the known frames, the known/unknown mask and time-to-keyframe encodings. Long gaps are seen through at most
`max_tokens` evenly spaced gap frames (attention cost is quadratic in tokens).

Training (humangen.training.inbetween) and the fill (humangen.fills.InbetweenFill) both build their batches here,
so the two can never disagree on features.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from . import rotations as rot
from .skeleton import forward_kinematics

FREQS_HZ = (0.5, 1.0, 2.0, 4.0)  # walking: a stride is about 1 Hz, a step 2 Hz
EYE6 = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0)  # the identity rotation in 6D


def n_features(n_model_joints: int) -> int:
    """Per-frame input size: 6D pose + root + positions + velocities (joints, root) + flags + times + sinusoids."""
    k = n_model_joints
    return k * 6 + 3 + k * 3 + k * 3 + 3 + 3 + 6 + 4 * len(FREQS_HZ)


# --- canonical frame ---------------------------------------------------------------------------------------------


# --- windows -----------------------------------------------------------------------------------------------------


@dataclass
class WindowItem:
    """One gap as the model sees it: C context frames a-C+1 .. a, g gap frames, frame b; T = C + g + 1.

    lrot (T, J, 3, 3), root (T, 3): only frames with known[t] (and, for training targets, the gap frames) are
    read; anything else may hold NaN. known (T,) bool: True for the known context frames (frame a always) and b.
    offsets (J, 3): the skeleton's; trans (T, J, 3) or None: per-frame local translations (joint_trans files).
    gpos (T, J, 3) or None: global positions if already computed (training); else FK of the known frames here.
    """

    lrot: np.ndarray
    root: np.ndarray
    known: np.ndarray
    g: int
    offsets: np.ndarray
    trans: np.ndarray | None = None
    gpos: np.ndarray | None = None


@dataclass
class WindowBatch:
    """Padded to T = the most tokens in the batch. A token is a frame the network sees: every context frame,
    frame b, and up to `max_tokens` evenly spaced gap frames (all of them for short gaps). Arrays are float64
    numpy unless noted."""

    x: torch.Tensor  # (B, T, F) float32 raw features (normalised inside the model)
    pad: torch.Tensor  # (B, T) bool, True on padding
    frame: np.ndarray  # (B, T) int, each token's frame in its window (a = context - 1, b = context + g)
    gap: np.ndarray  # (B, T) bool, tokens inside the gap
    env: np.ndarray  # (B, T) 4 t (1 - t) on gap tokens, 0 elsewhere
    g: np.ndarray  # (B,) gap lengths in frames
    n_known: np.ndarray  # (B,) known frames in the unbroken run ending at a
    tau: np.ndarray  # (B, T) (frame - a) / (g + 1): 0 at a, 1 at b
    b_index: np.ndarray  # (B,) token index of frame b
    lrot: np.ndarray  # (B, T, J, 3, 3) canonical input pose (root rotation canonical; SLERP on gap tokens)
    root: np.ndarray  # (B, T, 3) canonical root (lerp on gap tokens)
    yaw: np.ndarray  # (B, 3, 3) world -> canonical rotation (about the world's up axis, then up onto +Y)
    origin: np.ndarray  # (B, 3) removed horizontal root position
    offsets: np.ndarray  # (J, B, T, 3) local translations per token, for FK
    target: dict | None = None  # canonical truth at the tokens: lrot (B,T,J,3,3), root (B,T,3), gpos (B,T,J,3)


def token_frames(context: int, g: int, max_tokens: int) -> np.ndarray:
    """Window frames the network sees: 0 .. context-1, gap frames (every one if g <= max_tokens, else
    max_tokens evenly spaced), and b = context + g."""
    if g <= max_tokens:
        gap = np.arange(context, context + g)
    else:
        gap = np.unique(np.rint(np.linspace(context - 1, context + g, max_tokens + 2)[1:-1]).astype(int))
    return np.concatenate([np.arange(context), gap, [context + g]])


def interp_matrix(f_tok: np.ndarray, f_all: np.ndarray) -> np.ndarray:
    """(len(f_all), len(f_tok)) weights of linear interpolation in frame index, flat past the ends."""
    w = np.zeros((len(f_all), len(f_tok)))
    if len(f_tok) == 1:
        w[:, 0] = 1.0
        return w
    r = np.clip(np.searchsorted(f_tok, f_all, side="right"), 1, len(f_tok) - 1)
    lo, hi = f_tok[r - 1], f_tok[r]
    u = np.clip((f_all - lo) / (hi - lo), 0.0, 1.0)
    rows = np.arange(len(f_all))
    w[rows, r - 1] = 1 - u
    w[rows, r] += u
    return w


def _gap_slerps(items: list[WindowItem], sel: list[np.ndarray], c: int) -> list[np.ndarray | None]:
    """Per window, SLERP of its keyframes' local rotations at its gap tokens (n_gap, J, 3, 3), or None without
    any: the same conversions rot.slerp makes, done in two calls for the whole batch (one call per window cost
    more than the rest of building it)."""
    keys = [(it.lrot[c - 1], it.lrot[c + int(it.g)]) for it in items]
    if not keys:
        return []
    q = rot.matrix_to_quat(np.stack([np.stack(k) for k in keys]))  # (B, 2, J, 4)
    out, counts = [], []
    for i, (it, fr) in enumerate(zip(items, sel)):
        g = int(it.g)
        ig = (fr >= c) & (fr < c + g)
        counts.append(int(ig.sum()))
        if counts[-1]:
            q0, q1 = np.broadcast_arrays(q[i, 0], q[i, 1])
            out.append(rot.quat_slerp(q0, q1, (fr[ig] - (c - 1)) / (g + 1)))
    if not out:
        return [None] * len(items)
    m = iter(np.split(rot.quat_to_matrix(np.concatenate(out)), np.cumsum([n for n in counts if n])[:-1]))
    return [next(m) if n else None for n in counts]


def _one_window(it: WindowItem, fr: np.ndarray, c: int, parents, slerped: np.ndarray | None) -> dict:
    """One window at its tokens fr (n,): the interpolation baseline (real pose on known tokens, SLERP / lerp on
    gap tokens; slerped: _gap_slerps' rotations), translations, known positions (FK), masks. World frame; (n, ...)
    arrays."""
    g = int(it.g)
    a, bb = c - 1, c + g
    kn_all = np.asarray(it.known, dtype=bool).copy()
    kn_all[c:c + g] = False  # gap frames are never inputs, whatever the caller says
    if not (kn_all[a] and kn_all[bb]):
        raise ValueError("window: frames a and b must be known")
    kn = kn_all[fr]
    ig = (fr >= c) & (fr < c + g)
    # np.where, not arithmetic, so NaN in frames that are not known never enters any sum.
    la, lb, ra, rb = it.lrot[a], it.lrot[bb], it.root[a], it.root[bb]
    src_l = np.where(kn[:, None, None, None], it.lrot[fr], la)
    src_r = np.where(kn[:, None], it.root[fr], ra)
    tau = (fr - a) / (g + 1)
    if g:
        src_l[ig] = slerped
        src_r[ig] = (1 - tau[ig, None]) * ra + tau[ig, None] * rb
    j = it.lrot.shape[1]
    if it.trans is not None:
        tr = np.where(kn[:, None, None], it.trans[fr], it.trans[a])
        tr[ig] = (1 - tau[ig, None, None]) * it.trans[a] + tau[ig, None, None] * it.trans[bb]  # lerped, as fills do
    else:
        tr = np.broadcast_to(it.offsets, (len(fr), j, 3))
    if it.gpos is not None:
        gp = np.where(kn[:, None, None], it.gpos[fr], 0.0)
    else:
        idx = np.flatnonzero(kn)
        gp = np.zeros((len(fr), j, 3))
        jt = None
        if it.trans is not None:
            jt = tr[idx].copy()
            jt[:, 0] = src_r[idx]
        gp[idx] = forward_kinematics(_FKSkel(parents, it.offsets), src_l[idx], src_r[idx], jt)[1]
    return {"lrot": src_l, "root": src_r, "trans": tr, "gpos": gp, "known": kn, "gap": ig, "last_l": lb,
            "last_r": rb}


def _padded(items: list[WindowItem], sel: list[np.ndarray], c: int, parents, with_target: bool) -> dict:
    """Every window's tokens in (B, T_max, ...) arrays; padding repeats frame b (and is masked by `pad`)."""
    b_, t_max, j = len(items), max(len(f) for f in sel), items[0].lrot.shape[1]
    out = {"lrot": np.empty((b_, t_max, j, 3, 3)), "root": np.empty((b_, t_max, 3)),
           "trans": np.empty((b_, t_max, j, 3)), "gpos": np.zeros((b_, t_max, j, 3)),
           "frame": np.zeros((b_, t_max), dtype=np.int64), "known": np.zeros((b_, t_max), dtype=bool),
           "gap": np.zeros((b_, t_max), dtype=bool), "pad": np.ones((b_, t_max), dtype=bool)}
    if with_target:
        out.update(t_lrot=np.empty((b_, t_max, j, 3, 3)), t_root=np.empty((b_, t_max, 3)),
                   t_gpos=np.empty((b_, t_max, j, 3)))
    for i, (it, fr, sl) in enumerate(zip(items, sel, _gap_slerps(items, sel, c))):
        n, bb = len(fr), c + int(it.g)
        w = _one_window(it, fr, c, parents, sl)
        out["known"][i, :n], out["gap"][i, :n], out["pad"][i, :n] = w["known"], w["gap"], False
        out["frame"][i, :n] = fr
        out["frame"][i, n:] = bb + 1 + np.arange(t_max - n)  # keeps spacings positive; padding is masked anyway
        out["lrot"][i, :n], out["root"][i, :n] = w["lrot"], w["root"]
        out["lrot"][i, n:], out["root"][i, n:] = w["last_l"], w["last_r"]
        out["trans"][i, :n], out["trans"][i, n:] = w["trans"], w["trans"][-1]
        out["gpos"][i, :n] = w["gpos"]
        if with_target:
            out["t_lrot"][i, :n], out["t_root"][i, :n], out["t_gpos"][i, :n] = it.lrot[fr], it.root[fr], it.gpos[fr]
            out["t_lrot"][i, n:], out["t_root"][i, n:], out["t_gpos"][i, n:] = w["last_l"], w["last_r"], it.gpos[bb]
    return out


def _token_features(lrot, root, gpos_c, known, gap, frame, gs, jidx, c: int, fps: float):
    """(B, T, F) per-token features (see n_features) and the envelope 4 t (1 - t), tau and the velocity mask."""
    b_, t_max = frame.shape
    k = len(jidx)
    step = np.ones_like(frame, dtype=np.float64)
    step[:, 1:] = frame[:, 1:] - frame[:, :-1]
    vel_ok = known.copy()
    vel_ok[:, 1:] &= known[:, :-1]
    vel_ok[:, 0] = False
    pos_k = gpos_c[:, :, jidx]  # (B, T, K, 3)
    vel = np.zeros_like(pos_k)
    vel[:, 1:] = (pos_k[:, 1:] - pos_k[:, :-1]) * (fps / step[:, 1:, None, None])
    vel *= vel_ok[..., None, None]
    rvel = np.zeros_like(root)
    rvel[:, 1:] = (root[:, 1:] - root[:, :-1]) * (fps / step[:, 1:, None])
    rvel *= vel_ok[..., None]
    tau = (frame - (c - 1)) / (gs[:, None] + 1)
    d_a = (frame - (c - 1)) / fps  # (B, T) seconds from a
    d_b = ((c + gs)[:, None] - frame) / fps  # (B, T) seconds to b
    env = np.where(gap, 4 * tau * (1 - tau), 0.0)
    gap_s = np.broadcast_to(((gs + 1) / fps)[:, None], d_b.shape)
    logg = np.broadcast_to(np.log1p(gs)[:, None], d_b.shape)
    w = 2 * math.pi * np.asarray(FREQS_HZ)
    sinus = np.concatenate([np.sin(d_a[..., None] * w), np.cos(d_a[..., None] * w),
                            np.sin(d_b[..., None] * w), np.cos(d_b[..., None] * w)], axis=-1)
    x = np.concatenate([
        rot.matrix_to_6d(lrot[:, :, jidx]).reshape(b_, t_max, k * 6), root,
        pos_k.reshape(b_, t_max, k * 3), vel.reshape(b_, t_max, k * 3), rvel,
        np.stack([known, vel_ok, gap], axis=-1).astype(np.float64),
        np.stack([tau, d_a, d_b, gap_s, logg, env], axis=-1), sinus], axis=-1)
    return x, env, tau


def build_windows(items: list[WindowItem], *, joint_idx, parents, context: int, fps: float, up_axis: int,
                  forward_axis: int, max_tokens: int, with_target: bool = False) -> WindowBatch:
    """Features, canonical interpolation baseline and (optionally) canonical targets for a list of gaps."""
    c = context
    gs = np.array([it.g for it in items])
    sel = [token_frames(c, int(g), max_tokens) for g in gs]
    w = _padded(items, sel, c, parents, with_target)
    lrot, known = w["lrot"], w["known"]
    # canonical frame of frame a
    yaw = rot.facing_rotation(lrot[:, c - 1, 0], up_axis, forward_axis)  # (B, 3, 3)
    origin = w["root"][:, c - 1].copy()
    origin[:, up_axis] = 0.0
    yt = np.swapaxes(yaw, -1, -2)[:, None]  # (B, 1, 3, 3) for row vectors

    def canon_pos(p):  # (B, T, ..., 3)
        extra = p.ndim - 3
        o = origin.reshape(len(items), 1, *([1] * extra), 3)
        y = yt.reshape(len(items), 1, *([1] * extra), 3, 3)
        d = p - o
        # the row vector times the matrix written out: numpy's matmul on 1x3 @ 3x3 batches is ten times slower
        return d[..., 0, None] * y[..., 0, :] + d[..., 1, None] * y[..., 1, :] + d[..., 2, None] * y[..., 2, :]

    lrot[:, :, 0] = yaw[:, None] @ lrot[:, :, 0]
    root = canon_pos(w["root"])
    gpos_c = canon_pos(w["gpos"]) * known[..., None, None]
    target = None
    if with_target:
        w["t_lrot"][:, :, 0] = yaw[:, None] @ w["t_lrot"][:, :, 0]
        target = {"lrot": w["t_lrot"], "root": canon_pos(w["t_root"]), "gpos": canon_pos(w["t_gpos"])}
    x, env, tau = _token_features(lrot, root, gpos_c, known, w["gap"], w["frame"], gs, np.asarray(joint_idx), c, fps)
    x[w["pad"]] = 0.0
    run = np.cumprod(known[:, :c][:, ::-1], axis=1).sum(1)  # unbroken known frames ending at a
    return WindowBatch(x=torch.as_tensor(x, dtype=torch.float32), pad=torch.as_tensor(w["pad"]), frame=w["frame"],
                       gap=w["gap"], env=env, g=gs, n_known=run, tau=tau,
                       b_index=np.array([len(f) - 1 for f in sel]), lrot=lrot, root=root, yaw=yaw, origin=origin,
                       offsets=np.ascontiguousarray(np.moveaxis(w["trans"], 2, 0)), target=target)


class _FKSkel:
    """The two fields forward_kinematics reads, without building (and validating) a whole Skeleton per call."""

    offsets_known = True

    def __init__(self, parents, offsets):
        self.parents, self.offsets = np.asarray(parents), np.asarray(offsets)
