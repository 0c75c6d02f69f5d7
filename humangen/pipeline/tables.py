"""The report's tables that are not a library result as they stand: a dataset's normalisation, a checkpoint's
training history, and the in-betweener's ratios to SLERP overall and per subject."""
from __future__ import annotations

import pandas as pd

from .. import evaluation as E
from .. import summaries as S
from ..datasets import Dataset
from .methods import split_method


def normalisation_table(ds: Dataset) -> pd.DataFrame:
    """The shared block statistics (unitless rotation-matrix entries): rows r0..r2 of the 3x3 mean and std, in an
    index named `row` (6D: one row per entry e0..e5). Save it with index=True so the rows keep their labels."""
    mean, std = ds.normalizer.block_stats()
    if mean.ndim == 1:
        return pd.DataFrame({"mean": mean, "std": std},
                            index=pd.Index([f"e{k}" for k in range(len(mean))], name="entry"))
    cols = {}
    for name, a in (("mean", mean), ("std", std)):
        for c in range(3):
            cols[f"{name} c{c}"] = a[:, c]
    return pd.DataFrame(cols, index=pd.Index([f"r{r}" for r in range(3)], name="row"))


def history_frame(ck: dict) -> pd.DataFrame:
    """A checkpoint's training history as a DataFrame, as stored (a frame, or a list of row dicts) or empty."""
    h = ck.get("history")
    return h if isinstance(h, pd.DataFrame) else pd.DataFrame(h or {})


def history(ck: dict) -> pd.DataFrame:
    """The per-epoch losses of a pose checkpoint (epoch times left out: they are not results)."""
    h = pd.DataFrame(ck["history"])
    return h.drop(columns=[c for c in ("epoch_s",) if c in h])


def inbetween_ratios(results: dict, n_boot: int, seed: int) -> pd.DataFrame:
    """In-betweener / SLERP per protocol and gap, with paired bootstrap intervals (results: protocol -> rows)."""
    table = S.ratio_table(results, "in-betweener", n_boot=n_boot, seed=seed)
    seconds = pd.concat(results.values()).groupby("gap")["gap_s"].first()  # the data's frame rate, not a constant
    table["gap_s"] = table["gap"].map(seconds)
    return table[["protocol", "gap", "gap_s", "ratio", "lo", "hi", "n", "trials"]]


def per_subject_ratios(results: dict, n_boot: int, seed: int) -> pd.DataFrame:
    """The same per test subject, with SLERP's own error in cm beside each ratio."""
    return S.ratio_table(results, "in-betweener", by="subject", n_boot=n_boot, seed=seed)


def jumpiness(errors: pd.DataFrame) -> pd.DataFrame:
    """protocol2020.jumpiness with labelled rows (index `model`), the unit in each header (the report's local 4x4
    MSE, raw units) and `jumps per error`: the mean frame-to-frame change over the mean error, a jumpiness that does
    not grow with the error itself."""
    from .. import protocol2020

    j = protocol2020.jumpiness(errors).rename_axis("model")
    j.columns = ["mean error (MSE)", "mean abs change per frame (MSE)", "max abs change (MSE)"]
    j["jumps per error"] = j["mean abs change per frame (MSE)"] / j["mean error (MSE)"]
    return j


def show_best(table: pd.DataFrame, precision: int = 3, uid: str = "t"):
    """A method_table for display: fixed decimals, the best per gap in bold (summaries.best_per_gap), no index;
    a fixed uid keeps a stored notebook's HTML the same from run to run."""
    best = S.best_per_gap(table)
    return (table.style.format(precision=precision).hide(axis="index").set_uuid(uid)
            .apply(lambda _: best.map(lambda b: "font-weight: bold" if b else ""), axis=None))


def show(table: pd.DataFrame, precision: int = 6, uid: str = "t", index: bool = False):
    """Any table for display with fixed decimals (never pandas' switch to scientific notation for small values);
    index=True keeps labelled rows."""
    style = table.style.format(precision=precision).set_uuid(uid)
    return style if index else style.hide(axis="index")


def test_set(subject: str) -> str:
    """walk-mix's test sets: Bandai Namco's held-out styles together, each CMU subject alone."""
    return "Bandai" if str(subject).startswith("bandai-") else f"CMU {subject}"


def mix_ratios(rows: pd.DataFrame, models: list[str], n_boot: int, seed: int) -> pd.DataFrame:
    """Each model / SLERP position error per protocol, test set ("CMU": every CMU subject; "CMU 08", ...; "Bandai")
    and gap, with paired bootstrap intervals over the same placements (their trials resampled); rows: evaluate()
    rows of SLERP and the models on walk-mix's test split, every protocol."""
    sets = rows["subject"].map(test_set)
    groups = {"CMU": ~sets.eq("Bandai"), **{s: sets.eq(s) for s in sorted(set(sets)) if s != "Bandai"},
              "Bandai": sets.eq("Bandai")}
    seconds = rows.groupby("gap")["gap_s"].first()
    parts = []
    for p in dict.fromkeys(rows["protocol"]):
        for name, mask in groups.items():
            d = rows[mask & rows["protocol"].eq(p)]
            if not len(d):
                continue
            r = S.ratio_to(d, "SLERP", n_boot=n_boot, seed=seed)
            r = r[r.method.isin(models)].rename(columns={"method": "model"})
            r.insert(0, "test set", name)
            r.insert(0, "protocol", p)
            r["gap_s"] = r["gap"].map(seconds)
            r["SLERP cm"] = r["gap"].map(d[d.method == "SLERP"].groupby("gap")["pos_cm"].mean())
            parts.append(r)
    out = pd.concat(parts, ignore_index=True)
    return out[["protocol", "test set", "model", "gap", "gap_s", "SLERP cm", "ratio", "lo", "hi", "n", "trials"]]


def subject_name(subject: str) -> str:
    """A test subject as the tables name it: a CMU subject by number, a Bandai style by its name."""
    s = str(subject)
    return f"Bandai {s[len('bandai-'):]}" if s.startswith("bandai-") else f"CMU {s}"


COLUMNS_SUBJECTS = ["model", "protocol", "subject", "gap", "gap_s", "SLERP cm", "ratio", "lo", "hi", "n", "trials"]


def subject_ratios(rows_by_model: dict, n_boot: int, seed: int) -> pd.DataFrame:
    """Each model / SLERP position error per protocol, test subject (each CMU subject, each Bandai style alone) and
    gap, with paired bootstrap intervals over that subject's trials (one trial: its placements): where a pooled
    test set's ratio comes from. rows_by_model: model -> evaluate() rows holding SLERP and that model on the same
    placements."""
    parts = []
    for model, rows in rows_by_model.items():
        mine = rows[rows["method"].isin(["SLERP", model])]
        if not mine["method"].eq(model).any():
            continue
        t = S.ratio_table(dict(tuple(mine.groupby("protocol", sort=False))), model, by="subject", n_boot=n_boot,
                          seed=seed)
        t = t.assign(model=model, subject=t["subject"].map(subject_name),
                     gap_s=t["gap"].map(rows.groupby("gap")["gap_s"].first()))
        parts.append(t)
    return pd.concat(parts, ignore_index=True)[COLUMNS_SUBJECTS] if parts else pd.DataFrame(columns=COLUMNS_SUBJECTS)


_ORDER = {p: i for i, p in enumerate(E.PROTOCOLS)}
_TIE = 1e-9


def subject_summary(table: pd.DataFrame, from_s: float = 1.0, models=()) -> str:
    """A paragraph from subject_ratios' table: per model (`models` first, in that order, then any other the table
    holds), the subjects it does worst and best on over the gaps of from_s seconds and longer (subjects tied there
    all count), and every cell where its mean error is above SLERP's by more than the goals' tie tolerance, with
    what the verdict rules make of that cell (a subject's cell is often under their placements or trials: then it
    describes, it does not decide)."""
    long = table[table.gap_s >= from_s * (1 - 1e-9)]
    head = f"Per test subject, at the gaps of {from_s:g} s and longer (Table 29):"
    names = list(dict.fromkeys([*models, *long["model"]]))
    if not names:
        return f"{head} no cell to show."
    lines = [head]
    for m in names:
        d = long[long.model == m]
        if d.empty:
            lines.append(f"{m}: no such cell.")
            continue
        keys = ["protocol", "gap"]
        cells = d.groupby(keys).ngroups
        if d["subject"].nunique() < 2:
            text = f"{m}: scored on one subject only ({d['subject'].iloc[0]}, {_cells(cells)})"
        else:
            hi, lo = d.groupby(keys)["ratio"].transform("max"), d.groupby(keys)["ratio"].transform("min")
            apart = d[hi - lo > _TIE]  # cells where the subjects differ
            if apart.empty:
                text = f"{m}: alike on every subject in {'all ' if cells > 1 else ''}{_cells(cells)}"
            else:
                n = apart.groupby(keys).ngroups
                worst = apart[hi[apart.index] - apart.ratio <= _TIE]["subject"].value_counts()
                best = apart[apart.ratio - lo[apart.index] <= _TIE]["subject"].value_counts()
                text = (f"{m}: of the {_cells(n, 'protocol and gap ')} where its subjects differ, worst on " +
                        ", ".join(f"{s} in {c}" for s, c in worst.items()) + " and best on " +
                        ", ".join(f"{s} in {c}" for s, c in best.items()))
        above = d[d.ratio > S.NOT_WORSE].sort_values(keys, key=lambda c: c.map(_ORDER) if c.name == "protocol"
                                                      else c)
        if above.empty:
            text += "; its mean error is never above SLERP's (beyond the goals' tie tolerance) on any subject."
        else:
            text += ("; its mean error is above SLERP's on " + "; ".join(
                f"{r.subject} {r.protocol} {r.gap_s:.3g} s ({r.ratio:.3f}x, interval {r.lo:.3f} to {r.hi:.3f}, "
                f"n={int(r.n)}, {int(r.trials)} trial{'' if int(r.trials) == 1 else 's'}: {_above_verdict(r)})"
                for r in above.itertuples()) + ".")
        lines.append(text)
    return " ".join(lines)


def _cells(n: int, what: str = "") -> str:
    return f"{n} {what}cell{'' if n == 1 else 's'}"


def _above_verdict(r) -> str:
    """What the verdict rules make of a cell whose mean ratio is above 1."""
    if r.trials < S.MIN_TRIALS:
        return f"under {S.MIN_TRIALS} trials, too few to decide"
    if r.n < S.MIN_PLACEMENTS:
        return f"under {S.MIN_PLACEMENTS} placements, too few to decide"
    return "worse by its whole interval" if r.lo > 1 else "undecided"


def calibration_choices(checkpoints: dict) -> pd.DataFrame:
    """What each calibration chose on its validation trials: one row per (model, calibration) and shrink row, the
    factor on the correction per gap length ("gap: factor", gaps in frames at the model's rate, which differ between
    models, hence one text column). checkpoints: (model, calibration) -> an in-betweener checkpoint with a
    `calibration` in its config."""
    rows = []
    for (model, calibration), ck in checkpoints.items():
        cal = ck["config"]["calibration"]
        for known in ("keyframes", "context"):
            rows.append({"model": model, "calibration": calibration, "frames known before the gap":
                         "one" if known == "keyframes" else "more",
                         "factor per gap (frames)": ", ".join(f"{g}: {f:.2f}" for g, f in
                                                              zip(cal["gaps"], cal[f"shrink_{known}"]))})
    return pd.DataFrame(rows)


def mix_ablation(ratios: pd.DataFrame, from_s: float = S.MIX_ABLATION_FROM_S) -> pd.DataFrame:
    """One row per model and calibration (methods.split_method), one column per protocol and test set: the mean of
    its per-gap ratios to SLERP over the gaps of at least `from_s` seconds (what the data, the frame rate, the
    network's size and the calibration each change)."""
    long = ratios[ratios["gap_s"] >= from_s - 1e-9]
    model, calibration = zip(*map(split_method, long["model"])) if len(long) else ((), ())
    long = long.assign(model=list(model), calibration=list(calibration),
                       column=long["protocol"] + ", " + long["test set"])
    table = long.pivot_table(index=["model", "calibration"], columns="column", values="ratio", aggfunc="mean",
                             sort=False)
    table.columns.name = None
    return table.reset_index()
