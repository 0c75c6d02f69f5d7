"""Evaluation rows kept beside the models, so a model is scored once: humangen.evaluation.evaluate's rows of one
method on one dataset, gap list and protocol, stored in the profile's store under a digest of everything they are
computed from, and read back on the next run instead of filling and scoring every placement again.

    <store>/rows/<method>-<digest>.csv.gz   the method's rows, floats written with 17 significant digits (they read
                                            back bit for bit)
    <store>/rows/<method>-<digest>.json     {"digest", "file", "sha256", "rows", "material"}

A complete pipeline run removes the rows it neither read nor wrote (stale: another model, data or code); with
HUMANGEN_ROWS_REFRESH=1 (what `make reproduce` sets) every method is scored again and its rows replaced.

The material: the method's name and what its fill computes with (`fill_key`: the network's weights and config for
a model, the function's name for SLERP, hold and lerp, the body for a retargeted fill, and for motion matching, the
mirror check and the reversal their tables with the fills inside and their own module's code), the dataset's content
(modelstore.data_hash) and test trials, the gaps, protocol and stride, and `code`: the syntax-tree hashes of the
evaluation, the fills and everything they import (the readers and retargeting included). A change to any of them
is another digest: the rows are computed again, never reused stale. A method whose fill is none of the kinds known
here is always computed. Rows of one call come back in evaluate's own order, so every table is the same whether a
row was stored or computed (tests/test_rowcache.py).
"""
from __future__ import annotations

import functools
import gzip
import json
import os
import time
from pathlib import Path

import pandas as pd

from .. import evaluation as E
from .. import paths
from ..atomic import atomic_path, write_text
from . import modelstore

CODE_ROOTS = ("humangen.evaluation", "humangen.fills")
REFRESH = "HUMANGEN_ROWS_REFRESH"  # set to 1 (make reproduce does): every method scored again, its rows replaced
STR_COLUMNS = {"method": str, "protocol": str, "trial": str, "subject": str}


@functools.lru_cache(maxsize=None)
def _code() -> tuple:
    # drawing reads nothing; the readers act only through the data, which data_hash covers (retargeting stays:
    # RetargetedFill runs it)
    return tuple(modelstore.fingerprint_of(CODE_ROOTS, paths.ROOT, exclude=("humangen.viz", "humangen.io")).items())


@functools.lru_cache(maxsize=None)
def _code_of(module: str) -> tuple:
    # motion matching, the mirror check and the reversal live outside the fills the evaluation imports; their rows
    # follow their own code
    return tuple(modelstore.fingerprint_of((module,), paths.ROOT, exclude=("humangen.viz", "humangen.io")).items())


def _weights(module) -> str:
    from ..matching import model_digest

    return model_digest(module.state_dict())


def fill_key(fill) -> dict | None:
    """What a fill computes with, as plain data; None for a fill of a kind this module does not know."""
    from .. import agreement as A
    from .. import fills as F
    from .. import matching as M
    from .. import reversal as R

    if isinstance(fill, R.ReversalFill):
        inner = fill_key(fill.fill)
        return None if inner is None else {"reversal": inner, "weight": fill.weight, "rate": fill.rate,
                                           "code": dict(_code_of("humangen.reversal"))}
    if isinstance(fill, R.PerGap):
        parts = {repr(w): fill_key(f) for w, f in fill.fills.items()}
        return None if None in parts.values() else {"per_gap": parts, "table": [list(r) for r in fill.table],
                                                    "code": dict(_code_of("humangen.reversal"))}
    if isinstance(fill, A.AgreementFill):
        inner = fill_key(fill.fill)
        return None if inner is None else {"agreement": inner, "table": [list(r) for r in fill.table],
                                           "code": dict(_code_of("humangen.agreement"))}
    if isinstance(fill, M.Memo):
        return fill_key(fill.inner)
    if isinstance(fill, M.MatchFill):
        return {**fill.key(), "code": dict(_code_of("humangen.matching"))}
    if isinstance(fill, M.BlendFill):
        parts = [fill_key(fill.first), fill_key(fill.second)]
        return None if None in parts else {"blend": parts, "table": [list(r) for r in fill.table],
                                           "root_table": [list(r) for r in fill.root_table],
                                           "code": dict(_code_of("humangen.matching"))}
    if isinstance(fill, M.SplitFill):
        inner = fill_key(fill.fill)
        return None if inner is None else {"split": inner, "table": [list(r) for r in fill.table],
                                           "fps": fill.fps, "code": dict(_code_of("humangen.matching"))}
    if fill in (F.fill_slerp, F.fill_hold, F.fill_lerp):
        return {"function": fill.__name__}
    if isinstance(fill, F.RetargetedFill):
        inner = fill_key(fill.fill)
        return None if inner is None else {"retargeted": inner, "body": modelstore.canonical(fill.skeleton.signature())}
    if isinstance(fill, F.InbetweenFill):
        return {"inbetween": _weights(fill.model), "config": modelstore.digest(json.loads(json.dumps(fill.config))),
                "context": fill.context, "calibrated": fill.calibrated, "batch_size": fill.batch_size}
    if isinstance(fill, F.LatentFill):
        return {"latent": _weights(fill.model), "model": type(fill.model).__name__, "joints": list(fill.joints),
                "rep": fill.rep, "normalizer": modelstore.digest(json.loads(json.dumps(
                    {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in fill.normalizer.to_dict().items()})))}
    return None


def material(ds, name: str, fill, gaps, protocol: str, stride_scale: float) -> dict | None:
    key = fill_key(fill)
    if key is None:
        return None
    return {"kind": "rows", "method": name, "fill": key, "data": modelstore.data_hash(ds),
            "trials": list(ds.test_ids), "gaps": [int(g) for g in gaps], "protocol": protocol,
            "stride_scale": float(stride_scale), "code": dict(_code())}


class RowCache:
    """One folder of stored rows (see the module docstring)."""

    def __init__(self, store: str | Path):
        folder = Path(store)
        self.dir = (folder if folder.is_absolute() else paths.ROOT / folder) / "rows"

    def _paths(self, m: dict) -> tuple[Path, Path]:
        stem = f"{m['method'].replace('/', '-').replace(' ', '_')}-{modelstore.digest(m)}"
        return self.dir / f"{stem}.csv.gz", self.dir / f"{stem}.json"

    def get(self, m: dict, tries: int = 3) -> pd.DataFrame | None:
        """The stored rows of this material (verified), or None; StoreError for a pair that does not verify (read
        again first: two processes, two of a run's notebooks or two nbval workers, may be replacing the pair)."""
        data, rec = self._paths(m)
        for attempt in range(tries):
            if not rec.exists():
                return None
            r = json.loads(rec.read_text())
            if modelstore.canonical(r.get("material", {})) == modelstore.canonical(m) and data.is_file() and \
                    modelstore._sha256(data) == r.get("sha256"):
                break
            time.sleep(0.5 * (attempt + 1))
        else:
            raise modelstore.StoreError(f"{data}: stored evaluation rows that do not verify against {rec.name}: "
                                        "delete both and the next run scores the method again")
        # seconds and metrics as the evaluation makes them, floats, even where every value is whole (gaps of 1, 2
        # and 4 s): read as integers, a table of them would print otherwise than a computed one
        floats = {c: float for c in ("gap_s", *E.METRICS)}
        rows = pd.read_csv(data, dtype={**STR_COLUMNS, **floats}, keep_default_na=False, na_values=[""])
        if "subject" in rows:
            rows["subject"] = rows["subject"].fillna("")
        os.utime(rec)  # read by this run: prune() keeps it
        return rows

    def put(self, m: dict, rows: pd.DataFrame) -> None:
        data, rec = self._paths(m)
        self.dir.mkdir(parents=True, exist_ok=True)
        with atomic_path(data) as tmp:
            # mtime=0: the same rows give the same bytes, so a rerun leaves git nothing to commit
            with open(tmp, "wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", mtime=0) as gz:
                gz.write(rows.to_csv(index=False, float_format="%.17g").encode())
        write_text(rec, json.dumps({"digest": modelstore.digest(m), "file": data.name,
                                    "sha256": modelstore._sha256(data), "rows": len(rows), "material": m},
                                   indent=1, sort_keys=True) + "\n")

    def prune(self, since: float) -> list[str]:
        """Remove the rows no call read or wrote since `since` (time.time()): after a complete run, the rows of
        methods, data or code that run no longer has. Returns the files removed."""
        gone = []
        for rec in sorted(self.dir.glob("*.json")) if self.dir.is_dir() else []:
            if rec.stat().st_mtime < since:
                for f in (rec.parent / (rec.stem + ".csv.gz"), rec):
                    if f.exists():
                        f.unlink()
                        gone.append(f.name)
        return gone


def cached(store: str | Path | None, m: dict | None, compute) -> pd.DataFrame:
    """Rows that are not evaluate()'s (an analysis over placements, e.g. longgaps.stretch_oracle's) kept the same
    way: those of material m (its "method" names the files) read from the store, else compute() stored under m.
    store or m None: computed, nothing kept; HUMANGEN_ROWS_REFRESH=1: computed again and replaced."""
    if store is None or m is None:
        return compute()
    cache = RowCache(store)
    rows = None if os.environ.get(REFRESH) == "1" else cache.get(m)
    if rows is None:
        rows = compute()
        cache.put(m, rows)
    return rows


def evaluate(ds, methods: dict, gaps, protocol: str = "keyframes", stride_scale: float = 1.0,
             store: str | Path | None = None, progress=None) -> pd.DataFrame:
    """humangen.evaluation.evaluate(ds, methods, gaps, protocol, stride_scale=...) on ds's test split, each method's
    rows read from the store when it holds them and computed (all missing methods in one call, so they share
    their work on each motion) and stored otherwise. store None: computed, nothing kept."""
    if store is None:
        return E.evaluate(ds, methods, list(gaps), protocol=protocol, stride_scale=stride_scale, progress=progress)
    cache = RowCache(store)
    mats = {n: material(ds, n, f, gaps, protocol, stride_scale) for n, f in methods.items()}
    fresh = os.environ.get(REFRESH) == "1"
    got = {} if fresh else {n: cache.get(m) for n, m in mats.items() if m is not None}
    missing = {n: f for n, f in methods.items() if got.get(n) is None}
    if missing:
        new = E.evaluate(ds, missing, list(gaps), protocol=protocol, stride_scale=stride_scale, progress=progress)
        for n in missing:
            mine = new[new.method == n].reset_index(drop=True)
            got[n] = mine
            if mats[n] is not None and len(mine):
                cache.put(mats[n], mine)
    parts = [got[n] for n in methods if len(got[n])]
    if not parts:
        return E.evaluate(ds, {}, list(gaps), protocol=protocol, stride_scale=stride_scale)  # its empty frame
    rows = pd.concat(parts, ignore_index=True)
    # evaluate's order: trials, then gaps, then methods, then placements
    order = pd.DataFrame({"t": rows.trial.map({t: i for i, t in enumerate(ds.test_ids)}),
                          "g": rows.gap.map({int(g): i for i, g in enumerate(gaps)}),
                          "m": rows.method.map({n: i for i, n in enumerate(methods)}), "i": range(len(rows))})
    return rows.iloc[order.sort_values(["t", "g", "m", "i"], kind="stable").index].reset_index(drop=True)
