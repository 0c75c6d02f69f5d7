"""Training speed: optimiser steps per second of each model at the report's batch size, and the paper profile's
projected wall time.

Compared, on the real cmu-walk training poses, in one run:
- baseline: the report's code's way: float64, a Dataset returning one normalised pose per item,
  DataLoader(shuffle=True, num_workers=4), autograd, torch.optim.Adam. Timed with torch's default thread count
  and with one thread; the faster counts (so a busy machine cannot flatter the ratio).
- autograd32: plain PyTorch done well: float32 tensors in memory, autograd, torch.optim.Adam(fused=True).
- fast: humangen.training.pose.FastEngine (hand-written forward/backward, one flat fused Adam), one thread.
Then the paper profile (notebooks/profiles/paper.yaml: ceil(N / batch) steps x epochs per model, plus one
test-set evaluation per epoch) is
projected for two processes of one thread each, as the pipeline trains the three models: once from the solo
rates and once with the slow-down measured when two training processes share the machine.

    .venv/bin/python benchmarks/bench_train.py [--quick]
"""
from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import os
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import torch  # noqa: E402
import yaml  # noqa: E402
from torch.utils.data import DataLoader, Dataset  # noqa: E402

from humangen import paths  # noqa: E402
from humangen.datasets import load_dataset  # noqa: E402
from humangen.models import build_model  # noqa: E402
from humangen.training.pose import AutogradEngine, FastEngine, evaluate  # noqa: E402

ORDER = ["ae_large", "ae_small", "vae"]
MAX_S = 10.0  # seconds at most per measurement
# the report's hyperparameters per model (epochs, batch_size, lr), as the pipeline runs them
PAPER_HPARAMS = yaml.safe_load((paths.PROFILES / "paper.yaml").read_text())["models"]


class OriginalPoses(Dataset):
    """As the report's code: raw float64 features, normalised one pose at a time in __getitem__."""

    def __init__(self, raw: np.ndarray, mean: np.ndarray, std: np.ndarray, eps: float):
        self.raw, self.mean, self.den = raw, mean, std + eps

    def __len__(self):
        return len(self.raw)

    def __getitem__(self, i):
        return torch.from_numpy((self.raw[i] - self.mean) / self.den)


def _batches(loader):
    while True:  # epochs restart the workers, as in the original loop
        yield from loader


def baseline_rate(name, raw, norm, batch, steps, threads):
    torch.set_num_threads(threads)
    ds = OriginalPoses(raw, norm["mean"], norm["std"], norm["eps"])
    loader = DataLoader(ds, batch_size=batch, shuffle=True, num_workers=4)
    torch.manual_seed(0)
    model = build_model(name, raw.shape[1]).double()
    opt = torch.optim.Adam(model.parameters(), lr=1e-5)
    it = _batches(loader)

    def step(x):
        out = model(x)
        loss = model.loss(x, out)["total"]
        opt.zero_grad()
        loss.backward()
        opt.step()

    for _ in range(20):
        step(next(it))
    done, t0 = 0, time.perf_counter()
    # capped in time too: with more threads than free cores OpenMP can slow a step a hundredfold
    while done < steps and time.perf_counter() - t0 < MAX_S:
        step(next(it))
        done += 1
    rate = done / (time.perf_counter() - t0)
    del it, loader
    return rate


def engine_rate(kind, name, x, batch, steps):
    """Steps/s of one engine at one thread; x: (N, D) float32 normalised training poses."""
    torch.set_num_threads(1)
    torch.manual_seed(0)
    model = build_model(name, x.shape[1])
    eng = FastEngine(model, 1e-5) if kind == "fast" else AutogradEngine(model, 1e-5)
    g = torch.Generator().manual_seed(0)
    lat = model.latent_dim if model.variational else None
    warm = min(len(x), 20 * batch)
    eng.train_epoch(x[:warm], torch.randn(warm, lat, generator=g) if lat else None, batch)
    done, t0 = 0, time.perf_counter()
    while done < steps:  # whole epochs when steps exceed one, else the first `steps` batches of one
        n = min(len(x), (steps - done) * batch)
        perm = torch.randperm(len(x), generator=g)[:n]
        eng.train_epoch(x[perm], torch.randn(n, lat, generator=g) if lat else None, batch)
        done += math.ceil(n / batch)
    rate = done / (time.perf_counter() - t0)
    return rate, eng


def _parallel_worker(name, x, batch, steps, q):
    rate, _ = engine_rate("fast", name, x, batch, steps)
    q.put((name, rate))


def parallel_rates(x, steps):
    """Steps/s of the two batch-8 models trained at the same time in two processes."""
    ctx = mp.get_context("fork")
    q = ctx.Queue()
    procs = [ctx.Process(target=_parallel_worker, args=(n, x, PAPER_HPARAMS[n]["batch_size"], steps, q))
             for n in ("vae", "ae_small")]
    for p in procs:
        p.start()
    out = dict(q.get() for _ in procs)
    for p in procs:
        p.join()
    return out


def schedule(jobs: dict, slowdown: float = 1.0) -> float:
    """Wall seconds for jobs {name: solo seconds} on two one-thread processes, longest first onto the less loaded
    one; while both processes run each goes `slowdown` times slower than alone."""
    load = [0.0, 0.0]
    for t in sorted(jobs.values(), reverse=True):
        load[int(load[1] < load[0])] += t
    work = sorted(load)  # solo seconds per lane
    both = work[0] * slowdown  # until the shorter lane ends, both run
    return both + (work[1] - work[0])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps (a smoke run; numbers are rougher)")
    args = ap.parse_args(argv)
    warnings.filterwarnings("ignore", message="This DataLoader will create")
    t_start = time.perf_counter()
    load = os.getloadavg()[0]
    ds = load_dataset("cmu-walk", progress=False)
    raw = ds.split_features("train", normalized=False)
    xtr = torch.from_numpy(ds.split_features("train")).float()
    xte = torch.from_numpy(ds.split_features("test")).float()
    norm = ds.normalizer.to_dict()
    n = len(xtr)
    scale = 0.25 if args.quick else 1.0
    print(f"cmu-walk train poses: {tuple(xtr.shape)}, test {tuple(xte.shape)}; torch {torch.__version__}, "
          f"{os.cpu_count()} CPUs, default threads {torch.get_num_threads()}, load average {load:.2f}")
    if load > 0.5:
        print("  note: the machine was not idle when the benchmark started; rates may be low", flush=True)
    default_threads = torch.get_num_threads()
    rows = []
    for name in ORDER:
        hp = PAPER_HPARAMS[name]
        b = hp["batch_size"]
        big = b >= 64
        base_steps = int((254 if big else 500) * scale)
        base = max(baseline_rate(name, raw, norm, b, base_steps, t) for t in sorted({1, default_threads}))
        auto, _ = engine_rate("autograd", name, xtr, b, int((254 if big else 1000) * scale))
        fast, eng = engine_rate("fast", name, xtr, b, int((508 if big else 2000) * scale))
        print(f"  {name}: baseline {base:.0f}, autograd32 {auto:.0f}, fast {fast:.0f} steps/s", flush=True)
        model = eng.sync_model()
        t0 = time.perf_counter()
        for _ in range(3):
            evaluate(model, xte)
        eval_s = (time.perf_counter() - t0) / 3
        spe = math.ceil(n / b)
        steps = spe * hp["epochs"]
        rows.append(dict(name=name, batch=b, spe=spe, epochs=hp["epochs"], steps=steps, base=base, auto=auto,
                         fast=fast, eval_s=eval_s, fast_s=steps / fast + hp["epochs"] * eval_s,
                         base_s=steps / base + hp["epochs"] * eval_s))
    torch.set_num_threads(1)
    par = parallel_rates(xtr, int(2000 * scale))
    solo = {r["name"]: r["fast"] for r in rows}
    slow = float(np.mean([solo[k] / v for k, v in par.items()]))

    print()
    print("optimiser steps per second, each model at the report's batch size (one process)")
    hdr = (f"{'model':<9}{'batch':>6}{'baseline':>10}{'autograd32':>12}{'fast':>8}{'fast/base':>11}"
           f"{'steps/ep':>10}{'epochs':>8}{'paper steps':>13}{'eval/ep s':>11}{'fast time':>11}")
    print(hdr)
    print("-" * len(hdr))
    for r in rows:
        print(f"{r['name']:<9}{r['batch']:>6}{r['base']:>10.0f}{r['auto']:>12.0f}{r['fast']:>8.0f}"
              f"{r['fast'] / r['base']:>10.1f}x{r['spe']:>10}{r['epochs']:>8}{r['steps']:>13,}"
              f"{r['eval_s']:>11.3f}{r['fast_s'] / 60:>9.1f} m")
    total = sum(r["steps"] for r in rows)
    print(f"{'':<9}{'':>6}{'':>10}{'':>12}{'':>8}{'':>11}{'':>10}{'':>8}{total:>13,}")
    print()
    print("two processes at once (vae + ae_small, fast engine, one thread each): "
          + ", ".join(f"{k} {v:.0f} steps/s ({solo[k] / v:.2f}x slower than alone)" for k, v in par.items()))
    fast_jobs = {r["name"]: r["fast_s"] for r in rows}
    base_jobs = {r["name"]: r["base_s"] for r in rows}
    print()
    print("paper profile (3 models, 2 processes, longest first; per-epoch test evaluation included):")
    print(f"  fast engine:  {schedule(fast_jobs) / 60:6.1f} min if the processes did not slow each other, "
          f"{schedule(fast_jobs, slow) / 60:6.1f} min with the measured {slow:.2f}x slow-down")
    print(f"  baseline:     {schedule(base_jobs) / 60:6.1f} min if the processes did not slow each other "
          "(its own DataLoader workers already use every core)")
    print(f"  one process, all three in a row, fast engine: {sum(fast_jobs.values()) / 60:.1f} min")
    print(f"\nbenchmark took {time.perf_counter() - t_start:.0f} s")


if __name__ == "__main__":
    main()
