"""The fill methods the evaluation notebooks compare, and the baselines' per-window rows notebook 41 reuses."""
from __future__ import annotations

from pathlib import Path

import pandas as pd

from .. import evaluation as E
from ..datasets import Dataset
from ..fills import fill_hold, fill_lerp, fill_slerp
from . import registry


def baselines(latent_fills: dict) -> dict:
    """hold, lerp, SLERP and the report's latent interpolations (name -> LatentFill), behind one signature."""
    methods = {"hold": fill_hold, "lerp": fill_lerp, "SLERP": fill_slerp}
    methods.update({f"latent {name}": f for name, f in latent_fills.items()})
    return methods


def baseline_rows(out: Path, ds: Dataset, latent_fills, gaps, stride_scale: float, progress=None) -> pd.DataFrame:
    """Notebook 40's per-window rows when it ran into the same folder with the same gaps and test trials, else
    computed anew; latent_fills is called (it loads the pose models) only then."""
    path = Path(out) / registry.find("eval_rows").file
    if path.exists():
        rows = pd.read_csv(path, dtype={"trial": str, "subject": str})
        rows["subject"] = rows["subject"].fillna("")  # datasets without subjects write "" and read back NaN
        if sorted(rows["gap"].unique()) == sorted(gaps) and set(rows["trial"]) == set(ds.test_ids):
            return rows
    methods = baselines(latent_fills())
    return pd.concat([E.evaluate(ds, methods, gaps, protocol=p, stride_scale=stride_scale, progress=progress)
                      for p in E.PROTOCOLS], ignore_index=True)
