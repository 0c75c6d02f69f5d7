"""Gap schedules and every fill method behind one signature: `fill(motion, gaps) -> Motion`.

A gap (a, b) means frames a and b are known keyframes and the frames strictly between them are replaced. Every
method returns a full copy of the motion with only those frames changed, so SLERP, latent interpolation and the
sequence model are scored by the same code on the same frames.

Translations (root position, and per-joint translations for files that animate them) are either copied from the
reference (`root="true"`, the report's protocol: only rotations were modelled) or linearly interpolated between
the keyframes (`root="lerp"`, what a user filling a real gap gets).
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, replace

import numpy as np
import torch

from . import checkpoints
from .device import resolve as resolve_device
from . import rotations as rot
from .features import Normalizer, features_to_rotations, pose_features
from .models.inbetween import Inbetweener, feet_root_height
from .motion import Motion, bridge_unknown, known_frames, resample, splice
from .windows import WindowItem, build_windows, interp_matrix

Gap = tuple[int, int]


def keyframe_gaps(n_frames: int, step: int) -> list[Gap]:
    """The report's schedule: keyframes at 0, step, 2*step, ...; frames after the last keyframe stay as they are."""
    if step < 1:
        raise ValueError(f"step must be >= 1, got {step}")
    return [(a, a + step) for a in range(0, n_frames - step, step)]


def check_gaps(n_frames: int, gaps: list[Gap]) -> None:
    for a, b in gaps:
        if not (0 <= a < b < n_frames):
            raise ValueError(f"gap ({a}, {b}) must satisfy 0 <= a < b < {n_frames} (both keyframes inside the motion)")


def gap_frames(gaps: list[Gap]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """For every filled frame: its index, its two keyframes and its fraction t in (0, 1). Each (N,)."""
    idx, ka, kb = [], [], []
    for a, b in gaps:
        f = np.arange(a + 1, b)
        idx.append(f)
        ka.append(np.full(f.size, a))
        kb.append(np.full(f.size, b))
    if not idx:
        e = np.zeros(0, dtype=int)
        return e, e, e, np.zeros(0)
    idx, ka, kb = (np.concatenate(x) for x in (idx, ka, kb))
    return idx, ka, kb, (idx - ka) / (kb - ka)


def _translations(out: Motion, ref: Motion, gaps, root: str) -> None:
    if root == "true":
        return
    if root != "lerp":
        raise ValueError(f"root must be 'true' or 'lerp', got {root!r}")
    idx, ka, kb, t = gap_frames(gaps)
    tt = t[:, None]
    out.root_pos[idx] = (1 - tt) * ref.root_pos[ka] + tt * ref.root_pos[kb]
    if ref.joint_trans is not None:
        out.joint_trans[idx] = (1 - tt[..., None]) * ref.joint_trans[ka] + tt[..., None] * ref.joint_trans[kb]


def fill_slerp(motion: Motion, gaps: list[Gap], root: str = "true") -> Motion:
    """Per-joint SLERP of the local rotations between the keyframes (the report's "linear")."""
    check_gaps(motion.n_frames, gaps)
    out = motion.copy()
    idx, ka, kb, t = gap_frames(gaps)
    if idx.size:
        out.lrot[idx] = rot.slerp_pairs(motion.lrot[ka], motion.lrot[kb], t)
    _translations(out, motion, gaps, root)
    return out


def fill_hold(motion: Motion, gaps: list[Gap], root: str = "true") -> Motion:
    """Zero velocity: the pose before the gap is held (translations too, with root="lerp")."""
    check_gaps(motion.n_frames, gaps)
    if root not in ("true", "lerp"):
        raise ValueError(f"root must be 'true' or 'lerp', got {root!r}")
    out = motion.copy()
    idx, ka, _, _ = gap_frames(gaps)
    out.lrot[idx] = motion.lrot[ka]
    if root == "lerp":
        out.root_pos[idx] = motion.root_pos[ka]
        if motion.joint_trans is not None:
            out.joint_trans[idx] = motion.joint_trans[ka]
    return out


def fill_lerp(motion: Motion, gaps: list[Gap], root: str = "true") -> Motion:
    """Linear interpolation of the raw 3x3 matrix entries, each block projected back onto a rotation."""
    check_gaps(motion.n_frames, gaps)
    out = motion.copy()
    idx, ka, kb, t = gap_frames(gaps)
    tt = t[:, None, None, None]
    out.lrot[idx] = rot.nearest_rotation((1 - tt) * motion.lrot[ka] + tt * motion.lrot[kb])
    _translations(out, motion, gaps, root)
    return out


@dataclass
class LatentFill:
    """The report's latent in-painting: encode both keyframes (VAE: mu), interpolate the latent linearly, decode,
    un-normalise, project each 3x3 block onto a rotation. Joints outside the model's selection are SLERPed.

    normalizer and joints are the model's own (saved in its checkpoint): a model never meets features scaled by
    another dataset's statistics."""

    model: object  # a humangen.models.pose_ae model
    normalizer: Normalizer
    joints: list[str]
    rep: str = "matrix"
    name: str = "latent"

    @classmethod
    def from_checkpoint(cls, ck_or_path, name: str | None = None, device: str = "auto") -> "LatentFill":
        from .models.pose_ae import build_model

        ck = ck_or_path if isinstance(ck_or_path, dict) else checkpoints.load(ck_or_path, "pose")
        dev = resolve_device(device)
        with checkpoints.reading(ck_or_path):
            cfg = ck["config"]
            model = build_model(cfg["model"], cfg["input_dim"])
            model.load_state_dict(ck["model"])
            fill = cls(model=model.to(dev).eval(), normalizer=Normalizer.from_dict(ck["normalizer"]),
                       joints=list(cfg["joints"]), rep=str(cfg.get("rep", "matrix")), name=name or str(cfg["model"]))
        return fill

    def _tensor(self, x: np.ndarray) -> torch.Tensor:
        dev = next(self.model.parameters(), torch.empty(0)).device  # where the model lives
        return torch.as_tensor(x, dtype=torch.float32, device=dev)

    def _features(self, motion: Motion, lrot: np.ndarray) -> tuple[np.ndarray, list[int]]:
        jidx = motion.skeleton.index(self.joints)
        return self.normalizer(pose_features(lrot, jidx, self.rep)), jidx

    def __call__(self, motion: Motion, gaps: list[Gap], root: str = "true") -> Motion:
        out = fill_slerp(motion, gaps, root=root)
        idx, ka, kb, t = gap_frames(gaps)
        if not idx.size:
            return out
        keys = np.unique(np.concatenate([ka, kb]))
        x, jidx = self._features(motion, motion.lrot[keys])
        self.model.eval()
        with torch.no_grad():
            z = self.model.encode(self._tensor(x)).double().cpu().numpy()  # (K, Z)
            pos = {k: i for i, k in enumerate(keys)}
            za, zb = z[[pos[k] for k in ka]], z[[pos[k] for k in kb]]
            zt = (1 - t[:, None]) * za + t[:, None] * zb  # (N, Z)
            dec = self.model.decode(self._tensor(zt)).double().cpu().numpy()
        rots = features_to_rotations(self.normalizer.inverse(dec), self.rep)  # (N, K, 3, 3)
        out.lrot[idx[:, None], np.asarray(jidx)[None, :]] = rots
        return out

    def autoencode(self, motion: Motion) -> Motion:
        """Every pose through the model and back (Figures 6, 7, 11): root translation and other joints kept."""
        out = motion.copy()
        x, jidx = self._features(motion, motion.lrot)
        self.model.eval()
        with torch.no_grad():
            dec = self.model.decode(self.model.encode(self._tensor(x))).double().cpu().numpy()
        out.lrot[:, jidx] = features_to_rotations(self.normalizer.inverse(dec), self.rep)
        return out


class RetargetedFill:
    """A fill trained on one body (`skeleton`: the shared body of humangen.retarget, or a dataset's skeleton) for a
    motion on any skeleton a joint map fits (CMU, Bandai Namco, AMASS/SMPL; `retarget.source_of`): the motion is
    retargeted onto the model's body, filled there (the fill resamples to its own rate), and retargeted back; joints
    of the motion no map covers (CMU's fingers) are SLERPed, translations lerped. Only the frames inside the gaps
    change, so the known frames are the input's own, bit for bit."""

    def __init__(self, fill, skeleton, name: str | None = None):
        self.fill, self.skeleton = fill, skeleton
        self.name = name or getattr(fill, "name", "retargeted")
        if hasattr(fill, "context"):
            self.context = fill.context  # evaluate() checks it against the protocol

    def __call__(self, motion: Motion, gaps: list[Gap], root: str = "lerp") -> Motion:
        from .retarget import retarget

        if motion.skeleton.signature() == self.skeleton.signature():
            return self.fill(motion, gaps, root)
        check_gaps(motion.n_frames, gaps)
        known = known_frames(motion)
        there = retarget(bridge_unknown(motion), self.skeleton)  # retargeting takes no NaN: bridged, then unknown again
        there.lrot[~known], there.root_pos[~known] = np.nan, np.nan
        filled = bridge_unknown(self.fill(there, gaps, root))
        slerp = fill_slerp(motion, gaps, root=root)
        back = retarget(filled, motion.skeleton, up_axis=motion.up_axis, unmapped=slerp.lrot)
        if motion.joint_trans is not None:
            back = self._in_source_convention(back, slerp)
        return splice(motion, back, gaps)

    @staticmethod
    def _in_source_convention(back: Motion, slerp: Motion) -> Motion:
        """A file that animates joint translations (Bandai: the trajectory on Hips, the root still at the origin)
        keeps them: its lerped translations, with the trajectory joint's moved so that joint lands where the
        retargeted fill puts it."""
        from .retarget import anchor

        sk = back.skeleton
        a = anchor(sk)
        target = back.positions()[:, a]
        out = replace(back, root_pos=slerp.root_pos.copy(), joint_trans=slerp.joint_trans.copy())
        if a == 0:
            out.root_pos[:] = target
            return out
        grot, gpos = out.global_()
        p = sk.parents[a]
        out.joint_trans[:, a] = np.einsum("tji,tj->ti", grot[:, p], target - gpos[:, p])  # R_p^T (x - x_p)
        return out


class InbetweenFill:
    """`fill(motion, gaps, root="lerp") -> Motion` with a trained in-betweening model.

    context: how many frames up to and including a it may read (1: the `keyframes` protocol, 10: `context`); it
    never reads more than that (nor more than the model was trained with) nor anything after the gap but frame b.
    Context frames that are NaN, or inside another gap of the same call, count as unknown (only the unbroken known
    run ending at a is used), so NaN in any unseen frame cannot reach the output.
    """

    def __init__(self, *, model: Inbetweener, config: dict, context: int, name: str | None = None,
                 batch_size: int = 64, calibrated: bool = True):
        if isinstance(context, bool) or not isinstance(context, (int, np.integer)) or context < 1:
            raise ValueError(f"context must be an int >= 1, got {context!r}")
        self.model = model.eval()
        self.config = config
        self.context = int(context)
        self._reads = min(self.context, int(config["context"]))  # a model trained on fewer uses only those
        self.name = name or f"inbetween-c{context}{'' if calibrated else '-uncalibrated'}"
        self.batch_size = batch_size
        self.calibrated = bool(calibrated)  # False: the raw residual (factor 1), for the calibration's ablation
        # fills of networks with the same weights that differ only in calibration (notebook 42 scores each model as
        # trained, gated and uncalibrated) may share one dict: the network then runs once per motion and gaps
        self.shared: dict | None = None

    @classmethod
    def from_checkpoint(cls, ck_or_path, context: int | None = None, name: str | None = None,
                        device: str = "auto", calibrated: bool = True) -> "InbetweenFill":
        """context None: the context it was trained with (1 gives the `keyframes` protocol); calibrated False: the
        residual unscaled, as before calibration."""
        ck = ck_or_path if isinstance(ck_or_path, dict) else checkpoints.load(ck_or_path, "inbetween")
        with checkpoints.reading(ck_or_path):
            cfg = ck["config"]
            model = Inbetweener(n_joints=len(cfg["joint_idx"]), n_scale_gaps=len(cfg["s_pos_gaps"]), **cfg["arch"])
            model.load_state_dict(ck["model"])
            for key in ("skeleton", "fps", "context", "max_tokens", "forward_axis", "hp"):
                cfg[key]  # noqa: B018 - fail here, naming the file, rather than at the first fill
        ctx = int(cfg["context"]) if context is None else context
        return cls(model=model.to(resolve_device(device)), config=cfg, context=ctx, name=name, calibrated=calibrated)

    def _check(self, motion: Motion) -> None:
        sig = motion.skeleton.signature()
        cfg = self.config["skeleton"]
        if sig != cfg:
            raise ValueError(f"{self.name}: the motion's skeleton ({len(sig['names'])} joints: "
                             f"{sig['names'][:4]}...) is not the one the model was trained on "
                             f"({len(cfg['names'])} joints: {cfg['names'][:4]}...); train a model on this skeleton")
        if (motion.joint_trans is not None) != bool(self.config.get("joint_trans", False)):
            had = "with" if self.config.get("joint_trans") else "without"
            raise ValueError(f"{self.name}: the model was trained {had} per-joint translations (joint_trans); "
                             "this motion differs")

    def __call__(self, motion: Motion, gaps: list[Gap], root: str = "lerp") -> Motion:
        self._check(motion)
        check_gaps(motion.n_frames, gaps)
        rate = float(self.config["fps"])
        if not np.isclose(motion.fps, rate):
            return self._at_model_rate(motion, gaps, root, rate)
        return self._fill(motion, gaps, root, factor=None if self.calibrated else 1.0, shared=self.shared)

    def _at_model_rate(self, motion: Motion, gaps: list[Gap], root: str, rate: float) -> Motion:
        """A motion at another frame rate: resampled to the model's, filled, resampled back; the known frames are
        the input's own. Unknown (NaN) frames are bridged from the known ones before resampling, and each resampled
        keyframe must come from known frames only: with a non-integer ratio the frames just before a and after b
        must be known too."""
        r = rate / motion.fps
        known = known_frames(motion)
        for a, b in gaps:
            known[a + 1:b] = False  # a real file has numbers in its missing frames: they must not be read either
        hi = resample(bridge_unknown(motion), rate)
        src = np.arange(hi.n_frames) / r  # each resampled frame's time in the input's frames
        i0 = np.clip(np.floor(src + 1e-9).astype(int), 0, motion.n_frames - 1)
        i1 = np.clip(np.ceil(src - 1e-9).astype(int), 0, motion.n_frames - 1)
        hi_known = known[i0] & known[i1]  # made of known frames only; the others stay unknown (NaN)
        hi.lrot[~hi_known], hi.root_pos[~hi_known] = np.nan, np.nan
        if hi.joint_trans is not None:
            hi.joint_trans[~hi_known] = np.nan
        hgaps = []
        for a, b in gaps:
            ha, hb = int(np.floor(a * r + 1e-9)), int(np.ceil(b * r - 1e-9))
            where = f"gap ({a}, {b}) at {motion.fps:g} fps: resampled to the model's {rate:g} fps, its keyframes"
            if hb > hi.n_frames - 1:
                raise ValueError(f"{self.name}: {where} would lie past the motion's last frame; end the gap earlier")
            if not (hi_known[ha] and hi_known[hb]):
                frames = sorted({int(i0[ha]), int(i1[ha]), int(i0[hb]), int(i1[hb])})
                raise ValueError(f"{self.name}: {where} come from frames {frames}, which must be known (not inside "
                                 "this or another gap); leave more known frames between gaps")
            hgaps.append((ha, hb))
        back = resample(bridge_unknown(self._fill(hi, hgaps, root, factor=None if self.calibrated else 1.0,
                                                  shared=self.shared)), motion.fps)
        n = min(back.n_frames, motion.n_frames)
        return splice(motion, replace(back, lrot=back.lrot[:n], root_pos=back.root_pos[:n],
                                      joint_trans=None if back.joint_trans is None else back.joint_trans[:n]), gaps)

    def scaled(self, factors) -> dict:
        """name -> a fill whose residual is times that factor at every gap (instead of the calibrated shrink table),
        all sharing one window build and network pass per motion and gaps: what calibrating the table scores."""
        shared: dict = {}
        return {f"x{lam:.3f}": _ScaledFill(self, float(lam), shared) for lam in factors}

    def _fill(self, motion: Motion, gaps: list[Gap], root: str, factor: float | None = None,
              shared: dict | None = None) -> Motion:
        out = fill_slerp(motion, gaps, root=root)
        gaps = [(int(a), int(b)) for a, b in gaps if b - a > 1]
        if not gaps:
            return out
        for batch, raw, cg in self._network(motion, gaps, shared):
            for i, (a, b) in enumerate(cg):
                self._apply(out, motion, batch, raw, i, a, b, root, factor)
        return out

    def _items(self, motion: Motion, gaps: list[Gap]) -> list[WindowItem]:
        """The model's view of each gap: the unbroken run of known frames up to a (at most the context) and b."""
        c_model, c = int(self.config["context"]), self._reads
        inside = np.zeros(motion.n_frames, dtype=bool)
        for a, b in gaps:
            inside[a + 1:b] = True
        items = []
        for a, b in gaps:
            g = b - a - 1
            t = c_model + g + 1
            lr = np.full((t, motion.skeleton.n_joints, 3, 3), np.nan)
            rp = np.full((t, 3), np.nan)
            tr = None if motion.joint_trans is None else np.full((t, motion.skeleton.n_joints, 3), np.nan)
            kn = np.zeros(t, dtype=bool)
            # frames a-c+1 .. a, newest first, stopping at the first one not usable
            for back in range(c):
                f = a - back
                if f < 0 or (back > 0 and inside[f]) or not self._finite(motion, f):
                    if back == 0:
                        raise ValueError(f"{self.name}: keyframe {a} of gap ({a}, {b}) is not finite")
                    break
                w = c_model - 1 - back
                lr[w], rp[w], kn[w] = motion.lrot[f], motion.root_pos[f], True
                if tr is not None:
                    tr[w] = motion.joint_trans[f]
            if not self._finite(motion, b):
                raise ValueError(f"{self.name}: keyframe {b} of gap ({a}, {b}) is not finite")
            lr[-1], rp[-1], kn[-1] = motion.lrot[b], motion.root_pos[b], True
            if tr is not None:
                tr[-1] = motion.joint_trans[b]
            items.append(WindowItem(lrot=lr, root=rp, known=kn, g=g, offsets=motion.skeleton.offsets, trans=tr))
        return items

    @torch.no_grad()
    def _network(self, motion: Motion, gaps: list[Gap], shared: dict | None) -> list:
        """[(batch, raw (B, T, K*6 + 4) on the CPU, the batch's gaps)]; with `shared`, reused for the same motion
        contents and gaps (the model must not change meanwhile: scaled() makes one per calibration)."""
        key = None
        if shared is not None:
            h = hashlib.blake2b(motion.lrot.tobytes(), digest_size=16)
            h.update(motion.root_pos.tobytes())
            if motion.joint_trans is not None:
                h.update(motion.joint_trans.tobytes())
            key = (h.digest(), tuple(gaps), self._reads)
            if key in shared:
                return shared[key]
        cfg, items = self.config, self._items(motion, gaps)
        out = []
        for s0 in range(0, len(items), self.batch_size):
            batch = build_windows(items[s0:s0 + self.batch_size], joint_idx=np.asarray(cfg["joint_idx"]),
                                  parents=cfg["skeleton"]["parents"], context=int(cfg["context"]),
                                  fps=float(motion.fps), up_axis=motion.up_axis,
                                  forward_axis=int(cfg["forward_axis"]), max_tokens=int(cfg["max_tokens"]))
            out.append((batch, self.model(batch).cpu(), gaps[s0:s0 + self.batch_size]))
        if shared is not None:
            shared.clear()  # one motion at a time: evaluate fills every method on one motion before the next
            shared[key] = out
        return out

    @torch.no_grad()
    def _apply(self, out: Motion, motion: Motion, batch, raw, i: int, a: int, b: int, root: str,
               factor: float | None) -> None:
        """Window i's residual onto SLERP (and the root's lerp) in out's frames a+1 .. b-1; factor None: the
        calibrated shrink table, else the residual times factor."""
        cfg, c_model = self.config, int(self.config["context"])
        jidx = np.asarray(cfg["joint_idx"])
        g = b - a - 1
        f_all = np.arange(c_model, c_model + g)
        tok = np.flatnonzero(batch.gap[i])
        # gap tokens -> every gap frame (the identity when the gap has no more frames than tokens)
        w = torch.as_tensor(interp_matrix(batch.frame[i, tok], f_all), dtype=raw.dtype)
        tau = (f_all - (c_model - 1)) / (g + 1)
        r = (w @ raw[i, tok])[None]
        known = batch.n_known[i:i + 1] if factor is None else None
        drot, droot, alpha = self.model.residual(r if factor is None else r * factor, (4 * tau * (1 - tau))[None],
                                                 [g], known)
        drot, droot, alpha = (v[0].double().numpy() for v in (drot, droot, alpha))
        fr = np.arange(a + 1, b)
        # right-multiplied residuals do not depend on the canonical yaw; exactly SLERP when identity
        out.lrot[fr[:, None], jidx[None]] = out.lrot[fr[:, None], jidx[None]] @ drot
        if root != "lerp":
            return
        up = motion.up_axis  # the world's: the model's canonical frame is Y-up whatever data it was trained on
        lerp_up = out.root_pos[fr, up].copy()
        out.root_pos[fr] = out.root_pos[fr] + droot @ batch.yaw[i]  # canonical -> world
        feet = list(cfg.get("feet_idx", [])) if cfg["hp"].get("feet_root", False) else []
        if feet:
            seg = out[a:b + 1]
            h = (seg.positions() - seg.root_pos[:, None])[:, feet, up]  # (g + 2, F) heights above the root
            low = h.min(-1)
            ga, gb = motion.root_pos[a, up] + low[0], motion.root_pos[b, up] + low[-1]
            y = feet_root_height(h[1:-1], tau, np.asarray(ga), np.asarray(gb))
            out.root_pos[fr, up] += alpha * (y - lerp_up)

    @staticmethod
    def _finite(motion: Motion, f: int) -> bool:
        ok = np.isfinite(motion.lrot[f]).all() and np.isfinite(motion.root_pos[f]).all()
        if motion.joint_trans is not None:
            ok = ok and np.isfinite(motion.joint_trans[f]).all()
        return bool(ok)


class _ScaledFill:
    """InbetweenFill.scaled's fills: the same signature as every fill (see the module docstring)."""

    def __init__(self, fill: InbetweenFill, factor: float, shared: dict):
        self.fill, self.factor, self.shared = fill, factor, shared
        self.context, self.name = fill.context, f"{fill.name} x{factor:g}"

    def __call__(self, motion: Motion, gaps: list[Gap], root: str = "lerp") -> Motion:
        self.fill._check(motion)
        check_gaps(motion.n_frames, gaps)
        if not np.isclose(motion.fps, float(self.fill.config["fps"])):
            raise ValueError(f"{self.name}: calibration runs at the model's own frame rate")
        return self.fill._fill(motion, gaps, root, factor=self.factor, shared=self.shared)
