"""The pose models' part of training (humangen.models.pose_ae): engines, shuffled batches, loss, evaluation.

The report's loop: Adam, every epoch the training poses shuffled into batches, loss = MSE summed over batch and
features [+ the VAE's KLD]. Two engines compute the same math:
- "autograd": the models' own forward, loss.backward() and torch.optim.Adam(fused=True); the reference, and the
  engine for CUDA.
- "fast" (default, CPU): FastEngine, a hand-written forward/backward for these MLPs without autograd: every step
  is a fixed list of out= calls on preallocated buffers, biases ride in the weight matrices (a ones column on
  each input), the GELU derivatives of all small layers are formed in four calls, and all parameters, gradients
  and Adam moments live in ONE flat vector so a single call of torch's fused Adam kernel updates the whole model.
  At the report's batch size of 8 a step is then bound by the memory traffic of its matmuls and by Adam (one
  sqrt and two divisions per parameter), not by Python: ~1,150 steps/s for ae_small and the VAE on one core
  here, against ~240 for the report's code's way (benchmarks/bench_train.py measures it).

Data-parallel (torchrun): both engines train each rank on its rows of every global batch; the loss is a sum over
rows, so the ranks' gradients are summed (the fast engine all-reduces its flat gradient before Adam; the autograd
engine runs in DistributedDataParallel with its loss scaled by the number of ranks).

Checkpoints (humangen.checkpoints, kind "pose") hold the model's state_dict and a torch.optim.Adam state_dict, so
either engine can resume either's run; the scaffold (humangen.training.scaffold) makes a resumed run end with
bit-for-bit the weights of an uninterrupted one (same engine, seed and thread count): each epoch's shuffle and
VAE noise come from its seeded generator, whose state is checkpointed.

Logged losses follow the report: per-pose sums in normalised space, i.e. an epoch's summed loss / N. The train
loss is the sum of the epoch's batch losses as they were trained (weights moving, VAE sampling); the test loss is
one pass over the test set after the epoch, in eval mode (the VAE decodes mu).
"""
from __future__ import annotations

import functools
import hashlib
import math
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from torch import nn

from .. import checkpoints
from ..models.pose_ae import MODELS, build_model
from .scaffold import Run, World, check_choice, check_ints, check_lr, to_cpu

ENGINES = ("fast", "autograd")
ADAM_BETAS = (0.9, 0.999)
ADAM_EPS = 1e-8
FAST_CPU_ONLY = "the fast engine runs on the CPU; use engine='autograd' on CUDA"
# A changed value of any of these makes a checkpoint belong to another run; epochs may grow (train further).
RUN_KEYS = ("model", "input_dim", "latent_dim", "batch_size", "lr", "seed", "betas", "adam_eps", "n_train",
            "n_test", "train_sha", "test_sha")


def _mine(rows, noise, world: World | None):
    """This rank's rows of every batch (B_i, ...) and of its noise (or None); all of them in one process."""
    if world is None:
        return rows, noise
    take = lambda batches: [b[world.shard(len(b))] for b in batches]  # noqa: E731
    return take(rows), (take(noise) if noise is not None else None)


def make_adam(model: nn.Module, lr: float, fused: bool = True) -> torch.optim.Adam:
    return torch.optim.Adam(model.parameters(), lr=lr, betas=ADAM_BETAS, eps=ADAM_EPS, weight_decay=0.0,
                            fused=fused)


# --- the reference engine ------------------------------------------------------------------------------------------


class AutogradEngine:
    """The models' own forward and loss, loss.backward(), torch.optim.Adam; on any device.

    world: under torchrun, each batch is this rank's rows of the global batch and the model runs inside
    DistributedDataParallel. DDP averages the ranks' gradients; the loss is a SUM over the rows, so each rank's
    loss is scaled by the number of ranks and the averaged gradient is the single-process one.
    """

    name = "autograd"

    def __init__(self, model: nn.Module, lr: float, opt_state: dict | None = None, fused: bool = True,
                 world: World | None = None):
        self.model = model
        self.world = world if world is not None and world.size > 1 else None
        self.net = self.world.wrap(model) if self.world else model
        self.opt = make_adam(model, lr, fused=fused)
        if opt_state is not None:
            self.opt.load_state_dict(opt_state)

    def step(self, x: torch.Tensor, eps: torch.Tensor | None = None) -> tuple[float, float]:
        """One optimiser step on batch x (B, D); returns the batch's summed (mse, kld) before the update."""
        self.net.train()
        out = self.net(x, eps=eps)
        loss = self.model.loss(x, out)
        self.opt.zero_grad(set_to_none=True)
        (loss["total"] * self.world.size if self.world else loss["total"]).backward()
        self.opt.step()
        return loss["mse"].item(), loss["kld"].item()

    def train_epoch(self, xs: torch.Tensor, eps: torch.Tensor | None, batch_size: int) -> tuple[float, float]:
        """xs (N, D) already in this epoch's order, eps (N, L) or None; returns the epoch's summed (mse, kld)."""
        mse = kld = 0.0
        rows, noise = _mine(xs.split(batch_size), eps.split(batch_size) if eps is not None else None, self.world)
        for xb, eb in zip(rows, noise or [None] * len(rows)):
            m, k = self.step(xb, eb)
            mse += m
            kld += k
        return mse, kld

    def sync_model(self) -> nn.Module:
        return self.model

    def optimizer_state_dict(self) -> dict:
        return self.opt.state_dict()


# --- the fast engine -----------------------------------------------------------------------------------------------


def _linear_stack(seq: nn.Sequential, where: str) -> list[tuple[nn.Linear, bool]]:
    """[(linear, followed_by_gelu)] of a Sequential made only of Linear and exact GELU layers."""
    mods, out, i = list(seq), [], 0
    while i < len(mods):
        lin = mods[i]
        if not isinstance(lin, nn.Linear) or lin.bias is None:
            raise TypeError(f"fast engine: {where}[{i}] is {lin!r}, expected a Linear with bias")
        nxt = mods[i + 1] if i + 1 < len(mods) else None
        gelu = isinstance(nxt, nn.GELU)
        if gelu and nxt.approximate != "none":
            raise TypeError(f"fast engine: {where}[{i + 1}] is a tanh GELU; only the exact one is implemented")
        if nxt is not None and not gelu and not isinstance(nxt, nn.Linear):
            raise TypeError(f"fast engine: {where}[{i + 1}] is {nxt!r}; only Linear and GELU are supported")
        out.append((lin, gelu))
        i += 2 if gelu else 1
    return out


class _Layer:
    """One dense layer in the flat vector: a block (n_in + 1, n_out) = [W^T; b], so that x_aug @ block = x W^T + b
    for x_aug = [x, 1] (no separate bias add), and x_aug^T @ g gives dW^T and db in one matmul."""

    def __init__(self, linears: list[nn.Linear], gelu: bool):
        self.linears = linears  # one, or the VAE's (fc_mu, fc_logvar) side by side
        self.n_in = linears[0].in_features
        self.n_out = sum(lin.out_features for lin in linears)
        self.gelu = gelu
        self.size = (self.n_in + 1) * self.n_out
        self.offset = 0

    def block(self, flat: torch.Tensor) -> torch.Tensor:
        return flat[self.offset:self.offset + self.size].view(self.n_in + 1, self.n_out)

    def param_views(self, flat: torch.Tensor) -> list[tuple[nn.Parameter, torch.Tensor]]:
        """(module parameter, its view in `flat` of the parameter's shape) pairs."""
        blk, pairs, c = self.block(flat), [], 0
        for lin in self.linears:
            k = lin.out_features
            pairs.append((lin.weight, blk[:self.n_in, c:c + k].t()))  # (out, in)
            pairs.append((lin.bias, blk[self.n_in, c:c + k]))
            c += k
        return pairs


# Constants as 0-d tensors: a Python scalar in an out= op costs a conversion per call.
_K = {k: torch.tensor(v, dtype=torch.float64) for k, v in
      {"zero": 0.0, "half": 0.5, "one": 1.0, "two": 2.0, "neg_r2": -1.0 / math.sqrt(2.0)}.items()}
_TWO_C = 2.0 / math.sqrt(2.0 * math.pi)
# Above this many elements per layer torch's fused GELU kernels win; below, their fixed cost (~8 us) loses to a
# few plain ops.
_ATEN_GELU_MIN = 32768


class _Program:
    """One training step at batch size b as a fixed list of calls on preallocated buffers (functools.partial
    objects, so a step is one Python loop with no allocation, attribute lookup or branching).

    Per step the caller copies the batch into `x` (or, with its ones column, into `xa`), the VAE's noise into
    `eps`, and runs `ops`. The loss sums accumulate elementwise in float32 over an epoch (no per-step reduction or
    .item()); summed once at the end, they match per-step float64 sums to ~1e-6 relative.

    __init__ is long on purpose: it writes out the step's calls in the order they run (forward, loss, backward,
    Adam), each next to the buffers it reads and writes.
    """

    def __init__(self, eng: "FastEngine", b: int):
        """Build the step's buffers and call list. One long function on purpose: the forward, loss, backward and
        Adam calls must be laid out in order on shared buffers, and splitting it would pass a dozen buffers
        around."""
        P = functools.partial
        mm, mul, addcmul = torch.mm, torch.mul, torch.addcmul
        k = {n: v.to(eng.dtype) for n, v in _K.items()}
        layers, dtype, n = eng.layers, eng.dtype, len(eng.layers)
        e = lambda *s: torch.empty(*s, dtype=dtype)  # noqa: E731
        d = layers[0].n_in
        self.b = b
        self.xa = torch.ones(b, d + 1, dtype=dtype)  # (B, D + 1): the batch and a ones column
        self.x = self.xa[:, :d]
        small = [i for i, L in enumerate(layers) if L.gelu and b * L.n_out < _ATEN_GELU_MIN]
        # The small GELU layers' pre-activations, 2 Phi and derivatives live side by side in flat buffers, so the
        # derivatives of all of them are formed by four calls after the forward pass instead of four per layer.
        tot = sum(b * layers[i].n_out for i in small)
        PRE, PHI2, T, DER = (e(tot) for _ in range(4))
        pre, phi2, der, off = {}, {}, {}, 0
        for i in small:
            m = b * layers[i].n_out
            pre[i], phi2[i], der[i] = (t[off:off + m].view(b, layers[i].n_out) for t in (PRE, PHI2, DER))
            off += m
        for i, L in enumerate(layers):
            pre.setdefault(i, e(b, L.n_out))
        aug, hid, gp, gq = {}, {}, {}, {}
        for i, L in enumerate(layers):
            if L.gelu:
                gp[i] = e(b, L.n_out)  # d loss / d output, written by the next layer's input-gradient matmul
                if i in small:
                    aug[i] = e(b, L.n_out + 1)  # the output with the ones column the next layer needs
                    aug[i][:, -1] = 1
                    hid[i] = aug[i][:, :L.n_out]
                else:
                    # aten's GELU writes wrong values into a strided out= (torch 2.13), so a big layer's output
                    # is a plain contiguous buffer and the next layer adds its bias with addmm instead
                    aug[i] = hid[i] = e(b, L.n_out)
                    gq[i] = e(b, L.n_out)  # d loss / d pre-activation (aten's GELU backward is out of place)
        inp = [self.xa] + [aug.get(i - 1) for i in range(1, n)]
        # whether layer i's input carries the ones column (else: bias by addmm, db by a sum)
        has_ones = [True] + [not (layers[i - 1].gelu and (i - 1) not in small) for i in range(1, n)]
        self.diff = e(b, layers[-1].n_out)  # (B, D)
        self.sq = torch.zeros(b, layers[-1].n_out, dtype=dtype)  # squared errors, summed over the steps
        self.kacc = None
        self.eps = None
        vae = None
        if eng.latent is not None:
            L, h = eng.latent, eng.n_enc
            z = e(b, L + 1)  # (B, L + 1)
            z[:, -1] = 1
            inp[h + 1] = z
            ghead = e(b, 2 * L)  # (B, 2L): d loss / d (mu | logvar)
            vae = dict(mu=pre[h][:, :L], lv=pre[h][:, L:], std=e(b, L), z=z[:, :L], t=e(b, L), gz=e(b, L),
                       ghead=ghead, gmu=ghead[:, :L], glv=ghead[:, L:])
            self.eps = e(b, L)
            self.kacc = torch.zeros(b, L, dtype=dtype)  # the KLD's terms 1 + lv - mu^2 - exp(lv), summed
        ops = []
        # forward
        for i, L in enumerate(layers):
            if has_ones[i]:
                ops.append(P(mm, inp[i], eng.W[i], out=pre[i]))  # (B, n_out)
            else:
                w = eng.W[i]
                ops.append(P(torch.addmm, w[L.n_in], inp[i], w[:L.n_in], out=pre[i]))
            if L.gelu and i in small:
                # gelu(x) = x Phi(x), Phi(x) = erfc(-x / sqrt 2) / 2
                ops += [P(mul, pre[i], k["neg_r2"], out=phi2[i]), P(torch.Tensor.erfc_, phi2[i]),
                        P(addcmul, k["zero"], pre[i], phi2[i], value=0.5, out=hid[i])]
            elif L.gelu:
                ops.append(P(torch._C._nn.gelu, pre[i], out=hid[i]))
            elif vae is not None and i == eng.n_enc:
                v = vae
                ops += [P(mul, v["lv"], k["half"], out=v["std"]), P(torch.Tensor.exp_, v["std"]),
                        P(addcmul, v["mu"], self.eps, v["std"], out=v["z"]),  # z = mu + eps exp(lv / 2)
                        P(torch.Tensor.add_, self.kacc, v["lv"]),
                        P(torch.Tensor.addcmul_, self.kacc, v["mu"], v["mu"], value=-1.0),
                        P(torch.Tensor.addcmul_, self.kacc, v["std"], v["std"], value=-1.0)]
        if small:
            # gelu'(x) = Phi(x) + x exp(-x^2 / 2) / sqrt(2 pi), for every small layer at once
            ops += [P(addcmul, k["zero"], PRE, PRE, value=-0.5, out=T), P(torch.Tensor.exp_, T),
                    P(addcmul, PHI2, PRE, T, value=_TWO_C, out=DER), P(torch.Tensor.mul_, DER, k["half"])]
        # loss: sum of squares; its gradient 2 (xhat - x)
        ops += [P(torch.sub, pre[n - 1], self.x, out=self.diff),  # (B, D): xhat - x
                P(torch.Tensor.addcmul_, self.sq, self.diff, self.diff),
                P(torch.Tensor.mul_, self.diff, k["two"])]
        # backward
        for i in range(n - 1, -1, -1):
            L = layers[i]
            if i == n - 1:
                g = self.diff
            elif L.gelu and i in small:
                g = gp[i]
                ops.append(P(torch.Tensor.mul_, g, der[i]))
            elif L.gelu:
                g = gq[i]
                ops.append(P(torch.ops.aten.gelu_backward.grad_input, gp[i], pre[i], grad_input=g))
            else:  # the VAE's heads
                g = vae["ghead"]
            if has_ones[i]:
                ops.append(P(mm, inp[i].t(), g, out=eng.dW[i]))  # (n_in + 1, n_out): dW^T over db
            else:
                dw = eng.dW[i]
                ops += [P(mm, inp[i].t(), g, out=dw[:L.n_in]), P(torch.sum, g, 0, out=dw[L.n_in])]
            if i == 0:
                break
            if vae is not None and i == eng.n_enc + 1:
                v = vae
                ops += [P(mm, g, eng.Wt[i], out=v["gz"]),  # d loss / dz
                        P(torch.add, v["gz"], v["mu"], out=v["gmu"]),  # dmu = dz + mu
                        # dlogvar = (dz eps std + exp(lv) - 1) / 2, exp(lv) = std^2
                        P(mul, v["gz"], self.eps, out=v["t"]), P(torch.Tensor.add_, v["t"], v["std"]),
                        P(torch.Tensor.mul_, v["t"], v["std"]), P(torch.Tensor.sub_, v["t"], k["one"]),
                        P(mul, v["t"], k["half"], out=v["glv"])]
            elif layers[i - 1].gelu:
                ops.append(P(mm, g, eng.Wt[i], out=gp[i - 1]))  # (B, n_in)
            else:
                raise TypeError("fast engine: a plain Linear may only end the decoder or be the VAE's heads")
        if eng.world is not None:  # data-parallel: the loss is a sum over rows, so the ranks' gradients add up
            ops.append(P(eng.world.all_reduce_, eng.G))
        # Adam, as torch.optim.Adam(fused=True) does it: count the step, then one fused update of everything
        ops += [P(torch.Tensor.add_, eng.step_t, _K["one"].float()),
                P(torch._fused_adam_, [eng.P], [eng.G], [eng.M], [eng.V], [], [eng.step_t], amsgrad=False,
                  lr=eng.lr, beta1=ADAM_BETAS[0], beta2=ADAM_BETAS[1], weight_decay=0.0, eps=ADAM_EPS,
                  maximize=False, grad_scale=None, found_inf=None)]
        self.ops = ops

    def reset_sums(self):
        self.sq.zero_()
        if self.kacc is not None:
            self.kacc.zero_()

    def sums(self, steps: int) -> tuple[float, float]:
        """(mse, kld) summed over the `steps` steps since reset_sums."""
        kld = 0.0
        if self.kacc is not None:
            kld = -0.5 * (self.kacc.numel() * steps + float(self.kacc.sum(dtype=torch.float64)))
        return float(self.sq.sum(dtype=torch.float64)), kld


class FastEngine:
    """Forward, backward and Adam for the pose MLPs by hand: the math of AutogradEngine, to float rounding.

    All parameters (and gradients, and Adam's moments) live in one flat vector, so one fused Adam call (torch's
    own kernel) updates the whole model. The layers are stored last-first: Adam sweeps the vector front to back,
    so the first layers' weights are the ones still in cache when the next forward pass starts.

    CPU only. world: under torchrun each rank trains on its rows of every batch, and one all_reduce of the flat
    gradient per step (before Adam) sums the ranks' gradients into the single-process one.
    """

    name = "fast"

    def __init__(self, model: nn.Module, lr: float, opt_state: dict | None = None, world: World | None = None):
        self.model, self.lr = model, float(lr)
        self.world = world if world is not None and world.size > 1 else None
        self.variational = bool(getattr(model, "variational", False))
        enc = _linear_stack(model.encoder, "encoder")
        dec = _linear_stack(model.decoder, "decoder")
        if dec[-1][1]:
            raise TypeError("fast engine: the decoder must end in a plain Linear")
        groups = [([lin], g) for lin, g in enc]
        self.n_enc = len(groups)
        self.latent = None
        if self.variational:
            heads = [model.fc_mu, model.fc_logvar]
            if heads[0].in_features != heads[1].in_features or heads[0].out_features != heads[1].out_features:
                raise TypeError("fast engine: mu and logvar heads must have the same shape")
            groups.append((heads, False))
            self.latent = heads[0].out_features
        groups += [([lin], g) for lin, g in dec]
        self.layers = [_Layer(lins, g) for lins, g in groups]
        off = 0
        for L in reversed(self.layers):
            L.offset = off
            off += L.size
        self.params = list(model.parameters())
        self.dtype = self.params[0].dtype
        if any(p.dtype != self.dtype for p in self.params):
            raise TypeError("fast engine: all parameters must have one dtype")
        covered = {id(p) for L in self.layers for p, _ in L.param_views(torch.empty(off))}
        if covered != {id(p) for p in self.params}:
            raise TypeError("fast engine: the model has parameters outside its encoder, heads and decoder")
        self.P = torch.zeros(off, dtype=self.dtype)  # parameters
        self.G = torch.zeros(off, dtype=self.dtype)  # gradients
        self.M = torch.zeros(off, dtype=self.dtype)  # Adam's first moment
        self.V = torch.zeros(off, dtype=self.dtype)  # Adam's second moment
        self.step_t = torch.zeros((), dtype=torch.float32)  # Adam's step count, kept as torch keeps it
        with torch.no_grad():
            for p, v in zip(self.params, self._ordered(self.P)):
                v.copy_(p)
        if opt_state is not None:
            self.load_optimizer_state(opt_state)
        self.W = [L.block(self.P) for L in self.layers]  # (n_in + 1, n_out)
        self.Wt = [w[:L.n_in].t() for w, L in zip(self.W, self.layers)]  # (n_out, n_in): dx = g @ W
        self.dW = [L.block(self.G) for L in self.layers]
        self._programs: dict[int, _Program] = {}

    # state in and out ------------------------------------------------------------------------------------------

    def _ordered(self, flat: torch.Tensor) -> list[torch.Tensor]:
        """Views of `flat` in model.parameters() order, each of its parameter's shape."""
        by_id = {id(p): v for L in self.layers for p, v in L.param_views(flat)}
        return [by_id[id(p)] for p in self.params]

    @torch.no_grad()
    def load_optimizer_state(self, sd: dict) -> None:
        """From a torch.optim.Adam state_dict of this model (params in model.parameters() order)."""
        state = sd.get("state", {})
        if not state:
            self.M.zero_(), self.V.zero_(), self.step_t.zero_()
            return
        for i, (m, v) in enumerate(zip(self._ordered(self.M), self._ordered(self.V))):
            m.copy_(state[i]["exp_avg"])
            v.copy_(state[i]["exp_avg_sq"])
        self.step_t.fill_(float(state[0]["step"]))

    def optimizer_state_dict(self) -> dict:
        """The dict torch.optim.Adam(fused=True) would hold after the same steps."""
        sd = make_adam(self.model, self.lr, fused=True).state_dict()
        if float(self.step_t) > 0:
            sd["state"] = {i: {"step": self.step_t.clone(), "exp_avg": m.contiguous().clone(),
                               "exp_avg_sq": v.contiguous().clone()}
                           for i, (m, v) in enumerate(zip(self._ordered(self.M), self._ordered(self.V)))}
        return sd

    @torch.no_grad()
    def sync_model(self) -> nn.Module:
        """Copy the flat parameters into the model's own (for eval, checkpoints, the caller)."""
        for p, v in zip(self.params, self._ordered(self.P)):
            p.copy_(v)
        return self.model

    def grads(self) -> list[torch.Tensor]:
        """The last step's gradients, in model.parameters() order (for tests)."""
        return [g.contiguous().clone() for g in self._ordered(self.G)]

    # steps -------------------------------------------------------------------------------------------------------

    def _program(self, b: int) -> _Program:
        if b not in self._programs:
            self._programs[b] = _Program(self, b)
        return self._programs[b]

    @torch.no_grad()
    def step(self, x: torch.Tensor, eps: torch.Tensor | None = None) -> tuple[float, float]:
        """One optimiser step on batch x (B, D); returns the batch's summed (mse, kld), as AutogradEngine.step."""
        prog = self._program(x.shape[0])
        prog.reset_sums()
        prog.x.copy_(x)
        if prog.eps is not None:
            prog.eps.copy_(eps)
        for op in prog.ops:
            op()
        return prog.sums(1)

    @torch.no_grad()
    def train_epoch(self, xs: torch.Tensor, eps: torch.Tensor | None, batch_size: int) -> tuple[float, float]:
        """xs (N, D) in this epoch's order, eps (N, L) or None; returns the epoch's summed (mse, kld)."""
        n, d = xs.shape
        xa = torch.ones(n, d + 1, dtype=self.dtype)  # (N, D + 1): each batch then copies in one contiguous block
        xa[:, :d] = xs
        rows, noise = _mine(xa.split(batch_size), eps.split(batch_size) if eps is not None else None, self.world)
        mse = kld = 0.0
        nfull = n // batch_size
        for lo, hi in [(0, nfull), (nfull, len(rows))]:  # the full batches, then the short last one
            if hi <= lo:
                continue
            prog = self._program(rows[lo].shape[0])
            prog.reset_sums()
            ops, xcopy = prog.ops, prog.xa.copy_
            ecopy = prog.eps.copy_ if noise is not None else None
            for j in range(lo, hi):
                xcopy(rows[j])
                if ecopy is not None:
                    ecopy(noise[j])
                for op in ops:
                    op()
            m, k = prog.sums(hi - lo)
            mse += m
            kld += k
        return mse, kld


def make_engine(engine: str, model: nn.Module, lr: float, opt_state: dict | None = None,
                world: World | None = None):
    if engine == "fast":
        return FastEngine(model, lr, opt_state, world=world)
    if engine == "autograd":
        return AutogradEngine(model, lr, opt_state, world=world)
    raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")


# --- evaluation ----------------------------------------------------------------------------------------------------


@torch.no_grad()
def evaluate(model: nn.Module, x: torch.Tensor, chunk: int = 4096) -> dict:
    """Summed losses over every row of x (N, D) in eval mode (the VAE uses mu): {'mse', 'kld', 'total'}."""
    was = model.training
    model.eval()
    mse = kld = 0.0
    try:
        for xb in x.split(chunk):
            loss = model.loss(xb, model(xb))
            mse += float(loss["mse"])
            kld += float(loss["kld"])
    finally:
        model.train(was)
    return {"mse": mse, "kld": kld, "total": mse + kld}


# --- data and checkpoints ------------------------------------------------------------------------------------------


def _normalizer_plain(normalizer: dict, d: int) -> dict:
    out = {}
    for k, v in normalizer.items():
        if isinstance(v, (np.ndarray, torch.Tensor, list, tuple)):
            t = torch.as_tensor(np.asarray(v, dtype=np.float64))
            if k in ("mean", "std") and t.shape != (d,):
                raise ValueError(f"normalizer {k!r} has shape {tuple(t.shape)}, the data has {d} features")
            out[k] = t
        elif isinstance(v, (np.floating, np.integer)):
            out[k] = v.item()
        else:
            out[k] = checkpoints.plain(v, f"normalizer[{k!r}]")
    return out


def load_model(path: str | Path) -> tuple[nn.Module, dict]:
    """The trained model (eval mode, float32) and the whole checkpoint dict."""
    ck = checkpoints.load(path, "pose")
    cfg = ck["config"]
    model = build_model(cfg["model"], cfg["input_dim"])
    model.load_state_dict(ck["model"])
    model.eval()
    return model, ck


def _sha(x: torch.Tensor) -> str:
    return hashlib.blake2b(x.contiguous().numpy().tobytes(), digest_size=10).hexdigest()


def _as_tensor(x, what: str) -> torch.Tensor:
    t = torch.as_tensor(np.asarray(x) if not isinstance(x, torch.Tensor) else x)
    if t.ndim != 2 or t.shape[0] == 0 or t.shape[1] == 0:
        raise ValueError(f"{what} must be a non-empty (N, D) array, got shape {tuple(t.shape)}")
    t = t.to(torch.float32).contiguous()
    if not torch.isfinite(t).all():
        raise ValueError(f"{what} has non-finite values")
    return t


def _config(name, model, xtr, xte, *, batch_size, lr, seed, epochs, engine, threads, checkpoint_every,
            extra) -> dict:
    n, d = xtr.shape
    cfg = {"model": name, "input_dim": d, "latent_dim": model.latent_dim, "batch_size": int(batch_size),
           "lr": float(lr), "seed": int(seed), "epochs": int(epochs), "betas": list(ADAM_BETAS),
           "adam_eps": ADAM_EPS, "n_train": n, "n_test": int(xte.shape[0]), "train_sha": _sha(xtr),
           "test_sha": _sha(xte), "engine": engine, "threads": int(threads), "dtype": "float32",
           "checkpoint_every": int(checkpoint_every)}
    # the caller's own entries (dataset name, profile, ...) sit beside ours, so config["dataset"] just works
    extra = checkpoints.plain(dict(extra or {}))
    clash = sorted(set(extra) & set(cfg))
    if clash:
        raise ValueError(f"config keys {clash} are reserved for the training parameters")
    return {**cfg, **extra}


# --- training ------------------------------------------------------------------------------------------------------


def train(name: str, train_x, test_x, *, epochs: int, batch_size: int, lr: float, seed: int,
          out_dir: str | Path, normalizer: dict, config: dict | None = None, progress: bool | None = None,
          checkpoint_every: int = 10, engine: str = "fast", threads: int = 1, resume: bool = True,
          device: str = "auto", time_limit_s: float | None = None) -> tuple[nn.Module, pd.DataFrame]:
    """Train model `name` on normalised poses train_x (N, D); test_x (M, D) is evaluated after every epoch.

    Writes out_dir/history.csv (after every epoch) and out_dir/checkpoint.pt (every `checkpoint_every` epochs,
    at the end, and when time_limit_s runs out). With resume=True an existing checkpoint of the same run (model,
    data, batch size, lr, seed) is continued; one of another run is an error. `threads`: torch's intra-op threads
    for this process (1: the pipeline trains one model per core); bit-exact resumption needs the same engine and
    thread count. device: "auto" (CUDA for the autograd engine when available; the fast engine is CPU code),
    "cpu" or "cuda[:N]". Under torchrun every rank trains on its rows of each batch (see the module docstring).
    Returns the model of the last epoch (eval mode, on the device) and the history (one row per epoch).
    """
    if name not in MODELS:
        raise ValueError(f"unknown model {name!r}; known: {sorted(MODELS)}")
    check_ints(("epochs", epochs, 0), ("batch_size", batch_size, 1), ("seed", seed, 0),
               ("checkpoint_every", checkpoint_every, 1), ("threads", threads, 1))
    lr = check_lr(lr)
    check_choice("engine", engine, ENGINES)
    xtr, xte = _as_tensor(train_x, "train_x"), _as_tensor(test_x, "test_x")
    if xte.shape[1] != xtr.shape[1]:
        raise ValueError(f"test_x has {xte.shape[1]} features, train_x {xtr.shape[1]}")
    n, d = xtr.shape
    norm = _normalizer_plain(dict(normalizer), d)
    with Run(out_dir, "pose", count_key="epoch", seed=seed, threads=threads, engine=engine, device=device,
             cpu_only=FAST_CPU_ONLY if engine == "fast" else None, progress=progress,
             time_limit_s=time_limit_s) as run:
        model = build_model(name, d)  # the run's seeded RNG: the same initialisation on every rank
        cfg = _config(name, model, xtr, xte, batch_size=batch_size, lr=lr, seed=seed, epochs=epochs,
                      engine=engine, threads=threads, checkpoint_every=checkpoint_every, extra=config)
        ck = run.resume(cfg, RUN_KEYS, epochs, resume)
        cols = ["epoch", "train_loss", "test_loss"]
        cols += ["train_mse", "train_kld", "test_mse", "test_kld"] if model.variational else []
        start = run.start_history(cols + ["epoch_s"], ck)
        run.start_rng(ck)
        if ck is not None:
            model.load_state_dict(ck["model"])
        eng = make_engine(engine, model.to(run.device), lr, ck["optimizer"] if ck else None, run.world)
        step = functools.partial(_epoch, eng, run, xtr, xte, batch_size=batch_size)

        def checkpoint(epoch):
            run.save(epoch, lambda: {"model": to_cpu(eng.sync_model().state_dict()),
                                     "optimizer": to_cpu(eng.optimizer_state_dict()), "config": cfg,
                                     "normalizer": norm})

        run.write_history()
        done = run.loop(start, epochs, step, desc=f"train {name}", checkpoint=checkpoint,
                        checkpoint_every=checkpoint_every, timing="epoch_s",
                        postfix=lambda r: {"train": f"{r['train_loss']:.3f}", "test": f"{r['test_loss']:.3f}"})
        run.finish(done, checkpoint)  # epochs=0: the initial model
        model = eng.sync_model()
        model.eval()
        return model, run.frame()


def _epoch(eng, run: Run, xtr: torch.Tensor, xte: torch.Tensor, epoch: int, *, batch_size: int) -> dict:
    """One epoch: the shuffle and VAE noise from the run's generator (the same on every rank, on the CPU so
    every device draws the same numbers), training, then the test loss; the history row."""
    n, dev = len(xtr), run.device
    latent = eng.model.latent_dim if eng.model.variational else None
    perm = torch.randperm(n, generator=run.gen)
    eps = torch.randn(n, latent, generator=run.gen).to(dev) if latent else None
    mse, kld = run.world.sum(eng.train_epoch(xtr[perm].to(dev), eps, batch_size))
    # each rank scores its rows of the test set: the losses are sums
    te = evaluate(eng.sync_model(), xte[run.world.shard(len(xte))].to(dev))
    te_mse, te_kld = run.world.sum([te["mse"], te["kld"]])
    row = {"train_loss": (mse + kld) / n, "test_loss": (te_mse + te_kld) / len(xte)}
    if latent:
        row.update(train_mse=mse / n, train_kld=kld / n, test_mse=te_mse / len(xte), test_kld=te_kld / len(xte))
    return row
