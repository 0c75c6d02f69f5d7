"""The training scaffold every model shares; a model brings only its network, its batches and its loss.

A `Run` holds what one call of a training entry point (humangen.training.pose.train,
humangen.training.inbetween.train_inbetween) sets up, uses and puts back:

- threads: torch's intra-op thread count, set for the call and restored after it;
- RNG: torch's global RNG is forked (the caller's stream is untouched) and seeded, so the initialisation is the
  seed's; the data order comes from a torch.Generator of its own. Both states go into every checkpoint, so a
  resumed run draws exactly what an uninterrupted one draws;
- device: "auto" is CUDA (this process's GPU under torchrun) when it is available and the model's code runs
  there (not the pose models' fast engine), else the CPU: the default path, and the one CI runs;
- ranks: under `torchrun` (RANK, WORLD_SIZE, LOCAL_RANK in the environment) the process joins the process group
  (gloo on the CPU, NCCL on CUDA); every rank draws the same global batches from the same seeded generator and
  trains on its own rows of each (`World.shard`), so W processes train on the batches of one. Only rank 0
  writes files;
- checkpoints through humangen.checkpoints (atomic, fsync'd). The previous good one is kept as
  checkpoint.prev.pt: a damaged or missing latest one falls back to it, with a warning naming both files;
- resumption: a checkpoint of another run (a run key differs) is an error naming the keys. One written with
  another thread count, engine, device or number of ranks is continued with a warning: the numbers then differ
  from an uninterrupted run's;
- history.csv (written atomically), a plain progress bar (humangen.progress), and a time limit: when it runs
  out the run checkpoints and stops, and a rerun continues.
"""
from __future__ import annotations

import contextlib
import math
import os
import reprlib
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd
import torch

from .. import checkpoints
from ..atomic import atomic_path
from ..device import resolve
from ..progress import bar

CHECKPOINT = "checkpoint.pt"
PREVIOUS = "checkpoint.prev.pt"
HISTORY = "history.csv"


# --- argument checks -----------------------------------------------------------------------------------------


def check_ints(*checks: tuple[str, object, int]) -> None:
    """Each (name, value, lo): the value must be an int (not a bool) >= lo."""
    for what, v, lo in checks:
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
            raise ValueError(f"{what} must be an int >= {lo}, got {v!r}")


def check_lr(lr) -> float:
    if isinstance(lr, bool) or not (isinstance(lr, (int, float, np.floating)) and math.isfinite(lr) and lr > 0):
        raise ValueError(f"lr must be a positive finite number, got {lr!r}")
    return float(lr)


def check_keys(what: str, given: dict | None, known) -> None:
    unknown = set(given or {}) - set(known)
    if unknown:
        raise ValueError(f"unknown {what} keys {sorted(unknown)}; known: {sorted(known)}")


def check_choice(what: str, value, choices) -> None:
    if value not in choices:
        raise ValueError(f"{what} must be one of {tuple(choices)}, got {value!r}")


# --- process state: threads, device, ranks -----------------------------------------------------------------------


@contextlib.contextmanager
def torch_threads(n: int):
    prev = torch.get_num_threads()
    torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(prev)


@contextlib.contextmanager
def flush_denormals():
    """Denormal floats (below 1.2e-38 in float32) flushed to zero on the CPU while training. As the pose models
    train, their GELUs' exp(-x^2 / 2) and erfc tails underflow into denormals, which x86 computes in microcode:
    without this the VAE's fast engine falls to about half its speed within the first epochs
    (benchmarks/bench_denormal.py). Values that small change no loss or weight a float32 can show."""
    ok = torch.set_flush_denormal(True)
    try:
        yield ok
    finally:
        if ok:
            torch.set_flush_denormal(False)


def resolve_device(device="auto", *, local_rank: int = 0, cpu_only: str | None = None) -> torch.device:
    """humangen.device.resolve ('auto': CUDA when available, else the CPU; 'cpu'; 'cuda[:N]'), where a bare CUDA
    device is this process's local GPU under torchrun. cpu_only: why the model runs on the CPU only (then 'auto'
    is the CPU and CUDA an error)."""
    if cpu_only is not None and device in (None, "auto"):
        return torch.device("cpu")
    d = resolve(device)
    if d.type == "cuda":
        if cpu_only is not None:
            raise ValueError(f"device {device!r}: {cpu_only}")
        if d.index is None:
            d = torch.device("cuda", local_rank)
    return d


def ranks_from_env() -> tuple[int, int, int]:
    """(rank, world size, local rank) as torchrun sets them; (0, 1, 0) without it."""
    env = os.environ
    return int(env.get("RANK", 0)), int(env.get("WORLD_SIZE", 1)), int(env.get("LOCAL_RANK", 0))


@dataclass(frozen=True)
class World:
    """This process's place among the data-parallel ranks: rank 0 of 1 without torchrun."""

    rank: int = 0
    size: int = 1
    local_rank: int = 0
    device: torch.device = field(default_factory=lambda: torch.device("cpu"))

    @property
    def main(self) -> bool:
        return self.rank == 0

    def shard(self, n: int) -> slice:
        """This rank's rows of a global batch of n: contiguous blocks whose sizes differ by at most one."""
        base, extra = divmod(n, self.size)
        lo = self.rank * base + min(self.rank, extra)
        return slice(lo, lo + base + int(self.rank < extra))

    def share(self, n: int) -> float:
        """The factor on this rank's MEAN loss over its rows of a global batch of n that makes DDP's average of
        the ranks' gradients the gradient of the global batch's mean: 1 when the rows split evenly."""
        s = self.shard(n)
        return (s.stop - s.start) * self.size / n

    def all_reduce_(self, t: torch.Tensor) -> torch.Tensor:
        """t summed over the ranks, in place."""
        if self.size > 1:
            torch.distributed.all_reduce(t)
        return t

    def sum(self, values: list[float]) -> list[float]:
        """Python numbers summed over the ranks (returned as they are in one process)."""
        if self.size == 1:
            return list(values)
        t = torch.tensor(values, dtype=torch.float64, device=self.device)
        return self.all_reduce_(t).tolist()

    def any(self, flag: bool) -> bool:
        """True on every rank if it is True on one (so all ranks stop, or checkpoint, together)."""
        return bool(flag) if self.size == 1 else self.sum([float(flag)])[0] > 0

    def gather(self, obj) -> list:
        if self.size == 1:
            return [obj]
        out = [None] * self.size
        torch.distributed.all_gather_object(out, obj)
        return out

    def broadcast_(self, t: torch.Tensor) -> torch.Tensor:
        """Rank 0's t on every rank, in place."""
        if self.size > 1:
            torch.distributed.broadcast(t, 0)
        return t

    def barrier(self) -> None:
        if self.size > 1:
            torch.distributed.barrier()

    def wrap(self, model: torch.nn.Module) -> torch.nn.Module:
        """The model itself in one process; under torchrun a DistributedDataParallel of it, whose backward
        AVERAGES the ranks' gradients (the callers scale their losses to get the single-process gradient).
        Buffers are not synchronised at every forward: they are fixed statistics, equal on every rank."""
        if self.size == 1:
            return model
        ids = [self.device.index] if self.device.type == "cuda" else None
        return torch.nn.parallel.DistributedDataParallel(model, device_ids=ids, forward_sync_buffers=False)


def join_world(device: torch.device, rank: int, size: int, local_rank: int) -> World:
    """The World of this process, joining torchrun's process group on first use (it lives as long as the
    process, so one process can train several models)."""
    if size > 1:
        dist = torch.distributed
        if device.type == "cuda":
            torch.cuda.set_device(device)
        if not dist.is_initialized():
            dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    return World(rank=rank, size=size, local_rank=local_rank, device=device)


def to_cpu(tree):
    """A state dict (nested dicts / lists of tensors and plain values) with every tensor on the CPU (a CPU tensor
    is itself, not a copy)."""
    if isinstance(tree, torch.Tensor):
        return tree.detach().cpu()
    if isinstance(tree, dict):
        return {k: to_cpu(v) for k, v in tree.items()}
    if isinstance(tree, (list, tuple)):
        return type(tree)(to_cpu(v) for v in tree)
    return tree


def _differences(old: dict, new: dict, keys) -> str:
    """'key: old there, new here' for each differing key (one level into dicts), values shortened."""
    short = reprlib.Repr()
    short.maxstring, short.maxother, short.maxlist, short.maxdict = 60, 60, 6, 6
    out = []
    for k in keys:
        a, b = old.get(k), new[k]
        if isinstance(a, dict) and isinstance(b, dict):
            sub = sorted(s for s in set(a) | set(b) if a.get(s) != b.get(s))
            out += [f"{k}.{s}: {short.repr(a.get(s))} there, {short.repr(b.get(s))} here" for s in sub]
        else:
            out.append(f"{k}: {short.repr(a)} there, {short.repr(b)} here")
    return ", ".join(out)


# --- one run -----------------------------------------------------------------------------------------------------


class Run:
    """One call of a training entry point: its folder, process state, checkpoints, history and step loop.

    Use as a context manager: entering sets threads, denormal flushing, device, ranks and the seeded RNG; leaving
    restores the threads, the flushing and torch's global RNG. count_key names what the run counts ("epoch",
    "step") in checkpoints and history; engine, threads and the flushing are recorded with every checkpoint, with
    the device and number of ranks.
    """

    def __init__(self, out_dir, kind: str, *, count_key: str, seed: int, threads: int, engine: str,
                 device="auto", cpu_only: str | None = None, progress: bool | None = None,
                 time_limit_s: float | None = None):
        self.out_dir = Path(out_dir)
        self.kind, self.count_key = kind, count_key
        self.latest, self.previous = self.out_dir / CHECKPOINT, self.out_dir / PREVIOUS
        self.history_path = self.out_dir / HISTORY
        self.seed, self.threads, self.engine = int(seed), int(threads), engine
        self._device, self._cpu_only = device, cpu_only
        self.progress, self.time_limit_s = progress, time_limit_s
        self.t0 = time.perf_counter()
        self.columns: list[str] = []
        self.history: dict[str, list] = {}
        self.train_s = 0.0
        # whether the files there are good checkpoints of this run (read or written here): only a good latest one
        # becomes the previous one, and a previous one of nobody's (resume=False) is removed at the first save
        self._latest_ok = self._previous_ok = False
        self._stack: contextlib.ExitStack | None = None

    def __enter__(self) -> "Run":
        stack = contextlib.ExitStack()
        try:
            stack.enter_context(torch_threads(self.threads))
            self.flush_denormal = stack.enter_context(flush_denormals())
            rank, size, local = ranks_from_env()
            self.device = resolve_device(self._device, local_rank=local, cpu_only=self._cpu_only)
            self.world = join_world(self.device, rank, size, local)
            # manual_seed seeds every CUDA device: fork them all (none on the CPU path)
            gpus = list(range(torch.cuda.device_count())) if self.device.type == "cuda" else []
            stack.enter_context(torch.random.fork_rng(devices=gpus))
            torch.manual_seed(self.seed)  # the initialisation: the same on every rank
            self.gen = torch.Generator().manual_seed(self.seed)  # the data order: the same on every rank
        except BaseException:
            stack.close()
            raise
        self._stack = stack
        if not self.world.main:
            self.progress = False
        return self

    def __exit__(self, *exc) -> None:
        self._stack.close()

    @property
    def env(self) -> dict:
        """What a checkpoint records of how it was computed (a change makes the numbers differ)."""
        return {"threads": self.threads, "engine": self.engine, "device": self.device.type,
                "world_size": self.world.size, "flush_denormal": self.flush_denormal}

    # resuming ----------------------------------------------------------------------------------------------------

    def _read(self) -> tuple[dict | None, Path | None]:
        """The latest checkpoint; else, with a warning, the previous one; (None, None) when there is neither."""
        try:
            ck = checkpoints.load(self.latest, self.kind)
            self._latest_ok = True
            return ck, self.latest
        except checkpoints.CheckpointError as e:
            err = e
        missing = not self.latest.exists()
        if not self.previous.exists():
            if missing:
                return None, None
            raise err
        try:
            ck = checkpoints.load(self.previous, self.kind)
        except checkpoints.CheckpointError as e:
            if missing:
                raise
            raise checkpoints.CheckpointError(f"{err}; and the previous one: {e}") from None
        self._previous_ok = True
        if self.world.main:
            why = f"{self.latest}: no such file (a crash while saving?)" if missing else str(err)
            warnings.warn(f"{why}; resuming from the previous checkpoint {self.previous}", stacklevel=4)
        return ck, self.previous

    def resume(self, cfg: dict, run_keys, total: int, resume: bool = True) -> dict | None:
        """The checkpoint to continue from, checked to belong to this run (cfg's run_keys) and to be at most at
        `total`; None to start afresh (no checkpoint, or resume=False)."""
        ck, path = self._read() if resume else (None, None)
        self.world.barrier()  # every rank has read before rank 0 may write
        if ck is None:
            return None
        diff = [k for k in run_keys if ck["config"].get(k) != cfg[k]]
        if diff:
            raise ValueError(f"{path} belongs to another run ({_differences(ck['config'], cfg, diff)}); use another "
                             "out_dir or resume=False")
        key = self.count_key
        if ck[key] > total:
            raise ValueError(f"{path} is already at {key} {ck[key]} > {key}s={total}")
        self._warn_env(path, ck)
        self.train_s = float(ck.get("train_s", 0.0))
        return ck

    def _warn_env(self, path: Path, ck: dict) -> None:
        old = ck.get("env")
        if not old:  # written before the scaffold: what the config recorded, on the CPU, in one process
            cfg = ck["config"]
            old = {"threads": cfg.get("threads"), "engine": cfg.get("engine", self.engine), "device": "cpu",
                   "world_size": 1}
        diff = [f"{k} {v!r} (it was written with {k} {old[k]!r})" for k, v in self.env.items()
                if old.get(k) is not None and old[k] != v]
        if diff and self.world.main:
            warnings.warn(f"{path}: resuming with {', '.join(diff)}; the numbers will differ from those of an "
                          "uninterrupted run", stacklevel=4)

    def start_rng(self, ck: dict | None = None) -> None:
        """Call after the model's initialisation. With a checkpoint: the RNG states it saved. Without: ranks
        other than 0 move to streams of their own (dropout must differ between shards); rank 0 keeps the seeded
        one, so a one-process run is unchanged."""
        mine = None
        if ck is not None:
            rng = ck["rng"]
            self.gen.set_state(rng["generator"] if "generator" in rng else rng["sampler"])  # older in-betweeners
            ranks = rng.get("ranks")  # per rank, when several wrote it
            if ranks and len(ranks) == self.world.size:
                mine = ranks[self.world.rank]
            elif self.world.main:
                mine = rng
        if mine is None:
            if self.world.rank:
                torch.manual_seed(self.seed + (self.world.rank << 32))
            return
        if "torch" in mine:
            torch.set_rng_state(mine["torch"])
        if "cuda" in mine and self.device.type == "cuda":
            torch.cuda.set_rng_state(mine["cuda"], self.device)

    def _rng_state(self) -> dict:
        mine = {"torch": torch.get_rng_state()}
        if self.device.type == "cuda":
            mine["cuda"] = torch.cuda.get_rng_state(self.device)
        ranks = self.world.gather(mine)
        return {"generator": self.gen.get_state(), **ranks[0], **({"ranks": ranks} if self.world.size > 1 else {})}

    # saving ------------------------------------------------------------------------------------------------------

    def save(self, count: int, body: Callable[[], dict]) -> None:
        """Checkpoint at `count`: rank 0 writes body() with the count, history, RNG states and environment, and
        the history file. Every rank must call it (the ranks' RNG states are gathered)."""
        rng = self._rng_state()
        rotate = self._latest_ok
        if self.world.main:
            ck = {**body(), self.count_key: int(count), "history": self.history, "rng": rng, "env": self.env,
                  "train_s": float(self.train_s)}
            if rotate:
                os.replace(self.latest, self.previous)  # the last good one stays until the new one is on disk
            elif self.previous.exists() and not self._previous_ok:
                self.previous.unlink()  # another run's (resume=False): never a fallback for this one
            checkpoints.save(self.latest, self.kind, ck)
            self.write_history()
        self._latest_ok = True
        self._previous_ok = self._previous_ok or rotate

    def finish(self, count: int, checkpoint: Callable[[int], None]) -> None:
        """Checkpoint unless the latest file already is this run's at its end (a finished run is not rewritten)."""
        if not self._latest_ok:
            checkpoint(count)

    # history and the loop ----------------------------------------------------------------------------------------

    def start_history(self, columns: list[str], ck: dict | None = None) -> int:
        """Columns of the history; with a checkpoint its rows up to its count (a column it lacks is NaN).
        Returns the count to start from."""
        self.columns = list(columns)
        start = int(ck[self.count_key]) if ck is not None else 0
        old = ck["history"] if ck is not None else {}
        self.history = {}
        for c in self.columns:
            vals = list(old.get(c, []))[:start]
            self.history[c] = vals + [float("nan")] * (start - len(vals))
        return start

    def record(self, row: dict) -> None:
        for c in self.columns:
            v = row.get(c, float("nan"))
            self.history[c].append(int(v) if c == self.count_key else float(v))

    def frame(self) -> pd.DataFrame:
        return pd.DataFrame(self.history)

    def write_history(self) -> None:
        if self.world.main:
            with atomic_path(self.history_path) as tmp:
                self.frame().to_csv(tmp, index=False)

    def out_of_time(self) -> bool:
        if self.time_limit_s is None:
            return False
        return self.world.any(time.perf_counter() - self.t0 > self.time_limit_s)

    def loop(self, start: int, total: int, step: Callable[[int], dict], *, desc: str,
             checkpoint: Callable[[int], None], checkpoint_every: int, timing: str, postfix: Callable[[dict], dict],
             history_every: int = 1) -> int:
        """Rows step(i) for i = start .. total - 1 into the history, each timed into column `timing`;
        checkpoint(done) every `checkpoint_every`, at the end and when the time limit runs out (then it stops);
        else the history file every `history_every`. Returns how many are done."""
        done = start
        pbar = bar(range(start, total), desc=desc, total=total, initial=start, progress=self.progress)
        for i in pbar:
            t0 = time.perf_counter()
            row = step(i)
            row[timing] = time.perf_counter() - t0
            self.train_s += row[timing]
            done = row[self.count_key] = i + 1
            self.record(row)
            late = self.out_of_time()
            if done % checkpoint_every == 0 or done == total or late:
                checkpoint(done)
            elif done % history_every == 0:
                self.write_history()
            pbar.set_postfix(postfix(row), refresh=False)
            if late:
                break
        return done
