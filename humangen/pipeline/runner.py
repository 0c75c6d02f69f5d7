"""The report pipeline: train every model and execute every notebook under a profile, then build the book.

    python -m humangen.pipeline --profile paper            # what `make report` runs; writes reports/
    python -m humangen.pipeline --profile smoke --out build/smoke --check
    python -m humangen.pipeline --profile paper --plan     # print the planned schedule only

Each step runs in a process of its own with its thread settings (see `schedule`); executed notebooks go to
<out>/notebooks/, never over the source notebooks, and each step's console output to build/logs/<profile>/.
The run writes <out>/timings.txt: each step's planned and measured wall time, the whole run's, and the machine,
and, when it ran every step, the Jupyter Book of the run into <out>/book/ (`book`; index.html is its front page).
"""
from __future__ import annotations

import argparse
import contextlib
import datetime
import json
import os
import platform
import signal
import subprocess
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from pathlib import Path

from .. import paths
from ..atomic import write_text
from . import registry, rowcache, schedule
from .artifacts import out_dir as make_out_dir, prune
from .profiles import relative, resolve

THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
_RUNNING: dict[str, subprocess.Popen] = {}  # step name -> its process, while it runs


def step_env(step: schedule.Step) -> dict:
    """The step's environment: no progress bars (they would be stored) and, for a step that holds n cores, n
    threads in every library pool (torch's OpenMP, MKL, numpy's OpenBLAS), so nothing oversubscribes the cores;
    papermill's kernels inherit it."""
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARS}
    env["HUMANGEN_PROGRESS"] = "0"
    if step.cores:  # as the scheduler, never more than the machine has
        env.update({k: str(min(step.cores, os.cpu_count() or 1)) for k in THREAD_VARS})
    return env


def run_step(step: schedule.Step, profile: str, out: Path, kernel: str | None, log: Path,
             retrain: frozenset = frozenset()) -> float:
    """Run one step in its own process (group, so a failure elsewhere can stop it); returns its wall seconds.
    retrain: the training targets to train anew whatever the store holds."""
    spec = {"kind": step.kind, "target": step.target, "model": step.model, "profile": profile,
            "out_dir": relative(out), "kernel": kernel, "retrain": step.kind == "train" and step.target in retrain}
    log.parent.mkdir(parents=True, exist_ok=True)
    t = time.perf_counter()
    with open(log, "w") as f:
        proc = subprocess.Popen([sys.executable, "-m", "humangen.pipeline.step", json.dumps(spec)], cwd=paths.ROOT,
                                env=step_env(step), stdout=f, stderr=subprocess.STDOUT, start_new_session=True)
        _RUNNING[step.name] = proc
        rc = proc.wait()
        _RUNNING.pop(step.name, None)
    if rc != 0:
        tail = log.read_text().strip().splitlines()[-3:]
        raise RuntimeError(f"{step.name} failed (exit {rc}); its output: {relative(log)}\n    " + "\n    ".join(tail))
    return time.perf_counter() - t


@contextlib.contextmanager
def _stopping_on_interrupt():
    """Steps run in sessions of their own (Ctrl-C does not reach them): stop them when the runner is stopped."""
    try:
        yield
    except KeyboardInterrupt:
        _stop_running()
        raise


def _stop_running() -> None:
    for proc in list(_RUNNING.values()):  # trainings resume from their last checkpoint on the next run
        try:
            os.killpg(proc.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass


def execute(steps: list[schedule.Step], cores: int, profile: str, out: Path, kernel: str | None, logs: Path,
            times: list, retrain: frozenset = frozenset()) -> None:
    """Run the steps on `cores` cores in the scheduler's order, appending (step, start s, wall s) to `times` as
    each ends; the first failure stops the others and raises SystemExit."""
    sched, t0, futures = schedule.Scheduler(steps, cores), time.perf_counter(), {}
    with ThreadPoolExecutor(max_workers=max(1, len(steps))) as pool, _stopping_on_interrupt():
        while sched.pending or sched.running:
            while (started := sched.start_next()) is not None:
                step, lanes = started
                print(f"[{time.perf_counter() - t0:6.0f} s] start {step.name} (core {','.join(map(str, lanes))})",
                      flush=True)
                fut = pool.submit(run_step, step, profile, out, kernel, logs / f"{step.slug}.log", retrain)
                futures[fut] = (step, time.perf_counter() - t0)
            finished, _ = wait(list(futures), return_when=FIRST_COMPLETED)
            for fut in finished:
                step, start = futures.pop(fut)
                try:
                    dt = fut.result()
                except Exception as e:  # any failure stops the other steps' processes before it is reported
                    _stop_running()
                    raise SystemExit(f"humangen pipeline: {e}") from None
                sched.finish(step)
                times.append((step, start, dt))
                print(f"[{time.perf_counter() - t0:6.0f} s] done  {step.name} in {dt:.0f} s", flush=True)


def machine() -> str:
    model = next((line.split(":", 1)[1].strip() for line in _cpuinfo() if line.startswith("model name")), "")
    return f"{os.cpu_count()} cores, {platform.machine()}{', ' + model if model else ''}"


def _cpuinfo() -> list[str]:
    try:
        return Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return []


def write_timings(out: Path, prof: dict, times, total_s: float, cores: int, only, complete: bool = True) -> Path:
    """Planned and measured wall time per step and of the whole run, the cores used and the machine; appended to
    when the run did only some steps or stopped at a failure. No machine paths."""
    stamp = datetime.datetime.now().isoformat(timespec="seconds")
    lines = [f"# {stamp} profile {prof['name']}{' only ' + ' '.join(only) if only else ''}"
             f"{'' if complete else ' (stopped by a failure)'}; {cores} cores used; machine: {machine()}",
             f"{'step':24s} {'cores':>5s} {'planned s':>10s} {'start s':>8s} {'wall s':>8s}"]
    for step, start, dt in sorted(times, key=lambda x: x[1]):
        lines.append(f"{step.name:24s} {step.cores or cores:5d} {step.cost_s:10.0f} {start:8.0f} {dt:8.0f}")
    lines.append(f"{'total (wall)':24s} {'':5s} {'':10s} {'':8s} {total_s:8.0f}")
    path = out / "timings.txt"
    old = path.read_text() if path.exists() and (only or not complete) else ""
    write_text(path, old + "\n".join(lines) + "\n\n")
    return path


def check(out: Path, prof: dict) -> list[str]:
    """Every registered artefact of the profile was written (and is not empty); returns the problems found."""
    problems = []
    for a in registry.expected(prof):
        files = [out / a.file] + ([(out / a.file).with_suffix(".md")] if a.kind == "table" else [])
        for f in files:
            if not f.exists() and not a.optional:
                problems.append(f"missing: {relative(f)} ({a.key}, notebook {a.notebook})")
            elif f.exists() and f.stat().st_size == 0:
                problems.append(f"empty: {relative(f)}")
    if not (out / "book" / "index.html").exists():
        problems.append(f"missing: {relative(out / 'book' / 'index.html')}")
    return problems


def profile_arg(profile: str) -> str:
    """What the notebooks are passed: a profile name as it is, a YAML path relative to the project root."""
    return profile if not Path(profile).suffix else relative(Path(profile).resolve())


def _retrain_set(prof: dict, retrain) -> frozenset:
    from .models import targets

    names = [n for r in (retrain or []) for n in str(r).replace(",", " ").split()]
    known = targets(prof)
    if "all" in names:
        return frozenset(known)
    unknown = [n for n in names if n not in known]
    if unknown:
        raise SystemExit(f"humangen pipeline: --retrain {' '.join(unknown)}: profile {prof['name']} trains "
                         f"{', '.join(known)} (or say all)")
    return frozenset(names)


def store_plan(prof: dict, retrain: frozenset) -> list[dict]:
    """The profile's trainings against its store (models.store_status), printed: what is loaded, what is trained
    and why. A stored file that does not verify stops the run, naming it."""
    from .modelstore import StoreError
    from .models import store_status

    try:
        status = store_status(prof)
    except StoreError as e:
        raise SystemExit(f"humangen pipeline: model store: {e}") from None
    print(f"model store {prof['store']}:")
    for s in status:
        rec = s["stored"]
        if s["target"] in retrain:
            s["action"] = "retrain"
            print(f"  train {s['target']}: retrain asked for" + (f" (replacing {rec['file']})" if rec else ""))
        elif rec:
            s["action"] = "load"
            p = rec["provenance"]
            print(f"  load  {s['target']}: {rec['file']} (trained {p['date'][:10]} at {p['commit']}, "
                  f"{p['wall_s']:.0f} s on {p['machine'].split(',')[0]})")
        else:
            s["action"] = "train"
            print(f"  train {s['target']}: {s['why']}")
    return status


def write_models(out: Path, prof: dict, status: list[dict]) -> Path:
    """<out>/models.json: per training of the run, whether this run trained or loaded it and its store record's
    provenance (which run trained it), as the store holds it after the run (status: models.stored_now's)."""
    from .. import checkpoints
    from .modelstore import Store

    st, rows = Store(prof["store"]), []
    for s in status:
        rec = s["stored"] or {}
        mat = rec.get("material", {})
        params = None
        if rec.get("file"):
            ck = checkpoints.load(st.dir / rec["file"], rec["kind"])
            params = sum(int(v.numel()) for k, v in ck["model"].items() if not k.startswith(("feat_", "scale_",
                         "rho_", "shrink")))  # the in-betweener's buffers are statistics, not parameters
        rows.append({"target": s["target"], "digest": s["digest"], "this_run": "loaded" if s["action"] == "load"
                     else "trained", "file": rec.get("file"), "bytes": rec.get("bytes"),
                     "recipe": {k: mat[k] for k in ("epochs", "steps", "batch_size", "lr", "seed") if k in mat},
                     "parameters": params, "provenance": rec.get("provenance")})
    path = out / "models.json"
    write_text(path, json.dumps({"store": prof["store"], "models": rows}, indent=1) + "\n")
    return path


def run(profile: str, out: str | None = None, only: list[str] | None = None, cores: int | None = None,
        kernel: str | None = None, plan_only: bool = False, retrain=None, reproduce: bool = False) -> Path:
    from ..datasets import load_dataset

    t0, started = time.perf_counter(), time.time()
    prof = resolve(profile, out_dir=out)
    cores = cores or os.cpu_count() or 1
    ds = load_dataset(prof["dataset"], **prof["dataset_args"])  # fails early on a bad dataset; warms its cache
    steps = schedule.plan(prof, len(ds.split_features("train")))
    retrain = _retrain_set(prof, ["all"] if reproduce else retrain)
    status = store_plan(prof, retrain) if prof.get("store") else None
    plan = steps
    if status is not None:  # stored models are loaded by the notebooks: no training step for them
        steps = schedule.drop(steps, {f"train {s['target']}" for s in status if s["action"] == "load"})
    steps = schedule.select(steps, only, known=plan)
    out_path = make_out_dir(prof["out_dir"])
    print(f"humangen pipeline, profile {prof['name']}: {len(steps)} steps into {relative(out_path)}")
    print(schedule.format_plan(schedule.simulate(steps, cores), cores), flush=True)
    if plan_only:
        return out_path
    before = None
    if reproduce:
        from .reproduce import snapshot

        before = snapshot(prof, out_path)
        os.environ[rowcache.REFRESH] = "1"  # every method scored again too; the notebooks' kernels inherit it
    times = []
    try:
        execute(steps, cores, profile_arg(profile), out_path, kernel, paths.BUILD / "logs" / prof["name"], times,
                retrain)
    finally:  # a failed run's timings too: what finished, and how long it took
        total_s = time.perf_counter() - t0
        write_timings(out_path, prof, times, total_s, cores, only, complete=len(times) == len(steps))
    if status is not None and not only:
        from .models import prune_store, stored_now

        status = stored_now(prof, status)
        write_models(out_path, prof, status)
        for f in prune_store(prof, status):
            print(f"removed {prof['store']}/{f}: stale (no model of this run)", flush=True)
        if len(times) == len(steps):  # every notebook ran: rows none of them read or wrote are stale
            for f in rowcache.RowCache(prof["store"]).prune(started):
                print(f"removed {prof['store']}/rows/{f}: stale (no method of this run)", flush=True)
    if before is not None and not only:
        from .reproduce import compare

        record = compare(before, prof, out_path, total_s)
        print(f"reproduction record: {relative(record)}", flush=True)
    if not only:  # the book quotes timings.txt, so it comes after it
        from .book import build_book

        for f in prune(out_path):
            print(f"removed {relative(out_path / f)}: no longer an artefact of the registry", flush=True)

        t_book = time.perf_counter()
        index = build_book(out_path)
        print(f"book: {relative(index)} ({time.perf_counter() - t_book:.0f} s)", flush=True)
    if not only and out_path.resolve() == paths.REPORTS.resolve():
        from .readme import rewrite  # the README's results summary comes from the run that just wrote reports/

        rewrite()
    print(f"run: {relative(out_path)} ({total_s:.0f} s in all, the book not counted)", flush=True)
    return out_path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m humangen.pipeline", description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="paper", help="smoke, quick, paper, or a path to a profile YAML")
    ap.add_argument("--out", default=None, help="output folder (default: the profile's out_dir)")
    ap.add_argument("--only", nargs="*", help="run only these steps: notebooks (30_inpainting), trainings "
                                              "(train vae) or all trainings (train)")
    ap.add_argument("--jobs", type=int, default=None, help="cores to use (default: all)")
    ap.add_argument("--kernel", default=None, help="Jupyter kernel name (default: the notebook's own)")
    ap.add_argument("--check", action="store_true", help="fail unless every registered artefact was written")
    ap.add_argument("--plan", action="store_true", help="print the planned schedule and stop")
    ap.add_argument("--retrain", nargs="*", default=None,
                    help="train these models anew whatever the store holds (vae inbetween_mix ..., or all)")
    ap.add_argument("--reproduce", action="store_true",
                    help="retrain every model, then compare each with the stored one it replaces and every table "
                         "with the one it overwrote: <out>/reproduction.json and .md")
    args = ap.parse_args(argv)
    from .profiles import ProfileError

    try:
        out = run(args.profile, args.out, args.only, args.jobs, args.kernel, args.plan, args.retrain, args.reproduce)
    except ProfileError as e:
        raise SystemExit(f"humangen pipeline: {e}") from None
    if args.check and not args.plan:
        problems = check(out, resolve(args.profile, out_dir=args.out))
        if problems:
            raise SystemExit("report check failed:\n  " + "\n  ".join(problems))
        print("report check: every registered figure, table and file of the profile was written", flush=True)
    return 0
