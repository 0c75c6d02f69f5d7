"""Evaluation on every motion of the test split: gaps of many lengths at many positions, two protocols.

Protocols (what a fill method may see around a gap of frames a+1 .. b-1):
- `keyframes` (the report's): only the pose before the gap (a) and the pose after it (b);
- `context` (LaFAN1-style, Harvey et al. 2020): the `context` frames a-context+1 .. a before the gap and frame b.
Everything else is wiped (NaN) before the method is called, so no method can peek at the answer.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .fills import Gap
from .motion import Motion

GAPS = [1, 2, 4, 8, 16, 32, 64, 128]
PROTOCOLS = {"keyframes": 1, "context": 10}  # frames known before the gap (a included)


@dataclass(frozen=True)
class Window:
    """One evaluation case: trial, keyframes a and b (b - a - 1 missing frames), known frames start .. a and b."""

    trial: str
    a: int
    b: int
    context: int

    @property
    def gap(self) -> Gap:
        return (self.a, self.b)

    @property
    def start(self) -> int:
        return self.a - self.context + 1


def gap_windows(trial: str, n_frames: int, gap: int, context: int, stride: int | None = None,
                margin: int = 2) -> list[Window]:
    """Non-overlapping-ish placements of a `gap`-frame hole in one motion, every `stride` frames (default: the
    gap plus its context, at least 8 frames) leaving `margin` frames at both ends for velocity-based measures."""
    if gap < 1 or context < 1:
        raise ValueError(f"gap and context must be >= 1, got gap={gap}, context={context}")
    stride = stride or max(8, gap + context)
    first = max(context - 1, margin)
    last = n_frames - 1 - margin - (gap + 1)
    return [Window(trial, a, a + gap + 1, context) for a in range(first, last + 1, stride)]


def visible(motion: Motion, w: Window) -> Motion:
    """The motion as a method may see it for window w: frames outside start .. a and b are NaN."""
    return visible_all(motion, [w])


# --- running -----------------------------------------------------------------------------------------------------

MARGIN = 2  # frames kept beyond the window on both sides, for the velocity-based measures (pop)
METRICS = {  # column: (label, unit)
    "pos_cm": ("mean joint position error", "cm"),
    "rot_deg": ("global rotation error", "degrees"),
    "report_mse": ("the report's local 4x4 MSE", "raw units"),
    "l2q": ("L2Q (LaFAN1)", ""),
    "l2p": ("L2P (LaFAN1)", ""),
    "npss": ("NPSS", ""),
    "skate": ("foot skating in the gap", "cm/s"),
    "pop": ("velocity jump at the gap boundaries beyond the reference's", "cm/s"),
}


def crop(motion: Motion, w: Window) -> tuple[Motion, Window]:
    """The frames w.start - MARGIN .. w.b + MARGIN, and the window in the crop's frame numbers."""
    lo = max(0, w.start - MARGIN)
    hi = min(motion.n_frames, w.b + MARGIN + 1)
    return motion[lo:hi], Window(w.trial, w.a - lo, w.b - lo, w.context)


def visible_all(motion: Motion, windows: list[Window]) -> Motion:
    """The motion with every frame that no window's protocol allows wiped to NaN."""
    out = motion.copy()
    hide = np.ones(motion.n_frames, dtype=bool)
    for w in windows:
        hide[w.start: w.a + 1] = False
        hide[w.b] = False
    out.lrot[hide] = np.nan
    out.root_pos[hide] = np.nan
    if out.joint_trans is not None:
        out.joint_trans[hide] = np.nan
    return out


def _scorers(ds, ref0: Motion, with_l2p: bool) -> dict:
    """metric -> score(pred crop, ref crop, window in crop frames, floor) for one dataset's test motions."""
    from . import metrics

    joint_idx = ds.joint_idx(ref0)
    feet = [f for f in ds.spec.feet if f in ref0.skeleton.names]
    fwd = ds.spec.forward_axis

    def gap(w):
        return np.arange(w.a + 1, w.b)

    out = {"pos_cm": lambda p, r, w, fl: metrics.joint_position_error_cm(p, r, gap(w)),
           "rot_deg": lambda p, r, w, fl: metrics.global_rotation_error_deg(p, r, gap(w), joints=joint_idx),
           "report_mse": lambda p, r, w, fl: metrics.report_mse(p, r, joint_idx, gap(w)),
           "l2q": lambda p, r, w, fl: metrics.l2q(p, r, gap(w), joints=joint_idx),
           "npss": lambda p, r, w, fl: (metrics.npss(p, r, gap(w), joints=joint_idx, forward_axis=fwd)
                                        if w.b - w.a - 1 >= 4 else np.nan)}
    if with_l2p:
        train = [ds.motions[t] for t in ds.train_ids]
        stats = metrics.position_stats(train, joints=joint_idx, forward_axis=fwd)
        # a joint that never moves (Bandai's joint_Root) has zero std: L2P cannot normalise it, and it carries nothing
        still = (stats[1].reshape(-1, 3) <= 0).any(axis=1)
        l2p_joints = [j for j, s in zip(joint_idx, still) if not s]
        if still.any():
            stats = metrics.position_stats(train, joints=l2p_joints, forward_axis=fwd)
        out["l2p"] = lambda p, r, w, fl: metrics.l2p(p, r, gap(w), stats, joints=l2p_joints, forward_axis=fwd)
    if feet:
        # speeds into and out of the gap both count
        out["skate"] = lambda p, r, w, fl: metrics.foot_skate(p, feet, np.arange(w.a, w.b), floor=fl)
    out["pop"] = lambda p, r, w, fl: metrics.pop(p, r, w.a + 1, w.b) if w.a + 1 >= 2 and w.b <= p.n_frames - 2 else np.nan
    return out


def _check_methods(methods: dict, protocol: str) -> int:
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol must be one of {list(PROTOCOLS)}, got {protocol!r}")
    context = PROTOCOLS[protocol]
    for name, fill in methods.items():
        if getattr(fill, "context", 1) > context:
            raise ValueError(f"method {name} reads {fill.context} frames before a gap; protocol {protocol} allows "
                             f"{context}")
    return context


def fill_windows(fill, name: str, ref: Motion, windows: list[Window], seen: Motion | None = None) -> Motion:
    """The reference with every window's gap filled by `fill`, which sees only what the windows' protocol allows
    (all placements in one call: they do not overlap); seen: visible_all(ref, windows) if already made."""
    from .motion import splice

    gaps = [w.gap for w in windows]
    filled = fill(visible_all(ref, windows) if seen is None else seen, gaps, root="lerp")
    gap_idx = np.concatenate([np.arange(w.a + 1, w.b) for w in windows])
    if not (np.isfinite(filled.lrot[gap_idx]).all() and np.isfinite(filled.root_pos[gap_idx]).all()):
        raise ValueError(f"method {name} left non-finite values in the gaps of {ref.name}: did it read frames its "
                         "protocol hides?")
    return splice(ref, filled, gaps)  # the known frames are the reference's; only the gaps come from the method


def evaluate(ds, methods: dict, gaps=GAPS, protocol: str = "keyframes", trials=None, stride_scale: float = 1.0,
             with_l2p: bool = True, metrics=None, progress=None) -> "pd.DataFrame":
    """One row per (method, trial, gap placement) with every metric (or those named in `metrics`) over the gap.

    methods: name -> fill(motion, gaps, root="lerp"); a method with a `context` attribute larger than the
    protocol allows is refused. Placements: gap_windows every round(max(8, gap + context) * stride_scale) frames.
    Each window is scored on its crop (MARGIN frames beyond it), with the dataset's up and forward axes.
    """
    import pandas as pd

    from .metrics import foot_floor
    from .progress import bar

    context = _check_methods(methods, protocol)
    trials = list(trials or ds.test_ids)
    ref0 = ds.motions[trials[0]]
    scorers = _scorers(ds, ref0, with_l2p and (metrics is None or "l2p" in metrics))
    if metrics is not None:
        unknown = set(metrics) - set(METRICS)
        if unknown:
            raise ValueError(f"unknown metrics {sorted(unknown)}; known: {list(METRICS)}")
        scorers = {k: v for k, v in scorers.items() if k in metrics}
    feet = [f for f in ds.spec.feet if f in ref0.skeleton.names]
    rows = []
    for trial, g in bar([(t, g) for t in trials for g in gaps], desc=f"evaluating ({protocol})", progress=progress):
        ref = ds.motions[trial]
        stride = int(round(max(8, g + context) * stride_scale))
        windows = gap_windows(trial, ref.n_frames, g, context, stride=max(stride, g + context))
        if not windows:
            continue
        floor = foot_floor(ref, feet) if feet and "skate" in scorers else None
        crops = [crop(ref, w) for w in windows]
        seen = visible_all(ref, windows)  # the same object for every method: they may share work on it
        for name, fill in methods.items():
            pred = fill_windows(fill, name, ref, windows, seen)
            for w, (r, wl) in zip(windows, crops):
                p, _ = crop(pred, w)
                rows.append({"method": name, "protocol": protocol, "trial": trial,
                             "subject": ref.source.get("subject", ""), "gap": g, "gap_s": g / ref.fps, "a": w.a,
                             **{k: score(p, r, wl, floor) for k, score in scorers.items()}})
    return pd.DataFrame(rows)


# --- summaries ---------------------------------------------------------------------------------------------------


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


def mean_ci(values, n_boot: int = 1000, seed: int = 0, ci: float = 0.95) -> dict:
    """Mean of values with a percentile-bootstrap interval (seeded: same inputs, same interval); NaN values (e.g.
    foot_skate with no contact frames) are left out, n says how many were used. Returns dict(mean, lo, hi, n)."""
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[~np.isnan(v)]
    if v.size == 0:
        raise ValueError("mean_ci: no (non-NaN) values")
    if not np.all(np.isfinite(v)):
        raise ValueError("mean_ci: values contain infinities")
    if not 0 < ci < 1:
        raise ValueError(f"ci must lie in (0, 1), got {ci}")
    if n_boot < 1:
        raise ValueError(f"n_boot must be >= 1, got {n_boot}")
    lo, hi = _interval((v,), np.mean, n_boot, seed, ci)
    return {"mean": float(v.mean()), "lo": lo, "hi": hi, "n": int(v.size)}


def summarize(df, metric: str = "pos_cm", by=("method", "gap"), n_boot: int = 1000, seed: int = 0):
    """Mean with a bootstrap 95% interval over gap placements, per group."""
    import pandas as pd

    out = []
    for key, d in df.groupby(list(by), sort=False):
        vals = d[metric].to_numpy(dtype=float)
        vals = vals[np.isfinite(vals)]
        if not vals.size:
            continue
        agg = mean_ci(vals, n_boot=n_boot, seed=seed)
        out.append({**dict(zip(by, key if isinstance(key, tuple) else (key,))), "metric": metric,
                    "mean": agg["mean"], "lo": agg["lo"], "hi": agg["hi"], "n": int(vals.size)})
    return pd.DataFrame(out)


def _ratio_of_means(v, b, axis=-1):
    return v.mean(axis=axis) / b.mean(axis=axis)


def ratio_to(df, baseline: str = "SLERP", metric: str = "pos_cm", n_boot: int = 1000, seed: int = 0):
    """Per method and gap: mean(method) / mean(baseline) over the same gap placements, with a paired bootstrap
    95% interval (placements resampled together for both)."""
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
        lo, hi = _interval((v, b), _ratio_of_means, n_boot, seed, 0.95)
        out.append({"method": method, "gap": gap, "ratio": v.mean() / b.mean(), "lo": lo, "hi": hi, "n": int(v.size)})
    return pd.DataFrame(out, columns=["method", "gap", "ratio", "lo", "hi", "n"])


def ratio_table(results: dict, method: str, baseline: str = "SLERP", by: str | None = None, n_boot: int = 1000,
                seed: int = 0):
    """`method` / `baseline` position error per protocol (and per `by` group, e.g. "subject") and gap, with paired
    intervals and the baseline's own error in cm. results: protocol -> evaluate() rows of both methods."""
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
    cols = ["protocol"] + ([by] if by else []) + ["gap", f"{baseline} cm", "ratio", "lo", "hi", "n"]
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
NOT_WORSE = 1.0005  # "never worse than SLERP": a mean ratio within 0.05% of 1 counts as a tie, not a loss


def goal_table(ratios, protocol_col: str = "protocol"):
    """Per protocol: worst ratio to SLERP at any gap, and the worst at gaps >= 32, against the goals."""
    import pandas as pd

    rows = []
    for p, d in ratios.groupby(protocol_col, sort=False):
        long = d[d["gap"] >= 32]
        worst_any = d.loc[d["ratio"].idxmax()]
        worst_long = long.loc[long["ratio"].idxmax()] if len(long) else None
        goal = GOALS[p]
        rows.append({"protocol": p,
                     "worst ratio, any gap": round(float(worst_any["ratio"]), 4),
                     "at gap": int(worst_any["gap"]),
                     "never worse than SLERP": bool(worst_any["ratio"] <= NOT_WORSE),
                     "worst ratio, gaps >= 32": round(float(worst_long["ratio"]), 3) if worst_long is not None
                     else float("nan"),
                     "goal, gaps >= 32": goal,
                     "goal met": bool(worst_long is not None and worst_long["ratio"] <= goal
                                      and worst_any["ratio"] <= NOT_WORSE)})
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
    """One row per goal, protocol and model: the worst mean ratio over the goal's gaps (and its gap and interval),
    the limit, whether it is met and by how much it is missed (worst - limit; <= 0 when met). ratios: rows with
    protocol, test set, model, gap_s, ratio, lo, hi (pipeline.tables.mix_ratios)."""
    import pandas as pd

    rows = []
    for test_set, p, lo, hi, limit, name in mix_goal_names(goals):
        for model, d in ratios[(ratios["test set"] == test_set) & (ratios["protocol"] == p)].groupby(
                "model", sort=False):
            d = d[(d["gap_s"] >= lo - 1e-9) & (d["gap_s"] <= hi + 1e-9)]
            if not len(d):
                continue
            w = d.loc[d["ratio"].idxmax()]
            rows.append({"goal": name, "test set": test_set, "protocol": p, "model": model,
                         "worst ratio": float(w["ratio"]), "at gap s": float(w["gap_s"]), "lo": float(w["lo"]),
                         "hi": float(w["hi"]), "limit": float(limit), "met": bool(w["ratio"] <= limit),
                         "missed by": float(w["ratio"] - limit)})
    return pd.DataFrame(rows)
