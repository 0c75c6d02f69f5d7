"""Why long gaps fail (notebook 42): where in a gap the error lies, how much of it is the root's path, and whether
the fill takes the steps the reference takes. Measured on the model's validation trials only (the training side),
so what it finds may steer the next model without touching the test split.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd

from .. import evaluation as E
from ..datasets import Dataset
from ..fills import fill_slerp


def validation_view(ds: Dataset, val_ids) -> Dataset:
    """ds with its validation trials as the only scored ("test") split and its other training trials as training;
    its test trials dropped, so nothing here reads them."""
    val = set(val_ids)
    keep = [dataclasses.replace(t, split="test" if t.id in val else "train") for t in ds.spec.trials
            if t.split == "train"]
    if not any(t.split == "test" for t in keep):
        raise ValueError(f"dataset {ds.name} holds none of the validation trials {sorted(val)[:3]}")
    spec = dataclasses.replace(ds.spec, trials=keep)
    return dataclasses.replace(ds, spec=spec, motions={t.id: ds.motions[t.id] for t in keep}, _split={})


def _placements(view: Dataset, gap: int, context: int):
    """(trial, a, b) end to end over every scored trial: keyframes a and b = a + gap + 1, context frames before a."""
    for t in view.test_ids:
        n = view.motions[t].n_frames
        for a in range(context - 1, n - gap - 1, gap + 1):
            yield t, a, a + gap + 1


def _footfalls(h: np.ndarray, threshold: float) -> int:
    """Contacts begun in a stretch of foot heights (T, feet): a frame below threshold after one above it."""
    down = h < threshold
    return int((down[1:] & ~down[:-1]).sum())


def diagnose(view: Dataset, fills: dict, gap: int, protocol: str, feet, bins: int = 8,
             threshold: float = 2.5) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Each fill (and SLERP) over the validation placements of one gap length and protocol.

    Returns (profile, summary). profile: per method and position bin in the gap (0 = the first missing frame,
    1 = the last) the mean joint position error and the root's horizontal error, cm. summary: per method the mean
    joint position error, the root's share of it (horizontal root error / joint error), footfalls in the gap
    (contacts begun, feet's height below `threshold` cm over the reference's own floor) against the reference's,
    the mean absolute difference and the share of placements with the same count."""
    context = E.PROTOCOLS[protocol]
    methods = {"SLERP": fill_slerp, **fills}
    prof_acc: dict = {}
    rows = {m: {"err": [], "root": [], "steps": [], "ref_steps": []} for m in methods}
    floors: dict = {}
    for t, a0, b0 in _placements(view, gap, context):
        full = view.motions[t]
        unit, up = full.skeleton.unit_cm, full.up_axis
        horiz = [k for k in range(3) if k != up]
        fj = full.skeleton.index(list(feet)) if feet else []
        if fj and t not in floors:  # the reference's own floor, over the whole trial
            floors[t] = (full.positions()[:, fj, up] * unit).min(axis=0)
        floor = floors.get(t)
        ref = full[a0 - context + 1:b0 + 1]  # all the protocol may read, and the gap
        a, b = context - 1, context + gap
        pref = ref.positions()[a + 1:b] * unit  # (gap, J, 3)
        rref = ref.root_pos[a + 1:b] * unit
        seen = E.visible(ref, E.Window(t, a, b, context))
        pos_bin = np.minimum((np.arange(gap) / max(gap - 1, 1) * bins).astype(int), bins - 1)
        for name, f in methods.items():
            out = f(seen, [(a, b)], root="lerp") if name == "SLERP" else f(seen, [(a, b)])
            p = out.positions()[a + 1:b] * unit
            err = np.linalg.norm(p - pref, axis=-1).mean(axis=1)  # (gap,) cm
            root = np.linalg.norm((out.root_pos[a + 1:b] * unit - rref)[:, horiz], axis=-1)
            for k in range(bins):
                acc = prof_acc.setdefault((name, k), np.zeros(3))
                sel = pos_bin == k
                acc += [err[sel].sum(), root[sel].sum(), sel.sum()]
            r = rows[name]
            r["err"].append(err.mean())
            r["root"].append(root.mean())
            if fj:
                r["steps"].append(_footfalls(p[:, fj, up] - floor, threshold))
                r["ref_steps"].append(_footfalls(pref[:, fj, up] - floor, threshold))
    profile = pd.DataFrame([{"method": m, "position": (k + 0.5) / bins, "joint error cm": v[0] / v[2],
                             "root error cm": v[1] / v[2]} for (m, k), v in prof_acc.items() if v[2]])
    summary = []
    for name, r in rows.items():
        steps, ref_steps = np.asarray(r["steps"]), np.asarray(r["ref_steps"])
        summary.append({"method": name, "gap": gap, "protocol": protocol, "placements": len(r["err"]),
                        "joint error cm": float(np.mean(r["err"])) if r["err"] else np.nan,
                        "root error cm": float(np.mean(r["root"])) if r["root"] else np.nan,
                        "root share": float(np.mean(r["root"]) / np.mean(r["err"])) if r["err"] else np.nan,
                        "footfalls": float(steps.mean()) if steps.size else np.nan,
                        "reference footfalls": float(ref_steps.mean()) if ref_steps.size else np.nan,
                        "footfall difference": float(np.abs(steps - ref_steps).mean()) if steps.size else np.nan,
                        "same footfalls": float((steps == ref_steps).mean()) if steps.size else np.nan})
    return profile, pd.DataFrame(summary)


def long_gap_tables(view: Dataset, fills: dict, gaps, feet, bins: int = 8) -> tuple[pd.DataFrame, pd.DataFrame]:
    """diagnose() for every gap and protocol, stacked: (profile with gap and protocol columns, summary)."""
    profiles, summaries = [], []
    for g in gaps:
        for p in E.PROTOCOLS:
            prof, summ = diagnose(view, fills[p], g, p, feet, bins)
            profiles.append(prof.assign(gap=g, protocol=p))
            summaries.append(summ)
    return pd.concat(profiles, ignore_index=True), pd.concat(summaries, ignore_index=True)


def choice(summary: pd.DataFrame, gap: int, default: str) -> str:
    """One paragraph from long_gap_tables' summary at one gap: each model's mean joint position error and footfall
    difference averaged over the protocols, on the validation trials, and which model is lowest there (the choice
    of a next default, made on validation; one training per ablation, so a small lead is no effect)."""
    d = summary[summary.gap == gap]
    if d.empty:
        return f"No validation placement holds a gap of {gap} frames."
    by = d.groupby("method", sort=False)[["joint error cm", "footfall difference", "reference footfalls"]].mean()
    models = by.drop(index="SLERP", errors="ignore")
    best = models["joint error cm"].idxmin()
    parts = [f"{m} {r['joint error cm']:.2f} cm (footfalls off by {r['footfall difference']:.1f} of "
             f"{r['reference footfalls']:.1f})" for m, r in models.iterrows()]
    slerp = f"; SLERP {by.loc['SLERP', 'joint error cm']:.2f} cm" if "SLERP" in by.index else ""
    lead = (f"{best} is lowest, {1 - models.loc[best, 'joint error cm'] / models.loc[default, 'joint error cm']:.1%} "
            f"below {default}" if best != default else f"{default} stays lowest")
    return (f"On the validation trials at a gap of {gap} frames (mean over both protocols): " + "; ".join(parts) +
            f"{slerp}. {lead}.")
