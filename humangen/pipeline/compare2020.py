"""The 2020 report beside this run: its published values next to ours, and a verdict for each of its claims.

    from humangen.pipeline import compare2020
    compare2020.published_vs_ours(Path("build/smoke"))   # one row per published value compared
    compare2020.inpaint_side_by_side(Path("reports"))    # Tables 1a/1b/2, one row per model and step
    compare2020.claims_table(Path("reports"))            # one row per claim of data/report2020/claims.csv

Everything is read from files: the report's values and claims from `data/report2020/`, ours from an output
folder's `tables/*.csv` (a pipeline run's `reports/` or `build/<profile>/`). Columns are found by name (cells'
`**` bold markers stripped, unit suffixes such as "gap 32 (cm)" accepted, a named or unnamed first column), so
the tables may gain units or index names without breaking this module. The DataFrames stay numeric: a ratio over
one of the report's printed zeros is NaN, and the renderer (the book) decides how to show
it. Every verdict comes from a rule stated in the `rule` column; no number in `ours` is typed by hand.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from .. import paths
from .numbers import header_key

MODELS = ("ae_large", "ae_small", "vae")
INPAINT = {"ae_large": ("table1a", "table1a_inpaint_ae_large", "Table 1a"),
           "ae_small": ("table1b", "table1b_inpaint_ae_small", "Table 1b"),
           "vae": ("table2", "table2_inpaint_vae", "Table 2")}
FIGURE = {"ae_large": "Figure 4a", "ae_small": "Figure 4b", "vae": "Figure 10"}
PROTOCOLS = ("keyframes", "context")

# Rule parameters (stated in each rule's text).
NEAR_IDENTICAL = 0.10  # c11: |latent - linear| / linear at most this is "almost identical"
NEAR_PERFECT = 0.05  # c08: linear loss at steps <= 4 under this fraction of its loss at 32 frames
SIMILAR = 2.0  # c18: "similar" values are within this factor of each other
LARGE_GAP = 2.0  # c13: a "large" train/test gap: final test MSE at least this many times the train MSE
MOST = 0.75  # c27: "partly" when the table motion's conclusion holds in at least this share of the cells
IRREGULAR = 1.5  # c01/c02: a path code that moves this many times as far as a real one under re-encoding
EFFECT = 0.05  # the claims' sweeps (one training run per setting): a smaller relative difference is no effect
TREND = 0.5  # c23: a Spearman correlation at least this counts as "more accurate, better"

# The jumpiness table's per-frame change column, by the names it has had.
CHANGE = ("mean abs change per frame", "mean |change| per frame")

NOT_TESTED = "not tested here"
VERDICTS = ("reproduces", "partly", "does not reproduce", NOT_TESTED)


# --- reading ---------------------------------------------------------------------------------------------------------


class Missing(KeyError):
    """A table, a column or a row that a rule needs is not in the output folder; `why(e)` says which."""


def why(e: Exception) -> str:
    return str(e.args[0]) if e.args else str(e)


def _numeric(s: pd.Series) -> pd.Series:
    """Cells as numbers where every non-empty cell is one (bold markers stripped), else the stripped strings."""
    if s.dtype != object and not pd.api.types.is_string_dtype(s):
        return s
    txt = s.astype("string").str.replace("*", "", regex=False).str.strip()
    low = txt.str.lower()
    if low.dropna().isin(["true", "false"]).all() and low.notna().any():
        return low.map({"true": True, "false": False}).astype(object)
    num = pd.to_numeric(txt, errors="coerce")
    if num.notna().sum() == txt.replace("", pd.NA).notna().sum():
        return num
    return txt.astype(object)


@dataclass
class Table:
    name: str
    df: pd.DataFrame

    def col(self, *names: str) -> pd.Series:
        """The first column found by one of its names (compared as `header_key`, so aliases of a renamed column may be
        given); Missing names the table and the columns it has."""
        for name in names:
            want = header_key(name)
            for c in self.df.columns:
                if header_key(c) == want:
                    return self.df[c]
        raise Missing(f"table {self.name} has no column {' or '.join(map(repr, names))} (it has "
                      f"{list(self.df.columns)})")

    def has(self, *names: str) -> bool:
        return any(header_key(c) == header_key(n) for c in self.df.columns for n in names)

    def row(self, key_col: str, key) -> pd.Series:
        """The one row whose `key_col` equals key (strings compared as `header_key`, numbers as numbers)."""
        keys = self.col(key_col)
        hit = (keys.map(header_key) == header_key(key) if isinstance(key, str)
               else pd.to_numeric(keys, errors="coerce") == key)
        if not hit.any():
            raise Missing(f"table {self.name} has no row {key_col}={key!r}")
        return self.df[hit.to_numpy()].iloc[0]

    def value(self, key_col: str, key, col: str) -> float:
        r = self.row(key_col, key)
        want = header_key(col)
        for c in r.index:
            if header_key(c) == want:
                return float(r[c])
        raise Missing(f"table {self.name} has no column {col!r} (it has {list(self.df.columns)})")


def read_table(out: Path, name: str, first_col: str | None = None) -> Table:
    """out/tables/<name>.csv (or .csv.gz), cleaned: column names and cells without `**`, numbers as numbers; an
    unnamed first column (a written index) is called `first_col` (default "index")."""
    base = Path(out) / "tables"
    path = next((p for p in (base / f"{name}.csv", base / f"{name}.csv.gz") if p.exists()), None)
    if path is None:
        raise Missing(f"table {name} missing")
    df = pd.read_csv(path, dtype=str, keep_default_na=False, na_values=["", "nan", "NaN"])
    cols = [str(c).replace("*", "").strip() for c in df.columns]
    if cols and (cols[0] == "" or cols[0].startswith("Unnamed")):
        cols[0] = first_col or "index"
    df.columns = cols
    for c in df.columns:
        df[c] = _numeric(df[c])
    return Table(name, df)


def _published() -> pd.DataFrame:
    return pd.read_csv(paths.DATA / "report2020" / "published.csv", dtype={"value": str, "step": str})


def _claims() -> pd.DataFrame:
    return pd.read_csv(paths.DATA / "report2020" / "claims.csv", dtype=str, keep_default_na=False)


def _ratio(a, b) -> float:
    """a / b; NaN where either is missing or b is zero (the report prints zeros at step 1)."""
    if a is None or b is None or not np.isfinite(a) or not np.isfinite(b) or b == 0:
        return float("nan")
    return float(a) / float(b)


# --- published values beside ours ------------------------------------------------------------------------------------

_TABLE_KEY = re.compile(r"^(table1a|table1b|table2)_(\w+?)_step_(\d+)$")
# published.csv key suffix of a loss-curve reading -> (quantity, history column kind, statistic)
_CURVES = {"_train_mse_final": ("train MSE, last epoch", "train", "last"),
           "_test_mse_final": ("test MSE, last epoch", "test", "last"),
           "_train_kld_final": ("train KLD, last epoch", "train_kld", "last"),
           "_test_kld_final": ("test KLD, last epoch", "test_kld", "last"),
           "_test_mse_min": ("test MSE, minimum", "test", "min"),
           "_test_mse_min_epoch": ("epoch of the test MSE minimum", "test", "argmin"),
           "_epochs": ("training epochs", "test", "epochs")}


def history(out: Path, model: str) -> Table:
    return read_table(out, f"train_history_{model}")


def _history_series(h: Table, kind: str) -> pd.Series:
    """The reconstruction-MSE curve: a VAE's `train_mse`/`test_mse` (its loss adds the KLD), else `*_loss`."""
    if kind in ("train_kld", "test_kld"):
        return h.col(kind)
    return h.col(f"{kind}_mse") if h.has(f"{kind}_mse") else h.col(f"{kind}_loss")


def _history_stat(h: Table, kind: str, stat: str) -> float:
    s = pd.to_numeric(_history_series(h, kind), errors="coerce")
    epochs = pd.to_numeric(h.col("epoch"), errors="coerce") if h.has("epoch") else pd.Series(np.arange(1, len(s) + 1))
    if stat == "last":
        return float(s.iloc[-1])
    if stat == "min":
        return float(s.min())
    if stat == "argmin":
        return float(epochs.iloc[int(np.nanargmin(s.to_numpy()))])
    return float(epochs.max())


def published_vs_ours(out: Path) -> pd.DataFrame:
    """One row per published value a run can be compared with: Tables 1a/1b/2 (latent loss, linear loss,
    difference at every printed step) and the loss-curve readings of Figures 4a/4b/10, beside ours.

    Columns: source (the report's table or figure), key (published.csv), model, step (Int64, <NA> for curves),
    quantity, published (float), published_text (as printed), ours (float, NaN where our table lacks it),
    ours_from (our file and column), ours/published (NaN where the report printed 0 or ours is missing).
    """
    pub = _published()
    rows = []
    cache: dict[str, Table | None] = {}

    def table(name):
        if name not in cache:
            try:
                cache[name] = read_table(out, name)
            except Missing:
                cache[name] = None
        return cache[name]

    for _, p in pub.iterrows():
        key, text = p["key"], p["value"]
        m = _TABLE_KEY.match(key)
        ours, frm = float("nan"), ""
        if m:
            prefix, which, step = m.group(1), m.group(2), int(m.group(3))
            model = next(k for k, v in INPAINT.items() if v[0] == prefix)
            quantity, col = {"linear": ("linear loss", "linear loss"),
                             "difference": ("difference", "difference")}.get(which, ("latent loss", "latent loss"))
            name = INPAINT[model][1]
            t = table(name)
            frm = f"tables/{name}.csv: {col!r} at step {step}"
            if t is not None:
                try:
                    ours = t.value("step", step, col)
                except Missing:
                    pass
            rows.append(dict(source=p["table_or_figure"], key=key, model=model, step=step, quantity=quantity,
                             published=float(text), published_text=text, ours=ours, ours_from=frm))
            continue
        suffix = next((s for s in sorted(_CURVES, key=len, reverse=True) if key.endswith(s)), None)
        if suffix is None or p["model"] not in MODELS or not str(p["table_or_figure"]).startswith("Figure"):
            continue
        quantity, kind, stat = _CURVES[suffix]
        model = p["model"]
        t = table(f"train_history_{model}")
        frm = f"tables/train_history_{model}.csv"
        if t is not None:
            try:
                ours = _history_stat(t, kind, stat)
                frm += ": last 'epoch'" if stat == "epochs" else f": {_history_series(t, kind).name!r} ({stat})"
            except Missing:
                pass
        rows.append(dict(source=p["table_or_figure"], key=key, model=model, step=pd.NA, quantity=quantity,
                         published=float(text), published_text=text, ours=ours, ours_from=frm))
    df = pd.DataFrame(rows)
    df["step"] = df["step"].astype("Int64")
    df["ours/published"] = [_ratio(o, p) for o, p in zip(df["ours"], df["published"])]
    return df


def inpaint_side_by_side(out: Path) -> pd.DataFrame:
    """Tables 1a/1b/2 wide: per model and step the report's latent, linear and difference beside ours, ours over
    theirs, and latent / linear for each (the ratio that carries over between datasets). NaN, never text."""
    long = published_vs_ours(out)
    long = long[long["step"].notna()]
    wide = long.pivot_table(index=["model", "step"], columns="quantity", values=["published", "ours"],
                            aggfunc="first", dropna=False)
    res = pd.DataFrame(index=wide.index)
    for q in ("latent loss", "linear loss", "difference"):
        res[f"{q}, 2020"] = wide[("published", q)]
        res[f"{q}, ours"] = wide[("ours", q)]
        res[f"{q}, ours / 2020"] = [_ratio(a, b) for a, b in zip(res[f"{q}, ours"], res[f"{q}, 2020"])]
    for who in ("2020", "ours"):
        res[f"latent / linear, {who}"] = [_ratio(a, b) for a, b in
                                          zip(res[f"latent loss, {who}"], res[f"linear loss, {who}"])]
    # the report printed six decimals: a value v stands for [v - h, v + h], so its ratio is a range
    text = long.pivot_table(index=["model", "step"], columns="quantity", values="published_text",
                            aggfunc="first", dropna=False)
    lows, highs = [], []
    for idx in res.index:
        lo, hi = _printed_ratio_range(text.loc[idx].get("latent loss"), text.loc[idx].get("linear loss"))
        lows.append(lo)
        highs.append(hi)
    res["latent / linear, 2020 low"], res["latent / linear, 2020 high"] = lows, highs
    order = {m: i for i, m in enumerate(MODELS)}
    res = res.reset_index()
    res = res.sort_values(["model", "step"], key=lambda s: s.map(order) if s.name == "model" else s)
    return res.reset_index(drop=True)


def _half_unit(printed) -> float:
    """Half the last printed digit of a published value ("0.000004" -> 5e-7): how far the true value may lie."""
    digits = str(printed).strip().split(".")[1] if "." in str(printed) else ""
    return 0.5 * 10.0 ** -len(digits)


def _printed_ratio_range(latent, linear) -> tuple[float, float]:
    """The range of latent / linear that the report's printed (rounded) values allow; NaN where not printed."""
    try:
        a, b = float(latent), float(linear)
    except (TypeError, ValueError):
        return float("nan"), float("nan")
    ha, hb = _half_unit(latent), _half_unit(linear)
    if b - hb <= 0:
        return (max(a - ha, 0.0) / (b + hb), float("inf")) if b + hb > 0 else (float("nan"), float("nan"))
    return max(a - ha, 0.0) / (b + hb), (a + ha) / (b - hb)


# --- claims ----------------------------------------------------------------------------------------------------------


class _Run:
    """Lazy access to an output folder's tables for the rules; a missing one raises Missing."""

    def __init__(self, out: Path):
        self.out = Path(out)
        self._t: dict[str, Table] = {}

    def t(self, name: str, first_col: str | None = None) -> Table:
        if name not in self._t:
            self._t[name] = read_table(self.out, name, first_col)
        return self._t[name]

    def inpaint(self, model: str) -> pd.DataFrame:
        """Our Table 1a/1b/2 for `model`: columns step, latent, linear, difference (numeric, by step)."""
        t = self.t(INPAINT[model][1])
        df = pd.DataFrame({"step": t.col("step").astype(int), "latent": t.col("latent loss").astype(float),
                           "linear": t.col("linear loss").astype(float), "difference": t.col("difference")
                           .astype(float)})
        return df.set_index("step").sort_index()

    def final(self, model: str, kind: str) -> float:
        return _history_stat(self.t(f"train_history_{model}"), kind, "last")

    def jumpiness(self) -> pd.DataFrame:
        """Per model (index): mean error, mean change (per frame), jumps per error."""
        t = self.t("table_autoencode_jumpiness", first_col="model")
        first = t.df.columns[0]
        names = t.df[first].map(header_key)
        err = t.col("mean error").astype(float).to_numpy()
        chg = t.col(*CHANGE).astype(float).to_numpy()
        jpe = t.col("jumps per error").astype(float).to_numpy() if t.has("jumps per error") else chg / err
        return pd.DataFrame({"error": err, "change": chg, "jumps per error": jpe}, index=names.to_numpy())

    def regularity_test(self) -> pd.DataFrame:
        """table_claims_regularity by model (index)."""
        t = self.t("table_claims_regularity").df
        return t.assign(model=t["model"].map(header_key)).set_index("model")

    def sweep(self) -> pd.DataFrame:
        """table_claims_sweep by target (index: claims_base, claims_lr_0.001, ..., paper)."""
        df = self.t("table_claims_sweep").df.copy()
        for col in df.columns:  # numbers as floats (a diverged setting's empty cells: NaN, never pd.NA)
            if col not in ("target", "sweep", "setting", "data", "norm", "diverged"):
                df[col] = pd.to_numeric(df[col], errors="coerce").astype(float)
        return df.set_index("target")

    def method_by_gap(self, name: str) -> pd.DataFrame:
        """A method x gap table (rows: methods by `header_key`; columns: gap lengths as ints)."""
        t = self.t(name)
        gaps = {}
        for c in t.df.columns:
            m = re.search(r"(?:^|[\s_])gap (\d+)$", header_key(c))  # "gap 32", "gap 32 (cm)", "pos_cm gap 32"
            if m:
                gaps[int(m.group(1))] = pd.to_numeric(t.df[c], errors="coerce").to_numpy()
        if not gaps:
            raise Missing(f"table {name} has no 'gap N' columns (it has {list(t.df.columns)})")
        return pd.DataFrame(gaps, index=t.col("method").map(header_key).to_numpy())


def _pub() -> pd.Series:
    return _published().set_index("key")["value"].astype(float)


def _g(x: float) -> str:
    return f"{x:.3g}"


def _pct(x: float) -> str:
    return f"{100 * x:.1f}%"


def _n(k: int, word: str) -> str:
    """'1 step', '2 steps' (word given in the singular)."""
    return f"{k} {word}" + ("" if k == 1 else "s")


def _steps(steps) -> str:
    steps = list(steps)
    return ", ".join(str(s) for s in steps) if steps else "none"


def _grade(n_ok: int, n: int) -> str:
    return "reproduces" if n_ok == n else ("partly" if n_ok > 0 else "does not reproduce")


_RULES: dict[str, tuple[str, Callable[[_Run], tuple[str, str]]]] = {}


def rule(cid: str, text: str):
    def deco(fn):
        _RULES[cid] = (text, fn)
        return fn
    return deco


# Claims that need an experiment this project does not run: the reason.
NOT_RUN: dict[str, str] = {}

@rule("c01_ae_latent_not_regular", f"table_claims_regularity 're-encoding, path / real' (a code on the straight "
      f"path between two real codes, decoded and encoded again, moves this many times as far as a real pose's "
      f"code): two checks, ae_small's above {IRREGULAR:g} (its path codes are not codes the encoder makes) and "
      f"above the vae's by more than {EFFECT:.0%}; reproduces if both, partly if one, else does not reproduce")
def _c01(r: _Run):
    reg = r.regularity_test()
    a, v = reg.loc["ae_small", "re-encoding, path / real"], reg.loc["vae", "re-encoding, path / real"]
    ours = (f"Re-encoding moves a code on a straight latent path {_g(a)}x as far as a real pose's code for "
            f"ae_small, {_g(v)}x for the vae; decoded path poses lie {_g(reg.loc['ae_small', 'nearest pose, path / real'])}x "
            f"(ae_small) and {_g(reg.loc['vae', 'nearest pose, path / real'])}x (vae) as far from the nearest "
            f"training pose as decoded real codes.")
    return ours, _grade(int(a > IRREGULAR) + int(a > v * (1 + EFFECT)), 2)


@rule("c02_vae_latent_regular", f"table_claims_regularity, vae: two checks, 're-encoding, path / real' and "
      f"'nearest pose, path / real' each at most {IRREGULAR:g} (interpolated codes decode to poses the encoder "
      f"maps back near the same code, and that lie as near the training poses as decoded real codes); reproduces "
      f"if both, partly if one, else does not reproduce (poses decoded from random N(0, I) samples are not scored)")
def _c02(r: _Run):
    reg = r.regularity_test()
    re_, near = reg.loc["vae", "re-encoding, path / real"], reg.loc["vae", "nearest pose, path / real"]
    ours = (f"For the vae, re-encoding moves a path code {_g(re_)}x as far as a real code, and decoded path poses "
            f"lie {_g(near)}x as far from the nearest training pose as decoded real codes.")
    return ours, _grade(int(re_ <= IRREGULAR) + int(near <= IRREGULAR), 2)


# --- the claims' own experiments (notebook 43) ---


@rule("c04_normalisation_small_trainset", f"table_claims_sweep 'test cm' (autoencoding error on the test motions, "
      f"comparable across normalisations), rows norm: the base (training-set statistics) against 'all' (train + "
      f"test statistics, the leak, an ablation only): reproduces if the base is worse by more than {EFFECT:.0%}, "
      f"else does not reproduce (one training run each: smaller differences are not called effects)")
def _c04(r: _Run):
    t = r.sweep()
    base, leak = _setting(t, "claims_base")["test cm"], _setting(t, "claims_norm_all")["test cm"]
    none = (f", {_g(t.loc['claims_norm_none', 'test cm'])} cm without normalisation"
            if "claims_norm_none" in t.index else "")
    ours = (f"Test autoencoding error: {_g(base)} cm with training-set statistics, {_g(leak)} cm with train + test "
            f"statistics{none} ({_pct(base / leak - 1)} from the leak).")
    return ours, "reproduces" if base > leak * (1 + EFFECT) else "does not reproduce"


@rule("c05_ae_like_pca", f"table_claims_pca 'test mse' of each trained model against the PCA of its latent size: "
      f"'similar' when within a factor {SIMILAR:g}; reproduces if for every model, partly if for some, else does "
      f"not reproduce")
def _c05(r: _Run):
    t = r.t("table_claims_pca").df
    trained = t[t["kind"] == "trained"]
    pca = t[t["kind"] == "PCA"].set_index("latent")
    parts, ok = [], 0
    for _, m in trained.iterrows():
        q = float(m["test mse"]) / float(pca.loc[int(m["latent"]), "test mse"])
        ok += int(1 / SIMILAR <= q <= SIMILAR)
        parts.append(f"{m['method']} {_g(float(m['test mse']))} vs PCA {int(m['latent'])} "
                     f"{_g(float(pca.loc[int(m['latent']), 'test mse']))} ({_g(q)}x)")
    ours = "Test reconstruction MSE: " + "; ".join(parts) + "."
    return ours, _grade(ok, len(trained))


@rule("c06_lower_lr_better", "table_claims_sweep 'test mse' and 'wall s', the base and its lr rows (same epochs, "
      "batch and normalisation): reproduces if the final test MSE falls as the learning rate falls, does not "
      "reproduce if the lowest learning rate ends worst, partly otherwise (at a fixed number of epochs a slower "
      "training shows as a higher final loss)")
def _c06(r: _Run):
    t = r.sweep()
    d = t[t["sweep"].isin(["base", "lr"])].sort_values("lr")
    if len(d) < 2:
        raise Missing("table table_claims_sweep has one learning rate only (the profile's claims section sweeps none)")
    mse = d["test mse"].astype(float).fillna(np.inf).to_numpy()  # a diverged training ends worst of all
    falls = bool(np.all(np.diff(mse) > 0))
    worst_low = bool(mse[0] == mse.max())
    ours = ("Final test MSE after the same epochs: " + ", ".join(
        f"lr {_g(float(x.lr))} " + ("diverged" if not np.isfinite(float(x["test mse"])) else _g(float(x["test mse"])))
        + f" ({_g(float(x['wall s']))} s)" for _, x in d.iterrows()) + ".")
    return ours, "reproduces" if falls else "does not reproduce" if worst_low else "partly"


@rule("c07_smaller_batch_better", "table_claims_sweep, the base (batch 8) and its batch_size rows at the same "
      "epochs: two checks, the smallest batch ends with the lowest test MSE, and its training takes the longest "
      "wall time; reproduces if both, partly if one, else does not reproduce")
def _c07(r: _Run):
    t = r.sweep()
    d = t[t["sweep"].isin(["base", "batch_size"])].sort_values("batch_size")
    if len(d) < 2:
        raise Missing("table table_claims_sweep has one batch size only (the profile's claims section sweeps none)")
    small = d.iloc[0]
    ok = int(float(small["test mse"]) == d["test mse"].astype(float).fillna(np.inf).min()) + \
        int(float(small["wall s"]) == d["wall s"].astype(float).max())
    ours = ("After the same epochs: " + ", ".join(
        f"batch {int(x.batch_size)} test MSE {_g(float(x['test mse']))} in {_g(float(x['wall s']))} s"
        for _, x in d.iterrows()) + ".")
    return ours, _grade(ok, 2)


@rule("c14_more_data_helps", f"table_claims_sweep data rows, both scored on walk-mix's CMU test subjects after the "
      f"same optimiser steps: two checks, more data (walk-mix: CMU + Bandai) lowers the test autoencoding error "
      f"('test cm') and the train/test gap ('test cm' / 'train cm') each by more than {EFFECT:.0%} against CMU "
      f"alone; reproduces if both, partly if one, else does not reproduce")
def _c14(r: _Run):
    t = r.sweep()
    more, less = _setting(t, "claims_data_walk-mix"), _setting(t, "claims_data_walk-mix-cmu")
    g_more, g_less = float(more["test cm"]) / float(more["train cm"]), float(less["test cm"]) / float(less["train cm"])
    ok = int(float(more["test cm"]) < float(less["test cm"]) * (1 - EFFECT)) + int(g_more < g_less * (1 - EFFECT))
    ours = (f"On CMU's test subjects: test error {_g(float(more['test cm']))} cm with every walking dataset against "
            f"{_g(float(less['test cm']))} cm with CMU alone; test / train error {_g(g_more)} against {_g(g_less)}.")
    return ours, _grade(ok, 2)


def _setting(t: pd.DataFrame, target: str) -> pd.Series:
    """One sweep setting's row of table_claims_sweep; Missing when the profile has no such setting."""
    if target not in t.index:
        raise Missing(f"table table_claims_sweep has no setting {target} (the profile's claims section lacks it)")
    return t.loc[target]


def _group(r: _Run, method: str, group: str) -> pd.Series:
    t = r.t("table_claims_joint_groups").df
    d = t[(t["method"] == method) & (t["group"] == group)]
    if d.empty:
        raise Missing(f"table table_claims_joint_groups has no rows for {method} {group}")
    return d.loc[d["gap"].astype(int).idxmax()]


@rule("c17_ae_small_inpaint_diverges", f"table_claims_joint_groups, all joints, the longest gap: two checks, "
      f"ae_small's error against the reference above SLERP's by more than {EFFECT:.0%}, and its distance from the "
      f"SLERP fill above SLERP's own error (farther from both than they are from each other); reproduces if both, "
      f"partly if one, else does not reproduce")
def _c17(r: _Run):
    a = _group(r, "ae_small", "all")
    ok = int(float(a["to reference cm"]) > float(a["SLERP to reference cm"]) * (1 + EFFECT)) + \
        int(float(a["to SLERP cm"]) > float(a["SLERP to reference cm"]))
    ours = (f"At gap {int(a['gap'])}: ae_small's fill is {_g(float(a['to reference cm']))} cm from the reference "
            f"and {_g(float(a['to SLERP cm']))} cm from the SLERP fill; SLERP is {_g(float(a['SLERP to reference cm']))} "
            f"cm from the reference ({int(a['placements'])} placements).")
    return ours, _grade(ok, 2)


@rule("c20_vae_legs_closer_to_real", "table_claims_joint_groups, legs, the longest gap: two checks, the vae's "
      "legs nearer the reference than the SLERP fill ('to reference cm' < 'to SLERP cm', the claim's words), and "
      "nearer the reference than SLERP's legs are (learned something of walking); reproduces if both, partly if "
      "one, else does not reproduce")
def _c20(r: _Run):
    v = _group(r, "vae", "legs")
    ok = int(float(v["to reference cm"]) < float(v["to SLERP cm"])) + \
        int(float(v["to reference cm"]) < float(v["SLERP to reference cm"]))
    ours = (f"At gap {int(v['gap'])}, legs: the vae's fill is {_g(float(v['to reference cm']))} cm from the "
            f"reference and {_g(float(v['to SLERP cm']))} cm from the SLERP fill; SLERP's legs are "
            f"{_g(float(v['SLERP to reference cm']))} cm from the reference.")
    return ours, _grade(ok, 2)


@rule("c21_vae_arm_artefacts", f"table_claims_joint_groups, arms, the longest gap: two checks, the vae's arms "
      f"move faster in the gap than the reference's by more than {EFFECT:.0%} (spurious movement), and their error "
      f"is above SLERP's arms'; reproduces if both, partly if one, else does not reproduce")
def _c21(r: _Run):
    v = _group(r, "vae", "arms")
    ok = int(float(v["speed cm/frame"]) > float(v["reference speed cm/frame"]) * (1 + EFFECT)) + \
        int(float(v["to reference cm"]) > float(v["SLERP to reference cm"]))
    ours = (f"At gap {int(v['gap'])}, arms: the vae's move {_g(float(v['speed cm/frame']))} cm per frame against "
            f"the reference's {_g(float(v['reference speed cm/frame']))}; error {_g(float(v['to reference cm']))} cm "
            f"against SLERP's {_g(float(v['SLERP to reference cm']))} cm.")
    return ours, _grade(ok, 2)


@rule("c23_better_vae_would_work", f"table_claims_sweep, every VAE trained and scored on the profile's dataset "
      f"(the sweeps but the data settings, which are scored at another frame rate, and the paper's), latent "
      f"in-painting / SLERP at every gap of the table (>= 8 frames): reproduces if some VAE's interval upper end is "
      f"below 1 at every gap; else partly if the ratio at the longest gap falls with the autoencoding error "
      f"(Spearman correlation of 'test cm' and the ratio at least {TREND:g}: more accurate, better, though never "
      f"below SLERP); else does not reproduce")
def _c23(r: _Run):
    t = r.sweep()
    t = t[t["data"] == "default"] if "data" in t else t
    t = t[t["test cm"].astype(float).notna()]  # a diverged training has nothing to in-paint with
    gaps = sorted(int(c.split()[-1]) for c in t.columns if c.startswith("ratio gap "))
    if not gaps:
        raise Missing("table table_claims_sweep has no 'ratio gap N' columns")
    below = t[np.all([t[f"hi gap {g}"].astype(float) < 1 for g in gaps], axis=0)]
    rho = float(t["test cm"].astype(float).rank().corr(t[f"ratio gap {gaps[-1]}"].astype(float).rank()))
    best = t.loc[t[f"ratio gap {gaps[-1]}"].astype(float).idxmin()]
    ours = (f"Over {len(t)} VAEs (test autoencoding error {_g(t['test cm'].min())} to {_g(t['test cm'].max())} cm), "
            f"{len(below)} beat SLERP at every gap {gaps[0]}-{gaps[-1]} with the interval's upper end; the lowest "
            f"ratio at gap {gaps[-1]} is {_g(float(best[f'ratio gap {gaps[-1]}']))} ({best.name}); Spearman "
            f"correlation of error and ratio {_g(rho)}.")
    return ours, "reproduces" if len(below) else "partly" if rho >= TREND else "does not reproduce"


@rule("c24_vqvae_less_overfitting", f"table_claims_vqvae, the VQ-VAE against the VAE trained with the same recipe "
      f"(the claims' base: epochs, batch, lr, data): two checks, its test / train reconstruction MSE below the "
      f"VAE's by more than {EFFECT:.0%} (it overfits less), and its test autoencoding error (cm) at most "
      f"{EFFECT:.0%} above the VAE's (it still learns the poses); reproduces if both, partly if one, else does not "
      f"reproduce (one training run each)")
def _c24(r: _Run):
    from .claims import VQ_ROWS

    t = r.t("table_claims_vqvae").df.set_index("model")
    for row in (VQ_ROWS["vqvae"], VQ_ROWS["base"]):
        if row not in t.index:
            raise Missing(f"table table_claims_vqvae has no row {row!r}")
    vq, vae = t.loc[VQ_ROWS["vqvae"]], t.loc[VQ_ROWS["base"]]
    f = lambda row, col: float(row[col])  # noqa: E731
    less = f(vq, "test / train mse") < f(vae, "test / train mse") * (1 - EFFECT)
    learns = f(vq, "test cm") <= f(vae, "test cm") * (1 + EFFECT)
    ours = (f"Test / train reconstruction MSE: VQ-VAE {_g(f(vq, 'test / train mse'))}, VAE of the same recipe "
            f"{_g(f(vae, 'test / train mse'))}; test autoencoding error {_g(f(vq, 'test cm'))} cm against "
            f"{_g(f(vae, 'test cm'))} cm ({int(f(vq, 'codes used'))} of {int(f(vq, 'codes'))} codes in use).")
    return ours, _grade(int(less) + int(learns), 2)


@rule("c03_no_temporal_long_gaps", "Tables 1a/1b/2 'latent loss' at steps 32, 64, 128, and table_inbetween_pos_"
      "{keyframes,context} rows 'in-betweener' and 'latent *' at gaps >= 32: two checks, latent loss rising with "
      "the step from 32 to 128 for every model, and the time-aware in-betweener below every latent method at every "
      "gap >= 32 in both protocols; reproduces if both hold, partly if one, else does not reproduce")
def _c03(r: _Run):
    grow = []
    for m in MODELS:
        lat = r.inpaint(m)["latent"]
        s = [k for k in lat.index if k >= 32]
        grow.append(bool(np.all(np.diff(lat.loc[s].to_numpy()) > 0)) and len(s) > 1)
    beat, worst = [], []
    for p in PROTOCOLS:
        tab = r.method_by_gap(f"table_inbetween_pos_{p}")
        if "in-betweener" not in tab.index:
            raise Missing(f"table table_inbetween_pos_{p} has no row 'in-betweener'")
        lat = tab.loc[[i for i in tab.index if i.startswith("latent")]]
        if lat.empty:
            raise Missing(f"table table_inbetween_pos_{p} has no 'latent ...' rows")
        for g in [g for g in tab.columns if g >= 32]:
            beat.append(tab.loc["in-betweener", g] < lat[g].min())
            worst.append(tab.loc["in-betweener", g] / lat[g].min())
    ok = int(all(grow)) + int(all(beat) and len(beat) > 0)
    ours = (f"Latent loss rises from step 32 to 128 for {sum(grow)} of {len(MODELS)} models; the in-betweener is "
            f"below every latent method in {sum(beat)} of {len(beat)} protocol-gap cells at gaps >= 32 (at most "
            f"{_g(max(worst))}x the best latent method's error).")
    return ours, _grade(ok, 2)


@rule("c08_linear_near_perfect_small_gaps", f"Tables 1a/1b/2 'linear loss': reproduces if the largest linear loss at "
      f"steps 1-4 is under {NEAR_PERFECT:.0%} of the linear loss at step 32, else does not reproduce (the 2020 "
      f"values are shown for comparison)")
def _c08(r: _Run):
    lin = r.inpaint("ae_large")["linear"]
    small = lin.loc[[s for s in lin.index if s <= 4]].max()
    frac = _ratio(small, lin.loc[32])
    pub = _pub()
    theirs = _ratio(max(pub[f"table1a_linear_step_{s}"] for s in (1, 2, 4)), pub["table1a_linear_step_32"])
    ours = (f"SLERP's loss at steps 1-4 is at most {_pct(frac)} of its loss at step 32 ({_g(small)} vs "
            f"{_g(lin.loc[32])}; the 2020 table: {_pct(theirs)}).")
    return ours, "reproduces" if frac < NEAR_PERFECT else "does not reproduce"


@rule("c09_ae_large_autoencodes_well", "train_history_{ae_large,ae_small,vae} final 'train_loss'/'test_loss' (the "
      "vae's 'train_mse'/'test_mse'): reproduces if ae_large has the lowest final train and test MSE of the three "
      "models, partly if one of the two, else does not reproduce; beside the published Figure 4a readings")
def _c09(r: _Run):
    tr = {m: r.final(m, "train") for m in MODELS}
    te = {m: r.final(m, "test") for m in MODELS}
    ok = int(min(tr, key=tr.get) == "ae_large") + int(min(te, key=te.get) == "ae_large")
    pub = _pub()
    ours = (f"ae_large ends at train {_g(tr['ae_large'])} / test {_g(te['ae_large'])} (Figure 4a: "
            f"{_g(pub['fig4a_ae_large_train_mse_final'])} / {_g(pub['fig4a_ae_large_test_mse_final'])}); ae_small "
            f"{_g(tr['ae_small'])} / {_g(te['ae_small'])}, vae {_g(tr['vae'])} / {_g(te['vae'])}.")
    return ours, _grade(ok, 2)


@rule("c10_ae_large_smooth", "table_autoencode_jumpiness, 'mean error' and the jitter family's one metric, "
      "'jumps per error' (mean change of the error per frame / mean error: a jump, not an offset): reproduces if "
      "ae_large has the lowest of both among the three models, partly if one, else does not reproduce")
def _c10(r: _Run):
    j = r.jumpiness()
    ok = int(j["error"].idxmin() == "ae_large") + int(j["jumps per error"].idxmin() == "ae_large")
    ours = (f"Autoencoding the test motion, ae_large's mean error is {_g(j.loc['ae_large', 'error'])} and its jumps "
            f"per error {_g(j.loc['ae_large', 'jumps per error'])} (lowest error: {j['error'].idxmin()}; lowest "
            f"jumps per error: {j['jumps per error'].idxmin()}).")
    return ours, _grade(ok, 2)


@rule("c11_ae_large_latent_equals_linear", f"Table 1a 'latent loss' vs 'linear loss': at the steps where the 2020 "
      f"table's own |latent - linear| / linear is at most {NEAR_IDENTICAL:.0%}, reproduces if ours is too at all of "
      f"them, partly if at half or more, else does not reproduce")
def _c11(r: _Run):
    t = r.inpaint("ae_large")
    pub = _pub()
    steps = [s for s in t.index if f"table1a_linear_step_{s}" in pub.index and pub[f"table1a_linear_step_{s}"] > 0
             and abs(pub[f"table1a_ae_large_step_{s}"] - pub[f"table1a_linear_step_{s}"])
             / pub[f"table1a_linear_step_{s}"] <= NEAR_IDENTICAL]
    if not steps:
        raise Missing("no step where the 2020 Table 1a is within the threshold")
    rel = {s: abs(t.loc[s, "latent"] - t.loc[s, "linear"]) / t.loc[s, "linear"] for s in steps}
    ok = [s for s in steps if rel[s] <= NEAR_IDENTICAL]
    verdict = "reproduces" if len(ok) == len(steps) else ("partly" if 2 * len(ok) >= len(steps) else
                                                           "does not reproduce")
    ours = (f"At steps {_steps(steps)} ae_large's latent loss differs from SLERP's by "
            + ", ".join(_pct(rel[s]) for s in steps) + f" (within {NEAR_IDENTICAL:.0%} at {_steps(ok)}).")
    return ours, verdict


@rule("c12_ae_small_less_accurate", "train_history_{ae_small,ae_large} final 'train_loss' and 'test_loss': "
      "reproduces if ae_small's final train and test MSE are both above ae_large's, partly if one, else does not "
      "reproduce")
def _c12(r: _Run):
    s_tr, s_te = r.final("ae_small", "train"), r.final("ae_small", "test")
    l_tr, l_te = r.final("ae_large", "train"), r.final("ae_large", "test")
    ok = int(s_tr > l_tr) + int(s_te > l_te)
    ours = (f"Final MSE train / test: ae_small {_g(s_tr)} / {_g(s_te)}, ae_large {_g(l_tr)} / {_g(l_te)} "
            f"({_g(_ratio(s_te, l_te))}x on test).")
    return ours, _grade(ok, 2)


@rule("c13_train_test_gap_far_poses", f"train_history_ae_small final 'test_loss' / 'train_loss': partly if at least "
      f"{LARGE_GAP:g} (a large gap; the explanation, distance of test poses to the training poses, is not "
      f"measured, so never more than partly), else does not reproduce")
def _c13(r: _Run):
    tr, te = r.final("ae_small", "train"), r.final("ae_small", "test")
    pub = _pub()
    gap = _ratio(te, tr)
    theirs = _ratio(pub["fig4b_ae_small_test_mse_final"], pub["fig4b_ae_small_train_mse_final"])
    ours = (f"ae_small ends at test {_g(te)} vs train {_g(tr)}, {_g(gap)}x (Figure 4b: {_g(theirs)}x); nearest-"
            f"training-pose distances are not computed.")
    return ours, "partly" if gap >= LARGE_GAP else "does not reproduce"


@rule("c15_ae_small_worse_inpainting", "Tables 1b vs 1a 'latent loss' at every step >= 2, and "
      "table_autoencode_jumpiness 'mean error': two checks, ae_small's latent loss above ae_large's at every step, "
      "and ae_small's autoencoding error above ae_large's (the explanation offered); reproduces if both, partly if "
      "one, else does not reproduce")
def _c15(r: _Run):
    s, l = r.inpaint("ae_small")["latent"], r.inpaint("ae_large")["latent"]
    steps = [k for k in s.index if k >= 2 and k in l.index]
    worse = [k for k in steps if s.loc[k] > l.loc[k]]
    j = r.jumpiness()
    ae = j.loc["ae_small", "error"] > j.loc["ae_large", "error"]
    ok = int(len(worse) == len(steps) and steps != []) + int(ae)
    ours = (f"ae_small's latent loss is above ae_large's at {len(worse)} of {len(steps)} steps (at 32: "
            f"{_g(s.loc[32])} vs {_g(l.loc[32])}); its autoencoding error is {_g(j.loc['ae_small', 'error'])} vs "
            f"{_g(j.loc['ae_large', 'error'])}.")
    return ours, _grade(ok, 2)


@rule("c16_ae_small_jittery", "table_autoencode_jumpiness, the jitter family's one metric 'jumps per error' "
      "(mean change of the error per frame / mean error): reproduces if ae_small's is the highest of the three "
      "models, partly if above the vae's only, else does not reproduce")
def _c16(r: _Run):
    j = r.jumpiness()["jumps per error"]
    verdict = ("reproduces" if j.idxmax() == "ae_small" else
               "partly" if j["ae_small"] > j["vae"] else "does not reproduce")
    ours = (f"Jumps per error of the autoencoded test motion: ae_small {_g(j['ae_small'])}, ae_large "
            f"{_g(j['ae_large'])}, vae {_g(j['vae'])}.")
    return ours, verdict


@rule("c18_vae_similar_to_ae_small", f"train_history_{{vae,ae_small}} final train and test MSE ('train_mse'/"
      f"'test_mse' for the vae, 'train_loss'/'test_loss' for ae_small) and their test/train ratios: three checks, "
      f"each 'similar' when within a factor {SIMILAR:g}; reproduces if all three, partly if one or two, else does "
      f"not reproduce")
def _c18(r: _Run):
    v_tr, v_te = r.final("vae", "train"), r.final("vae", "test")
    s_tr, s_te = r.final("ae_small", "train"), r.final("ae_small", "test")

    def close(a, b):
        q = _ratio(a, b)
        return bool(np.isfinite(q) and 1 / SIMILAR <= q <= SIMILAR)
    ok = int(close(v_tr, s_tr)) + int(close(v_te, s_te)) + int(close(_ratio(v_te, v_tr), _ratio(s_te, s_tr)))
    ours = (f"Final MSE train / test: vae {_g(v_tr)} / {_g(v_te)} ({_g(_ratio(v_te, v_tr))}x), ae_small "
            f"{_g(s_tr)} / {_g(s_te)} ({_g(_ratio(s_te, s_tr))}x).")
    return ours, _grade(ok, 3)


@rule("c19_vae_blends_without_jitter", "table_autoencode_jumpiness, the jitter family's one metric 'jumps per "
      "error' (mean change of the error per frame / mean error): reproduces if the vae's is the lowest of the "
      "three models, partly if below ae_small's only, else does not reproduce")
def _c19(r: _Run):
    j = r.jumpiness()["jumps per error"]
    verdict = ("reproduces" if j.idxmin() == "vae" else
               "partly" if j["vae"] < j["ae_small"] else "does not reproduce")
    ours = (f"Jumps per error of the autoencoded test motion: vae {_g(j['vae'])}, ae_small {_g(j['ae_small'])}, "
            f"ae_large {_g(j['ae_large'])}.")
    return ours, verdict


@rule("c22_vae_not_better_than_linear", "Table 2 'difference' (linear - latent) at every step >= 2 (step 1 has no "
      "gap): reproduces if it is negative (vae worse than SLERP) at every step, partly if at more than half, else "
      "does not reproduce")
def _c22(r: _Run):
    t = r.inpaint("vae")
    steps = [s for s in t.index if s >= 2]
    worse = [s for s in steps if t.loc[s, "difference"] < 0]
    verdict = ("reproduces" if len(worse) == len(steps) else
               "partly" if 2 * len(worse) > len(steps) else "does not reproduce")
    ratio = t.loc[steps, "latent"] / t.loc[steps, "linear"]
    ours = (f"The vae's latent loss is above SLERP's at {len(worse)} of {len(steps)} steps ({_g(ratio.min())}x to "
            f"{_g(ratio.max())}x SLERP's loss).")
    return ours, verdict


@rule("c25_vae_combats_ae_problems", "three checks, vae against ae_small, each on its family's one metric: "
      f"latent regularity, table_claims_regularity 're-encoding, path / real' lower by more than {EFFECT:.0%}; "
      f"jitter, table_autoencode_jumpiness 'jumps per error' lower by more than {EFFECT:.0%}; Table 2 "
      "'difference' positive (vae beats SLERP) at some step; reproduces if all three, partly if one or two, else "
      "does not reproduce")
def _c25(r: _Run):
    reg, j, t = r.regularity_test(), r.jumpiness(), r.inpaint("vae")
    rv, ra = reg.loc["vae", "re-encoding, path / real"], reg.loc["ae_small", "re-encoding, path / real"]
    checks = [rv < ra * (1 - EFFECT),
              j.loc["vae", "jumps per error"] < j.loc["ae_small", "jumps per error"] * (1 - EFFECT),
              bool((t.loc[[s for s in t.index if s >= 2], "difference"] > 0).any())]
    ours = (f"vae vs ae_small: re-encoding path / real {_g(rv)} vs {_g(ra)}, jumps per error "
            f"{_g(j.loc['vae', 'jumps per error'])} vs {_g(j.loc['ae_small', 'jumps per error'])}; the vae beats "
            f"SLERP at {_n(int((t['difference'] > 0).sum()), 'step')} of Table 2.")
    return ours, _grade(sum(map(bool, checks)), 3)


@rule("c26_no_model_beats_linear", "Tables 1a/1b/2 'difference' (linear - latent) at every step >= 2, every model: "
      "reproduces if no cell is positive or every positive cell is also positive in the 2020 tables (their own "
      "exception), else does not reproduce")
def _c26(r: _Run):
    pub = _pub()
    ours_pos, theirs_pos = set(), set()
    for m in MODELS:
        prefix = INPAINT[m][0]
        t = r.inpaint(m)
        for s in t.index:
            if s < 2:
                continue
            if t.loc[s, "difference"] > 0:
                ours_pos.add((m, int(s)))
            k = f"{prefix}_difference_step_{s}"
            if k in pub.index and pub[k] > 0:
                theirs_pos.add((m, int(s)))
    cells = ", ".join(f"{m} step {s}" for m, s in sorted(ours_pos)) or "none"
    verdict = "reproduces" if ours_pos <= theirs_pos else "does not reproduce"
    ours = (f"Latent in-painting beats SLERP in {_n(len(ours_pos), 'cell')} of (model, step): {cells} (the 2020 "
            f"tables: "
            + (", ".join(f"{m} step {s}" for m, s in sorted(theirs_pos)) or "none") + ").")
    return ours, verdict


@rule("c27_one_test_motion_representative", f"eval_windows_baselines 'report_mse' per test trial, keyframes protocol: "
      f"in each (latent model, gap, trial) cell, is the trial's mean latent loss above SLERP's, as on the table "
      f"motion in Tables 1a/1b/2? reproduces if in every cell, partly if in at least {MOST:.0%}, else does not "
      f"reproduce")
def _c27(r: _Run):
    t = r.t("eval_windows_baselines")
    df = pd.DataFrame({"method": t.col("method").map(header_key), "protocol": t.col("protocol").map(header_key),
                       "trial": t.col("trial").astype(str), "gap": t.col("gap").astype(int),
                       "mse": t.col("report_mse").astype(float)})
    df = df[df["protocol"] == "keyframes"]
    mean = df.groupby(["method", "gap", "trial"])["mse"].mean().unstack("method")
    if "slerp" not in mean.columns:
        raise Missing("table eval_windows_baselines has no SLERP rows")
    lat = [c for c in mean.columns if c.startswith("latent")]
    if not lat:
        raise Missing("table eval_windows_baselines has no 'latent ...' rows")
    ratio = mean[lat].div(mean["slerp"], axis=0)
    cells = ratio.stack().dropna()
    share = float((cells > 1).mean())
    g32 = ratio.xs(32, level="gap") if 32 in ratio.index.get_level_values("gap") else ratio
    ours = (f"Over {mean.index.get_level_values('trial').nunique()} test trials, latent in-painting is worse than "
            f"SLERP in {_pct(share)} of {len(cells)} (model, gap, trial) cells; at gap "
            f"{32 if g32 is not ratio else 'any'} its per-trial ratio to SLERP spans {_g(g32.min().min())}x to "
            f"{_g(g32.max().max())}x.")
    verdict = "reproduces" if share == 1 else ("partly" if share >= MOST else "does not reproduce")
    return ours, verdict


def claims_table(out: Path) -> pd.DataFrame:
    """One row per claim of data/report2020/claims.csv: id, claim, section, evidence_2020, check (what claims.csv
    asks), ours (a sentence from this run's tables), verdict (one of VERDICTS, or "not tested here (...)" naming
    what is missing), rule (what was compared and how the verdict follows)."""
    run = _Run(out)
    rows = []
    for _, c in _claims().iterrows():
        cid = c["id"]
        if cid in _RULES:
            text, fn = _RULES[cid]
            try:
                ours, verdict = fn(run)
            except Missing as e:
                ours = f"Not computed: {why(e)}."
                verdict = f"{NOT_TESTED} ({why(e)})"
        elif cid in NOT_RUN:
            text, ours, verdict = "no rule: the experiment is not run", f"Not run here: {NOT_RUN[cid]}.", NOT_TESTED
        else:
            text, ours, verdict = ("no rule for this claim in humangen.pipeline.compare2020",
                                   "No rule is defined for this claim.", NOT_TESTED)
        rows.append(dict(id=cid, claim=c["claim"], section=c["section"], evidence_2020=c["evidence"],
                         check=c["check"], ours=ours, verdict=verdict, rule=text))
    return pd.DataFrame(rows)


def verdict_counts(claims: pd.DataFrame) -> pd.Series:
    """How many claims got each verdict ("not tested here (...)" counted as "not tested here")."""
    v = claims["verdict"].where(~claims["verdict"].str.startswith(NOT_TESTED), NOT_TESTED)
    return v.value_counts().reindex(list(VERDICTS), fill_value=0)
