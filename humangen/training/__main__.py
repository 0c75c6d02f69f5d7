"""Train one model on a named dataset, in one process or data-parallel under torchrun (no profile needed).

    python -m humangen.training --model vae --epochs 700 --batch-size 8 --lr 1e-5 --out build/models/vae
    torchrun --standalone --nproc_per_node=4 -m humangen.training --model inbetween --steps 6000 \\
        --batch-size 32 --lr 1e-3 --val-subjects 06 --device auto --out build/models/inbetween

Under torchrun each rank trains on its share of every global batch (--batch-size is the global batch, as in one
process); rank 0 writes out/checkpoint.pt and out/history.csv. Rerunning the same command resumes.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

from ..models.pose_ae import MODELS


def _args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(prog="python -m humangen.training", description=__doc__.split("\n")[0])
    ap.add_argument("--model", required=True, choices=[*MODELS, "inbetween"])
    ap.add_argument("--dataset", default="cmu-walk", help="a registered dataset (humangen.datasets)")
    ap.add_argument("--out", required=True, help="output folder (checkpoint.pt, history.csv)")
    ap.add_argument("--epochs", type=int, help="pose models: epochs")
    ap.add_argument("--steps", type=int, help="in-betweener: optimiser steps")
    ap.add_argument("--batch-size", type=int, required=True, help="the global batch (all ranks together)")
    ap.add_argument("--lr", type=float, required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--device", default="auto", help="auto, cpu, cuda or cuda:N (auto: CUDA when present)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads per process")
    ap.add_argument("--engine", default="fast", choices=["fast", "autograd"],
                    help="pose models: fast (CPU) or autograd (any device)")
    ap.add_argument("--max-gap", type=int, default=128, help="in-betweener: longest gap, frames")
    ap.add_argument("--context", type=int, default=10, help="in-betweener: known frames before a gap")
    ap.add_argument("--val-subjects", nargs="*", default=[],
                    help="in-betweener: training subjects held out for validation and calibration")
    ap.add_argument("--time-limit", type=float, default=None, help="seconds; then checkpoint and stop")
    args = ap.parse_args(argv)
    need = "steps" if args.model == "inbetween" else "epochs"
    if getattr(args, need) is None:
        ap.error(f"--{need} is required for --model {args.model}")
    _check(ap, args, need)
    return args


def _check(ap: argparse.ArgumentParser, a: argparse.Namespace, need: str) -> None:
    """Every argument checked before any data is loaded (loading takes seconds, training much longer)."""
    from ..datasets import DatasetError, get_spec

    for flag, v, lo in ((need, getattr(a, need), 1), ("batch-size", a.batch_size, 1), ("threads", a.threads, 1),
                        ("max-gap", a.max_gap, 1), ("context", a.context, 1), ("seed", a.seed, 0)):
        if v < lo:
            ap.error(f"--{flag} must be >= {lo}, got {v}" + (" (a model trained for no step is untrained)"
                                                            if flag == need else ""))
    if not (math.isfinite(a.lr) and a.lr > 0):
        ap.error(f"--lr must be a positive finite number, got {a.lr}")
    if a.time_limit is not None and not (math.isfinite(a.time_limit) and a.time_limit > 0):
        ap.error(f"--time-limit must be a positive number of seconds, got {a.time_limit}")
    out = Path(a.out)
    if out.exists() and not out.is_dir():
        ap.error(f"--out {out}: is a file; give a folder (it will hold checkpoint.pt and history.csv)")
    try:
        spec = get_spec(a.dataset)
    except DatasetError as e:
        ap.error(f"--dataset {a.dataset}: {e.args[0] if e.args else e}")
    train_subjects = {t.subject for t in spec.trials if t.split == "train"}
    unknown = [s for s in a.val_subjects if s not in train_subjects]
    if unknown:
        ap.error(f"--val-subjects {' '.join(unknown)}: not training subjects of {a.dataset} "
                 f"(its training subjects: {' '.join(sorted(train_subjects))})")


def main(argv=None) -> int:
    import torch

    from ..datasets import load_dataset
    from . import train, train_inbetween

    a = _args(argv)
    ds = load_dataset(a.dataset)
    common = dict(batch_size=a.batch_size, lr=a.lr, seed=a.seed, out_dir=a.out, threads=a.threads, device=a.device,
                  time_limit_s=a.time_limit)
    if a.model == "inbetween":
        subjects = set(a.val_subjects)
        val_ids = [t.id for t in ds.spec.trials if t.split == "train" and t.subject in subjects]
        _, hist = train_inbetween(ds, steps=a.steps, max_gap=a.max_gap, context=a.context, val_ids=val_ids,
                                  **common)
    else:
        _, hist = train(a.model, ds.split_features("train"), ds.split_features("test"), epochs=a.epochs,
                        normalizer=ds.normalizer.to_dict(), engine=a.engine,
                        config={"dataset": ds.name, "dataset_key": ds.key, "joints": list(ds.joints), "rep": ds.rep},
                        **common)
    dist = torch.distributed
    if not dist.is_initialized() or dist.get_rank() == 0:
        print(hist.tail(3).to_string(index=False))
    if dist.is_initialized():
        dist.destroy_process_group()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
