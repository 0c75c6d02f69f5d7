"""The in-betweener's part of training (humangen.models.inbetween): clips and augmentation, the window sampler,
feature statistics, losses, the lr schedule, validation and calibration.

Windows come from the TRAINING trials only, minus `val_ids` (training-split people held out for model selection
and for calibrating the residual; the test split is never read). Augmentation: left/right mirroring, time reversal
(a reversed gap is still a gap; it also turns forward walking into the backward walking the training subjects never
do), time warping (x0.85 / x1.18: other cadences) and body size (+-10%). Subjects are weighted by
frames^-subject_power, so the one long-recorded person does not dominate. Each step draws one band of gap lengths
(so a batch pads to similar lengths) from a mixture of uniform and log-uniform over 1 .. max_gap, and per window a
number of known context frames: 1 (the `keyframes` protocol), `context` (the `context` protocol) or in between.

Loss per window, each term divided by SLERP's own error at that gap length (so every gap counts by how much it
beats interpolation, not by its size in cm): mean joint position error in cm over the gap (forward kinematics of
the whole skeleton, root trajectory included, as the evaluation scores it) + w_rot * L1 of the model joints' 6D
local rotations + w_skate * the feet's velocity error on frames where the true foot is planted. The batch's loss
is the MEAN over its windows; under torchrun each rank's mean over its windows is weighted (World.share) so that
DDP's average of the ranks' gradients is the gradient of the global batch's mean.

Validation (every `eval_every` steps) and calibration (after the last step) score the held-out people with the
evaluation engine (humangen.evaluation.evaluate: its gap windows, protocols and position metric): validation is
the model's mean position error over SLERP's per protocol and gap; calibration picks per gap length and protocol
the factor on the residual with the lowest error (0, plain SLERP, where the model does not beat SLERP there by
calibrate_margin: tiny gaps stay exactly SLERP).

The training scaffold (humangen.training.scaffold) makes a rerun with the same out_dir resume from the last
checkpoint and end bit-for-bit where an uninterrupted run with the same seed and thread count ends: the window
sampler draws from the run's generator and dropout from torch's global RNG (forked); both are checkpointed.
"""
from __future__ import annotations

import hashlib
import math
import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd
import torch

from .. import evaluation
from .. import rotations as rot
from ..fills import InbetweenFill, fill_slerp
from ..models.inbetween import Inbetweener, predict_canonical
from ..motion import mirror_motion, time_warp
from ..skeleton import forward_kinematics, forward_kinematics_torch, lateral_axis, mirror_permutation
from ..windows import EYE6, WindowItem, build_windows
from .scaffold import Run, check_ints, check_keys, check_lr, to_cpu

ARCH = {"d_model": 128, "n_layers": 4, "n_heads": 4, "d_ff": 256, "dropout": 0.1}
DEFAULTS = {
    "weight_decay": 0.01, "betas": [0.9, 0.99], "warmup": 200, "final_lr_frac": 0.05, "clip": 1.0,
    "w_rot": 0.5, "w_skate": 0.25, "contact_cm_s": 25.0, "p_uniform": 0.6, "band": 0.75,
    "p_keyframes": 0.4, "p_full_context": 0.4, "p_mirror": 0.5, "p_reverse": 0.3,
    "stat_batches": 16, "scale_windows": 96, "max_tokens": 32,
    "scale_aug": 0.1, "speeds": [0.85, 1.0, 1.18], "calibrate": True, "calibrate_margin": 0.01,
    "subject_power": 0.5, "feet_root": False,
}
# Changing any of these makes a checkpoint belong to another run; `steps` may grow (train further).
RUN_KEYS = ("skeleton", "joint_idx", "batch_size", "lr", "seed", "max_gap", "context", "arch", "hp", "train_ids",
            "val_ids", "data_sha")
STATS = ("feat_mean", "feat_std", "scale_gaps", "rho_rot", "rho_root")  # the model's buffers fit_stats sets


# --- data --------------------------------------------------------------------------------------------------------


@dataclass
class Clip:
    """One (possibly augmented) training trial: lrot (N, J, 3, 3), root (N, 3), gpos (N, J, 3), trans or None."""

    lrot: np.ndarray
    root: np.ndarray
    gpos: np.ndarray
    offsets: np.ndarray
    trans: np.ndarray | None
    fps: float
    mirrored: bool
    reversed: bool
    speed: float = 1.0
    subject: str = ""


def _clips(ds, ids, perm, lat, world_axis, speeds=(1.0,)) -> list[Clip]:
    out = []
    for tid in ids:
        m = ds.motions[tid]
        sk = m.skeleton
        for sp in speeds:
            base = time_warp(m.lrot, m.root_pos, m.joint_trans, float(sp))
            for mir in ((False, True) if perm is not None else (False,)):
                lr, rp, tr = base
                if mir:
                    lr, rp, tr = mirror_motion(lr, rp, tr, perm, lat, world_axis)
                for rev in (False, True):
                    l2, r2, t2 = (lr[::-1], rp[::-1], None if tr is None else tr[::-1]) if rev else (lr, rp, tr)
                    l2, r2 = np.ascontiguousarray(l2), np.ascontiguousarray(r2)
                    t2 = None if t2 is None else np.ascontiguousarray(t2)
                    jt = None
                    if t2 is not None:
                        jt = t2.copy()
                        jt[:, 0] = r2
                    gp = forward_kinematics(sk, l2, r2, jt)[1]
                    out.append(Clip(l2, r2, gp, sk.offsets, t2, float(m.fps), mir, rev, float(sp),
                                    str(m.source.get("subject", tid))))
    return out


def _item(clip: Clip, a: int, g: int, context: int, n_known: int, scale: float = 1.0) -> WindowItem:
    """The window of gap (a, a+g+1) with n_known context frames; scale: a body size factor (translations scale,
    rotations do not), so the model meets more than the training subjects' few heights."""
    s, e = a - context + 1, a + g + 2
    known = np.zeros(e - s, dtype=bool)
    known[context - n_known:context] = True
    known[-1] = True
    sc = (lambda x: x) if scale == 1.0 else (lambda x: x * scale)
    return WindowItem(lrot=clip.lrot[s:e], root=sc(clip.root[s:e]), known=known, g=g, offsets=sc(clip.offsets),
                      trans=None if clip.trans is None else sc(clip.trans[s:e]), gpos=sc(clip.gpos[s:e]))


class Sampler:
    """Random training windows; every draw comes from one torch.Generator (its state is the whole RNG state)."""

    def __init__(self, clips: list[Clip], *, max_gap: int, context: int, hp: dict):
        self.clips, self.max_gap, self.context, self.hp = clips, max_gap, context, hp
        self.orig = [i for i, c in enumerate(clips) if not c.mirrored and not c.reversed]
        self.variants = {(c.mirrored, c.reversed): [] for c in clips}
        for i, c in enumerate(clips):
            self.variants[(c.mirrored, c.reversed)].append(i)
        # a subject's windows are weighted by (its frames)^-subject_power: one long-recorded person (CMU 03's
        # uneven terrain is more than half the frames) should not be most of what the model learns people are
        frames: dict[str, int] = {}
        for c in clips:
            frames[c.subject] = frames.get(c.subject, 0) + len(c.lrot)
        self.weight = np.array([frames[c.subject] ** -hp["subject_power"] for c in clips])

    def _u(self, gen, n=1):
        return torch.rand(n, generator=gen, dtype=torch.float64).numpy()

    def gap_band(self, gen) -> tuple[int, int]:
        hp, mg = self.hp, self.max_gap
        u, v = self._u(gen, 2)
        if u < hp["p_uniform"]:
            hi = 1 + int(v * mg)
        else:
            hi = int(math.exp(v * math.log(mg + 1)))
        hi = min(max(hi, 1), mg)
        return max(1, math.ceil(hp["band"] * hi)), hi

    def draw(self, gen, batch_size: int, band: tuple[int, int] | None = None) -> list[WindowItem]:
        lo, hi = band or self.gap_band(gen)
        hp, c = self.hp, self.context
        items = []
        mirror_ok = any(k[0] for k in self.variants)
        for _ in range(batch_size):
            ug, um, ur, uk, un, ut, ua, us = self._u(gen, 8)
            g = lo + min(int(ug * (hi - lo + 1)), hi - lo)
            key = (bool(mirror_ok and um < hp["p_mirror"]), bool(ur < hp["p_reverse"]))
            pool = self.variants[key]
            # trials in proportion to the windows they hold
            room = np.array([max(0, len(self.clips[i].lrot) - c - g) for i in pool], dtype=np.float64)
            wroom = room * self.weight[pool]
            if room.sum() <= 0:
                raise ValueError(f"no training trial is long enough for a gap of {g} frames with {c} context frames")
            ci = pool[min(int(np.searchsorted(np.cumsum(wroom) / wroom.sum(), ut, side="right")), len(pool) - 1)]
            a = c - 1 + min(int(ua * room[pool.index(ci)]), int(room[pool.index(ci)]) - 1)
            if uk < hp["p_keyframes"]:
                nk = 1
            elif uk < hp["p_keyframes"] + hp["p_full_context"] or c <= 2:
                nk = c
            else:
                nk = 2 + min(int(un * (c - 2)), c - 3)
            scale = 1.0 + hp["scale_aug"] * (2 * us - 1)
            items.append(_item(self.clips[ci], a, g, c, nk, scale))
        return items


# --- statistics --------------------------------------------------------------------------------------------------


def _batch(items, cfg, with_target=True):
    return build_windows(items, joint_idx=cfg["joint_idx"], parents=cfg["skeleton"]["parents"],
                         context=cfg["context"], fps=cfg["fps"], up_axis=cfg["up_axis"],
                         forward_axis=cfg["forward_axis"], max_tokens=cfg["hp"]["max_tokens"],
                         with_target=with_target)


def _scale_gaps(max_gap: int) -> list[int]:
    return sorted({int(round(x)) for x in np.geomspace(1, max_gap, 10)} | {max_gap})


def fit_stats(sampler: Sampler, cfg: dict, seed: int) -> dict:
    """Feature mean/std over random training windows, and per gap length SLERP's error: the residual scales
    (rho_rot (G, K), rho_root (G, 3)) and the loss normalisers (s_pos (G,) cm, s_rot (G,))."""
    gen = torch.Generator().manual_seed(seed + 7919)  # its own stream: the training sampler is not touched
    hp = cfg["hp"]
    xs = []
    for _ in range(hp["stat_batches"]):
        b = _batch(sampler.draw(gen, 32), cfg, with_target=False)
        xs.append(b.x[~b.pad])
    x = torch.cat(xs).double()
    mean, std = x.mean(0), x.std(0)
    std = torch.where(std < 1e-6, torch.ones_like(std), std)
    gaps = _scale_gaps(cfg["max_gap"])
    jidx = np.asarray(cfg["joint_idx"])
    rho_rot, rho_root, s_pos, s_rot = [], [], [], []
    parents = cfg["skeleton"]["parents"]
    for g in gaps:
        b = _batch(sampler.draw(gen, hp["scale_windows"], band=(g, g)), cfg)
        gm = b.gap  # (B, T)
        tl = b.target["lrot"][:, :, jidx]
        d = rot.matrix_to_6d(np.swapaxes(b.lrot[:, :, jidx], -1, -2) @ tl) - np.asarray(EYE6)  # (B, T, K, 6)
        env2 = (b.env[gm] ** 2).mean()
        rho_rot.append(np.sqrt((d[gm] ** 2).mean(axis=(0, 2)) / env2))
        rho_root.append(np.sqrt(((b.target["root"] - b.root)[gm] ** 2).mean(0) / env2))
        s_rot.append(np.abs(rot.matrix_to_6d(b.lrot[:, :, jidx]) - rot.matrix_to_6d(tl))[gm].mean())
        _, gp = forward_kinematics_torch(parents, torch.as_tensor(b.offsets), torch.as_tensor(b.lrot),
                                         torch.as_tensor(b.root))
        err = np.linalg.norm(gp.numpy() - b.target["gpos"], axis=-1).mean(-1) * cfg["unit_cm"]  # (B, T)
        s_pos.append(err[gm].mean())
    return {"feat_mean": mean.float(), "feat_std": std.float(),
            "scale_gaps": torch.tensor(gaps, dtype=torch.float32),
            "rho_rot": torch.tensor(np.maximum(np.stack(rho_rot), 1e-8), dtype=torch.float32),
            "rho_root": torch.tensor(np.maximum(np.stack(rho_root), 1e-8), dtype=torch.float32),
            "s_pos": [float(max(v, 1e-6)) for v in s_pos], "s_rot": [float(max(v, 1e-8)) for v in s_rot]}


def _interp_table(g, gaps, table) -> np.ndarray:
    return np.interp(np.log(np.maximum(np.asarray(g, dtype=np.float64), 1)), np.log(gaps), table)


# --- losses ------------------------------------------------------------------------------------------------------


def losses(model: Inbetweener, batch, cfg: dict, raw: torch.Tensor | None = None) -> dict:
    """Per-window losses (see the module docstring), averaged over the batch; also `pos_cm`, the raw cm error.
    raw: the network's output on the batch when already computed (by its DistributedDataParallel wrapper)."""
    hp = cfg["hp"]
    jidx = cfg["joint_idx"]
    lrot, _, gpos = predict_canonical(model, batch, cfg, raw=raw)
    tgt = batch.target
    f32 = dict(dtype=torch.float32, device=gpos.device)
    t_gpos = torch.as_tensor(tgt["gpos"], **f32)
    gm = torch.as_tensor(batch.gap, **f32)  # (B, T)
    nf = gm.sum(1)  # (B,)
    s_pos = torch.as_tensor(_interp_table(batch.g, cfg["s_pos_gaps"], cfg["s_pos"]), **f32)
    s_rot = torch.as_tensor(_interp_table(batch.g, cfg["s_pos_gaps"], cfg["s_rot"]), **f32)
    unit = cfg["unit_cm"]
    # sqrt with a floor: the Euclidean distance's gradient is undefined at 0, and known frames sit exactly there
    dist = torch.sqrt(((gpos - t_gpos) ** 2).sum(-1) + 1e-10).mean(-1) * unit  # (B, T)
    pos_cm = (dist * gm).sum(1) / nf  # (B,)
    p6 = rot.matrix_to_6d_torch(lrot[:, :, jidx])
    t6 = torch.as_tensor(rot.matrix_to_6d(tgt["lrot"][:, :, jidx]), **f32)
    rot_l1 = ((p6 - t6).abs().mean((-1, -2)) * gm).sum(1) / nf
    total = pos_cm / s_pos + hp["w_rot"] * rot_l1 / s_rot
    skate = torch.zeros_like(pos_cm)
    feet = cfg["feet_idx"]
    if feet and hp["w_skate"] > 0:
        fr = torch.as_tensor(batch.frame, **f32)  # tokens of long gaps are several frames apart
        tf = t_gpos[:, :, feet]  # (B, T, F, 3)
        speed = torch.zeros(tf.shape[:3], **f32)
        span = (fr[:, 2:] - fr[:, :-2])[..., None]
        speed[:, 1:-1] = (tf[:, 2:] - tf[:, :-2]).norm(dim=-1) * (cfg["fps"] * unit) / span
        contact = (speed < hp["contact_cm_s"]).float() * gm[..., None]  # cm/s
        pf = gpos[:, :, feet]
        # the foot's velocity error where it should be planted: skating is a velocity error there, and the true
        # planted foot still moves a little, so penalising speed itself would fight the position loss
        dv = ((pf[:, 1:] - pf[:, :-1]) - (tf[:, 1:] - tf[:, :-1])) / (fr[:, 1:] - fr[:, :-1])[..., None, None]
        err = torch.zeros(pf.shape[:3], **f32)
        err[:, 1:] = torch.sqrt((dv ** 2).sum(-1) + 1e-10) * unit  # cm per frame
        # in cm per 1/30 s, so the weight means the same at any frame rate
        skate = (err * contact).sum((1, 2)) * (cfg["fps"] / 30.0) / contact.sum((1, 2)).clamp(min=1)
        total = total + hp["w_skate"] * skate / s_pos
    return {"total": total.mean(), "pos_cm": pos_cm.mean().detach(), "rot": rot_l1.mean().detach(),
            "skate": skate.mean().detach()}




# --- validation and calibration: the evaluation engine on the held-out people -----------------------------------

VAL_GAPS = (1, 4, 16, 32, 64, 128)
# windows every 2 x (gap + context) frames, as the paper profile evaluates: validation runs every eval_every steps;
# calibration fits factors on them, so by default (train_inbetween's calibrate_stride_scale) it takes every window the
# evaluation engine places (1)
VAL_STRIDE_SCALE, CALIBRATION_STRIDE_SCALE = 2.0, 1.0
SHRINK_GRID = np.linspace(0.0, 1.25, 11)
GATE_GRID = (0.0, 1.0)  # the on/off "gate": per gap the correction as trained, or none (SLERP)
SHRINK_ROWS = ("keyframes", "context")  # the model's shrink table: row 0 for one known frame, row 1 for more


def val_columns(cfg: dict) -> list[str]:
    return ["val_ratio"] + [f"val_{p}_g{g}" for p in evaluation.PROTOCOLS for g in VAL_GAPS if g <= cfg["max_gap"]]


def _mean_cm(ds, methods: dict, gaps, protocol: str, val_ids, stride_scale: float) -> pd.DataFrame:
    """Mean joint position error (cm) per gap (rows) and method (columns) over the evaluation engine's windows of
    the held-out trials; NaN where a gap fits in none of them."""
    df = evaluation.evaluate(ds, methods, gaps=list(gaps), protocol=protocol, trials=list(val_ids),
                             stride_scale=stride_scale, with_l2p=False, metrics=("pos_cm",), progress=False)
    if df.empty:
        return pd.DataFrame(np.nan, index=list(gaps), columns=list(methods))
    return df.groupby(["gap", "method"])["pos_cm"].mean().unstack("method").reindex(index=list(gaps),
                                                                                     columns=list(methods))


@torch.no_grad()
def validate(model: Inbetweener, ds, val_ids, cfg: dict) -> dict:
    """The model's mean position error over SLERP's on the held-out trials per protocol and gap (columns
    val_<protocol>_g<gap>), and their mean (val_ratio)."""
    was = model.training
    row = {}
    try:
        for p, c in evaluation.PROTOCOLS.items():
            fill = InbetweenFill(model=model, config=cfg, context=c, name="model")  # (puts it in eval mode)
            cm = _mean_cm(ds, {"model": fill, "SLERP": fill_slerp}, [g for g in VAL_GAPS if g <= cfg["max_gap"]], p,
                          val_ids, VAL_STRIDE_SCALE)
            row.update({f"val_{p}_g{g}": float(cm.loc[g, "model"] / cm.loc[g, "SLERP"]) for g in cm.index})
    finally:
        model.train(was)
    ratios = [v for v in row.values() if np.isfinite(v)]
    row["val_ratio"] = float(np.mean(ratios)) if ratios else float("nan")
    return row


@torch.no_grad()
def calibrate(model: Inbetweener, ds, val_ids, cfg: dict, grid=SHRINK_GRID) -> dict:
    """Fit the residual's shrink factor per gap length and protocol on held-out people (never the test split).

    For each gap of the scale table and each protocol, the factor in `grid` with the lowest mean position error on
    the evaluation engine's windows of the held-out trials; 0 (plain SLERP, which is factor 0 exactly) unless it
    beats SLERP there by calibrate_margin. grid GATE_GRID: the on/off gate. Sets model.shrink and returns a plain
    summary for the config.
    """
    grid = np.asarray(grid, dtype=float)
    if grid[0] != 0.0:
        raise ValueError(f"calibration grid must start at 0 (SLERP), got {grid.tolist()}")
    gaps, margin = list(cfg["s_pos_gaps"]), cfg["hp"]["calibrate_margin"]
    stride = float(cfg.get("calibrate_stride_scale", CALIBRATION_STRIDE_SCALE))  # older checkpoints have none
    table, gain = np.ones((2, len(gaps))), np.ones((2, len(gaps)))
    was = model.training
    try:
        for row, p in enumerate(SHRINK_ROWS):
            fill = InbetweenFill(model=model, config=cfg, context=evaluation.PROTOCOLS[p])
            methods = fill.scaled(grid)  # one network pass per motion for all the factors
            err = _mean_cm(ds, methods, gaps, p, val_ids, stride).to_numpy()  # (G, factors)
            for gi, e in enumerate(err):
                if not np.isfinite(e).all():
                    continue  # no held-out window of this gap
                best = int(np.argmin(e))
                ok = e[best] < (1 - margin) * e[0]
                table[row, gi] = grid[best] if ok else 0.0
                gain[row, gi] = e[best] / e[0] if ok else 1.0
    finally:
        model.train(was)
    model.shrink.copy_(torch.as_tensor(table, dtype=torch.float32))
    return {"gaps": gaps, "shrink_keyframes": table[0].tolist(), "shrink_context": table[1].tolist(),
            "val_ratio_keyframes": gain[0].tolist(), "val_ratio_context": gain[1].tolist(), "val_ids": list(val_ids),
            "grid": grid.tolist()}


# --- configuration -----------------------------------------------------------------------------------------------


def build_model(cfg: dict) -> Inbetweener:
    return Inbetweener(n_joints=len(cfg["joint_idx"]), n_scale_gaps=len(cfg["s_pos_gaps"]), **cfg["arch"])


def _data_sha(clips: list[Clip]) -> str:
    h = hashlib.blake2b(digest_size=10)
    for c in clips:
        if not c.mirrored and not c.reversed and c.speed == 1.0:
            h.update(np.ascontiguousarray(c.lrot, dtype=np.float64).tobytes())
            h.update(np.ascontiguousarray(c.root, dtype=np.float64).tobytes())
            h.update(np.ascontiguousarray(c.offsets, dtype=np.float64).tobytes())
    return h.hexdigest()


def _lr_at(step: int, steps: int, lr: float, hp: dict) -> float:
    """Linear warm-up, then cosine down to final_lr_frac * lr at `steps`."""
    w = min(hp["warmup"], max(1, steps // 10))
    if step < w:
        return lr * (step + 1) / w
    p = (step - w) / max(1, steps - w)
    f = hp["final_lr_frac"]
    return lr * (f + (1 - f) * 0.5 * (1 + math.cos(math.pi * min(p, 1.0))))




def root_forward_axis(root_rot: np.ndarray, lat: int | None, up_axis: int) -> int:
    """The root joint's local axis that points forward, from its rotations root_rot (N, 3, 3) in a world whose
    up axis is up_axis. With a left-right axis: of the other two, the one farther from the world's vertical on
    average (the other is the body's own up, near the world's while walking); without one, the local axis that is
    the most horizontal on average."""
    if lat is not None:
        vertical = np.abs(root_rot[:, up_axis, :]).mean(0)  # (3,) each local axis's world-up component
        return int(min((a for a in range(3) if a != lat), key=lambda a: vertical[a]))
    hn = [np.linalg.norm(np.delete(root_rot[:, :, a], up_axis, axis=1), axis=1).mean() for a in range(3)]
    return int(np.argmax(hn))


def make_config(ds, *, batch_size, lr, seed, max_gap, context, arch, hp, train_ids, val_ids, steps) -> dict:
    """The run's plain config: data, skeleton and axes (the world's up axis from ds.spec), sizes, hyperparameters."""
    m0 = ds.motions[train_ids[0]]
    sk = m0.skeleton
    for tid in list(train_ids) + list(val_ids):
        if not ds.motions[tid].skeleton.matches(sk):
            raise ValueError(f"trial {tid} has another skeleton than {train_ids[0]}; one model per skeleton")
        if not np.isclose(ds.motions[tid].fps, m0.fps):
            raise ValueError(f"trial {tid} is at {ds.motions[tid].fps} fps, {train_ids[0]} at {m0.fps}")
    longest = max(ds.motions[t].n_frames for t in train_ids)
    if max_gap + context + 1 > longest:
        raise ValueError(f"max_gap={max_gap} with context={context} needs a training trial of at least "
                         f"{max_gap + context + 1} frames; the longest has {longest} (gaps are in frames, at "
                         f"{m0.fps:g} fps)")
    up = int(ds.spec.up_axis)
    perm = mirror_permutation(sk.names)
    lat = lateral_axis(sk.offsets, perm) if perm is not None else None
    fwd = root_forward_axis(np.concatenate([ds.motions[t].lrot[:, 0] for t in train_ids]), lat, up)
    if fwd != ds.spec.forward_axis:
        warnings.warn(f"{ds.name}: the root's forward axis in the training motions is {'xyz'[fwd]}, the dataset "
                      f"declares {'xyz'[ds.spec.forward_axis]}; the in-betweener uses {'xyz'[fwd]}", stacklevel=3)
    feet = [sk.names.index(f) for f in ds.spec.feet if f in sk.names]
    return {"dataset": ds.name, "dataset_key": ds.key, "skeleton": sk.signature(), "joints": list(ds.joints),
            "joint_idx": [int(j) for j in ds.joint_idx(m0)], "feet_idx": feet, "unit_cm": float(sk.unit_cm),
            "fps": float(m0.fps), "joint_trans": m0.joint_trans is not None, "context": int(context),
            "max_gap": int(max_gap), "max_tokens": int(hp["max_tokens"]), "up_axis": up, "forward_axis": fwd,
            "mirror_perm": perm, "lateral_axis": lat, "arch": dict(arch), "hp": dict(hp),
            "batch_size": int(batch_size), "lr": float(lr), "seed": int(seed), "steps": int(steps),
            "train_ids": list(train_ids), "val_ids": list(val_ids)}


# --- training ----------------------------------------------------------------------------------------------------


def _sampler(ds, cfg: dict) -> Sampler:
    """The sampler of the augmented training clips; records the data's hash in cfg (a run key)."""
    perm, lat, up = cfg["mirror_perm"], cfg["lateral_axis"], cfg["up_axis"]
    # the root is reflected in the world across its left-right axis when that is horizontal, else another one
    world_axis = lat if lat not in (None, up) else next(a for a in range(3) if a != up)
    clips = _clips(ds, cfg["train_ids"], perm, lat, world_axis, cfg["hp"]["speeds"])
    cfg["data_sha"] = _data_sha(clips)
    return Sampler(clips, max_gap=cfg["max_gap"], context=cfg["context"], hp=cfg["hp"])


def _init_model(cfg: dict, ck: dict | None, sampler: Sampler, seed: int) -> Inbetweener:
    """The model, initialised from torch's RNG as the run seeded it. A fresh run fits its feature statistics and
    loss normalisers here; a resumed one has them in its checkpoint (config here, buffers with the weights)."""
    if ck is not None:
        for k in ("s_pos_gaps", "s_pos", "s_rot", "calibration"):
            if k in ck["config"]:
                cfg[k] = ck["config"][k]
        return build_model(cfg)
    stats = fit_stats(sampler, {**cfg, "s_pos_gaps": None}, seed)
    cfg["s_pos_gaps"] = [int(g) for g in stats["scale_gaps"].tolist()]
    cfg["s_pos"], cfg["s_rot"] = stats["s_pos"], stats["s_rot"]
    model = build_model(cfg)
    for k in STATS:
        getattr(model, k).copy_(stats[k])
    return model


def _step(model: Inbetweener, net, opt, sampler: Sampler, run: Run, cfg: dict, step: int) -> dict:
    """One optimiser step on a global batch (every rank draws all of it, so the generator stays the same on every
    rank, and trains on its own windows); returns the history row."""
    hp, world = cfg["hp"], run.world
    for grp in opt.param_groups:
        grp["lr"] = _lr_at(step, cfg["steps"], cfg["lr"], hp)
    band = sampler.gap_band(run.gen)
    items = sampler.draw(run.gen, cfg["batch_size"], band)
    mine = items[world.shard(len(items))]
    batch = _batch(mine, cfg)
    loss = losses(model, batch, cfg, raw=net(batch))
    opt.zero_grad(set_to_none=True)
    share = world.share(len(items))
    (loss["total"] * share if share != 1.0 else loss["total"]).backward()
    torch.nn.utils.clip_grad_norm_(model.net.parameters(), hp["clip"])
    opt.step()
    names = ("loss", "pos_cm", "rot", "skate")
    vals = [loss[k].item() for k in ("total", "pos_cm", "rot", "skate")]
    if world.size > 1:  # the global batch's means: each rank's mean weighted by its windows
        vals = [v / len(items) for v in world.sum([v * len(mine) for v in vals])]
    return {**dict(zip(names, vals)), "g_lo": band[0], "g_hi": band[1], "lr": opt.param_groups[0]["lr"]}


def _checkpoint_body(model: Inbetweener, opt, cfg: dict) -> dict:
    sd = to_cpu(model.state_dict())
    return {"model": sd, "optimizer": to_cpu(opt.state_dict()), "config": cfg,
            "stats": {k: sd[k].clone() for k in STATS}, "calibrated": "calibration" in cfg}


def train_inbetween(ds, *, out_dir, steps: int, batch_size: int, lr: float, seed: int, max_gap: int = 128,
                    context: int = 10, progress: bool | None = None, threads: int = 1,
                    time_limit_s: float | None = None, val_ids=(), arch: dict | None = None,
                    hp: dict | None = None, checkpoint_every: int = 100, eval_every: int = 250,
                    resume: bool = True, device: str = "auto",
                    calibrate_stride_scale: float = CALIBRATION_STRIDE_SCALE) -> tuple[Inbetweener, pd.DataFrame]:
    """Train (or resume) an in-betweening model on ds's training trials; returns (model, history DataFrame).

    val_ids: training-split trials held out of training, scored every `eval_every` steps (model selection) and
    used for the calibration after the last step (on every calibrate_stride_scale-th window the evaluation engine
    places; not a run key, since it only acts after the last step); arch / hp: overrides of ARCH / DEFAULTS. Writes
    out_dir/history.csv and out_dir/checkpoint.pt (every `checkpoint_every` steps, at the end, and when
    time_limit_s runs out: a rerun then continues); the checkpoint loads with humangen.fills.InbetweenFill.
    Bit-exact resumption needs the same thread count and device. device: "auto", "cpu" or "cuda[:N]" (the
    windows are built on the CPU, the network and losses run on the device). Under torchrun
    every rank trains on its windows of each batch; rank 0 validates, calibrates and writes the files (the
    history of the other ranks has no validation values). The returned model is in eval mode.
    """
    check_ints(("steps", steps, 0), ("batch_size", batch_size, 1), ("seed", seed, 0), ("max_gap", max_gap, 1),
               ("context", context, 1), ("threads", threads, 1), ("checkpoint_every", checkpoint_every, 1),
               ("eval_every", eval_every, 1))
    lr = check_lr(lr)
    if isinstance(calibrate_stride_scale, bool) or not isinstance(calibrate_stride_scale, (int, float)) \
            or not np.isfinite(calibrate_stride_scale) or calibrate_stride_scale <= 0:
        raise ValueError(f"calibrate_stride_scale must be a number > 0, got {calibrate_stride_scale!r}")
    val_ids = list(val_ids)
    bad = [t for t in val_ids if t not in ds.train_ids]
    if bad:
        raise ValueError(f"val_ids must be training trials (the test split stays unseen): {bad}")
    train_ids = [t for t in ds.train_ids if t not in val_ids]
    if not train_ids:
        raise ValueError("no training trials left after removing val_ids")
    check_keys("arch", arch, ARCH)
    check_keys("hp", hp, DEFAULTS)
    arch, hp = {**ARCH, **(arch or {})}, {**DEFAULTS, **(hp or {})}
    with Run(out_dir, "inbetween", count_key="step", seed=seed, threads=threads, engine="autograd", device=device,
             progress=progress, time_limit_s=time_limit_s) as run:
        if batch_size < run.world.size:
            raise ValueError(f"batch_size={batch_size} is less than the {run.world.size} ranks (one window each)")
        cfg = make_config(ds, batch_size=batch_size, lr=lr, seed=seed, max_gap=max_gap, context=context, arch=arch,
                          hp=hp, train_ids=train_ids, val_ids=val_ids, steps=steps)
        sampler = _sampler(ds, cfg)
        cfg["threads"] = int(threads)
        cfg["calibrate_stride_scale"] = float(calibrate_stride_scale)
        ck = run.resume(cfg, RUN_KEYS, steps, resume)
        model = _init_model(cfg, ck, sampler, seed).to(run.device)
        # fused: one kernel for every parameter, several times faster than the per-tensor loop on the CPU
        # (benchmarks/bench_inbetween_step.py); a checkpoint saved by an unfused optimiser resumes unfused (its
        # param groups are restored), which the store's digest rules out for stored models
        opt = torch.optim.AdamW(model.net.parameters(), lr=lr, betas=tuple(hp["betas"]),
                                weight_decay=hp["weight_decay"], fused=True)
        cols = ["step", "loss", "pos_cm", "rot", "skate", "g_lo", "g_hi", "lr", "step_s"]
        start = run.start_history(cols + (val_columns(cfg) if val_ids else []), ck)
        run.start_rng(ck)
        if ck is not None:
            model.load_state_dict(ck["model"])
            opt.load_state_dict(ck["optimizer"])
            if start < steps and "calibration" in cfg:  # training further: the old calibration no longer fits
                del cfg["calibration"]
                model.shrink.fill_(1.0)
        net = run.world.wrap(model)

        def step(i):
            row = _step(model, net, opt, sampler, run, cfg, i)
            if val_ids and run.world.main and ((i + 1) % eval_every == 0 or i + 1 == steps):
                row.update(validate(model, ds, val_ids, cfg))
            return row

        def checkpoint(n):
            run.save(n, lambda: _checkpoint_body(model, opt, cfg))

        model.train()
        done = run.loop(start, steps, step, desc="train inbetween", checkpoint=checkpoint,
                        checkpoint_every=checkpoint_every, timing="step_s", history_every=25,
                        postfix=lambda r: {"loss": f"{r['loss']:.3f}", "cm": f"{r['pos_cm']:.2f}"})
        if done == steps and val_ids and hp["calibrate"] and "calibration" not in cfg:
            if run.world.main:
                cfg["calibration"] = calibrate(model, ds, val_ids, cfg)
            run.world.broadcast_(model.shrink)  # every rank returns the calibrated model
            checkpoint(done)
        run.finish(done, checkpoint)
        model.eval()
        return model, run.frame()
