"""The sequence in-betweening network: a small transformer predicting a residual on top of SLERP (and on the
root's lerp), and the buffers that turn its output into poses.

Design (following Oreshkin et al., "Motion In-betweening via Deep Delta-Interpolator"; Harvey et al. 2020):
- it reads the canonical windows of humangen.windows and outputs a 6D rotation residual per model joint, applied
  on the right of the SLERP rotation, and a root offset on top of the lerp. Both are multiplied by an envelope
  4 t (1 - t) (zero at the keyframes) and by a per-gap-length scale fitted from the training data (the typical size
  of SLERP's error at that gap), so the network's outputs are O(1) at every gap and its noise shrinks with the
  gap: tiny gaps stay at SLERP's tiny error;
- optionally (hp feet_root; off by default: it did not help on the held-out subject) the root's height follows
  the predicted legs: a per-frame weight alpha moves it towards the height that keeps the lowest foot joint on a
  ground lerped between a and b;
- the network's output at the gap tokens is interpolated linearly to every frame before the envelope is applied;
- the output layer starts at zero, so an untrained model is exactly SLERP + lerp; after training a per-gap
  factor fitted on held-out people (`Inbetweener.shrink`) scales the residual, 0 where it did not help.
"""
from __future__ import annotations

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from .. import rotations as rot
from ..skeleton import forward_kinematics_torch
from ..rotations import CANONICAL_UP
from ..windows import EYE6, WindowBatch, n_features


# --- the network -------------------------------------------------------------------------------------------------


class InbetweenNet(nn.Module):
    """Per-frame linear embedding, pre-norm transformer encoder over the window, linear head (zero at init)."""

    def __init__(self, *, n_in: int, n_out: int, d_model: int = 128, n_layers: int = 4, n_heads: int = 4,
                 d_ff: int = 256, dropout: float = 0.0):
        super().__init__()
        self.embed = nn.Linear(n_in, d_model)
        layer = nn.TransformerEncoderLayer(d_model, n_heads, d_ff, dropout=dropout, activation="gelu",
                                           batch_first=True, norm_first=True)
        # its layers hold the parameters; forward computes them itself (see there)
        self.encoder = nn.TransformerEncoder(layer, n_layers, enable_nested_tensor=False)
        self.dropout = float(dropout)
        self.norm = nn.LayerNorm(d_model)
        self.head = nn.Linear(d_model, n_out)
        # zero output: an untrained model is exactly the interpolation baseline
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)

    def forward(self, x: torch.Tensor, pad: torch.Tensor) -> torch.Tensor:
        """x (B, T, n_in), pad (B, T) bool, True at padding -> (B, T, n_out).

        The encoder's layers computed from their parameters (nn.TransformerEncoderLayer's, so its initialisation,
        names and checkpoints are kept): the operations of its pre-norm GELU path as __init__ builds it, with the
        attention written out, and dropout's masks drawn by `_Masks` at the layer's four places (attention weights,
        after attention, after the GELU, after the feed-forward) at rate `self.dropout` (the layers' own dropout
        modules are not read). torch's dropout was the largest item of a forward pass on the CPU
        (benchmarks/bench_inbetween_step.py measures both). Every window has real tokens: a row padded throughout
        would give NaN (its softmax over no key)."""
        h = self.embed(x)  # (B, T, D)
        b, t, d = h.shape
        # additive key mask (B, 1, 1, T): padded keys get -inf before the softmax
        bias = torch.zeros(pad.shape, dtype=h.dtype, device=h.device).masked_fill_(pad, float("-inf"))
        bias = bias[:, None, None, :]
        masks = _Masks(self.dropout, h.device) if self.training and self.dropout > 0 else None
        for layer in self.encoder.layers:
            att = layer.self_attn
            nh = att.num_heads
            dh = d // nh
            y = F.layer_norm(h, (d,), layer.norm1.weight, layer.norm1.bias, layer.norm1.eps)
            qkv = F.linear(y, att.in_proj_weight, att.in_proj_bias).view(b, t, 3, nh, dh).permute(2, 0, 3, 1, 4)
            q, k, v = qkv.unbind(0)  # (B, H, T, dh); one stack in the backward, not three zero-filled copies
            w = torch.softmax((q * dh ** -0.5) @ k.transpose(-1, -2) + bias, dim=-1)  # (B, H, T, T)
            if masks is not None:
                w = masks(w)
            a = (w @ v).transpose(1, 2).reshape(b, t, d)
            a = F.linear(a, att.out_proj.weight, att.out_proj.bias)
            h = h + (masks(a) if masks is not None else a)
            y = F.layer_norm(h, (d,), layer.norm2.weight, layer.norm2.bias, layer.norm2.eps)
            y = F.gelu(F.linear(y, layer.linear1.weight, layer.linear1.bias))
            if masks is not None:
                y = masks(y)
            y = F.linear(y, layer.linear2.weight, layer.linear2.bias)
            h = h + (masks(y) if masks is not None else y)
        return self.head(self.norm(h))  # (B, T, n_out)


class _Masks:
    """Inverted-dropout masks for one forward pass, drawn from a numpy PCG64 stream seeded by one draw from torch's
    global RNG: runs stay deterministic and resumable (the scaffold checkpoints that RNG), and on the CPU a mask
    costs several times less than torch's dropout (benchmarks/bench_inbetween_step.py measures both). An element is
    dropped when a uniform 16-bit integer falls below round(p * 2^16) - 2^15, so the rate is p to within 2^-17 for
    0 <= p < 1 - 2^-17 (below 2^-17 nothing is dropped); kept ones are scaled by 1 / (1 - that rate), in float32.
    Other devices use torch's dropout (their generators are fast; that path has not been measured)."""

    def __init__(self, p: float, device: torch.device):
        self.p = float(p)
        cut = int(round(self.p * 65536))
        self.cut = cut - 32768  # on the int16 values
        self.scale = np.float32(65536.0 / (65536 - cut))
        self.cpu = torch.device(device).type == "cpu"
        self.rng = np.random.default_rng(int(torch.randint(0, 2 ** 62, (1,)).item())) if self.cpu else None

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        if not self.cpu:
            return F.dropout(x, self.p, True)
        keep = (self.rng.integers(-32768, 32768, x.shape, dtype=np.int16) >= self.cut).astype(np.float32)
        keep *= self.scale
        return x * torch.from_numpy(keep).to(x.dtype)


class Inbetweener(nn.Module):
    """The network plus everything needed to turn its output into poses: feature statistics and per-gap scales.

    Buffers (saved with the weights): feat_mean/feat_std (F,); scale_gaps (G,) gap lengths of the scale tables,
    rho_rot (G, K) and rho_root (G, 3): RMS of SLERP's 6D / root error at each gap divided by the RMS envelope;
    shrink (2, G): a factor on the residual per gap for one known frame before the gap (row 0) and more (row 1),
    fitted on held-out people after training (1 = as trained, 0 = plain SLERP where the model did not help).
    """

    def __init__(self, *, n_joints: int, d_model: int = 128, n_layers: int = 4, n_heads: int = 4, d_ff: int = 256,
                 dropout: float = 0.0, n_scale_gaps: int = 1):
        super().__init__()
        self.n_joints = n_joints
        f = n_features(n_joints)
        # per token: K 6D rotation residuals, a root offset, and the weight of the feet's root height (see
        # predict_canonical)
        self.net = InbetweenNet(n_in=f, n_out=n_joints * 6 + 4, d_model=d_model, n_layers=n_layers,
                                n_heads=n_heads, d_ff=d_ff, dropout=dropout)
        self.register_buffer("feat_mean", torch.zeros(f))
        self.register_buffer("feat_std", torch.ones(f))
        self.register_buffer("scale_gaps", torch.ones(n_scale_gaps))
        self.register_buffer("rho_rot", torch.zeros(n_scale_gaps, n_joints))
        self.register_buffer("rho_root", torch.zeros(n_scale_gaps, 3))
        self.register_buffer("shrink", torch.ones(2, n_scale_gaps))

    def scales(self, g: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """Per-sample (B, K) rotation and (B, 3) root scales, log-linear in the gap length, clamped at the ends."""
        lg = np.log(_np(self.scale_gaps))
        x = np.log(np.maximum(np.asarray(g, dtype=np.float64), 1.0))
        rr, ro = _np(self.rho_rot), _np(self.rho_root)
        r = np.stack([np.interp(x, lg, rr[:, q]) for q in range(rr.shape[1])], axis=-1)
        o = np.stack([np.interp(x, lg, ro[:, q]) for q in range(3)], axis=-1)
        return torch.as_tensor(r, dtype=torch.float32), torch.as_tensor(o, dtype=torch.float32)

    def shrink_factor(self, g, n_known) -> torch.Tensor:
        """(B,) calibrated residual factors for gaps g (B,) with n_known (B,) known frames before them."""
        lg = np.log(_np(self.scale_gaps))
        x = np.log(np.maximum(np.asarray(g, dtype=np.float64), 1.0))
        sh = _np(self.shrink)
        row = (np.asarray(n_known) > 1).astype(int)
        return torch.as_tensor(np.where(row == 1, np.interp(x, lg, sh[1]), np.interp(x, lg, sh[0])),
                               dtype=torch.float32)

    def forward(self, batch: WindowBatch) -> torch.Tensor:
        """(B, T, K*6 + 3) raw network output per token, before envelope and scales."""
        dev = self.feat_mean.device
        return self.net((batch.x.to(dev) - self.feat_mean) / self.feat_std, batch.pad.to(dev))

    def residual(self, raw: torch.Tensor, env, g, n_known=None):
        """raw (B, T, K*6 + 4), env (B, T), g (B,) -> rotations to right-multiply onto SLERP (B, T, K, 3, 3),
        canonical root offsets (B, T, 3) and the feet-height weight (B, T): identity, zero and zero where raw is
        zero (and the first two where env is). With n_known (B,) the calibrated shrink factors apply (inference);
        without, the residual is as trained."""
        if n_known is not None:
            raw = raw * self.shrink_factor(g, n_known).to(raw.device)[:, None, None]
        b, t = raw.shape[:2]
        k = self.n_joints
        rs, os_ = (v.to(raw.device) for v in self.scales(g))
        env = torch.as_tensor(env, dtype=raw.dtype, device=raw.device)
        d6 = raw[..., :k * 6].reshape(b, t, k, 6) * (env[:, :, None, None] * rs[:, None, :, None])
        eye = torch.tensor(EYE6, dtype=raw.dtype, device=raw.device)
        drot = rot.sixd_to_matrix_torch(eye + d6)
        droot = raw[..., k * 6:k * 6 + 3] * (env[..., None] * os_[:, None, :])
        return drot, droot, raw[..., k * 6 + 3]


def _np(buf: torch.Tensor) -> np.ndarray:
    return buf.detach().cpu().double().numpy()


def feet_root_height(rel_up, tau, ground_a, ground_b):
    """Root height that keeps the lowest foot joint on a ground lerped between its heights at a and b.

    rel_up (..., T, F): feet joints' heights above the root; tau (..., T); ground_a/b (...,). Walking root bob
    follows the legs: tying it to the predicted legs carries over to people whose bob the model never saw."""
    low = rel_up.amin(-1) if isinstance(rel_up, torch.Tensor) else rel_up.min(-1)
    return (1 - tau) * ground_a[..., None] + tau * ground_b[..., None] - low


def predict_canonical(model: Inbetweener, batch: WindowBatch, cfg: dict, raw=None, calibrated=False):
    """Differentiable canonical prediction at the tokens: local rotations (B, T, J, 3, 3), root (B, T, 3),
    gpos (B, T, J, 3).

    root = lerp + offset, plus on the up axis alpha * (feet_root_height - lerp) with alpha from the network
    (0 at init). raw: the network's output if already computed; calibrated: apply the shrink factors (as
    InbetweenFill does). Joints outside the model keep SLERP; FK runs on the whole skeleton (the metric scores
    every joint)."""
    raw = model(batch) if raw is None else raw
    drot, droot, alpha = model.residual(raw, batch.env, batch.g, batch.n_known if calibrated else None)

    def t(a):  # the batch's numpy arrays on the network's device
        return torch.as_tensor(a, dtype=torch.float32, device=raw.device)

    base = t(batch.lrot)  # (B, T, J, 3, 3)
    jidx = torch.as_tensor(np.asarray(cfg["joint_idx"]), device=raw.device)
    lrot = base.index_copy(2, jidx, base[:, :, jidx] @ drot)
    base_root = t(batch.root)
    off = t(batch.offsets)  # (J, B, T, 3)
    _, rel = forward_kinematics_torch(cfg["skeleton"]["parents"], off, lrot, torch.zeros_like(base_root))
    root = base_root + droot
    feet, up = cfg["feet_idx"], CANONICAL_UP
    if feet and cfg["hp"].get("feet_root", False):
        h = rel[..., feet, up]  # (B, T, F)
        ar = torch.arange(len(batch.g), device=raw.device)
        ia, ib = cfg["context"] - 1, torch.as_tensor(batch.b_index, device=raw.device)
        low = h.amin(-1)
        ga = base_root[:, ia, up] + low[:, ia]
        gb = base_root[ar, ib, up] + low[ar, ib]
        y = feet_root_height(h, t(batch.tau), ga, gb)
        gm = t(batch.gap)
        e_up = torch.zeros(3, device=raw.device)
        e_up[up] = 1.0
        root = root + (alpha * gm * (y - base_root[..., up]))[..., None] * e_up
    return lrot, root, rel + root[:, :, None]
