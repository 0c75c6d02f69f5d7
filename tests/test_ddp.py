"""Data-parallel training: `torchrun --nproc_per_node=2` on the CPU (gloo) trains what one process trains.

One torchrun launch (this file run as a script) trains a VAE with each engine and a tiny in-betweener, and writes
one step's gradients; the test trains the same in one process and compares.

Tolerances. Gradients: each rank sums (pose) or averages (in-betweener) its own rows and the ranks' results are
added, so they differ from one process's only in float32 summation order: rtol 1e-4 (a wrong reduction, a sum
where a mean belongs or a lost rank, is off by a factor of two, which the weights alone would not show: Adam's
steps do not depend on the gradient's scale). Weights after training: 1e-5 absolute (seen: <= 3e-7). The one
exception is a weight whose true gradient is exactly zero (the attention's key bias): Adam normalises rounding
noise into steps of up to lr either way, so there only 2 lr per step holds. Dropout is off: with it each rank
draws its own masks, a different (equally valid) random stream.
"""
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
TORCHRUN = Path(sys.executable).with_name("torchrun")
POSE = dict(epochs=2, batch_size=8, lr=1e-3, seed=3, normalizer=None, progress=False, checkpoint_every=1)
IB = dict(steps=4, batch_size=5, lr=3e-3, seed=0, max_gap=12, context=4, threads=1, progress=False,
          arch={"d_model": 16, "n_layers": 1, "n_heads": 2, "d_ff": 32, "dropout": 0.0},
          hp={"stat_batches": 2, "scale_windows": 8, "warmup": 2, "max_tokens": 6, "calibrate": False})
KEEP = ("02_01", "07_01", "08_01")  # two training trials, one test trial of cmu-walk


def _poses(n=297, d=27):
    """n random normalised poses (297 = 37 batches of 8 and one of 1: rank 1 gets an empty last shard)."""
    g = torch.Generator().manual_seed(0)
    return torch.randn(n, d, generator=g), torch.randn(40, d, generator=g)


def _norm(d=27):
    return {"mean": np.zeros(d), "std": np.ones(d), "mode": "shared", "rep": "matrix", "eps": 1e-8}


def _dataset():
    from humangen.datasets import Dataset, load_dataset

    cmu = load_dataset("cmu-walk", progress=False)
    spec = replace(cmu.spec, trials=[t for t in cmu.spec.trials if t.id in KEEP])
    return Dataset(spec=spec, motions={k: cmu.motions[k] for k in KEEP}, normalizer=cmu.normalizer, rep=cmu.rep,
                   key=cmu.key)


def _pose_grads(engine: str, world) -> list[torch.Tensor]:
    """The gradient of one step on one global batch of 8 (this rank's rows of it under torchrun)."""
    from humangen.models import build_model
    from humangen.training.pose import make_engine

    x, _ = _poses()
    torch.manual_seed(5)
    model = build_model("vae", x.shape[1])
    eng = make_engine(engine, model, 1e-3, world=world)
    eps = torch.randn(8, 8, generator=torch.Generator().manual_seed(6))
    eng.train_epoch(x[:8], eps, 8)
    return eng.grads() if engine == "fast" else [p.grad.clone() for p in model.parameters()]


def _inbetween_grads(ds, world) -> list[torch.Tensor]:
    """The gradient of the in-betweener's loss on one global batch of 5 windows (shards of 3 and 2)."""
    from humangen.training import inbetween as I

    cfg = I.make_config(ds, batch_size=5, lr=1e-3, seed=0, max_gap=IB["max_gap"], context=IB["context"],
                        arch={**I.ARCH, **IB["arch"]}, hp={**I.DEFAULTS, **IB["hp"]}, train_ids=["02_01", "07_01"],
                        val_ids=[], steps=1)
    sampler = I._sampler(ds, cfg)
    torch.manual_seed(0)
    model = I._init_model(cfg, None, sampler, 0)
    with torch.no_grad():  # a head that is not zero, so every layer gets a gradient
        model.net.head.weight.normal_(0, 0.1, generator=torch.Generator().manual_seed(1))
    items = sampler.draw(torch.Generator().manual_seed(2), 5)
    batch = I._batch(items[world.shard(5)], cfg)
    net = world.wrap(model)  # held until after backward: its hooks reduce the gradients
    loss = I.losses(model, batch, cfg, raw=net(batch))
    (loss["total"] * world.share(5)).backward()
    return [p.grad.clone() for p in model.net.parameters()]


def _worker(out: Path) -> None:
    """Run under torchrun: every rank trains; rank 0 writes the checkpoints and the gradients."""
    from humangen.training import train, train_inbetween
    from humangen.training.scaffold import join_world, ranks_from_env

    x, xt = _poses()
    for engine in ("fast", "autograd"):
        train("vae", x, xt, out_dir=out / f"vae-{engine}", engine=engine, **dict(POSE, normalizer=_norm()))
    ds = _dataset()
    train_inbetween(ds, out_dir=out / "inbetween", val_ids=["07_01"], eval_every=100, **IB)
    world = join_world(torch.device("cpu"), *ranks_from_env())
    grads = {e: _pose_grads(e, world) for e in ("fast", "autograd")}
    grads["inbetween"] = _inbetween_grads(ds, world)
    if world.main:
        torch.save(grads, out / "grads.pt")


def _close_weights(got: dict, want: dict, lr: float, steps: int) -> None:
    for k, w in want.items():
        d = (got[k].float() - w.float()).abs()
        if k.endswith("self_attn.in_proj_bias"):
            # the key projection's bias shifts every attention logit of a query alike, which softmax ignores: its
            # gradient is 0 up to rounding, and Adam turns that noise into steps of up to lr either way
            n = d.numel() // 3
            assert d[n:2 * n].max() <= 2 * lr * steps, k
            d = torch.cat([d[:n], d[2 * n:]])
        assert d.max() <= 1e-5, k


def test_torchrun_two_ranks_train_what_one_process_trains(tmp_path):
    from humangen import checkpoints
    from humangen.training import train, train_inbetween
    from humangen.training.scaffold import World

    env = {**os.environ, "OMP_NUM_THREADS": "1", "HUMANGEN_PROGRESS": "0", "PYTHONPATH": str(ROOT)}
    run = subprocess.run([str(TORCHRUN), "--standalone", "--nproc_per_node=2", __file__, str(tmp_path / "ddp")],
                         env=env, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    ddp = tmp_path / "ddp"
    x, xt = _poses()
    steps = POSE["epochs"] * -(-len(x) // POSE["batch_size"])
    for engine in ("fast", "autograd"):
        one, hist = train("vae", x, xt, out_dir=tmp_path / engine, engine=engine, **dict(POSE, normalizer=_norm()))
        ck = checkpoints.load(ddp / f"vae-{engine}" / "checkpoint.pt", "pose")
        assert ck["env"]["world_size"] == 2 and ck["epoch"] == POSE["epochs"]
        _close_weights(ck["model"], one.state_dict(), POSE["lr"], steps)
        # the logged losses are the global batch's sums
        np.testing.assert_allclose(ck["history"]["train_loss"], hist["train_loss"], rtol=1e-4)
        np.testing.assert_allclose(ck["history"]["test_loss"], hist["test_loss"], rtol=1e-4)
    ds = _dataset()
    model, hist = train_inbetween(ds, out_dir=tmp_path / "ib", val_ids=["07_01"], eval_every=100, **IB)
    ck = checkpoints.load(ddp / "inbetween" / "checkpoint.pt", "inbetween")
    assert ck["env"]["world_size"] == 2 and ck["step"] == IB["steps"]
    _close_weights(ck["model"], model.state_dict(), IB["lr"], IB["steps"])
    np.testing.assert_allclose(ck["history"]["loss"], hist["loss"], rtol=1e-4)
    np.testing.assert_allclose(ck["history"]["val_ratio"], hist["val_ratio"], rtol=1e-4, equal_nan=True)
    grads = torch.load(ddp / "grads.pt", weights_only=True)
    one = World()
    want = {e: _pose_grads(e, one) for e in ("fast", "autograd")}
    want["inbetween"] = _inbetween_grads(ds, one)
    for key, gs in want.items():
        for g_ddp, g in zip(grads[key], gs):
            torch.testing.assert_close(g_ddp, g, rtol=1e-4, atol=1e-6 * float(g.abs().max()), msg=key)


if __name__ == "__main__":  # under torchrun
    _worker(Path(sys.argv[1]))
