"""The report's tables that are not a library result as they stand: a dataset's normalisation, a checkpoint's
training history, and the in-betweener's ratios to SLERP overall and per subject."""
from __future__ import annotations

import pandas as pd

from .. import evaluation as E
from ..datasets import Dataset


def normalisation_table(ds: Dataset) -> pd.DataFrame:
    """The shared block statistics: rows r0..r2 of the 3x3 mean and std (6D: one row each)."""
    mean, std = ds.normalizer.block_stats()
    if mean.ndim == 1:
        return pd.DataFrame({"mean": mean, "std": std})
    cols = {}
    for name, a in (("mean", mean), ("std", std)):
        for c in range(3):
            cols[f"{name} c{c}"] = a[:, c]
    return pd.DataFrame(cols, index=[f"r{r}" for r in range(3)])


def history(ck: dict) -> pd.DataFrame:
    """The per-epoch losses of a pose checkpoint (epoch times left out: they are not results)."""
    h = pd.DataFrame(ck["history"])
    return h.drop(columns=[c for c in ("epoch_s",) if c in h])


def inbetween_ratios(results: dict, n_boot: int, seed: int) -> pd.DataFrame:
    """In-betweener / SLERP per protocol and gap, with paired bootstrap intervals (results: protocol -> rows)."""
    table = E.ratio_table(results, "in-betweener", n_boot=n_boot, seed=seed)
    return table[["protocol", "gap", "ratio", "lo", "hi", "n"]]


def per_subject_ratios(results: dict, n_boot: int, seed: int) -> pd.DataFrame:
    """The same per test subject, with SLERP's own error in cm beside each ratio."""
    return E.ratio_table(results, "in-betweener", by="subject", n_boot=n_boot, seed=seed)
