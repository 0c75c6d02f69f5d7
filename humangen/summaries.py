"""Summaries of the evaluation's rows (humangen.evaluation.evaluate): bootstrap intervals, ratios to a baseline,
method tables, and the goals decided on them. The report's side of the evaluation: no training reads it, so a
change here never makes a stored model stale (humangen.pipeline.modelstore).
"""
from __future__ import annotations

import math

import numpy as np

from .evaluation import PROTOCOLS


def _interval(samples: tuple, statistic, n_boot: int, seed: int, ci: float) -> tuple[float, float]:
    """Percentile-bootstrap interval of statistic(*samples, axis) with scipy (rows resampled together when there
    are several samples: a paired bootstrap); a single value is its own interval."""
    from scipy import stats

    if samples[0].size < 2:
        v = float(statistic(*samples, axis=-1))
        return v, v
    res = stats.bootstrap(samples, statistic, n_resamples=n_boot, confidence_level=ci, method="percentile",
                          paired=len(samples) > 1, vectorized=True, random_state=np.random.default_rng(seed))
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


# Intervals resample trials, not gap placements. The placements of one trial are one performer's one recording,
# often overlapping windows of it: they are not independent draws, and resampling them one by one gives intervals
# too narrow for what the goals claim (new recordings; the performers themselves are not resampled, there are too
# few). Each trial's sums are resampled together (a cluster bootstrap); a statistic of means is then a statistic of
# the resampled trials' sums. With one trial there is nothing to resample between, so its placements are resampled
# (the verdict rules call one trial too few to decide). With few trials a percentile interval runs short of its
# level, so it is expanded as for a small sample of k trials (Hesterberg's expanded percentile: the level whose
# normal quantile is sqrt(k / (k - 1)) times Student's t quantile on k - 1 degrees of freedom); tests/test_metrics.py
# measures its coverage, and MIN_TRIALS below still keeps a cell of very few trials from deciding.


def trial_interval(parts: tuple, trials, of_sums, n_boot: int, seed: int, ci: float = 0.95) -> tuple[float, float]:
    """Percentile-bootstrap `ci` interval over trials, expanded for their number (expanded_level). parts:
    per-placement arrays (N,), each summed within its trial; trials: (N,) each placement's trial; of_sums(*sums,
    axis): the statistic from sums (so it is the same statistic on the placements themselves). With fewer than two
    trials the placements are resampled (paired), at `ci` itself."""
    labels, inv = np.unique(np.asarray(trials), return_inverse=True)
    parts = tuple(np.asarray(p, dtype=np.float64) for p in parts)
    if labels.size < 2:
        return _interval(parts, of_sums, n_boot, seed, ci)
    sums = tuple(np.bincount(inv, weights=p, minlength=labels.size) for p in parts)
    return _interval(sums, of_sums, n_boot, seed, expanded_level(labels.size, ci))


def expanded_level(k: int, ci: float = 0.95) -> float:
    """The percentile level that gives a `ci` interval from k clusters (the expanded percentile bootstrap)."""
    from scipy import stats

    z = math.sqrt(k / (k - 1)) * stats.t.ppf(0.5 + ci / 2, k - 1)
    return float(1 - 2 * stats.norm.sf(z))


def mean_ci(values, n_boot: int = 1000, seed: int = 0, ci: float = 0.95, trials=None) -> dict:
    """Mean of values with a percentile-bootstrap interval (seeded: same inputs, same interval); NaN values (e.g.
    foot_skate with no contact frames) are left out, n says how many were used. trials: each value's trial (the
    interval then resamples trials, see trial_interval); None: values resampled one by one. Returns dict(mean,
    lo, hi, n)."""
    v = np.asarray(values, dtype=np.float64).ravel()
    if trials is not None:
        trials = np.asarray(trials).ravel()
        if trials.shape != v.shape:
            raise ValueError(f"mean_ci: {trials.size} trials for {v.size} values")
        trials = trials[~np.isnan(v)]
    v = v[~np.isnan(v)]
    if v.size == 0:
        raise ValueError("mean_ci: no (non-NaN) values")
    if not np.all(np.isfinite(v)):
        raise ValueError("mean_ci: values contain infinities")
    if not 0 < ci < 1:
        raise ValueError(f"ci must lie in (0, 1), got {ci}")
    if n_boot < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot}")
    if trials is None:
        lo, hi = _interval((v,), np.mean, n_boot, seed, ci)
    else:
        lo, hi = trial_interval((v, np.ones_like(v)), trials, _ratio_of_sums, n_boot, seed, ci)  # sum / count
    return {"mean": float(v.mean()), "lo": lo, "hi": hi, "n": int(v.size)}


def summarize(df, metric: str = "pos_cm", by=("method", "gap"), n_boot: int = 1000, seed: int = 0):
    """Mean with a bootstrap 95% interval over the trials (their gap placements together), per group."""
    import pandas as pd

    out = []
    for key, d in df.groupby(list(by), sort=False):
        vals = d[metric].to_numpy(dtype=float)
        ok = np.isfinite(vals)
        if not ok.any():
            continue
        trials = d["trial"].to_numpy()[ok] if "trial" in d else None  # rows without trials: values one by one
        agg = mean_ci(vals[ok], n_boot=n_boot, seed=seed, trials=trials)
        out.append({**dict(zip(by, key if isinstance(key, tuple) else (key,))), "metric": metric,
                    "mean": agg["mean"], "lo": agg["lo"], "hi": agg["hi"], "n": int(ok.sum())})
    return pd.DataFrame(out)


def _ratio_of_means(v, b, axis=-1):
    return v.mean(axis=axis) / b.mean(axis=axis)


def _ratio_of_sums(v, b, axis=-1):
    return v.sum(axis=axis) / b.sum(axis=axis)


def ratio_to(df, baseline: str = "SLERP", metric: str = "pos_cm", n_boot: int = 1000, seed: int = 0):
    """Per method and gap: mean(method) / mean(baseline) over the same gap placements, with a paired bootstrap
    95% interval over the trials (each trial's placements resampled together, for both: trial_interval)."""
    import pandas as pd

    keys = ["trial", "gap", "a"]
    base = df[df["method"] == baseline].set_index(keys)[metric]
    out = []
    for (method, gap), d in df.groupby(["method", "gap"], sort=False):
        d = d.set_index(keys)[metric]
        b = base.reindex(d.index).to_numpy(float)
        v = d.to_numpy(float)
        ok = np.isfinite(v) & np.isfinite(b)
        v, b = v[ok], b[ok]
        if not v.size or b.mean() == 0:
            continue
        t = d.index.get_level_values("trial")[ok].to_numpy()
        lo, hi = trial_interval((v, b), t, _ratio_of_sums, n_boot, seed)
        out.append({"method": method, "gap": gap, "ratio": v.mean() / b.mean(), "lo": lo, "hi": hi, "n": int(v.size),
                    "trials": int(np.unique(t).size)})
    return pd.DataFrame(out, columns=["method", "gap", "ratio", "lo", "hi", "n", "trials"])


def ratio_table(results: dict, method: str, baseline: str = "SLERP", by: str | None = None, n_boot: int = 1000,
                seed: int = 0):
    """`method` / `baseline` position error per protocol (and per `by` group, e.g. "subject") and gap, with paired
    intervals over the trials and the baseline's own error in cm. results: protocol -> evaluate() rows of both
    methods."""
    import pandas as pd

    parts = []
    for p, df in results.items():
        for grp, d in (df.groupby(by) if by else [(None, df)]):
            r = ratio_to(d, baseline, n_boot=n_boot, seed=seed)
            r = r[r.method == method].assign(protocol=p)
            if by:
                r[by] = grp
            r[f"{baseline} cm"] = r["gap"].map(d[d.method == baseline].groupby("gap")["pos_cm"].mean())
            parts.append(r)
    cols = ["protocol"] + ([by] if by else []) + ["gap", f"{baseline} cm", "ratio", "lo", "hi", "n", "trials"]
    return pd.concat(parts, ignore_index=True)[cols]


def method_table(summary, value: str = "mean"):
    """method x gap of one metric's `value`, numeric (the best per column is for a renderer to mark, see
    best_per_gap): a `method` column, then one column per gap named by the metric and the gap in frames, e.g.
    "pos_cm gap 32" (the metric's name carries its unit)."""
    metric = str(summary["metric"].iloc[0]) if "metric" in summary and len(summary) else value
    pv = summary.pivot(index="method", columns="gap", values=value)
    pv = pv.reindex(list(dict.fromkeys(summary["method"])))
    pv.columns = [f"{metric} gap {c}" for c in pv.columns]
    pv.columns.name = None
    return pv.reset_index()


def best_per_gap(table, lower_is_better: bool = True):
    """For a method_table: a boolean frame of the same shape, True where a method is the best of its gap column
    (ties all True); the `method` column is False. For renderers that bold the best value."""
    values = table.drop(columns="method")
    best = values.min() if lower_is_better else values.max()
    marks = values.eq(best) & values.notna()
    marks.insert(0, "method", False)
    return marks


GOALS = {"keyframes": 0.5, "context": 0.4}  # model / SLERP position error at gaps >= 32 frames (the goal)
NOT_WORSE = 1.0005  # "never worse than SLERP": within 0.05% of 1 counts as a tie, not a loss

# --- verdict rules: every goal and claim of the report is decided here, on one metric per family ---------------
# A ratio decides a limit only through its interval's far end (the upper end of the paired 95% bootstrap interval
# for "at most" limits), and only from enough evidence: a cell of fewer than MIN_PLACEMENTS gap placements or
# MIN_TRIALS trials decides nothing and reads "too few (n=...)". A goal over several gaps is met only when every
# gap's cell meets it; one cell that fails decides "not met"; otherwise one cell with too little evidence leaves it
# "too few".
MIN_PLACEMENTS = 10
# the trials a cell needs (in each protocol, where both count together): a bootstrap over fewer than five clusters
# has a handful of distinct resamples, and its percentile interval covers far less than 95%
MIN_TRIALS = 5
MET, NOT_MET, TOO_FEW = "met", "not met", "too few"


def cell_verdict(hi: float, limit: float, n: int, trials: int) -> str:
    """One ratio's verdict against an "at most `limit`" goal (see the rules above)."""
    if n < MIN_PLACEMENTS or trials < MIN_TRIALS:
        return TOO_FEW
    return MET if hi <= limit else NOT_MET


def span_verdict(cells) -> tuple[str, object]:
    """(verdict, the deciding row) over a goal's cells: rows with hi, limit, n, trials (see the rules above)."""
    cells = list(cells)
    verdicts = [cell_verdict(float(c["hi"]), float(c["limit"]), int(c["n"]), int(c.get("trials", MIN_TRIALS)))
                for c in cells]
    for want in (NOT_MET, TOO_FEW):
        hits = [c for c, v in zip(cells, verdicts) if v == want]
        if hits:
            return want, max(hits, key=lambda c: float(c["hi"])) if want == NOT_MET else min(hits, key=lambda c: c["n"])
    return MET, max(cells, key=lambda c: float(c["hi"]))


def shown(verdict: str, row) -> str:
    """The verdict as a table shows it: "too few" with its n and trials."""
    trials = int(row.get("trials", 0))
    return f"{TOO_FEW} (n={int(row['n'])}, {trials} trial{'' if trials == 1 else 's'})" if verdict == TOO_FEW \
        else verdict


def goal_table(ratios, protocol_col: str = "protocol"):
    """Per protocol: never worse than SLERP at any gap, and at most GOALS[protocol] at gaps >= 32, each decided by
    the verdict rules (the interval's upper end, enough placements and trials); the worst mean ratios beside."""
    import pandas as pd

    rows = []
    for p, d in ratios.groupby(protocol_col, sort=False):
        d = d.assign(trials=d["trials"] if "trials" in d else MIN_TRIALS, hi=d["hi"] if "hi" in d else d["ratio"],
                     n=d["n"] if "n" in d else MIN_PLACEMENTS)
        long = d[d["gap"] >= 32]
        worst_any = d.loc[d["ratio"].idxmax()]
        worst_long = long.loc[long["ratio"].idxmax()] if len(long) else None
        never, never_row = span_verdict({**r.to_dict(), "limit": NOT_WORSE} for _, r in d.iterrows())
        goal = GOALS[p]
        at_long, long_row = span_verdict({**r.to_dict(), "limit": goal} for _, r in long.iterrows()) if len(long) else \
            (TOO_FEW, {"n": 0, "trials": 0})
        met = never == MET and at_long == MET
        rows.append({"protocol": p,
                     "worst ratio, any gap": round(float(worst_any["ratio"]), 4),
                     "at gap": int(worst_any["gap"]),
                     "never worse than SLERP": never == MET,
                     "never worse, verdict": shown(never, never_row),
                     "worst ratio, gaps >= 32": round(float(worst_long["ratio"]), 3) if worst_long is not None
                     else float("nan"),
                     "worst upper end, gaps >= 32": round(float(long["hi"].max()), 3) if len(long) else float("nan"),
                     "goal, gaps >= 32": goal,
                     "goal met": met,
                     "verdict": shown(at_long, long_row) if never == MET else shown(never, never_row)})
    return pd.DataFrame(rows)


# Issue 10's goals for the model trained on every walking dataset, on each test set (model / SLERP position error):
# (test set, protocol or None for both, shortest gap s, longest gap s, at most). Test sets: "CMU" (subjects 08 and
# 09 together), "CMU 09", "Bandai" (its held-out styles); see pipeline.tables.test_set.
MIX_GOALS = [
    ("CMU", None, 0.0, math.inf, NOT_WORSE),
    ("Bandai", None, 0.0, math.inf, NOT_WORSE),
    ("CMU", "keyframes", 0.25, math.inf, GOALS["keyframes"]),
    ("CMU", "context", 0.25, math.inf, GOALS["context"]),
    ("CMU 09", None, 0.25, math.inf, 0.6),
    ("Bandai", None, 1.0, 1.0, 0.6),
    ("Bandai", None, 2.0, 2.0, 0.75),
]
MIX_ABLATION_FROM_S = 0.25  # notebook 42's ablations average each model's ratios over the gaps this long and longer


def _span(lo: float, hi: float) -> str:
    if lo == hi:
        return f"at {lo:g} s"
    return "at every gap" if lo == 0 and math.isinf(hi) else f"at gaps >= {lo:g} s"


def mix_goal_names(goals=MIX_GOALS) -> list[tuple[str, str, float, float, float, str]]:
    """(test set, protocol, lo s, hi s, limit, name) per goal and protocol, in order: a goal for both protocols is
    two rows. The names are the `goal` column of mix_goal_table."""
    out = []
    for test_set, protocol, lo, hi, limit in goals:
        for p in ([protocol] if protocol else list(PROTOCOLS)):
            what = "never worse than SLERP" if limit == NOT_WORSE else f"<= {limit:g}x SLERP"
            out.append((test_set, p, lo, hi, limit, f"{test_set}, {p}: {what} {_span(lo, hi)}"))
    return out


def mix_goal_table(ratios, goals=MIX_GOALS):
    """One row per goal, protocol and model, decided by the verdict rules: the verdict, the deciding gap's mean ratio,
    interval, placements and trials, the limit, and by how much the interval's upper end misses it (hi - limit; <= 0
    when met). ratios: rows with protocol, test set, model, gap_s, ratio, lo, hi, n, trials (pipeline.tables
    .mix_ratios)."""
    import pandas as pd

    rows = []
    for test_set, p, lo, hi, limit, name in mix_goal_names(goals):
        for model, d in ratios[(ratios["test set"] == test_set) & (ratios["protocol"] == p)].groupby(
                "model", sort=False):
            d = d[(d["gap_s"] >= lo - 1e-9) & (d["gap_s"] <= hi + 1e-9)]
            if not len(d):
                continue
            verdict, w = span_verdict({**r.to_dict(), "limit": limit} for _, r in d.iterrows())
            rows.append({"goal": name, "test set": test_set, "protocol": p, "model": model,
                         "verdict": shown(verdict, w), "worst ratio": float(d["ratio"].max()),
                         "at gap s": float(w["gap_s"]), "ratio": float(w["ratio"]), "lo": float(w["lo"]),
                         "hi": float(w["hi"]), "n": int(w["n"]), "trials": int(w["trials"]), "limit": float(limit),
                         "met": verdict == MET, "missed by": float(w["hi"] - limit)})
    return pd.DataFrame(rows)


# --- training randomness: the headline models trained with several seeds --------------------------------------
# A verdict over seeds is met only when every seed's is (the rules above, per seed); one seed that fails decides
# "not met". Values are shown as the shipped seed's with the seeds' mean, lowest and highest beside.


def over_seeds(per_seed: dict, keys, verdicts, values, flags=()):
    """One table from the same table computed per seed (per_seed: seed -> DataFrame, the shipped seed first):
    the shipped seed's rows, with each verdict column decided over every seed, each flag column (a bool "met")
    true only when it is for every seed, and beside each value column its seed mean, min and max; `seeds` counts
    them and `seed verdicts` lists the first verdict column's per seed."""
    import pandas as pd

    seeds = list(per_seed)
    first = per_seed[seeds[0]].reset_index(drop=True)
    idx = {k: t.set_index(list(keys)) for k, t in per_seed.items()}
    rows = []
    for _, r in first.iterrows():
        key = tuple(r[k] for k in keys) if len(keys) > 1 else r[keys[0]]
        have = [k for k in seeds if key in idx[k].index]  # a model may be trained with fewer seeds
        per = [idx[k].loc[key] for k in have]
        row = r.to_dict()
        for col in verdicts:
            vs = [str(p[col]) for p in per]
            row[col] = next((v for v in vs if v.startswith(NOT_MET)), None) or \
                next((v for v in vs if v.startswith(TOO_FEW)), None) or MET
        for col in flags:
            row[col] = all(bool(p[col]) for p in per)
        for col in values:
            xs = [float(p[col]) for p in per]
            row[f"{col}, seed mean"] = sum(xs) / len(xs)
            row[f"{col}, seed min"], row[f"{col}, seed max"] = min(xs), max(xs)
        row["seeds"] = len(have)
        row["seed verdicts"] = " / ".join(str(p[verdicts[0]]) for p in per) if verdicts else ""
        rows.append(row)
    return pd.DataFrame(rows)


def seed_spread(per_seed: dict, keys, value: str = "ratio"):
    """Per key (e.g. protocol, test set, model, gap): `value` for each seed (columns `seed <k>`), their mean and
    range (max - min), with the shipped seed's interval and n beside: the evidence behind over_seeds."""
    import pandas as pd

    seeds = list(per_seed)
    first = per_seed[seeds[0]]
    out = first[list(keys)].copy().reset_index(drop=True)
    for k in seeds:  # NaN where a model was not trained with seed k
        v = per_seed[k].set_index(list(keys))[value]
        out[f"seed {k}"] = [float(v.loc[key]) if key in v.index else float("nan")
                            for key in (tuple(r) if len(keys) > 1 else r[0]
                                        for r in out[list(keys)].itertuples(index=False))]
    cols = [f"seed {k}" for k in seeds]
    out["seeds"] = out[cols].notna().sum(axis=1)
    out["seed mean"] = out[cols].mean(axis=1)
    out["seed range"] = out[cols].max(axis=1) - out[cols].min(axis=1)
    for c in ("lo", "hi", "n", "trials"):
        if c in first:
            out[f"seed {seeds[0]} {c}" if c in ("lo", "hi") else c] = first[c].to_numpy()
    return out
