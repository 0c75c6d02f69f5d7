"""The fill methods the evaluation notebooks compare, and the baselines' per-window rows notebook 41 reuses."""
from __future__ import annotations

from pathlib import Path

import pandas as pd

from .. import evaluation as E
from ..datasets import Dataset
from ..fills import InbetweenFill, RetargetedFill, fill_hold, fill_lerp, fill_slerp
from . import registry, rowcache


def baselines(latent_fills: dict) -> dict:
    """hold, lerp, SLERP and the report's latent interpolations (name -> LatentFill), behind one signature."""
    methods = {"hold": fill_hold, "lerp": fill_lerp, "SLERP": fill_slerp}
    methods.update({f"latent {name}": f for name, f in latent_fills.items()})
    return methods


def baseline_rows(out: Path, ds: Dataset, latent_fills, gaps, stride_scale: float, progress=None,
                  store=None) -> pd.DataFrame:
    """Notebook 40's per-window rows when it ran into the same folder with the same gaps and test trials, else
    computed anew (or read from the store's rows: pipeline.rowcache); latent_fills is called (it loads the pose
    models) only then."""
    path = Path(out) / registry.find("eval_rows").file
    if path.exists():
        rows = pd.read_csv(path, dtype={"trial": str, "subject": str})
        rows["subject"] = rows["subject"].fillna("")  # datasets without subjects write "" and read back NaN
        if sorted(rows["gap"].unique()) == sorted(gaps) and set(rows["trial"]) == set(ds.test_ids):
            return rows
    methods = baselines(latent_fills())
    return pd.concat([rowcache.evaluate(ds, methods, gaps, p, stride_scale, store=store, progress=progress)
                      for p in E.PROTOCOLS], ignore_index=True)


# --- notebook 42 ---------------------------------------------------------------------------------------------------

# Each in-betweener is scored three ways: (method-name suffix, calibration label, the numbers' short name, which
# checkpoint: the one as trained or its on/off gate, whether its calibration applies).
CALIBRATIONS = (("", "per gap", "cal", "trained", True),
                (", gated", "on/off per gap", "gate", "gated", True),
                (", uncalibrated", "none", "raw", "trained", False))
# the profile's mix.ablations -> the model's name in notebook 42's tables
ABLATION_LABELS = {"cmu": "CMU only, 30 fps", "small": "walk-mix, small network",
                   "tokens64": "walk-mix, 64 tokens, 6,000 steps", "steps6k": "walk-mix, 6,000 steps",
                   "dropout3": "walk-mix, dropout 0.3, 6,000 steps", "tempo": "walk-mix, wider tempo, 6,000 steps",
                   "uniform": "walk-mix, uniform gaps, 6,000 steps", "subjects": "walk-mix, people alike, 6,000 steps",
                   "subjects12k": "walk-mix, people alike", "skate": "walk-mix, planted feet x4, 6,000 steps"}


def ablation_label(ablation: str) -> str:
    """The model name of a walk-mix ablation; one that a calibration's suffix would end is refused (its methods
    would be taken for another model's)."""
    label = ABLATION_LABELS.get(ablation, f"walk-mix, {ablation}")
    if split_method(label)[1] != CALIBRATIONS[0][1]:
        raise ValueError(f"mix.ablations: the name {ablation!r} ends like a calibration's method names; rename it")
    return label


def split_method(name: str) -> tuple[str, str]:
    """A notebook 42 method name -> (model, calibration label)."""
    for suffix, label, *_ in CALIBRATIONS[1:]:
        if name.endswith(suffix):
            return name[:-len(suffix)], label
    return name, CALIBRATIONS[0][1]


def mix_methods(models: dict) -> dict:
    """protocol -> {method name: fill}: SLERP and every model three ways (CALIBRATIONS), each through RetargetedFill
    so it fills walk-mix's shared-body motions on the body it was trained on. models: name -> (checkpoint, the same
    with its on/off gate fitted on its validation trials (models.gated_checkpoint), its body's Skeleton)."""
    out = {}
    for p, c in E.PROTOCOLS.items():
        out[p] = {"SLERP": fill_slerp}
        for name, (ck, gated, body) in models.items():
            shared: dict = {}  # the gate changes only the calibration: one network pass serves all three
            for suffix, _, _, which, calibrated in CALIBRATIONS:
                fill = InbetweenFill.from_checkpoint(gated if which == "gated" else ck, context=c,
                                                     calibrated=calibrated)
                fill.shared = shared
                out[p][name + suffix] = RetargetedFill(fill, body)
    return out


def seed_methods(models: dict) -> dict:
    """protocol -> {method name: fill}: SLERP and each model as trained (its per-gap calibration), through
    RetargetedFill like mix_methods; models: name -> (checkpoint, its body's Skeleton). For the seeds of a headline
    model, scored on the placements mix_methods' are."""
    out = {}
    for p, c in E.PROTOCOLS.items():
        out[p] = {"SLERP": fill_slerp}
        for name, (ck, body) in models.items():
            out[p][name] = RetargetedFill(InbetweenFill.from_checkpoint(ck, context=c), body)
    return out


def inbetween_seed_ratios(ds: Dataset, checkpoints: dict, base: pd.DataFrame, shipped: pd.DataFrame, gaps,
                          stride_scale: float, n_boot: int, seed: int, store=None) -> dict:
    """{training seed: notebook 41's in-betweener / SLERP ratios (tables.inbetween_ratios)} for each checkpoint of
    the recipe (checkpoints: seed -> checkpoint, the shipped seed first, whose ratios are `shipped`), every seed
    scored on the placements of `base` (notebook 40's baseline rows, SLERP among them); store: where scored rows
    are kept (pipeline.rowcache)."""
    from .models import inbetween_fills
    from .tables import inbetween_ratios

    out = {}
    for k, ck in checkpoints.items():
        if not out:
            out[k] = shipped
            continue
        fills = inbetween_fills(ck)
        results = {p: pd.concat([base[base.protocol == p],
                                 rowcache.evaluate(ds, {"in-betweener": fills[p]}, gaps, p, stride_scale, store=store)],
                                ignore_index=True)
                   for p in E.PROTOCOLS}
        out[k] = inbetween_ratios(results, n_boot, seed)
    return out


def mix_seed_ratios(ds: Dataset, checkpoints: dict, bodies: dict, shipped: pd.DataFrame, gaps, stride_scale: float,
                    n_boot: int, seed: int, store=None) -> dict:
    """{training seed: notebook 42's ratios (tables.mix_ratios) of the headline models as trained} for every seed;
    checkpoints: model name -> {seed: checkpoint}, the shipped seed first, whose ratios are `shipped`; bodies:
    model name -> the body it was trained on. Every seed is scored on the same placements of ds's test split;
    store: where scored rows are kept (pipeline.rowcache)."""
    from .tables import mix_ratios

    seeds = list(dict.fromkeys(k for cks in checkpoints.values() for k in cks))
    out = {seeds[0]: shipped}
    for k in seeds[1:]:  # a model trained with fewer seeds is left out of the seeds it lacks
        have = {name: (cks[k], bodies[name]) for name, cks in checkpoints.items() if k in cks}
        rows = pd.concat([rowcache.evaluate(ds, seed_methods(have)[p], gaps, p, stride_scale, store=store)
                          for p in E.PROTOCOLS], ignore_index=True)
        out[k] = mix_ratios(rows, list(have), n_boot, seed)
    return out
