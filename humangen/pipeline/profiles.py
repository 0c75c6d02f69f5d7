"""Profiles: notebooks/profiles/<name>.yaml, the one place every number of a run is set.

A profile changes numbers, never code paths. The pipeline passes each notebook only the profile's name and the
output folder; the notebook's setup call reads the same file, so the trainings the pipeline runs beforehand and the
notebooks see the same hyperparameters.
"""
from __future__ import annotations

import copy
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
    prof = yaml.safe_load(p.read_text())
    missing = [k for k in REQUIRED if k not in prof]
    if missing:
        raise ProfileError(f"{p}: profile lacks {missing}")
    return prof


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
    ev = prof["evaluation"]
    prof["evaluation"] = {"gaps": list(ev.get("gaps", prof["steps"])), "stride_scale": float(ev["stride_scale"]),
                          "n_boot": int(ev["n_boot"])}
    return prof


def mix_recipe(prof: dict, cmu_only: bool = False) -> tuple[str, dict, dict]:
    """(dataset, dataset_args, in-betweener recipe) of notebook 42's walk-mix model, or with cmu_only of its
    ablation: CMU's trials alone on the same body at the same rate (`mix.cmu_only`: its dataset_args and
    val_subjects), trained with the same recipe otherwise."""
    mix = prof["mix"]
    args, hp = dict(mix["dataset_args"]), dict(mix["inbetween"])
    if cmu_only:
        args.update(mix["cmu_only"].get("dataset_args", {}))
        hp["val_subjects"] = list(mix["cmu_only"]["val_subjects"])
    return mix["dataset"], args, hp


def relative(path: str | Path) -> str:
    """path relative to the project root when it lies inside it (what executed notebooks and logs show)."""
    p = Path(path)
    try:
        return str(p.resolve().relative_to(paths.ROOT)) if p.is_absolute() else str(p)
    except ValueError:
        return str(p)
