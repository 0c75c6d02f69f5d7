"""The pipeline's steps, what each costs, and the order they run in on a few cores.

Steps: one training per model (the three pose models, notebook 41's in-betweener and notebook 42's walk-mix one and
its ablations, each its own process) and the notebooks. A notebook that needs a model waits for its training; the
in-betweeners need no pose model, so they train beside them. Each step holds as many cores as it runs threads: a
training one (an in-betweener the profile's `threads`), 00_data and 10_train one (they run beside the trainings),
and the evaluation notebooks 20-43 every core, alone, with the libraries' default threads, as they always ran (so
their numbers do not change with the schedule), unless the profile's `notebook_cores` gives each that many cores
and threads (the smoke profile: 1, so two of its short, mostly single-threaded notebooks run side by side).

Whenever cores are free, the ready step with the longest expected path to the end of the run starts (a greedy
longest-first list schedule); expected seconds come from the profile's sizes and the costs measured below.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from .profiles import ProfileError, mix_ablation_of, mix_ablations, mix_recipe, mix_target, seed_of, seed_targets

# Seconds per training sample (optimiser steps x batch size), two trainings at a time on this project's 2-core
# machine: the pose models from the paper profile's runs recorded in reports/timings.txt (2026-12-15: one `make
# report`, vae and ae_small with denormals flushed, then the small network's training alone); the in-betweeners from
# the run that retrained them with the faster step (2026-12-18: cmu-walk's 989 s, walk-mix's 833 s, now the
# steps6k ablation, its 64-token ablation's 1,112 s for 6,000 steps of 32 windows, each less the process start),
# walk-mix's 12,000-step recipe from its two seeds trained side by side (2026-12-22: 1,918 and 1,929 s: its steps
# cost more than the 6,000-step recipe's). The small-network ablation is from 2026-12-15's code (no profile trains
# it now). The regularisation and batch ablations from their third seeds, trained two side by side (2026-12-24:
# dropout 763 s beside tempo's 771 s; uniform gaps 957 s beside people alike's 853 s).
SECONDS_PER_SAMPLE = {
    "vae": 3289 / (700 * 2023 * 8),  # 700 epochs of 2,023 steps of 8 poses
    "ae_small": 1980 / (400 * 2023 * 8),
    "ae_large": 492 / (400 * 127 * 128),
    "inbetween": 984 / (6000 * 32),
    "inbetween_mix": 1919 / (12000 * 32),
    "inbetween_mix_steps6k": 828 / (6000 * 32),
    "inbetween_mix_tokens64": 1107 / (6000 * 32),
    "inbetween_mix_small": 1236 / (6000 * 32),
    "inbetween_mix_dropout3": 763 / (6000 * 32),
    "inbetween_mix_tempo": 771 / (6000 * 32),
    "inbetween_mix_uniform": 957 / (6000 * 32),
    "inbetween_mix_subjects": 853 / (6000 * 32),
    # three trained at once on the two cores (2,664-2,692 s each): two thirds of that, as two at once would take
    "inbetween_mix_subjects12k": 1780 / (12000 * 32),
    "inbetween_mix_skate": 947 / (6000 * 32),  # the same way (1,404-1,422 s each)
    "vqvae": 26 / (2023 * 8),  # an epoch of 2,023 steps of 8 poses (autograd, one thread)
}
PROCESS_S = 5.0  # starting a process: python, torch, the dataset from its cache
# the same runs (00_data and 10_train beside the trainings; 10_train: loading a trained model, drawing its figures);
# 42_walk_mix from 2026-12-22's run after the walk-mix default moved to 12,000 steps: every row of the new default
# and its seeds scored again (the model's, motion matching's blends and the coarse-to-fine stage's), the ablations'
# rows loaded: 954 s (883 s on the run before, which scored only the matching rows; it is mostly one thread: the
# matching search is numpy), so a run that scores every row takes longer; then 2026-12-24's run scored only the
# mirror check's rows (Table 26d's grid and the checked blend of every seed), the rest loaded: 864 s, of which a
# warm run's 120 s is the rest, so 954 + 864 - 120 for a run that scores every row; then the same day's run chose
# the other two seeds' tables on validation and scored their blends with them, the rest loaded: 1,124 s, 1,001 s
# above a warm run's 123 s, so at most 1698 + 1001; then the reversal (Table 26e's grid for every seed and the
# blends it changed), the rest loaded: 1,057 s, 934 s above a warm run's, so at most 2699 + 934. That sum fell
# short: the same day's run after matching's k grid grew to 4-32 scored every matching row, stage and seed again
# (only the models' own rows and the ablations' loaded) in 3,862 s; the models' rows add about the 71 s by which
# the 954 s run exceeded the 883 s one
NOTEBOOK_S = {"00_data": 60, "10_train": 15, "20_autoencoding": 34, "30_inpainting": 77, "40_evaluation": 192,
              "41_inbetweening": 114, "42_walk_mix": 3862 + 71,
              "43_claims": 240}  # 43: an estimate until a run measures it
BESIDE_TRAINING = ("00_data", "10_train")  # one thread each; the other notebooks run alone


@dataclass
class Step:
    name: str  # "train vae", "10_train vae", "40_evaluation"
    kind: str  # "train" or "notebook"
    target: str  # the model a training trains, or the notebook's name
    cores: int  # cores held = intra-op threads; 0: every core, alone, the libraries' default threads
    cost_s: float
    needs: tuple[str, ...] = ()
    model: str | None = None  # 10_train's `model` parameter

    @property
    def slug(self) -> str:
        return self.name.replace(" ", "-")


def _mix_hp(prof: dict, target: str) -> dict:
    """The in-betweener recipe of training target inbetween_mix or inbetween_mix_<ablation> (or of a seed of one)."""
    return mix_recipe(prof, mix_ablation_of(seed_of(target)[0]))[2]


def training_samples(prof: dict, model: str, n_train: int) -> int:
    """Optimiser steps x batch size of one training."""
    if model.startswith("inbetween"):
        hp = prof["inbetween"] if seed_of(model)[0] == "inbetween" else _mix_hp(prof, model)
        return int(hp["steps"]) * int(hp["batch_size"])
    if model.startswith("claims_"):  # a claims setting or the VQ-VAE (its dataset's size taken as the profile's)
        from .claims import claim_targets

        hp = claim_targets(prof)[model]["hp"]
    else:
        hp = prof["models"][model]
    return int(hp["epochs"]) * math.ceil(n_train / int(hp["batch_size"])) * int(hp["batch_size"])


def plan(prof: dict, n_train: int) -> list[Step]:
    """Every step of a run of the profile; n_train: the dataset's training poses (sets the pose models' steps)."""
    mixes = [mix_target(a) for a in [None, *mix_ablations(prof)]] if "mix" in prof else []
    from .claims import claim_targets

    seeds, sweeps = seed_targets(prof), claim_targets(prof)
    trainings = [*prof["models"], *(["inbetween"] if "inbetween" in prof else []), *mixes, *seeds, *sweeps]
    steps = []
    for m in trainings:
        base = seed_of(m)[0]
        hp = prof["inbetween"] if base == "inbetween" else _mix_hp(prof, m) if base in mixes else None
        cores = int(hp.get("threads", 1)) if hp else 1
        arch = sweeps[m]["model"] if m in sweeps else base
        rate = SECONDS_PER_SAMPLE.get(arch, SECONDS_PER_SAMPLE["inbetween_mix" if base in mixes else "vae"])
        cost = PROCESS_S + training_samples(prof, m, n_train) * rate
        steps.append(Step(f"train {m}", "train", m, cores, cost))
    pose = tuple(f"train {m}" for m in prof["models"])
    nb = int(prof.get("notebook_cores", 0))  # the evaluation notebooks' cores: 0, every core, alone
    steps.append(Step("00_data", "notebook", "00_data", 1, NOTEBOOK_S["00_data"]))
    steps += [Step(f"10_train {m}", "notebook", "10_train", 1, NOTEBOOK_S["10_train"], (f"train {m}",), model=m)
              for m in prof["models"]]
    steps.append(Step("20_autoencoding", "notebook", "20_autoencoding", nb, NOTEBOOK_S["20_autoencoding"], pose))
    steps.append(Step("30_inpainting", "notebook", "30_inpainting", nb, NOTEBOOK_S["30_inpainting"], pose))
    steps.append(Step("40_evaluation", "notebook", "40_evaluation", nb, NOTEBOOK_S["40_evaluation"], pose))
    if "inbetween" in prof:  # 41 reuses 40's baseline rows
        steps.append(Step("41_inbetweening", "notebook", "41_inbetweening", nb, NOTEBOOK_S["41_inbetweening"],
                          ("train inbetween", "40_evaluation",
                           *(f"train {m}" for m in seeds if seed_of(m)[0] == "inbetween"))))
    if sweeps:  # 43 scores the claims' sweeps beside the paper's pose models
        steps.append(Step("43_claims", "notebook", "43_claims", nb, NOTEBOOK_S["43_claims"],
                          (*pose, *(f"train {m}" for m in sweeps))))
    if "mix" in prof and "inbetween" in prof:  # 42 compares the mixed model with the CMU-only one
        steps.append(Step("42_walk_mix", "notebook", "42_walk_mix", nb, NOTEBOOK_S["42_walk_mix"],
                          ("train inbetween", *(f"train {m}" for m in mixes), *(f"train {m}" for m in seeds))))
    return steps


def drop(steps: list[Step], names) -> list[Step]:
    """The steps but those named (stored models: nothing to train), and needs on them dropped."""
    names = set(names)
    return [Step(s.name, s.kind, s.target, s.cores, s.cost_s, tuple(n for n in s.needs if n not in names), s.model)
            for s in steps if s.name not in names]


def select(steps: list[Step], only: list[str] | None, known: list[Step] | None = None) -> list[Step]:
    """The steps named by `only` (step names, notebook names, training targets, or "train" for every training);
    needs on steps left out are dropped (a notebook trains a missing model itself). "train" beside targets
    (`--only train vae`, as the shell splits "train vae") names those trainings, not every one. known: the whole
    plan, before the trainings of stored models were dropped from `steps` (default: steps); a word that names
    nothing in it is refused."""
    if not only:
        return steps
    known = steps if known is None else known
    only = set(only)
    unknown = sorted(w for w in only if not any(w in (s.name, s.target, s.kind) for s in known))
    if unknown:
        raise ProfileError(f"--only: nothing in the plan is named {', '.join(unknown)} (the notebooks, e.g. "
                           "30_inpainting; the trainings, e.g. vae or \"train vae\"; or train, every training)")
    if "train" in only and only & {s.target for s in known if s.kind == "train"}:
        only.discard("train")
    kept = [s for s in steps if s.name in only or s.target in only or s.kind in only]
    names = {s.name for s in kept}
    return [Step(s.name, s.kind, s.target, s.cores, s.cost_s, tuple(n for n in s.needs if n in names), s.model)
            for s in kept]


def priorities(steps: list[Step]) -> dict[str, float]:
    """Each step's expected seconds from its start to the end of the run (its own cost plus its longest chain of
    dependants): the longest goes first."""
    after = {s.name: [t for t in steps if s.name in t.needs] for s in steps}
    memo: dict[str, float] = {}

    def rank(s: Step) -> float:
        if s.name not in memo:
            memo[s.name] = s.cost_s + max((rank(t) for t in after[s.name]), default=0.0)
        return memo[s.name]

    return {s.name: rank(s) for s in steps}


@dataclass
class Scheduler:
    """Which step starts next on `cores` cores; used both to plan (simulate) and to run."""

    steps: list[Step]
    cores: int
    done: set = field(default_factory=set)
    running: dict = field(default_factory=dict)  # name -> the lanes (core numbers) it holds

    def __post_init__(self):
        rank = priorities(self.steps)
        order = {s.name: i for i, s in enumerate(self.steps)}
        self.pending = sorted(self.steps, key=lambda s: (-rank[s.name], order[s.name]))

    def held(self, step: Step) -> int:
        return self.cores if step.cores == 0 else min(step.cores, self.cores)

    def start_next(self) -> tuple[Step, list[int]] | None:
        """The highest-priority ready step that fits the free cores (marked running), or None."""
        busy = {lane for lanes in self.running.values() for lane in lanes}
        free = [c for c in range(self.cores) if c not in busy]
        for s in self.pending:
            if all(n in self.done for n in s.needs) and self.held(s) <= len(free):
                self.pending.remove(s)
                self.running[s.name] = free[:self.held(s)]
                return s, self.running[s.name]
        return None

    def finish(self, step: Step) -> None:
        self.running.pop(step.name)
        self.done.add(step.name)


def simulate(steps: list[Step], cores: int) -> list[tuple[Step, list[int], float, float]]:
    """The planned schedule from the expected costs: (step, lanes, start s, end s) in start order."""
    sched, clock, ends, out = Scheduler(steps, cores), 0.0, {}, []
    while sched.pending or sched.running:
        while (started := sched.start_next()) is not None:
            step, lanes = started
            ends[step.name] = (clock + step.cost_s, step)
            out.append((step, lanes, clock, clock + step.cost_s))
        if not sched.running:
            raise ValueError(f"steps {[s.name for s in sched.pending]} wait for steps that never run")
        name = min(sched.running, key=lambda n: ends[n][0])
        clock = ends[name][0]
        sched.finish(ends[name][1])
    return out


def format_plan(schedule, cores: int) -> str:
    lines = [f"planned schedule on {cores} cores (expected seconds: the profile's sizes x the costs measured on the "
             "2-core machine, humangen/pipeline/schedule.py):"]
    for step, lanes, start, end in schedule:
        where = "all cores" if len(lanes) == cores and cores > 1 else f"core {','.join(map(str, lanes))}"
        lines.append(f"  {start:7.0f} - {end:7.0f} s  {where:9s}  {step.name}")
    total = max((end for *_, end in schedule), default=0.0)
    lines.append(f"  projected wall time: {total:.0f} s ({total / 60:.1f} min)")
    return "\n".join(lines)
