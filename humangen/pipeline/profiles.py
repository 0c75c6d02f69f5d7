"""Profiles: notebooks/profiles/<name>.yaml, the one place every number of a run is set.

A profile changes numbers, never code paths. The pipeline passes each notebook only the profile's name and the
output folder; the notebook's setup call reads the same file, so the trainings the pipeline runs beforehand and the
notebooks see the same hyperparameters.
"""
from __future__ import annotations

import copy
import math
from pathlib import Path

import yaml

from .. import paths

REQUIRED = ("name", "dataset", "dataset_args", "seed", "models", "steps", "out_dir", "models_dir", "gif_seconds",
            "evaluation")


class ProfileError(ValueError):
    pass


def profile_path(name_or_path: str | Path) -> Path:
    """A profile name (smoke, quick, paper) or a YAML path; relative paths are taken from the project root."""
    p = Path(name_or_path)
    if not p.suffix:
        return paths.PROFILES / f"{p}.yaml"
    return p if p.is_absolute() else paths.ROOT / p


def load_profile(name_or_path: str | Path) -> dict:
    p = profile_path(name_or_path)
    if not p.exists():
        known = sorted(x.stem for x in paths.PROFILES.glob("*.yaml"))
        raise ProfileError(f"profile {str(name_or_path)!r} not found ({p}); known profiles: {known}")
    if not p.is_file():
        raise ProfileError(f"profile {p}: is not a file")
    try:
        prof = yaml.safe_load(p.read_text())
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        raise ProfileError(f"{p}: not valid YAML{where}: {getattr(e, 'problem', None) or e}") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ProfileError(f"{p}: cannot be read ({type(e).__name__}: {e})") from None
    if not isinstance(prof, dict):
        raise ProfileError(f"{p}: holds {type(prof).__name__} {str(prof)[:40]!r}, not a profile (a mapping with "
                           f"{', '.join(REQUIRED)})")
    missing = [k for k in REQUIRED if k not in prof]
    if missing:
        raise ProfileError(f"{p}: profile lacks {missing}")
    check_numbers(prof, p)
    return prof


def _positive(where: str, v, kind=int) -> None:
    ok = not isinstance(v, bool) and isinstance(v, (int, float) if kind is float else int)
    if not ok or not v > 0 or (kind is float and not math.isfinite(v)):
        raise ProfileError(f"{where} must be a positive {'number' if kind is float else 'integer'}, got {v!r}")


def check_numbers(prof: dict, where) -> None:
    """The sizes a run divides by or loops over: positive, before any work starts."""
    if not isinstance(prof["models"], dict):
        raise ProfileError(f"{where}: models must be a mapping of model name to its hyperparameters")
    for name, hp in prof["models"].items():
        if not isinstance(hp, dict):
            raise ProfileError(f"{where}: models.{name} must be a mapping (epochs, batch_size, lr)")
        for k in ("epochs", "batch_size"):
            _positive(f"{where}: models.{name}.{k}", hp.get(k))
        _positive(f"{where}: models.{name}.lr", hp.get("lr"), float)
    seeds = prof.get("seeds") or []
    seeded = seedable(prof)
    if isinstance(seeds, dict) and set(seeds) - set(seeded):
        raise ProfileError(f"{where}: seeds names {sorted(set(seeds) - set(seeded))}; the models it may name are "
                           f"{seeded} (the headline models and the walk-mix ablations)")
    for lst in (seeds.values() if isinstance(seeds, dict) else [seeds]):
        if not isinstance(lst, list) or any(isinstance(k, bool) or not isinstance(k, int) or k < 0 for k in lst) \
                or len(set(lst)) != len(lst) or prof.get("seed") in lst:
            raise ProfileError(f"{where}: seeds must be a list (or per model a list) of distinct "
                               f"non-negative integers other than seed {prof.get('seed')!r}, got {seeds!r}")
    sections = [("inbetween", prof.get("inbetween"))] + [("mix.inbetween", (prof.get("mix") or {}).get("inbetween"))]
    for name, hp in sections:
        if hp is None:
            continue
        if not isinstance(hp, dict):
            raise ProfileError(f"{where}: {name} must be a mapping")
        for k in ("steps", "batch_size", "max_gap", "context"):
            if k in hp or k in ("steps", "batch_size"):
                _positive(f"{where}: {name}.{k}", hp.get(k))
        _positive(f"{where}: {name}.lr", hp.get("lr"), float)
    nb = prof.get("notebook_cores", 0)
    if isinstance(nb, bool) or not isinstance(nb, int) or nb < 0:
        raise ProfileError(f"{where}: notebook_cores must be an integer >= 0 (0: every core), got {nb!r}")
    if (prof.get("mix") or {}).get("stride_scale") is not None:
        _positive(f"{where}: mix.stride_scale", prof["mix"]["stride_scale"], float)


def merge(base: dict, overrides: dict, strict: bool = True) -> dict:
    """base with overrides applied key by key, nested dicts merged; with strict, a top-level key the profile does
    not have is an error (a typo would otherwise be ignored silently)."""
    out = copy.deepcopy(base)
    for k, v in (overrides or {}).items():
        if strict and k not in out:
            raise ProfileError(f"overrides: unknown profile entry {k!r}; known: {sorted(out)}")
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = merge(out[k], v, strict=False)
        else:
            out[k] = copy.deepcopy(v)
    return out


def resolve(profile: str | Path | dict, *, dataset: str | None = None, dataset_args: dict | None = None,
            out_dir: str | None = None, overrides: dict | None = None) -> dict:
    """The profile with a notebook's overrides applied: dataset / dataset_args / out_dir when not None, then
    `overrides` (any other entry, e.g. {"models": {"vae": {"epochs": 5}}}). A new dataset starts from no args."""
    prof = load_profile(profile) if not isinstance(profile, dict) else copy.deepcopy(profile)
    if dataset is not None and dataset != prof["dataset"]:
        prof["dataset"], prof["dataset_args"] = dataset, {}
    if dataset_args is not None:
        prof["dataset_args"] = dict(dataset_args)
    if out_dir is not None:
        prof["out_dir"] = str(out_dir)
    prof = merge(prof, overrides or {})
    if overrides:  # a notebook's overrides are held to the same checks as the file
        check_numbers(prof, f"profile {prof['name']} with its overrides")
    ev = prof["evaluation"]
    prof["evaluation"] = {"gaps": list(ev.get("gaps", prof["steps"])), "stride_scale": float(ev["stride_scale"]),
                          "n_boot": int(ev["n_boot"])}
    return prof


def mix_recipe(prof: dict, ablation: str | None = None) -> tuple[str, dict, dict]:
    """(dataset, dataset_args, in-betweener recipe) of notebook 42's walk-mix model, or of one of its ablations:
    `mix.ablations.<name>` replaces entries of that recipe (dataset_args merged into the dataset's, anything else
    into the `inbetween` section, nested dicts such as arch merged key by key), the rest trained the same way."""
    mix = prof["mix"]
    args, hp = dict(mix["dataset_args"]), dict(mix["inbetween"])
    if ablation is not None:
        known = mix.get("ablations") or {}
        if ablation not in known:
            raise ProfileError(f"profile {prof['name']}: mix.ablations has no {ablation!r}; known: {sorted(known)}")
        change = copy.deepcopy(known[ablation])
        allowed = {"dataset_args", "arch", "hp", *mix["inbetween"]}
        if set(change) - allowed:
            raise ProfileError(f"profile {prof['name']}: mix.ablations.{ablation} changes "
                               f"{sorted(set(change) - allowed)}; it may change {sorted(allowed)}")
        args.update(change.pop("dataset_args", {}))
        hp = merge(hp, change, strict=False)
    return mix["dataset"], args, hp


def mix_target(ablation: str | None = None) -> str:
    """The pipeline's training target of the walk-mix model (None) or of one of its ablations."""
    return "inbetween_mix" + (f"_{ablation}" if ablation else "")


def mix_ablation_of(target: str) -> str | None:
    """The ablation a training target names (mix_target's inverse): inbetween_mix -> None,
    inbetween_mix_<name> -> name."""
    return target.removeprefix("inbetween_mix").removeprefix("_") or None


def mix_ablations(prof: dict) -> list[str]:
    """The names of the profile's walk-mix ablations (each one more training for notebook 42)."""
    return list((prof.get("mix") or {}).get("ablations") or {})


# the two headline in-betweeners: the ones trained again under the profile's `seeds` (training randomness)
HEADLINE = ("inbetween", "inbetween_mix")


def seedable(prof: dict) -> list[str]:
    """The in-betweener targets `seeds` may name: the headline ones the profile trains, and each walk-mix ablation
    (a mapping entry only: an ablation trained again per seed, so that a recipe is judged against another over
    seeds on both sides, Table 24b)."""
    present = [t for t in HEADLINE if (t == "inbetween" and "inbetween" in prof) or (t == "inbetween_mix" and "mix" in prof)]
    return present + [mix_target(a) for a in mix_ablations(prof)]


def _extra_seeds(prof: dict, target: str) -> list[int]:
    """The profile's `seeds` for one target: a list (both headline models) or a mapping target -> list."""
    seeds = prof.get("seeds") or []
    if isinstance(seeds, dict):
        return list(seeds.get(target) or [])
    return list(seeds) if target in HEADLINE else []


def seed_targets(prof: dict) -> list[str]:
    """The extra-seed trainings: <target>_seed<k> for each of the profile's `seeds` (the profile's own `seed` is the
    target itself, the shipped model), the headline in-betweeners' and any walk-mix ablation's."""
    return [f"{t}_seed{k}" for t in seedable(prof) for k in _extra_seeds(prof, t)]


def seed_of(target: str) -> tuple[str, int | None]:
    """(the target a seed training repeats, its seed), or (target, None) for a target of the profile's seed."""
    base, sep, k = target.rpartition("_seed")
    if sep and (base in HEADLINE or base.startswith("inbetween_mix_")) and k.isdigit():
        return base, int(k)
    return target, None


def seeds_of(prof: dict, target: str) -> list[int]:
    """Every seed an in-betweener target is trained with, the profile's own first."""
    return [int(prof["seed"]), *(int(k) for k in _extra_seeds(prof, target))]


def relative(path: str | Path) -> str:
    """path relative to the project root when it lies inside it (what executed notebooks and logs show)."""
    p = Path(path)
    try:
        return str(p.resolve().relative_to(paths.ROOT)) if p.is_absolute() else str(p)
    except ValueError:
        return str(p)
