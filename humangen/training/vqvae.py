"""Training of the VQ-VAE pose model (humangen.models.vqvae) on the pose models' data and recipe: normalised poses
(N, D), Adam as the report's models (humangen.training.pose: no weight decay, no scheduler, the last epoch kept),
the test loss after every epoch. Its own module, so the report's models' training code (and so their stored
models) is untouched by it.

The codebook starts as the encoder's outputs for `codes` training poses drawn by the run's generator; the codes
then follow moving averages (decay `decay`) of the encoder outputs nearest to them, and every code that no training
pose chose during an epoch restarts at the encoding of a random training pose (the run's generator), so the
codebook stays in use (Dhariwal et al. 2020's random restarts). Checkpoints are the pose models' format
(config["model"] = "vqvae"; humangen.checkpoints kind "pose"), resumed bit-for-bit by the training scaffold.
"""
from __future__ import annotations

import functools
from pathlib import Path

import pandas as pd
import torch

from ..models.vqvae import PoseVQVAE
from .pose import _as_tensor, _normalizer_plain, _sha, make_adam
from .scaffold import Run, check_ints, check_lr, to_cpu

NAME = "vqvae"
DEFAULTS = {"codes": 512, "beta": 0.25, "latent_dim": 8, "decay": 0.99}
RUN_KEYS = ("model", "input_dim", "latent_dim", "codes", "beta", "decay", "batch_size", "lr", "seed", "n_train",
            "train_sha", "test_sha")


def build(cfg: dict) -> PoseVQVAE:
    return PoseVQVAE(input_dim=int(cfg["input_dim"]), latent_dim=int(cfg["latent_dim"]), codes=int(cfg["codes"]),
                     beta=float(cfg["beta"]))


def load_state(ck: dict) -> PoseVQVAE:
    """The trained model of a checkpoint (eval mode, float32)."""
    model = build(ck["config"])
    model.load_state_dict(ck["model"])
    return model.eval()


def _losses(model: PoseVQVAE, x: torch.Tensor, chunk: int = 4096) -> tuple[float, float, torch.Tensor]:
    """(summed reconstruction MSE, summed total loss, per-code use counts) over every row of x, in eval mode."""
    mse = total = 0.0
    used = torch.zeros(model.codes, dtype=torch.long)
    with torch.no_grad():
        for xb in x.split(chunk):
            out = model(xb)
            loss = model.loss(xb, out)
            mse, total = mse + float(loss["mse"]), total + float(loss["total"])
            used += torch.bincount(out["idx"], minlength=model.codes)
    return mse, total, used


def _epoch(model, opt, run: Run, xtr: torch.Tensor, xte: torch.Tensor, epoch: int, *, batch_size: int,
           decay: float) -> dict:
    model.train()
    perm = torch.randperm(len(xtr), generator=run.gen)
    mse = total = 0.0
    chosen = torch.zeros(model.codes, dtype=torch.bool)
    for i in range(0, len(xtr), batch_size):
        xb = xtr[perm[i:i + batch_size]]
        out = model(xb)
        loss = model.loss(xb, out)
        opt.zero_grad(set_to_none=True)
        loss["total"].backward()
        opt.step()
        model.ema_update(out["z_e"].detach(), out["idx"], decay)
        chosen[out["idx"]] = True
        mse, total = mse + float(loss["mse"].detach()), total + float(loss["total"].detach())
    dead = (~chosen).nonzero().flatten()
    if len(dead):
        with torch.no_grad():
            model.set_codes(dead, model.encoder(xtr[torch.randint(len(xtr), (len(dead),), generator=run.gen)]))
    model.eval()
    te_mse, te_total, used = _losses(model, xte)
    return {"train_loss": total / len(xtr), "test_loss": te_total / len(xte), "train_mse": mse / len(xtr),
            "test_mse": te_mse / len(xte), "test_codes_used": int((used > 0).sum()), "restarted": int(len(dead))}


def train_vqvae(train_x, test_x, *, epochs: int, batch_size: int, lr: float, seed: int, out_dir: str | Path,
                normalizer: dict, config: dict | None = None, progress: bool | None = None, threads: int = 1,
                resume: bool = True, codes: int = DEFAULTS["codes"], beta: float = DEFAULTS["beta"],
                latent_dim: int = DEFAULTS["latent_dim"], decay: float = DEFAULTS["decay"], checkpoint_every: int = 10) -> tuple[PoseVQVAE, pd.DataFrame]:
    """Train the VQ-VAE on normalised poses train_x (N, D); test_x (M, D) is scored after every epoch. Writes
    out_dir/history.csv and out_dir/checkpoint.pt (every `checkpoint_every` epochs and at the end). Returns the
    model of the last epoch (eval mode) and the history (one row per epoch)."""
    check_ints(("epochs", epochs, 1), ("batch_size", batch_size, 1), ("seed", seed, 0), ("threads", threads, 1),
               ("codes", codes, 2), ("latent_dim", latent_dim, 1), ("checkpoint_every", checkpoint_every, 1))
    lr = check_lr(lr)
    if not 0 < float(decay) < 1:
        raise ValueError(f"the codebook's moving-average decay must lie in (0, 1), got {decay}")
    xtr, xte = _as_tensor(train_x, "train_x"), _as_tensor(test_x, "test_x")
    if xte.shape[1] != xtr.shape[1]:
        raise ValueError(f"test_x has {xte.shape[1]} features, train_x {xtr.shape[1]}")
    if codes > len(xtr):
        raise ValueError(f"codes={codes} is more than the {len(xtr)} training poses the codebook starts from")
    n, d = xtr.shape
    norm = _normalizer_plain(dict(normalizer), d)
    with Run(out_dir, "pose", count_key="epoch", seed=seed, threads=threads, engine="autograd", device="cpu",
             progress=progress) as run:
        cfg = {"model": NAME, "input_dim": d, "latent_dim": int(latent_dim), "codes": int(codes), "beta": float(beta),
               "decay": float(decay), "batch_size": int(batch_size), "lr": float(lr), "seed": int(seed), "epochs": int(epochs),
               "n_train": n, "n_test": int(len(xte)), "train_sha": _sha(xtr), "test_sha": _sha(xte),
               "engine": "autograd", "threads": int(threads), "dtype": "float32"}
        clash = sorted(set(config or {}) & set(cfg))
        if clash:
            raise ValueError(f"config keys {clash} are reserved for the training parameters")
        cfg.update(dict(config or {}))
        model = build(cfg)  # the run's seeded RNG: the same initialisation every time
        ck = run.resume(cfg, RUN_KEYS, epochs, resume)
        start = run.start_history(["epoch", "train_loss", "test_loss", "train_mse", "test_mse", "test_codes_used",
                                   "restarted", "epoch_s"], ck)
        run.start_rng(ck)
        opt = make_adam(model, lr, fused=False)
        if ck is not None:
            model.load_state_dict(ck["model"])
            opt.load_state_dict(ck["optimizer"])
        else:
            with torch.no_grad():
                pick = torch.randperm(n, generator=run.gen)[:codes]
                model.set_codes(torch.arange(codes), model.encoder(xtr[pick]))
        step = functools.partial(_epoch, model, opt, run, xtr, xte, batch_size=batch_size,
                                 decay=float(decay))

        def checkpoint(epoch):
            run.save(epoch, lambda: {"model": to_cpu(model.state_dict()), "optimizer": to_cpu(opt.state_dict()),
                                     "config": cfg, "normalizer": norm})

        run.write_history()
        done = run.loop(start, epochs, step, desc="train vqvae", checkpoint=checkpoint,
                        checkpoint_every=checkpoint_every, timing="epoch_s",
                        postfix=lambda r: {"train": f"{r['train_loss']:.3f}", "codes": int(r["test_codes_used"])})
        run.finish(done, checkpoint)
        model.eval()
        return model, run.frame()
