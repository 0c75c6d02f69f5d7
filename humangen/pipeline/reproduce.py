"""`make reproduce`: every model retrained from the data, everything run, and the result compared with what it
replaced: each retrained model with the stored one of the same name (bit-equal expected on the same machine and
thread count, else the largest weight difference), each table with the one the run overwrote (the cells that
moved, by how much). The record goes to <out>/reproduction.json and <out>/reproduction.md; the book's Reproducing
chapter shows it.
"""
from __future__ import annotations

import datetime
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pandas as pd

from .. import paths
from ..atomic import write_text
from .modelstore import Store, git_commit

RECORD = "reproduction.json"
SHOWN_CELLS = 20  # moved table cells listed in the record (all are counted)


def snapshot(prof: dict, out: Path) -> Path:
    """Copy the store and <out>/tables aside (build/reproduce/<profile>/before) before the run replaces them."""
    before = paths.BUILD / "reproduce" / prof["name"] / "before"
    shutil.rmtree(before, ignore_errors=True)
    before.mkdir(parents=True)
    st = Store(prof["store"])
    if st.dir.is_dir():
        shutil.copytree(st.dir, before / "store")
    if (Path(out) / "tables").is_dir():
        shutil.copytree(Path(out) / "tables", before / "tables")
    return before


def compare_weights(old: dict, new: dict) -> dict:
    """{equal, max_abs_diff, tensors} over two state dicts (a key in one only counts as unequal)."""
    keys = sorted(set(old) | set(new))
    worst, equal = 0.0, True
    for k in keys:
        if k not in old or k not in new or old[k].shape != new[k].shape:
            return {"equal": False, "max_abs_diff": None, "tensors": len(keys), "note": f"tensor {k} differs in shape"}
        a, b = old[k].double(), new[k].double()
        if not bool((a == b).all()):
            equal = False
            worst = max(worst, float((a - b).abs().max()))
    return {"equal": equal, "max_abs_diff": worst, "tensors": len(keys)}


def _trained(records: list[dict]) -> list[dict]:
    """The records of trained models (notebook 42's gates are fitted on a trained one, not trained)."""
    return [r for r in records if r.get("name") != "gate"]


def _models(before: Path, prof: dict) -> list[dict]:
    from .. import checkpoints

    old_store, new_store = Store(before / "store"), Store(prof["store"])
    old = {r["name"]: r for r in _trained(old_store.records())} if old_store.dir.is_dir() else {}
    rows = []
    for r in _trained(new_store.records()):
        row = {"model": r["name"], "digest": r["digest"], "trained": r["provenance"]}
        o = old.get(r["name"])
        if o is None:
            row.update(compared="no stored model before this run")
        else:
            cmp = compare_weights(checkpoints.load(old_store.dir / o["file"], o["kind"])["model"],
                                  checkpoints.load(new_store.dir / r["file"], r["kind"])["model"])
            same_inputs = o["digest"] == r["digest"]
            row.update(compared=("same inputs" if same_inputs else "other inputs (digest changed)"),
                       previous=o["provenance"], **cmp)
        rows.append(row)
    return rows


def compare_tables(old_dir: Path, new_dir: Path) -> dict:
    """Cell by cell over the CSV tables both folders hold: files equal, files that differ, and the cells that moved
    (numeric: |new - old|; text: changed)."""
    files = sorted({f.name for f in Path(old_dir).glob("*.csv")} & {f.name for f in Path(new_dir).glob("*.csv")})
    moved, equal, differ, shape = [], 0, 0, []
    for name in files:
        a, b = pd.read_csv(Path(old_dir) / name), pd.read_csv(Path(new_dir) / name)
        if a.shape != b.shape or list(a.columns) != list(b.columns):
            differ += 1
            shape.append(f"{name}: {a.shape} -> {b.shape}")
            continue
        cells = []
        for c in a.columns:
            x, y = a[c], b[c]
            for i in range(len(a)):
                u, v = x.iloc[i], y.iloc[i]
                if (pd.isna(u) and pd.isna(v)) or u == v:
                    continue
                try:
                    d = abs(float(v) - float(u))
                except (TypeError, ValueError):
                    d = math.inf
                cells.append({"table": name, "row": i, "column": str(c), "old": _plain(u), "new": _plain(v),
                              "abs_diff": d})
        if cells:
            differ += 1
            moved += cells
        else:
            equal += 1
    moved.sort(key=lambda r: -r["abs_diff"] if math.isfinite(r["abs_diff"]) else -math.inf)
    return {"files": len(files), "equal": equal, "differ": differ, "shape_changed": shape,
            "cells_moved": len(moved), "largest": moved[:SHOWN_CELLS]}


def _plain(v):
    return v.item() if isinstance(v, np.generic) else v


def compare(before: Path, prof: dict, out: Path, wall_s: float) -> Path:
    """Write the reproduction record of the run that just ended; returns the JSON's path."""
    from .runner import machine

    rec = {"date": datetime.datetime.now().isoformat(timespec="seconds"), "commit": git_commit(),
           "profile": prof["name"], "machine": machine(), "wall_s": round(wall_s, 1),
           "models": _models(before, prof),
           "tables": compare_tables(before / "tables", Path(out) / "tables")}
    path = Path(out) / RECORD
    write_text(path, json.dumps(rec, indent=1, default=str) + "\n")
    write_text(path.with_suffix(".md"), markdown(rec))
    return path


def markdown(rec: dict) -> str:
    """The record as the book shows it."""
    lines = [f"`make reproduce` of {rec['date'][:10]} at commit `{rec['commit']}`: profile {rec['profile']}, "
             f"{rec['wall_s'] / 60:.1f} min of wall time on {rec['machine']}.", "",
             "| model | inputs | weights | largest weight difference | trained in (s) | before (s) |",
             "|---|---|---|---|---|---|"]
    for m in rec["models"]:
        eq = m.get("equal")
        weights = "–" if eq is None else "bit-equal" if eq else "differ"
        diff = "–" if m.get("max_abs_diff") in (None, 0.0) else f"{m['max_abs_diff']:.3g}"
        prev = (m.get("previous") or {}).get("wall_s")
        lines.append(f"| {m['model']} | {m['compared']} | {weights} | {diff} | {m['trained']['wall_s']:.0f} | "
                     f"{'–' if prev is None else f'{prev:.0f}'} |")
    t = rec["tables"]
    lines += ["", f"Tables: {t['files']} compared, {t['equal']} equal, {t['differ']} differ "
                  f"({t['cells_moved']} cells moved)."]
    if t["largest"]:
        lines += ["", "| table | row | column | before | now |", "|---|---|---|---|---|"]
        lines += [f"| {c['table']} | {c['row']} | {c['column']} | {c['old']} | {c['new']} |" for c in t["largest"]]
    return "\n".join(lines) + "\n"

