"""Denormal floats and the fast engine: optimiser steps per second with and without flush-to-zero, same run.

Late in training the pose models' pre-activations grow, and the GELUs' exp(-x^2 / 2) and erfc tails underflow into
denormal floats, which x86 CPUs compute slowly; humangen.training.scaffold.Run therefore flushes them to zero while
training. This measures the difference on a model state that has them: a checkpoint of a real run when one is
given (e.g. build/models/paper/vae-*/checkpoint.pt), else a fresh model whose hidden weights are scaled up, which
puts its pre-activations where a trained model's are.

    .venv/bin/python benchmarks/bench_denormal.py [--model vae] [--checkpoint PATH] [--scale 4] [--steps 1500]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import torch  # noqa: E402

from humangen import checkpoints  # noqa: E402
from humangen.datasets import load_dataset  # noqa: E402
from humangen.models import build_model  # noqa: E402
from humangen.training.pose import FastEngine  # noqa: E402

BATCH = {"ae_large": 128, "ae_small": 8, "vae": 8}


def rate(model, opt, xs, eps, batch, flush: bool, repeats: int = 3) -> float:
    """Best steps per second of `repeats` passes over xs, each from the same state."""
    torch.set_flush_denormal(flush)
    best = 0.0
    for _ in range(repeats):
        eng = FastEngine(model, 1e-5, opt)
        t = time.perf_counter()
        eng.train_epoch(xs, eps, batch)
        best = max(best, (len(xs) // batch) / (time.perf_counter() - t))
    torch.set_flush_denormal(False)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="vae", choices=sorted(BATCH))
    ap.add_argument("--checkpoint", default=None, help="a pose checkpoint of a real run (its model and optimiser)")
    ap.add_argument("--scale", type=float, default=4.0, help="without a checkpoint: hidden weights times this")
    ap.add_argument("--steps", type=int, default=1500)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    ds = load_dataset("cmu-walk")
    xtr = torch.from_numpy(ds.split_features("train")).float()
    torch.manual_seed(0)
    opt = None
    if args.checkpoint:
        ck = checkpoints.load(args.checkpoint, "pose")
        name = ck["config"]["model"]
        model = build_model(name, xtr.shape[1])
        model.load_state_dict(ck["model"])
        opt, what = ck["optimizer"], f"{args.checkpoint} (epoch {ck['epoch']})"
    else:
        name = args.model
        model = build_model(name, xtr.shape[1])
        with torch.no_grad():
            for mod in model.modules():
                if isinstance(mod, torch.nn.Linear) and mod.in_features > 16:
                    mod.weight.mul_(args.scale)
        what = f"a fresh {name}, hidden weights x{args.scale:g}"
    b = BATCH[name]
    n = min(len(xtr), args.steps * b)
    xs = xtr[torch.randperm(len(xtr))[:n]]
    latent = getattr(model, "fc_mu", None)
    eps = torch.randn(n, latent.out_features) if latent is not None else None
    plain = rate(model, opt, xs, eps, b, flush=False)
    flushed = rate(model, opt, xs, eps, b, flush=True)
    print(f"{name} fast engine, batch {b}, {n // b} steps, one thread, state: {what}")
    print(f"  denormals computed:     {plain:8.0f} steps/s")
    print(f"  denormals flushed:      {flushed:8.0f} steps/s   ({flushed / plain:.2f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
