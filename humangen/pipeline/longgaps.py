"""Why long gaps fail (notebook 42): where in a gap the error lies, how much of it is the root's path, and whether
the fill takes the steps the reference takes. Measured on the model's validation trials only (the training side),
so what it finds may steer the next model without touching the test split.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd

from .. import evaluation as E
from ..datasets import Dataset
from ..fills import fill_slerp
from ..matching import BlendFill, MatchFill, Memo, MotionDatabase, SplitFill
from . import placements as P
from .placements import placements, scored_placements
from .tables import history_frame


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


def validation_sets(view: Dataset, gaps) -> pd.DataFrame:
    """Who the validation placements of Tables 24 and 24b belong to: per test set (tables.test_set: each CMU
    subject alone, Bandai's styles together) its scored trials (those too short for any gap too) and, per gap
    (frames) and protocol, its placements and their share of that cell's (NaN where the cell has none). No fill is
    run."""
    from .tables import test_set

    subject = {t.id: t.subject for t in view.spec.trials}
    sets = {t: test_set(subject[t]) for t in view.test_ids}
    rows = {s: {"test set": s, "trials": sum(v == s for v in sets.values())} for s in dict.fromkeys(sets.values())}
    for g in gaps:
        for p, context in E.PROTOCOLS.items():
            placed = [sets[t] for t, _, _ in placements(view, g, context)]
            for s, r in rows.items():
                n = placed.count(s)
                r[f"{g} {p}"] = n
                r[f"{g} {p} share"] = n / len(placed) if placed else np.nan
    return pd.DataFrame(list(rows.values()))


def diagnose(view: Dataset, fills: dict, gap: int, protocol: str, feet, bins: int = 8,
             threshold: float = 2.5, parts: list | None = None,
             part_methods=None, part_only=()) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Each fill (and SLERP) over the validation placements of one gap length and protocol.

    Returns (profile, summary). profile: per method and position bin in the gap (0 = the first missing frame,
    1 = the last) the mean joint position error and the root's horizontal error, cm. summary: per method the mean
    joint position error, the root's share of it (horizontal root error / joint error), footfalls in the gap
    (contacts begun, feet's height below `threshold` cm over the reference's own floor) against the reference's,
    the mean absolute difference and the share of placements with the same count.

    parts: a list to extend with error_part_rows' rows (Table 24f) at every placement, for each method of
    part_methods (None: PART_METHODS) the fills have. part_only: fills scored for parts alone, without their timing
    parts (Table 24g's learned root paths), left out of profile and summary."""
    part_methods = PART_METHODS if part_methods is None else part_methods
    methods = {"SLERP": fill_slerp, **fills}
    only = set(part_only)
    prof_acc: dict = {}
    rows = {m: {"err": [], "root": [], "steps": [], "ref_steps": []} for m in methods if m not in only}
    pos_bin = np.minimum((np.arange(gap) / max(gap - 1, 1) * bins).astype(int), bins - 1)
    for sc in scored_placements(view, gap, protocol, feet):
        for name, f in methods.items():
            out = f(sc.seen, [(sc.a, sc.b)], root="lerp") if name == "SLERP" else f(sc.seen, [(sc.a, sc.b)])
            p = sc.positions(out)
            if name in only:
                if parts is not None:
                    parts += error_part_rows(sc, name, protocol, p, out.root_pos[sc.a + 1:sc.b] * sc.unit,
                                             timing=False)
                continue
            err = sc.error(p)  # (gap,) cm
            root = np.linalg.norm((out.root_pos[sc.a + 1:sc.b] * sc.unit - sc.rref)[:, sc.horiz], axis=-1)
            for k in range(bins):
                acc = prof_acc.setdefault((name, k), np.zeros(3))
                sel = pos_bin == k
                acc += [err[sel].sum(), root[sel].sum(), sel.sum()]
            if parts is not None and name in part_methods:
                parts += error_part_rows(sc, name, protocol, p, out.root_pos[sc.a + 1:sc.b] * sc.unit)
            r = rows[name]
            r["err"].append(err.mean())
            r["root"].append(root.mean())
            if sc.fj:
                r["steps"].append(sc.footfalls(p, threshold))
                r["ref_steps"].append(sc.footfalls(sc.pref, threshold))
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


def long_gap_tables(view: Dataset, fills: dict, gaps, feet, bins: int = 8, parts: list | None = None,
                    part_methods=None, part_only=()) -> tuple[pd.DataFrame, pd.DataFrame]:
    """diagnose() for every gap and protocol, stacked: (profile with gap and protocol columns, summary); parts,
    part_methods and part_only as diagnose's."""
    profiles, summaries = [], []
    for g in gaps:
        for p in E.PROTOCOLS:
            prof, summ = diagnose(view, fills[p], g, p, feet, bins, parts=parts, part_methods=part_methods,
                                  part_only=part_only)
            profiles.append(prof.assign(gap=g, protocol=p))
            summaries.append(summ)
    return pd.concat(profiles, ignore_index=True), pd.concat(summaries, ignore_index=True)


# Table 24f: each fill scored again with one part of it replaced by the reference's. The reference's pose (facing
# included) carried on the fill's root path: an error of the root's path alone, the same offset at every joint. The
# fill's pose on the reference's root path: an error of the pose alone. The fill's pose re-timed to the reference's
# (humangen.timing, on poses about the root, so it fits when the steps fall, not how far along the path the body
# is), carried on the fill's own root path: chosen with the truth in hand, an optimistic estimate, never a fill.
# Last, that re-timed pose on the reference's root path: what is left is the pose's shape alone. The timing fit's
# band (how far it may shift a frame) was set by hand at a quarter of the gap; the two timing parts are scored again
# with it halved and doubled, so the table shows how much of what re-timing removes hangs on that choice.
AS_FILLED, ROOT_ALONE, POSE_ALONE, TIMING_FITTED, SHAPE_ALONE = (
    "as filled", "reference pose on its root path", "its pose on the reference's root path",
    "its pose re-timed to the reference", "its pose re-timed, on the reference's root path")
BAND_DIVISORS, TIMING_DIVISOR = (8, 4, 2), 4  # band = gap // divisor frames, narrowest first; the one chosen
OTHER_DIVISORS = tuple(d for d in BAND_DIVISORS if d != TIMING_DIVISOR)  # the checks beside it


def band_part(part: str, divisor: int) -> str:
    """A timing part (TIMING_FITTED or SHAPE_ALONE) scored with a band of gap // divisor frames; the part itself
    at TIMING_DIVISOR."""
    return part if divisor == TIMING_DIVISOR else f"{part}, band gap/{divisor}"


PARTS = (AS_FILLED, ROOT_ALONE, POSE_ALONE) + tuple(
    band_part(part, d) for part in (TIMING_FITTED, SHAPE_ALONE) for d in BAND_DIVISORS)
ROOT_AXES = ("forward", "lateral", "vertical")  # the root's error along the keyframes' chord, across it, up


def part_name(method: str, part: str) -> str:
    """The rows' method name of one part of a fill (the fill's own for AS_FILLED)."""
    return method if part == AS_FILLED else f"{method}: {part}"


def timing_band(gap: int, divisor: int = TIMING_DIVISOR) -> int:
    """Frames either side of the diagonal the timing fit may shift a fill's frames: gap // divisor (a quarter of
    the gap unless asked), at least one."""
    return max(1, int(gap) // int(divisor))


def error_part_rows(sc, method: str, protocol: str, p: np.ndarray, root: np.ndarray,
                    timing: bool = True) -> list[dict]:
    """One fill at one placement (placements.Scored), its joint positions p (gap, J, 3) and root path (gap, 3) in
    cm: a row per part of PARTS (timing False: AS_FILLED, ROOT_ALONE and POSE_ALONE only) with the mean joint
    position error pos_cm; the ROOT_ALONE row also has the root error's mean size along the keyframes' horizontal
    chord, across it and up (cm; along and across are NaN where the keyframes' roots lie under a centimetre apart,
    which no walking gap of a second does)."""
    from ..rootpath import chord_axes
    from ..timing import fit_timings

    off = root - sc.rref  # (gap, 3)
    ra, rb = sc.seen.root_pos[sc.a] * sc.unit, sc.seen.root_pos[sc.b] * sc.unit
    ax = dict(zip(ROOT_AXES, chord_axes(ra, rb, sc.up)))
    if np.linalg.norm(np.delete(rb - ra, sc.up)) < 1.0:  # no chord to measure along or across
        ax = {"vertical": ax["vertical"]}
    pose, ref_pose = p - root[:, None], sc.pref - sc.rref[:, None]  # (gap, J, 3) about each one's root
    where = {"method": method, "protocol": protocol, "trial": sc.trial, "a": sc.a0, "gap": sc.b - sc.a - 1}
    errs = {AS_FILLED: sc.error(p), ROOT_ALONE: np.linalg.norm(off, axis=-1),
            POSE_ALONE: sc.error(pose + sc.rref[:, None])}
    divisors = BAND_DIVISORS if timing else ()
    bands = [timing_band(sc.b - sc.a - 1, d) for d in divisors]
    for d, timed in zip(divisors, fit_timings(pose, ref_pose, bands)):
        errs[band_part(TIMING_FITTED, d)] = sc.error(timed + root[:, None])
        errs[band_part(SHAPE_ALONE, d)] = sc.error(timed + sc.rref[:, None])
    errs = {k: errs[k] for k in PARTS if k in errs}  # the table's order
    rows = {k: {**where, "method": part_name(method, k), "part": k, "pos_cm": float(e.mean())}
            for k, e in errs.items()}
    rows[ROOT_ALONE].update({f"{k} cm": float(np.abs(off @ ax[k]).mean()) if k in ax else np.nan
                             for k in ROOT_AXES})
    return list(rows.values())


def _mean_of(d: pd.DataFrame, column: str) -> pd.Series:
    """(gap,) the mean over both protocols of each one's mean of a column (as _mean_cm's of pos_cm)."""
    return d.groupby(["gap", "protocol"])[column].mean().groupby("gap").mean()


def _against(e, limit: float, plain: bool) -> str:
    """An _evidence row's interval against a goal's ratio: `above` when its lower end is above, `below` when its
    upper end is below, else `undecided`; _evidence's `too few` where it says so; `plain` for SLERP itself."""
    from ..summaries import TOO_FEW

    if plain:
        return PLAIN
    if str(e["evidence"]).startswith(TOO_FEW):
        return e["evidence"]
    return "above" if e["lo"] > limit else "below" if e["hi"] < limit else UNDECIDED


def error_parts(rows: pd.DataFrame, methods=None, limit: float = 0.5, n_boot: int = 1000,
                seed: int = 0) -> pd.DataFrame:
    """Table 24f from diagnose's parts rows (validation). Per gap, fill and part: n placements (both protocols),
    trials, the mean joint position error (cm, _mean_cm's), its ratio to SLERP's as filled, that ratio's paired 95%
    interval over trials (_evidence, seeded) and the interval against `limit` (_against); the ROOT_ALONE rows add
    the root error along the keyframes' chord, across it and up (cm). methods: the fills to show (None:
    PART_METHODS), those the rows have."""
    rows, methods = pd.DataFrame(rows), PART_METHODS if methods is None else methods
    slerp = _mean_cm(rows[rows.method == "SLERP"])
    out = []
    for m in [m for m in methods if (rows.method == m).any()]:
        for part in PARTS:
            name = part_name(m, part)
            d = rows[rows.method == name]
            if d.empty:  # a fill scored without its timing parts
                continue
            ev = _evidence(rows, name, "SLERP", n_boot, seed).set_index("gap")
            axes = {f"{ax} cm": _mean_of(d, f"{ax} cm") for ax in ROOT_AXES} if part == ROOT_ALONE else {}
            for g, v in _mean_cm(d).items():
                e = ev.loc[g]
                out.append({"gap": g, "method": m, "part": part, "n": int((d.gap == g).sum()),
                            "trials": int(e["trials"]), "cm": float(v), "ratio": float(v / slerp[g]),
                            "lo": float(e["lo"]), "hi": float(e["hi"]),
                            f"against {limit:g}x": _against(e, limit, plain=name == "SLERP"),
                            **{k: float(s.get(g, np.nan)) for k, s in axes.items()}})
    return pd.DataFrame(out)


def parts_summary(table: pd.DataFrame, model: str = "walk-mix", limit: float = 0.5) -> str:
    """Table 24f in words, at its longest gap: the reference's pose on the straight root path, on the model's root
    path, the model's pose on the reference's, and what re-timing the pose leaves, on the fill's root path and on
    the reference's (and the latter with the timing fit's other bands)."""
    g = table.gap.max()
    t = table[table.gap == g].set_index(["method", "part"])

    def r(m, part):
        x = t.loc[(m, part)]
        verdict = x[f"against {limit:g}x"]
        return f"{x.ratio:.3f} ({x.lo:.3f} to {x.hi:.3f}, n={int(x.n)}, {int(x.trials)} trials: {verdict})"

    parts = [f"At {g} frames the reference's own pose carried on SLERP's straight root path scores "
             f"{r('SLERP', ROOT_ALONE)} of SLERP's error against the goal's {limit:g}x."]
    if (model, AS_FILLED) in t.index:
        fw = {m: t.loc[(m, ROOT_ALONE), "forward cm"] for m in ("SLERP", model)}
        parts.append(f"The reference's pose on {model}'s root path scores {r(model, ROOT_ALONE)}, its error along the "
                     f"chord {fw[model]:.2f} cm against the straight line's {fw['SLERP']:.2f}; {model}'s pose on the "
                     f"reference's root path {r(model, POSE_ALONE)}; {model} as filled "
                     f"{t.loc[(model, AS_FILLED), 'ratio']:.3f}.")
    fitted = [m for m in dict.fromkeys((model, BLEND, "motion matching")) if (m, TIMING_FITTED) in t.index]
    if fitted:
        parts.append("With the pose re-timed to the reference's (optimistic): " + "; ".join(
            f"{m} {t.loc[(m, TIMING_FITTED), 'ratio']:.3f} against {t.loc[(m, AS_FILLED), 'ratio']:.3f} as filled"
            for m in fitted) + "; and that pose on the reference's root path, the pose's shape alone: " + "; ".join(
            f"{m} {r(m, SHAPE_ALONE)}" for m in fitted) + ".")
        banded = [m for m in fitted if all((m, band_part(SHAPE_ALONE, d)) in t.index for d in OTHER_DIVISORS)]
        if banded:
            parts.append("With the timing fit's band changed, the pose's shape alone: " + "; ".join(
                f"{m} " + " and ".join(f"{r(m, band_part(SHAPE_ALONE, d))} at gap/{d}" for d in OTHER_DIVISORS)
                for m in banded) + f" (gap/{TIMING_DIVISOR}: the sentence before).")
    return " ".join(parts)


# Table 24g: "predicting the root path first" (issue 19) tried the cheapest way that learns from data: a ridge
# regression from what each protocol sees to the root's path (humangen.rootpath), fitted on the training trials
# with its penalty chosen by folds of them, then put under SLERP's pose and under the blend's in place of their own
# root path. Scored with Table 24f's parts on the same validation placements, in the same pass.
LEARNED = "learned root"
ROOT_PARTS = (AS_FILLED, ROOT_ALONE)


def learned_name(method: str) -> str:
    return f"{method}, {LEARNED}"


def learned_root_fills(view: Dataset, fills: dict, gaps, methods=None, seed: int = 0):
    """(fills with learned_name(m) added per protocol beside each method m (None: ROOT_FILLS; SLERP is
    fill_slerp), those names, the ridge's choice per protocol and gap as a DataFrame). Each added fill is a
    rootpath.LearnedRoot around m's fill with a RootRidge per protocol fitted on view's training trials alone (its
    scored trials, validation's, never read) for these gaps (missing frames), its fold errors also split by the
    test set a trial belongs to (tables.test_set); m's own fill is wrapped in a Memo, so diagnose fills each
    placement once for both. fills: protocol -> name -> fill, left as it is; a method it lacks is an error."""
    from ..rootpath import LearnedRoot, RootRidge
    from .tables import test_set

    methods = ROOT_FILLS if methods is None else methods
    subject = {t.id: t.subject for t in view.spec.trials}
    train = {t: view.motions[t] for t in view.train_ids}
    sets = {t: test_set(subject[t]) for t in train}
    out, names, choice = {}, [], []
    for p, context in E.PROTOCOLS.items():
        ridge = RootRidge(context, seed=seed).fit(train, gaps, sets)
        choice += [{"protocol": p, **c} for c in ridge.choice]
        out[p] = dict(fills.get(p, {}))
        for m in methods:
            if m == "SLERP":
                inner = fill_slerp
            elif m in out[p]:
                inner = out[p][m] = out[p][m] if isinstance(out[p][m], Memo) else Memo(out[p][m])
            else:
                raise ValueError(f"learned_root_fills: no fill {m!r} for protocol {p!r} (it has "
                                 f"{sorted(out[p])})")
            out[p][learned_name(m)] = LearnedRoot(inner, ridge, learned_name(m))
            names.append(learned_name(m))
    return out, list(dict.fromkeys(names)), pd.DataFrame(choice)


def learned_root_table(rows: pd.DataFrame, methods=None, limit: float = 0.5, n_boot: int = 1000,
                       seed: int = 0) -> pd.DataFrame:
    """Table 24g from diagnose's parts rows: per gap, each method and its learned-root twin, as filled and the
    reference's pose on its root path (error_parts' columns), and the twin's ratio to the method's own root path
    on the same placements with its paired interval and verdict (`vs own root`: lower, higher, undecided)."""
    rows, methods = pd.DataFrame(rows), ROOT_FILLS if methods is None else methods
    names = [n for m in methods for n in (m, learned_name(m))]
    t = error_parts(rows, names, limit, n_boot, seed)
    t = t[t.part.isin(ROOT_PARTS)].reset_index(drop=True)
    cm = t.set_index(["gap", "method", "part"])["cm"]
    paired = []
    for m in methods:
        for part in ROOT_PARTS:
            if not {(m, part), (learned_name(m), part)} <= set(zip(t.method, t.part)):
                continue
            ev = _evidence(rows, part_name(learned_name(m), part), part_name(m, part), n_boot, seed)
            # same placements: diagnose scores both at each
            paired += [{"gap": r.gap, "method": learned_name(m), "part": part,
                        "vs own root": float(cm[(r.gap, learned_name(m), part)] / cm[(r.gap, m, part)]),
                        "own lo": r.lo, "own hi": r.hi, "vs own verdict": r.evidence} for r in ev.itertuples()]
    if not paired:
        return t
    return t.merge(pd.DataFrame(paired), on=["gap", "method", "part"], how="left")


def path_straightness(view: Dataset, gap: int, stride: int = 4) -> pd.DataFrame:
    """How far the training side walks off the straight line between two keyframes gap + 1 frames apart (a data
    description, no fill): per split of validation_view's view (train, and validation: its scored trials) and test
    set (tables.test_set), the placements (every `stride` frames of every trial), trials, and the root's mean offset
    from that line, 3-D and across the chord, cm (rootpath.offsets: their mean and median over placements). It
    shows whether the validation trials walk the paths the training trials do; it reads no test trial, and nothing
    is chosen from it."""
    from ..rootpath import offsets
    from .tables import test_set

    scored, rows = set(view.test_ids), []
    for t in view.spec.trials:
        m = view.motions[t.id]
        for a in range(0, m.n_frames - gap - 1, stride):
            o = offsets(m, a, a + gap + 1).reshape(-1, 3) * m.skeleton.unit_cm  # (gap, 3) forward, lateral, up
            rows.append({"split": "validation" if t.id in scored else "train", "test set": test_set(t.subject),
                         "trial": t.id, "cm": float(np.linalg.norm(o, axis=1).mean()),
                         "lateral": float(np.abs(o[:, 1]).mean())})
    d = pd.DataFrame(rows, columns=["split", "test set", "trial", "cm", "lateral"])
    out = d.groupby(["split", "test set"]).agg(
        placements=("cm", "size"), trials=("trial", "nunique"), **{"mean cm": ("cm", "mean")},
        **{"median cm": ("cm", "median")}, **{"lateral cm": ("lateral", "mean")}).reset_index()
    first = {"train": 0, "validation": 1}
    return out.assign(gap=int(gap)).sort_values(["split", "test set"], ignore_index=True, key=lambda c: c.map(
        first) if c.name == "split" else c)


def learned_root_summary(table: pd.DataFrame, choice: pd.DataFrame, limit: float = 0.5) -> str:
    """Table 24g in words at its longest gap: the learned root under the reference's pose and under the blend's,
    each against the root path it replaces, and the penalties the folds chose."""
    g = table.gap.max()
    t = table[table.gap == g].set_index(["method", "part"])

    def r(m, part):
        x = t.loc[(m, part)]
        return (f"{x.ratio:.3f} ({x.lo:.3f} to {x.hi:.3f}, n={int(x.n)}, {int(x.trials)} trials: "
                f"{x[f'against {limit:g}x']})")

    def own(m, part):
        x = t.loc[(learned_name(m), part)]
        return f"{x['vs own root']:.3f}x its own ({x['own lo']:.3f} to {x['own hi']:.3f}: {x['vs own verdict']})"

    out = []
    for m, what in (("SLERP", "the straight line"), (BLEND, f"{BLEND}'s root path")):
        if (learned_name(m), ROOT_ALONE) not in t.index:
            continue
        out.append(f"At {g} frames the reference's pose on the learned root path in place of {what} scores "
                   f"{r(learned_name(m), ROOT_ALONE)}, {own(m, ROOT_ALONE)}; the fill itself on it "
                   f"{r(learned_name(m), AS_FILLED)}, {own(m, AS_FILLED)}.")
    c = choice[choice.gap == g]
    if len(c):
        def chosen(x):
            cm = x[f"penalty {x['chosen penalty']:g} cm"]
            return (f"{x['chosen penalty']:g} ({x.protocol}: a root error of {cm:.2f} cm against the straight "
                    f"line's {x['straight line cm']:.2f} cm over the training trials' folds)")

        out.append("The folds chose the penalty " + " and ".join(chosen(x) for _, x in c.iterrows()) + ".")
    return " ".join(out)


# Table 24e: the candidates an oracle picks among (the largest: how many are bent per placement); in the run of
# 2026-12-24 the best of 32 at 4 s still fell with more, so the grid goes on to where it flattens. The book reads
# these sizes' numbers (numbers.oracle_specs): another grid leaves its sentences "not in this run".
ORACLE_KS = (4, 16, 64, 256)


def stretch_oracle(view: Dataset, db: MotionDatabase, gaps, k: int, fills: dict | None = None,
                   oracle_ks=ORACLE_KS, feet=(), threshold: float = 2.5, limit: float = 0.5, n_boot: int = 1000,
                   seed: int = 0, store=None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """How far choosing one real stretch of walking could go (Table 24e), on the validation placements of
    diagnose: per placement, motion matching's max(oracle_ks) lowest-cost candidates each bent to the keyframes
    alone (humangen.pipeline.placements), scored against the reference. Options: SLERP; fills (protocol -> name ->
    fill; e.g. the model and the blend); matching's mean of k candidates (MEAN_STRETCHES, as the blend uses it);
    the lowest-cost candidate alone (a real stretch, no truth read); the expected error of one of the candidates
    drawn at random (their mean); and, per K of oracle_ks, the candidate of the K lowest-cost ones nearest the
    reference: an oracle, it reads the truth, so a bound on picking one of those stretches, never a fill (a mean or
    a blend of them is not bounded by it); and two told oracles (placements.oracle_options), means of k of the
    max(oracle_ks) candidates chosen by the reference's step count or its step phase (k <= max(oracle_ks)): what
    matching given that one thing, by that rule, would score.

    Returns (rows, table). rows: per option and placement (protocol, trial, subject, a, gap) its mean joint
    position error pos_cm and footfalls (diagnose's count) beside the reference's. table: per gap and option, the
    stretches it reads of its own (blank for SLERP and the fills), `oracle`, n placements (both protocols),
    trials, the error (the mean of the two protocols' means, cm), its ratio to SLERP's and that ratio's paired 95%
    interval over trials (lo, hi; _evidence against SLERP, seeded), the interval against `limit` (the long-gap
    goal's ratio): `above` when its lower end is above, `below` when its upper end is below, else `undecided`
    (_evidence's `too few` where it says so; `plain` for SLERP itself); the same against the largest oracle (its
    error over the oracle's, the paired interval, and _evidence's verdict: `lower`, `higher`, `undecided`, `too
    few`, `plain` for the oracle itself); the same against matching's mean (MEAN_STRETCHES); and mean footfalls
    beside the reference's.

    store: the rows are kept there (rowcache.cached) under a digest of all they are computed from (the
    candidates' and fills' keys, the data, trials, gaps, feet, threshold and the code of
    humangen.pipeline.placements and what it imports), so a run with the same ones reads them back instead of
    bending every candidate again; a fill of a kind the row cache cannot key leaves them uncached (a warning)."""
    import warnings

    from . import modelstore, rowcache
    from .. import paths

    ks = list(_oracle_ks(oracle_ks, "stretch_oracle: oracle_ks"))
    ranked, mean_k = P.Ranked(db, ks[-1]), MatchFill(db, k=k)  # MatchFill refuses a k that is no integer >= 1
    if k > ks[-1]:
        raise ValueError(f"stretch_oracle: k={k} is more than the largest of oracle_ks ({ks[-1]}): the told oracles "
                         "average k of those candidates")
    subject = {t.id: t.subject for t in view.spec.trials}
    keys = {p: {n: rowcache.fill_key(f) for n, f in fl.items()} for p, fl in (fills or {}).items()}
    unkeyed = sorted({n for v in keys.values() for n, key in v.items() if key is None})
    if unkeyed and store is not None:
        warnings.warn(f"stretch_oracle: the row cache cannot key the fills {unkeyed}; the rows are computed, not kept")
    material = None if unkeyed else {
        "kind": "stretch-oracle", "method": "stretch-oracle", "candidates": rowcache.fill_key(ranked), "k": int(k),
        "oracle_ks": ks, "fills": keys, "data": modelstore.data_hash(view), "trials": list(view.test_ids),
        "gaps": [int(g) for g in gaps], "feet": list(feet), "threshold": float(threshold),
        "code": modelstore.fingerprint_of(("humangen.pipeline.placements",), paths.ROOT,
                                          exclude=("humangen.viz", "humangen.io"))}

    def compute() -> pd.DataFrame:
        rows = []
        for g in gaps:
            for p in E.PROTOCOLS:
                named = {"SLERP": None, **(fills or {}).get(p, {}), P.MEAN_STRETCHES: mean_k}
                for sc in P.scored_placements(view, g, p, feet):
                    where = {"protocol": p, "trial": sc.trial, "subject": subject[sc.trial], "a": sc.a0, "gap": g}
                    got = P.oracle_options(sc, named, ranked, ks, threshold, k=k)
                    rows += [{"method": m, **where, **r} for m, r in got.items()]
        return pd.DataFrame(rows)

    rows = rowcache.cached(store, material, compute)
    reads = {P.MEAN_STRETCHES: k, P.ONE_STRETCH: 1, P.any_name(ks[-1]): ks[-1], **{P.oracle_name(K): K for K in ks},
             P.COUNT_STRETCHES: k, P.PHASE_STRETCHES: k}
    best = P.oracle_name(ks[-1])
    cms = {name: _mean_cm(d) for name, d in rows.groupby("method", sort=False)}
    out = []
    for name, cm in cms.items():
        ev = _evidence(rows, name, "SLERP", n_boot, seed).set_index("gap")
        vs = _evidence(rows, name, best, n_boot, seed).set_index("gap")
        vm = _evidence(rows, name, P.MEAN_STRETCHES, n_boot, seed).set_index("gap")
        for g, v in cm.items():
            e, w, u = ev.loc[g], vs.loc[g], vm.loc[g]
            lo, hi = float(e["lo"]), float(e["hi"])
            against = _against(e, limit, plain=name == "SLERP")
            dg = rows[(rows.method == name) & (rows.gap == g)]
            out.append({"gap": g, "method": name, "stretches": reads.get(name, ""),
                        "oracle": name.endswith("(oracle)"), "n": len(dg), "trials": int(e["trials"]), "cm": float(v),
                        "ratio": float(v / cms["SLERP"][g]), "lo": lo, "hi": hi, f"against {limit:g}x": against,
                        "/ best oracle": float(v / cms[best][g]), "best oracle lo": float(w["lo"]),
                        "best oracle hi": float(w["hi"]), "against best oracle": w["evidence"],
                        "/ mean of stretches": float(v / cms[P.MEAN_STRETCHES][g]), "mean lo": float(u["lo"]),
                        "mean hi": float(u["hi"]), "against mean of stretches": u["evidence"],
                        "footfalls": float(pd.to_numeric(dg["footfalls"]).mean()),
                        "reference footfalls": float(pd.to_numeric(dg["reference footfalls"]).mean())})
    return rows, pd.DataFrame(out)


def oracle_summary(table: pd.DataFrame, limit: float = 0.5) -> str:
    """Table 24e in words, at its longest gap: the largest oracle against the goal's ratio, what a single real
    stretch and the mean of the candidates do to the error and the footfalls, and the model's and blend's ratios
    with their paired verdicts against that oracle."""
    g = table.gap.max()
    t = table[table.gap == g].set_index("method")
    oracles = t[t.oracle.astype(bool)]
    big = pd.to_numeric(oracles.stretches).idxmax()
    o = t.loc[big]
    say = {"above": f"even it misses {limit:g}x (the interval's lower end lies above): no single stretch among "
                    "these reaches the goal at this gap",
           "below": f"it would meet {limit:g}x (the interval's upper end lies below): one of these stretches holds "
                    "the answer, and picking it without the truth is the lead",
           UNDECIDED: f"its interval straddles {limit:g}x: undecided"}.get(o[f"against {limit:g}x"],
                                                                           o[f"against {limit:g}x"])

    def r(m):
        return f"{t.loc[m, 'ratio']:.3f} (n={int(t.loc[m, 'n'])})"

    mean = t.loc[P.MEAN_STRETCHES]
    parts = [f"At {g} frames the {big.replace(' (oracle)', '')}, picked with the truth in hand, scores {o.ratio:.3f} "
             f"of SLERP's error (95% interval {o.lo:.3f} to {o.hi:.3f}, n={int(o.n)}, {int(o.trials)} trials): {say}.",
             f"The lowest-cost stretch alone takes {t.loc[P.ONE_STRETCH, 'footfalls']:.1f} footfalls against the "
             f"reference's {o['reference footfalls']:.1f} and scores {r(P.ONE_STRETCH)}; the mean of "
             f"{int(mean.stretches)} stretches, as the blend uses them, takes {mean.footfalls:.1f} and scores "
             f"{r(P.MEAN_STRETCHES)}."]
    told = [m for m in (P.COUNT_STRETCHES, P.PHASE_STRETCHES) if m in t.index]
    if told:
        parts.append(f"Given one thing from the truth, against the mean of {int(mean.stretches)} stretches (paired): " +
                     "; ".join(f"the {m.replace(' (oracle)', '')} takes {t.loc[m, 'footfalls']:.1f} footfalls and "
                               f"scores {r(m)}, {t.loc[m, '/ mean of stretches']:.3f} of the mean's error "
                               f"({t.loc[m, 'mean lo']:.3f} to {t.loc[m, 'mean hi']:.3f}: "
                               f"{t.loc[m, 'against mean of stretches']})" for m in told) + ".")
    others = [m for m in ("walk-mix", BLEND) if m in t.index]
    if others:
        parts.append("On the same placements, against that oracle (paired): " + "; ".join(
            f"{m} {r(m)}, {t.loc[m, '/ best oracle']:.3f} of the oracle's error ({t.loc[m, 'best oracle lo']:.3f} to "
            f"{t.loc[m, 'best oracle hi']:.3f}: {t.loc[m, 'against best oracle']})" for m in others) + ".")
    return " ".join(parts)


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


def seed_name(model: str, seed: int) -> str:
    """The method name of one training seed of a recipe in recipe_table's summary."""
    return f"{model}, seed {seed}"


def recipe_changes(prof: dict, ablation: str, against: str | None = None) -> list[str]:
    """The entries in which a walk-mix ablation's recipe differs from the default's ("steps 12000 -> 6000"), or
    from another ablation's (against)."""
    from .modelstore import differences
    from .profiles import mix_recipe

    (_, a0, h0), (_, a1, h1) = mix_recipe(prof, against), mix_recipe(prof, ablation)
    return differences({"dataset_args": a0, **h0}, {"dataset_args": a1, **h1})


def recipe_bases(prof: dict, seeds: dict, label=lambda a: a) -> tuple[dict, dict]:
    """What recipe_table judges each walk-mix ablation against: (changes, against), both keyed by model name
    (label(ablation)). An ablation is judged against the default's recipe, with the entries it changes there, when
    it changes at most one of them; else against the first ablation with two seeds or more in `seeds` (model ->
    seeds) that lies one entry from it (against[model], changes[model] that entry), so that a change tried on the
    cheaper 6,000-step recipe is judged against that recipe's seeds; else it stays unjudged against the default."""
    from .profiles import mix_ablations

    seeded = [a for a in mix_ablations(prof) if len(seeds.get(label(a), ())) > 1]
    changes, against = {}, {}
    for a in mix_ablations(prof):
        changes[label(a)] = recipe_changes(prof, a)
        if len(changes[label(a)]) > 1:
            for b in seeded:
                if b != a and len(one := recipe_changes(prof, a, b)) == 1:
                    changes[label(a)], against[label(a)] = one, label(b)
                    break
    return changes, against


def recipe_table(summary: pd.DataFrame, default: str, seeds: dict, changes: dict | None = None,
                 against: dict | None = None) -> pd.DataFrame:
    """The rule a recipe becomes the default by, on the validation trials, from long_gap_tables' summary.

    seeds: model -> its training seeds, each scored as the method seed_name(model, seed); the default's and each
    ablation's. changes: model -> the entries its recipe changes against the recipe it is judged against: the
    default's, or against[model]'s (recipe_bases gives both). One row per model and seed: the mean joint position
    error per gap and protocol (the header gives each cell's placements, the same for every model), their mean
    (every gap and protocol weighted alike), what its recipe changes, the recipe it is judged against, and its
    model's verdict: an ablation that changes one entry of the default replaces it only when all its seeds lie below
    all the default's (ranges apart: a lead inside the spread that training randomness alone gives is no effect);
    one judged against another ablation's seeds the same way helps there, which says nothing yet of the default's
    recipe (the column "same change on the default" names the ablation that makes that one change on the
    default's recipe, if one does); one that changes more is not judged (the change it would credit is not one
    thing); with one seed on either side nothing is decided."""
    d = summary[summary.method != "SLERP"]
    names = {(m, k): seed_name(m, k) for m, ks in seeds.items() for k in ks}
    missing = sorted(set(names.values()) - set(d.method))
    if missing or default not in seeds:
        raise ValueError(f"recipe_table: the summary has no rows for {missing or default}")
    against = against or {}
    if set(against.values()) - set(seeds):
        raise ValueError(f"recipe_table: no seeds of {sorted(set(against.values()) - set(seeds))}, which an "
                         "ablation is judged against")
    d = d[d.method.isin(set(names.values()))]
    try:
        wide = d.pivot(index="method", columns=["gap", "protocol"], values="joint error cm")
    except ValueError as e:
        raise ValueError(f"recipe_table: a method scored twice on one gap and protocol ({e})") from None
    n = d.pivot(index="method", columns=["gap", "protocol"], values="placements")
    if wide.isna().any().any():
        bad = [(wide.index[i], *wide.columns[j]) for i, j in np.argwhere(wide.isna().to_numpy())]
        raise ValueError(f"recipe_table: no error for (method, gap, protocol) {bad[:3]}")
    if (n.nunique() > 1).any():
        raise ValueError("recipe_table: the models were scored on different placements")
    cells = [f"{g} {p} (n={int(n[(g, p)].iloc[0])})" for g, p in wide.columns]
    mean = wide.mean(axis=1)
    rng = {m: (min(mean[names[m, k]] for k in ks), max(mean[names[m, k]] for k in ks)) for m, ks in seeds.items()}
    # the same one change made on the default's recipe too, matched as recipe_changes words it (so only against
    # bases whose entry reads alike; the first such ablation): a verdict "helps there" names it
    on_default: dict = {}
    for m, c in (changes or {}).items():
        if m not in against and len(c) == 1 and m in seeds:
            on_default.setdefault(tuple(c), m)
    rows = []
    for (m, k), method in names.items():
        changed = (changes or {}).get(m, [])
        base = against.get(m, default)
        tried = on_default.get(tuple(changed), "") if base != default else ""
        lo, hi = rng[base]
        # verdicts are quoted in the book, whose typography curls an apostrophe: none in them
        if m == default:
            verdict = "the default recipe"
        elif len(changed) > 1:
            verdict = f"changes {len(changed)} entries: not judged"
        elif len(seeds[base]) < 2 or len(seeds[m]) < 2:
            verdict = f"one seed of {base if len(seeds[base]) < 2 else m}: too few to decide"
        elif rng[m][1] < lo:
            verdict = (f"below every seed of {base}: becomes the default" if base == default else
                       f"below every seed of {base}: helps there; on {default} see the same change" if tried else
                       f"below every seed of {base}: helps there (not yet tried on {default})")
        elif rng[m][0] > hi:
            verdict = f"above every seed of {base}"
        else:
            verdict = f"overlaps the seeds of {base}: no effect"
        rows.append({"model": m, "seed": k, **dict(zip(cells, wide.loc[method])), "mean cm": mean[method],
                     "changes": "; ".join(changed), "judged against": base if m != default else "",
                     "same change on the default": tried, "verdict": verdict})
    return pd.DataFrame(rows)


def recipe_summary(table: pd.DataFrame, default: str) -> str:
    """One paragraph from recipe_table: each recipe's range over its seeds and each ablation's verdict."""
    def span(t):
        lo, hi = t["mean cm"].min(), t["mean cm"].max()
        return (f"{lo:.3f} cm (1 seed)" if len(t) == 1 else f"{lo:.3f} to {hi:.3f} cm ({len(t)} seeds)")

    mine = table[table.model == default]
    others = table[table.model != default].groupby("model", sort=False)
    parts = [f"{m} {span(t)}: {t.verdict.iloc[0]}" for m, t in others]
    head = f"On the validation trials, over the long gaps and both protocols, {default} scores {span(mine)}"
    if not parts:
        return head + "; no ablation to compare."
    won = table[table.verdict.str.endswith("becomes the default")].model.unique()
    tail = (f" So the recipe of {' or '.join(won)} should replace {default}'s." if len(won) else
            f" So {default}'s recipe stays the default.")
    helps = table[table.verdict.str.contains("not yet tried")].groupby("model", sort=False)["judged against"].first()
    if len(helps):
        tail += (" " + "; ".join(f"{m} helps on the recipe of {b}" for m, b in helps.items()) +
                 f": the change is worth training on {default}'s recipe, with its seeds, before it may replace it.")
    tried = table[table.verdict.str.endswith("see the same change")].groupby("model", sort=False)
    for m, t in tried:
        b, other = t["judged against"].iloc[0], t["same change on the default"].iloc[0]
        tail += (f" {m} helps on the recipe of {b}; the same change on {default}'s recipe ({other}) reads: "
                 f"{table[table.model == other].verdict.iloc[0]}.")
    return head + "; " + "; ".join(parts) + "." + tail


FIT_BLOCKS = 6  # Table 24c's blocks per training: an even count, so one ends half way through the steps


def fit_curve(checkpoints: dict, blocks: int = FIT_BLOCKS, long_share: float = 0.75) -> pd.DataFrame:
    """Does a recipe lack optimiser steps or data? From the training histories alone (nothing is scored):
    checkpoints model -> {seed: checkpoint}. Per model, its steps cut into `blocks` equal blocks; per block, over
    its seeds, the mean training error (cm, the position loss's pos_cm) on the batches whose longest gap (g_hi)
    reaches long_share of the longest gap trained (a batch's gaps run from band x g_hi up), and the ratio to SLERP
    per protocol that the training's own validation (the validation trials) measured last by the block's end, at the
    longest gap it measures (the seeds' mean and range). A block without both (no long-gap batch, no validation yet)
    is left out for that seed."""
    rows = []
    for model, cks in checkpoints.items():
        hs = {seed: history_frame(ck) for seed, ck in cks.items()}
        for seed, h in hs.items():
            if h.empty or not {"step", "pos_cm", "g_hi"} <= set(h.columns):
                raise ValueError(f"fit_curve: {model} seed {seed} has no training history with pos_cm and g_hi")
        shared = set.intersection(*(set(h.columns) for h in hs.values()))
        first = next(iter(E.PROTOCOLS))
        gaps = [int(c.rsplit("_g", 1)[1]) for c in shared if c.startswith(f"val_{first}_g")]
        gap = max((g for g in gaps if all(f"val_{p}_g{g}" in shared for p in E.PROTOCOLS)), default=None)
        if gap is None:
            raise ValueError(f"fit_curve: {model}'s histories share no validated gap of both protocols")
        cols = [f"val_{p}_g{gap}" for p in E.PROTOCOLS]
        last = max(int(h.step.max()) for h in hs.values())
        every = max(1, -(-last // blocks))
        long_from = int(math.ceil(long_share * max(h.g_hi.max() for h in hs.values())))
        per_seed = []
        for seed, h in hs.items():
            h = h.assign(block=(h.step - 1) // every + 1)
            train = h[h.g_hi >= long_from].groupby("block").pos_cm.mean()
            # the validation measured last by the block's end (a block may hold none of its own)
            val = h.dropna(subset=cols).groupby("block")[cols].last().reindex(range(1, blocks + 1)).ffill()
            both = pd.concat([train.rename("train"), val], axis=1, join="inner").dropna()
            per_seed.append(both.assign(seed=seed))
        d = pd.concat(per_seed).reset_index(names="block")
        for b, g in d.groupby("block"):
            row = {"model": model, "block": int(b), "steps": min(int(b) * every, last),
                   "seeds": int(g.seed.nunique()), "long gaps from": long_from, "train cm, long gaps": g.train.mean(),
                   "val gap": gap}
            for p, c in zip(E.PROTOCOLS, cols):
                row.update({f"val {p}": g[c].mean(), f"val {p}, seed min": g[c].min(),
                            f"val {p}, seed max": g[c].max()})
            rows.append(row)
    columns = ["model", "block", "steps", "seeds", "long gaps from", "train cm, long gaps", "val gap",
               *(f"val {p}{x}" for p in E.PROTOCOLS for x in ("", ", seed min", ", seed max"))]
    return pd.DataFrame(rows, columns=columns)


def fit_summary(curve: pd.DataFrame, model: str) -> str:
    """One sentence from fit_curve for one model: how its training error on long gaps and its validation ratios
    move over the second half of its steps (from the block that ends at half its steps, or the one after)."""
    t = curve[curve.model == model].set_index("steps")
    if len(t) < 2:
        return f"{model}: {'one block' if len(t) else 'no block'} of steps with both errors, nothing to compare."
    since = t.index[t.index >= t.index.max() / 2].min()
    since = since if since < t.index.max() else t.index[-2]
    a, b = t.loc[since], t.iloc[-1]
    vals = [f"val {p}" for p in E.PROTOCOLS]
    moves = ", ".join(f"{c.removeprefix('val ')} {a[c]:.3f} to {b[c]:.3f}" for c in vals)
    gain = np.mean([b[c] / a[c] - 1 for c in vals])
    seeds = f"{int(b.seeds)} seed{'s' if b.seeds > 1 else ''}"
    tr = "train cm, long gaps"
    return (f"From step {since:,} to step {int(t.index.max()):,} ({seeds}), the training error of {model} on the "
            f"batches whose longest gap reaches {int(b['long gaps from'])} frames goes from {a[tr]:.2f} to "
            f"{b[tr]:.2f} cm ({b[tr] / a[tr] - 1:+.0%}); on the validation trials its ratio to SLERP at "
            f"{int(b['val gap'])} frames goes {moves} ({gain:+.0%} on average).")


# --- motion matching (humangen.matching): chosen on the validation trials ------------------------------------------

BLEND = "walk-mix + matching"
ROOT_FILLS = ("SLERP", BLEND)  # Table 24g's fills whose root path the ridge replaces
PART_METHODS = ("SLERP", "walk-mix", "motion matching", BLEND)  # Table 24f's fills, where the run has them
MATCH_KS = (4, 8, 16, 32)  # candidates averaged (8 was the largest of (4, 8) and every seed chose it: issue 19)
BLEND_WEIGHTS = (0.0, 0.25, 0.5, 0.75, 1.0)  # 0: the in-betweener alone, 1: matching alone


SETTINGS = ("ks", "weights", "pieces", "strengths", "reversal", "oracle_ks")


def _matching_entries(mix: dict) -> dict:
    m = (mix or {}).get("matching") or {}
    if set(m) - set(SETTINGS):
        raise ValueError(f"mix.matching: unknown entries {sorted(set(m) - set(SETTINGS))}; known: "
                         f"{', '.join(SETTINGS)}")
    return m


def match_settings(mix: dict) -> tuple[tuple[int, ...], tuple[float, ...]]:
    """(ks, weights) of the validation grid from a profile's `mix.matching` (`ks`, `weights`; MATCH_KS and
    BLEND_WEIGHTS where absent): the smoke profile searches a smaller grid."""
    m = _matching_entries(mix)
    for key in ("ks", "weights"):
        if key in m and not isinstance(m[key], (list, tuple)):
            raise ValueError(f"mix.matching.{key} must be a list, got {m[key]!r}")
    ks, weights = tuple(m.get("ks", MATCH_KS)), tuple(float(w) for w in m.get("weights", BLEND_WEIGHTS))
    if not ks or any(isinstance(k, bool) or not isinstance(k, int) or k < 1 for k in ks):
        raise ValueError(f"mix.matching.ks must be integers >= 1, got {list(ks)}")
    if not weights or any(not 0.0 <= w <= 1.0 for w in weights):
        raise ValueError(f"mix.matching.weights must lie in [0, 1], got {list(weights)}")
    return ks, weights


def oracle_settings(mix: dict) -> tuple[int, ...]:
    """Table 24e's oracle sizes from a profile's `mix.matching.oracle_ks` (ORACLE_KS where absent): the smoke
    profile bends fewer candidates."""
    return _oracle_ks(_matching_entries(mix).get("oracle_ks", ORACLE_KS), "mix.matching.oracle_ks")


def _oracle_ks(ks, what: str) -> tuple[int, ...]:
    """ks sorted, each once; anything but a non-empty list of integers >= 1 is an error naming `what`."""
    if not isinstance(ks, (list, tuple)) or not ks or any(isinstance(k, bool) or not isinstance(k, (int, np.integer))
                                                            or k < 1 for k in ks):
        raise ValueError(f"{what} must be a list of integers >= 1, got {ks!r}")
    return tuple(sorted({int(k) for k in ks}))


def match_database(view: Dataset) -> MotionDatabase:
    """The view's training trials (its validation trials excluded) and their mirror images, as matching's database."""
    return MotionDatabase([view.motions[t] for t in view.train_ids], view.spec.forward_axis,
                          names=list(view.train_ids))


def blend_name(k: int, w: float) -> str:
    return f"matching k={k}" if w == 1.0 else f"blend k={k} w={w:g}"


def match_grid(inbetween: dict, db: MotionDatabase, name: str, ks=MATCH_KS, weights=BLEND_WEIGHTS) -> dict:
    """protocol -> {method: fill} over the grid: SLERP, the in-betweener (inbetween[protocol], named `name`), and
    for every k matching alone and its blends with the in-betweener at every weight strictly inside (0, 1)."""
    out = {}
    for p, f in inbetween.items():
        first = Memo(f)
        methods = {"SLERP": fill_slerp, name: first}
        for k in ks:
            second = Memo(MatchFill(db, k=k))
            for w in weights:
                if w == 1.0:
                    methods[blend_name(k, w)] = second
                elif w > 0:
                    methods[blend_name(k, w)] = BlendFill(first, second, [(1.0, w)])
        out[p] = methods
    return out


def _mean_cm(d: pd.DataFrame) -> pd.Series:
    """(gap,) mean joint position error: the mean of each protocol's mean (both weigh alike, though keyframes places
    more gaps)."""
    return d.groupby(["gap", "protocol"])["pos_cm"].mean().groupby("gap").mean()


# the evidence beside a choice: each option against its stage's plain one (the in-betweener alone, the root as the
# blend has it, the gap whole) on the same validation placements, with the verdict rules of the report's goals
# (humangen.summaries: the interval's far end, enough placements of each protocol and enough trials). The choice
# itself stays the lowest mean error: this says how far the validation trials back it. It is optimistic: the
# placements that chose the option also score it (their trials are resampled, as every interval of the report).
LOWER, HIGHER, UNDECIDED, PLAIN = "lower", "higher", "undecided", "plain"


def _two_protocol_of_sums(vk, bk, nk, vc, bc, nc, axis=-1):
    """_mean_cm's statistic from sums (of v and b over keyframes placements, their count, the same over context
    ones): the mean over both protocols of each one's mean, of v over b (a protocol a resample misses counts as
    the other's)."""
    nk, nc = nk.sum(axis=axis), nc.sum(axis=axis)

    def both(k, c):
        mk = np.divide(k.sum(axis=axis), nk, out=np.full(np.shape(nk), np.nan), where=nk > 0)
        mc = np.divide(c.sum(axis=axis), nc, out=np.full(np.shape(nc), np.nan), where=nc > 0)
        return np.where(nk == 0, mc, np.where(nc == 0, mk, (mk + mc) / 2))
    return both(vk, vc) / both(bk, bc)


def _protocol_parts(v, b, kf) -> tuple:
    """_two_protocol_of_sums' per-placement parts; kf is 1 on keyframes placements, 0 on context ones."""
    return v * kf, b * kf, kf, v * (1 - kf), b * (1 - kf), 1 - kf


def _evidence(rows: pd.DataFrame, option: str, plain: str, n_boot: int, seed: int) -> pd.DataFrame:
    """Per gap: option / plain (_mean_cm's ratio), its paired percentile-bootstrap interval over the trials whose
    placements both scored (summaries.trial_interval, seeded), n placements (both protocols), trials, and the
    verdict: `lower` when the interval's upper end is below 1, `higher` when its lower end is above, else
    `undecided` (a NaN interval too); `too few` (with n and trials, both protocols together) when a protocol has
    fewer placements or trials than the goals' minimum (they count each protocol's alone); `plain` for the plain
    option itself."""
    from .. import summaries as S

    keys = ["protocol", "trial", "a", "gap"]
    a = rows[rows.method == option].set_index(keys)["pos_cm"]
    b = rows[rows.method == plain].set_index(keys)["pos_cm"]
    # in the placements' order, so the resamples (and the interval) do not depend on the rows' order
    j = pd.concat([a.rename("opt"), b.rename("plain")], axis=1, join="inner").dropna().sort_index().reset_index()
    out = []
    for gap, d in j.groupby("gap"):
        v, w = d["opt"].to_numpy(float), d["plain"].to_numpy(float)
        kf = (d["protocol"] == "keyframes").to_numpy(float)
        lo, hi = S.trial_interval(_protocol_parts(v, w, kf), d["trial"].to_numpy(), _two_protocol_of_sums, n_boot,
                                  seed)
        n, trials = len(d), d["trial"].nunique()
        # each protocol on its own must have the goals' placements and trials (a protocol the rows lack has none):
        # a resample then seldom misses every trial of one protocol, which would leave the other's ratio alone
        by = d.groupby("protocol")
        least, fewest = by.size().min(), by["trial"].nunique().min()
        if option == plain:
            verdict = PLAIN
        elif least < S.MIN_PLACEMENTS or d["protocol"].nunique() < len(E.PROTOCOLS) or fewest < S.MIN_TRIALS:
            verdict = S.shown(S.TOO_FEW, {"n": n, "trials": trials})
        else:
            verdict = LOWER if hi < 1 else HIGHER if lo > 1 else UNDECIDED
        out.append({"gap": gap, "lo": lo, "hi": hi, "trials": trials, "evidence": verdict})
    return pd.DataFrame(out, columns=["gap", "lo", "hi", "trials", "evidence"])


def _with_evidence(t: pd.DataFrame, rows: pd.DataFrame, name_of, value: str, plain: str, n_boot: int,
                   seed: int) -> pd.DataFrame:
    """t (one row per gap and value of column `value`) with _evidence's columns of name_of(value) against plain."""
    ev = [_evidence(rows, name_of(v), plain, n_boot, seed).assign(**{value: v}) for v in t[value].unique()]
    return t.merge(pd.concat(ev, ignore_index=True), on=["gap", value], how="left")


def blend_choice(rows: pd.DataFrame, name: str, ks=MATCH_KS, weights=BLEND_WEIGHTS, n_boot: int = 1000,
                 seed: int = 0):
    """From match_grid's evaluation rows on the validation trials: per gap the weight with the lowest mean joint
    position error (_mean_cm) for each k, and the k whose chosen weights give the lowest mean ratio to SLERP over
    the gaps. Returns (table, k, blend table [(gap s, weight)]): the table has per gap and k every weight's mean
    error and ratio, n placements (both protocols), its error over the in-betweener's alone (`/ model`) with
    _evidence's interval, trials and verdict (n_boot resamples, seeded), and which weight was chosen."""
    slerp = _mean_cm(rows[rows.method == "SLERP"])
    secs = rows.groupby("gap")["gap_s"].first()
    n = rows[rows.method == "SLERP"].groupby("gap").size()
    parts = []
    for k in ks:
        for w in weights:
            m = name if w == 0 else blend_name(k, w)
            e = _mean_cm(rows[rows.method == m])
            parts.append(pd.DataFrame({"gap": e.index, "gap_s": secs[e.index].values, "k": k, "weight": w,
                                       "n": n[e.index].values, "SLERP cm": slerp[e.index].values,
                                       "cm": e.values, "ratio": (e / slerp[e.index]).values}))
    t = pd.concat(parts, ignore_index=True)
    alone = _mean_cm(rows[rows.method == name])
    t["/ model"] = t["cm"] / t["gap"].map(alone)
    t = pd.concat([_with_evidence(t[t.k == k], rows, lambda w, k=k: name if w == 0 else blend_name(k, w), "weight",
                                  name, n_boot, seed) for k in ks], ignore_index=True)
    best = t.loc[t.groupby(["k", "gap"])["cm"].idxmin()]
    k = int(best.groupby("k")["ratio"].mean().idxmin())
    t["chosen"] = False
    t.loc[best[best.k == k].index, "chosen"] = True
    chosen = t[t.chosen].sort_values("gap")
    return t, k, [(float(s), float(w)) for s, w in zip(chosen.gap_s, chosen.weight)]


# the root path's weight toward the keyframes' straight line, chosen per gap after k and the blend table (a second
# stage: the grid then costs one blend's fills, shared through Memo, not k x weights x root weights of them)
ROOT_WEIGHTS = (0.0, 0.5, 1.0)


def root_name(r: float) -> str:
    return BLEND if r == 0 else f"{BLEND}, root {r:g} straight"


def root_grid(inbetween: dict, match: MatchFill, table, weights=ROOT_WEIGHTS) -> dict:
    """protocol -> {method: fill}: SLERP and the blend (inbetween[protocol] with matching by `table`) with its root
    path lerped toward the keyframes' straight line by each weight (root_name; 0: the blend as it is)."""
    out = {}
    for p, f in inbetween.items():
        first, second = Memo(f), Memo(match)
        out[p] = {"SLERP": fill_slerp}
        for r in weights:
            out[p][root_name(r)] = BlendFill(first, second, table, root_table=[(1.0, r)] if r else ())
    return out


def _per_gap_choice(rows: pd.DataFrame, values, name_of, column: str, n_boot: int = 1000,
                    seed: int = 0) -> tuple[pd.DataFrame, list]:
    """Per gap the value (named name_of(value) in the rows) with the lowest mean joint position error (_mean_cm):
    (table of every value's mean error, ratio to SLERP and to the blend as it is, n placements (both protocols),
    _evidence's interval, trials and verdict against the blend as it is, which was chosen; [(gap s, chosen
    value)])."""
    slerp, plain = _mean_cm(rows[rows.method == "SLERP"]), _mean_cm(rows[rows.method == BLEND])
    secs = rows.groupby("gap")["gap_s"].first()
    n = rows[rows.method == "SLERP"].groupby("gap").size()
    parts = []
    for v in values:
        e = _mean_cm(rows[rows.method == name_of(v)])
        parts.append(pd.DataFrame({"gap": e.index, "gap_s": secs[e.index].values, column: v,
                                   "n": n[e.index].values, "SLERP cm": slerp[e.index].values, "cm": e.values,
                                   "ratio": (e / slerp[e.index]).values,
                                   "/ blend": (e / plain[e.index]).values}))
    t = _with_evidence(pd.concat(parts, ignore_index=True), rows, name_of, column, BLEND, n_boot, seed)
    t["chosen"] = False
    t.loc[t.groupby("gap")["cm"].idxmin(), "chosen"] = True
    chosen = t[t.chosen].sort_values("gap")
    return t, [(float(s), v) for s, v in zip(chosen.gap_s, chosen[column])]


def root_choice(rows: pd.DataFrame, weights=ROOT_WEIGHTS, n_boot: int = 1000, seed: int = 0):
    """From root_grid's evaluation rows on the validation trials: per gap the root weight with the lowest mean joint
    position error (_mean_cm). Returns (table, root table [(gap s, weight)]): per gap every weight's mean error, its
    ratio to SLERP and to the blend as it is, n placements (both protocols), the evidence against the blend as it
    is (_evidence) and which was chosen. Between the gaps scored, BlendFill interpolates the weight in log gap
    length, as it does the blend table's."""
    t, chosen = _per_gap_choice(rows, weights, root_name, "root weight", n_boot, seed)
    return t, [(s, float(r)) for s, r in chosen]


# coarse to fine, a third stage after the blend and root tables, on the same validation placements: how many
# pieces a long gap (a second and longer) is cut into (1: not cut); a profile's mix.matching.pieces replaces it
SPLIT_PIECES = (1, 2, 4, 8)


def split_settings(mix: dict) -> tuple[int, ...]:
    """The pieces of the split stage's validation grid (the profile's `mix.matching.pieces`, else SPLIT_PIECES);
    1 (not cut) is always among them."""
    pieces = _matching_entries(mix).get("pieces", SPLIT_PIECES)
    if not isinstance(pieces, (list, tuple)):
        raise ValueError(f"mix.matching.pieces must be a list of integers >= 1, got {pieces!r}")
    pieces = tuple(pieces)
    if not pieces or any(isinstance(p, bool) or not isinstance(p, int) or p < 1 for p in pieces):
        raise ValueError(f"mix.matching.pieces must be integers >= 1, got {list(pieces)}")
    return tuple(sorted({1, *pieces}))


def split_name(p: int) -> str:
    return BLEND if p == 1 else f"{BLEND}, {p} pieces"


def split_grid(inbetween: dict, match: MatchFill, table, root_table=(), pieces=SPLIT_PIECES) -> dict:
    """protocol -> {method: fill}: SLERP and the blend (by both tables) with every long gap cut into each number of
    pieces (split_name; 1: the blend as it is)."""
    out = {}
    for p, f in inbetween.items():
        blend = BlendFill(Memo(f), Memo(match), table, root_table=root_table)
        out[p] = {"SLERP": fill_slerp}
        for n in sorted({1, *pieces}):
            out[p][split_name(n)] = Memo(blend) if n == 1 else SplitFill(blend, [(1e-3, n)])
    return out


def split_choice(rows: pd.DataFrame, pieces=SPLIT_PIECES, n_boot: int = 1000, seed: int = 0):
    """From split_grid's evaluation rows (long gaps only) on the validation trials: per gap the pieces with the
    lowest mean joint position error (_mean_cm). Returns (table as root_choice's, split table [(gap s, pieces)]):
    SplitFill leaves a gap shorter than the table's first (a gap not scored here) whole."""
    t, chosen = _per_gap_choice(rows, sorted({1, *pieces}), split_name, "pieces", n_boot, seed)
    return t, [(s, int(n)) for s, n in chosen]


# a fourth stage after the split, on the same validation placements: the blend checked against its own mirror image
# and pulled toward SLERP where the two disagree (humangen.agreement), the strength chosen per gap; a profile's
# mix.matching.strengths replaces the grid
def agreement_settings(mix: dict) -> tuple[float, ...]:
    """The pulls toward SLERP of the agreement stage's validation grid (the profile's `mix.matching.strengths`,
    else agreement.STRENGTHS), each on the mean of the blend and its mirror image; 0 (the mean alone) is always
    among them, and the blend as it is is always an option beside them."""
    from ..agreement import STRENGTHS

    return _number_grid(mix, "strengths", STRENGTHS, np.inf, "numbers >= 0")


def _number_grid(mix: dict, key: str, default, top: float, what: str) -> tuple[float, ...]:
    """The profile's `mix.matching.<key>` (else default): finite numbers in [0, top], with 0 added, sorted."""
    values = _matching_entries(mix).get(key, default)
    if not isinstance(values, (list, tuple)) or any(
            isinstance(v, (bool, str)) or not isinstance(v, (int, float)) or not np.isfinite(v) or not 0 <= v <= top
            for v in values):
        raise ValueError(f"mix.matching.{key} must be a list of {what}, got {values!r}")
    return tuple(sorted({0.0, *map(float, values)}))


TIE = 1e-9  # relative: an option of a stage that costs a second fill this close to the blend as it is ties it


def _plain_on_tie(t: pd.DataFrame, column: str, plain) -> None:
    """Where _per_gap_choice's chosen option only ties (within TIE) the option `plain` of `column`, choose plain:
    every other one costs a second fill (the float noise of a fill that is symmetric already is no gain)."""
    for _, d in t.groupby("gap"):
        base = d[d[column] == plain]
        if not base.empty and d.loc[d.chosen, "cm"].iloc[0] >= base["cm"].iloc[0] * (1 - TIE):
            t.loc[d.index, "chosen"] = t.loc[d.index, column] == plain


def agreement_label(m: float, s: float) -> str:
    """The option of mirror weight m and strength s, as the tables name it."""
    return "as it is" if m == s == 0 else "mirror mean" + (f", pull {s:g}" if s else "")


def agreement_options(strengths=None) -> dict:
    """option label -> (mirror weight, strength): the blend as it is, then the mean of it and its mirror image
    pulled toward SLERP by each strength (0: not pulled; None: agreement.STRENGTHS)."""
    from ..agreement import STRENGTHS

    pairs = [(0.0, 0.0)] + [(0.5, s) for s in sorted({0.0, *map(float, STRENGTHS if strengths is None else
                                                                     strengths)})]
    return {agreement_label(m, s): (m, s) for m, s in pairs}


def agreement_name(option: str) -> str:
    return BLEND if option == "as it is" else f"{BLEND}, {option}"


def _shipped_blend(f, match: MatchFill, table, root_table=(), split_table=()):
    blend = BlendFill(f, match, table, root_table=root_table)
    return SplitFill(blend, split_table) if any(n > 1 for _, n in split_table) else blend  # none cut: the blend's


def agreement_grid(inbetween: dict, match: MatchFill, table, root_table=(), split_table=(),
                   strengths=None) -> dict:
    """protocol -> {method: fill}: SLERP and the blend (by the three tables) with every agreement_options option
    (agreement_name), the options sharing one pair of fills."""
    from ..agreement import AgreementFill, MirrorPair

    out = {}
    for p, f in inbetween.items():
        plain = Memo(_shipped_blend(f, Memo(match), table, root_table, split_table))
        pair = MirrorPair(plain)
        out[p] = {"SLERP": fill_slerp}
        for option, (m, s) in agreement_options(strengths).items():
            out[p][agreement_name(option)] = plain if m == s == 0 else AgreementFill(plain, [(1.0, m, s)],
                                                                                     pair=pair)
    return out


def agreement_choice(rows: pd.DataFrame, strengths=None, n_boot: int = 1000, seed: int = 0):
    """From agreement_grid's evaluation rows on the validation trials: per gap the option with the lowest mean
    joint position error (_mean_cm), the blend as it is where none is lower by more than TIE. Returns (table as
    root_choice's, with each option's mirror weight and strength; agreement table [(gap s, mirror weight,
    strength)])."""
    options = agreement_options(strengths)
    t, _ = _per_gap_choice(rows, list(options), agreement_name, "option", n_boot, seed)
    _plain_on_tie(t, "option", "as it is")  # a blend mirror-symmetric already (matching alone) only ties
    at = t.columns.get_loc("option") + 1
    t.insert(at, "mirror weight", t["option"].map(lambda o: options[o][0]))
    t.insert(at + 1, "strength", t["option"].map(lambda o: options[o][1]))
    chosen = t[t.chosen].sort_values("gap")
    return t, [(float(s), *options[o]) for s, o in zip(chosen.gap_s, chosen.option)]


# a fifth stage after the mirror check, on the same validation placements: the in-betweener inside the blend averaged
# with its answer for the motion played backwards (humangen.reversal), the weight chosen per gap; a profile's
# mix.matching.reversal replaces the grid
def reversal_settings(mix: dict) -> tuple[float, ...]:
    """The weights toward the reversed answer of the reversal stage's grid (the profile's `mix.matching.reversal`,
    else reversal.WEIGHTS); 0 (the blend as it is) is always among them."""
    from ..reversal import WEIGHTS

    return _number_grid(mix, "reversal", WEIGHTS, 0.5, "numbers in [0, 0.5]")


def reversal_name(w: float) -> str:
    return BLEND if w == 0 else f"{BLEND}, reversed {w:g}"


def reversal_grid(inbetween: dict, match: MatchFill, choice: "BlendChoice", weights=None) -> dict:
    """protocol -> {method: fill}: SLERP and the blend of choice (its four tables) with the in-betweener inside it
    moved toward its reversed answer by each weight at every length, cut pieces included (reversal_name; 0: the
    blend as it is), the options sharing one matching fill: each option is what reversed_blend ships for a gap
    whose entry is that weight."""
    from ..reversal import ReversalFill

    out = {}
    for p, f in inbetween.items():
        second = Memo(match)
        out[p] = {"SLERP": fill_slerp}
        for w in weights or reversal_settings({}):
            out[p][reversal_name(w)] = _checked_blend(f if w == 0 else ReversalFill(f, w), second, choice.blend,
                                                      choice.root_table, choice.split_table, choice.agreement_table)
    return out


def reversal_choice(rows: pd.DataFrame, weights=None, n_boot: int = 1000, seed: int = 0):
    """From reversal_grid's evaluation rows on the validation trials: per gap the weight with the lowest mean joint
    position error (_mean_cm), the blend as it is where none is lower by more than TIE (each other weight costs a
    second fill of the in-betweener). Returns (table as root_choice's; reversal table [(gap s, weight)]: per gap
    length the option to ship, the nearest entry's, reversal.PerGap)."""
    weights = weights or reversal_settings({})
    t, _ = _per_gap_choice(rows, list(weights), reversal_name, "reversal weight", n_boot, seed)
    _plain_on_tie(t, "reversal weight", 0.0)
    chosen = t[t.chosen].sort_values("gap")
    return t, [(float(s), float(w)) for s, w in zip(chosen.gap_s, chosen["reversal weight"])]


@dataclasses.dataclass
class BlendChoice:
    """What the validation stages chose for one model (k, and the blend, root, split, agreement and reversal
    tables), with each stage's table (Tables 26a-26e; None for a stage not run)."""

    k: int
    blend: list
    root_table: list
    split_table: list
    agreement_table: list = dataclasses.field(default_factory=list)
    match_val: pd.DataFrame | None = None
    root_val: pd.DataFrame | None = None
    split_val: pd.DataFrame | None = None
    agree_val: pd.DataFrame | None = None
    reversal_table: list = dataclasses.field(default_factory=list)
    reversal_val: pd.DataFrame | None = None


def _stage_rows(view: Dataset, grid: dict, gaps, evaluate, stride_scale: float) -> pd.DataFrame:
    """A stage's validation rows: every protocol's grid (protocol -> {method: fill}) scored on the view."""
    return pd.concat([evaluate(view, grid[p], gaps, p, stride_scale) for p in E.PROTOCOLS], ignore_index=True)


def choose_blend(view: Dataset, inbetween: dict, db: MotionDatabase, gaps, evaluate, mix: dict, stride_scale: float,
                 n_boot: int, seed: int) -> BlendChoice:
    """The first three stages for the in-betweener `inbetween` (protocol -> fill) on the view's validation trials,
    one after the other on the same placements (evaluate(view, methods, gaps, protocol, stride_scale), e.g. the
    notebook's run.evaluate): k and the blend weight per gap (blend_choice), the root weight per gap (root_choice),
    then the pieces per long gap, a second and longer (split_choice); the grids from the profile's `mix`."""
    def rows(grid, at):
        return _stage_rows(view, grid, at, evaluate, stride_scale)

    fps = view.motions[view.test_ids[0]].fps
    long_gaps = [g for g in gaps if g >= fps]
    ks, weights = match_settings(mix)
    match_val, k, blend = blend_choice(rows(match_grid(inbetween, db, "walk-mix", ks, weights), gaps), "walk-mix",
                                       ks, weights, n_boot, seed)
    root_val, root_table = root_choice(rows(root_grid(inbetween, MatchFill(db, k=k), blend), gaps), n_boot=n_boot,
                                       seed=seed)
    pieces = split_settings(mix)
    split_val, split_table = split_choice(rows(split_grid(inbetween, MatchFill(db, k=k), blend, root_table, pieces),
                                               long_gaps), pieces, n_boot, seed)
    return BlendChoice(k, blend, root_table, split_table, match_val=match_val, root_val=root_val,
                       split_val=split_val)


def choose_agreement(view: Dataset, inbetween: dict, db: MotionDatabase, choice: BlendChoice, gaps, evaluate,
                     mix: dict, stride_scale: float, n_boot: int, seed: int) -> BlendChoice:
    """The fourth stage after choose_blend's three (agreement_choice, on the same placements): `choice` with its
    agreement table and Table 26d."""
    strengths = agreement_settings(mix)
    grid = agreement_grid(inbetween, MatchFill(db, k=choice.k), choice.blend, choice.root_table, choice.split_table,
                          strengths)
    agree_val, table = agreement_choice(_stage_rows(view, grid, gaps, evaluate, stride_scale), strengths, n_boot, seed)
    return dataclasses.replace(choice, agreement_table=table, agree_val=agree_val)


def choose_reversal(view: Dataset, inbetween: dict, db: MotionDatabase, choice: BlendChoice, gaps, evaluate,
                    mix: dict, stride_scale: float, n_boot: int, seed: int) -> BlendChoice:
    """The fifth stage after choose_agreement's (reversal_choice, on the same placements): `choice` with its
    reversal table and Table 26e."""
    weights = reversal_settings(mix)
    grid = reversal_grid(inbetween, MatchFill(db, k=choice.k), choice, weights)
    reversal_val, table = reversal_choice(_stage_rows(view, grid, gaps, evaluate, stride_scale), weights, n_boot,
                                          seed)
    return dataclasses.replace(choice, reversal_table=table, reversal_val=reversal_val)


def seed_choices(choices: dict) -> pd.DataFrame:
    """choices: seed -> BlendChoice. One row per seed and gap of its blend table: k, the blend weight (0: the
    in-betweener alone, 1: matching alone), the root weight, the pieces (1: whole), the mirror check's option
    (agreement_options' label) and the weight toward the reversed answer its tables hold at that gap, with each
    stage's error over its plain option there on the validation placements (NaN where the stage did not score that
    gap, or its table is not at hand)."""
    def entry(table, g, default):
        return next((v for gg, *v in table if np.isclose(gg, g)), default)

    def ratio(t, col, g):
        if t is None:
            return np.nan
        r = t[t.chosen & np.isclose(t.gap_s, g)]
        return float(r[col].iloc[0]) if len(r) else np.nan

    out = []
    for s, c in choices.items():
        for g, w in c.blend:
            option = agreement_label(*entry(c.agreement_table, g, (0.0, 0.0)))
            out.append({"seed": s, "gap_s": g, "k": c.k, "blend weight": w,
                        "/ model": ratio(c.match_val, "/ model", g),
                        "root weight": entry(c.root_table, g, [0.0])[0],
                        "root / blend": ratio(c.root_val, "/ blend", g),
                        "pieces": int(entry(c.split_table, g, [1])[0]),
                        "pieces / blend": ratio(c.split_val, "/ blend", g),
                        "mirror check": option, "mirror / blend": ratio(c.agree_val, "/ blend", g),
                        "reversal weight": entry(c.reversal_table, g, [0.0])[0],
                        "reversed / blend": ratio(c.reversal_val, "/ blend", g)})
    return pd.DataFrame(out)


def _checked_blend(f, match, table, root_table=(), split_table=(), agreement_table=()):
    from ..agreement import AgreementFill

    shipped = _shipped_blend(f, match, table, root_table, split_table)  # a table that cuts nothing: not cut
    if any(m > 0 or s > 0 for _, m, s in agreement_table):  # one that checks nothing: the blend's rows, reused
        shipped = AgreementFill(shipped, agreement_table)
    return shipped


def reversed_blend(f, match, table, root_table=(), split_table=(), agreement_table=(), reversal_table=()):
    """The checked blend around the in-betweener f, and per gap the option of the reversal table (reversal.PerGap:
    the blend around ReversalFill(f, w) where its entry is w > 0); a table that reverses nothing: the blend as it
    is. `humangen inpaint` builds the same."""
    from ..reversal import PerGap, ReversalFill

    plain = _checked_blend(f, match, table, root_table, split_table, agreement_table)
    weights = sorted({w for _, w in reversal_table if w > 0})
    if not weights:
        return plain
    return PerGap({0.0: plain, **{w: _checked_blend(ReversalFill(f, w), match, table, root_table, split_table,
                                                    agreement_table) for w in weights}}, reversal_table)


def blend_methods(inbetween: dict, match: MatchFill, table, with_matching: bool = True, root_table=(),
                  split_table=(), agreement_table=(), reversal_table=()) -> dict:
    """protocol -> {method: fill} for the test split: SLERP, the in-betweener (inbetween[protocol]) blended with
    matching by the tables chosen on validation ("walk-mix + matching": the blend table, then the root table, its
    long gaps then cut by the split table, then checked against its mirror image by the agreement table, and per gap
    the in-betweener inside it averaged with its reversed answer or not by the reversal table: reversed_blend), and
    matching alone ("motion matching")."""
    out = {}
    for p, f in inbetween.items():
        second = Memo(match)
        out[p] = {"SLERP": fill_slerp, BLEND: reversed_blend(f, second, table, root_table, split_table,
                                                             agreement_table, reversal_table)}
        if with_matching:
            out[p]["motion matching"] = second
    return out


def matching_comparison(walkmix: pd.DataFrame, per_seed: dict) -> pd.DataFrame:
    """Per protocol, test set and gap: the walk-mix model's ratio to SLERP (walkmix: tables.mix_ratios rows of
    model "walk-mix"), the blend's (the shipped seed's, its interval, and its range over per_seed: seed ->
    mix_ratios rows of the blend, the shipped seed first, which also holds matching alone) and matching alone's,
    with n placements and trials."""
    keys = ["protocol", "test set", "gap"]
    first = per_seed[next(iter(per_seed))]
    base = walkmix[walkmix.model == "walk-mix"].set_index(keys)
    blend = first[first.model == BLEND].set_index(keys)
    alone = first[first.model == "motion matching"].set_index(keys)
    seeds = pd.concat([r[r.model == BLEND].set_index(keys)["ratio"].rename(s) for s, r in per_seed.items()], axis=1)
    out = pd.DataFrame({"gap_s": blend["gap_s"], "n": blend["n"], "trials": blend["trials"],
                        "SLERP cm": blend["SLERP cm"], "walk-mix": base["ratio"].reindex(blend.index),
                        BLEND: blend["ratio"], "lo": blend["lo"], "hi": blend["hi"],
                        "seed min": seeds.min(axis=1), "seed max": seeds.max(axis=1), "seeds": seeds.count(axis=1),
                        "motion matching": alone["ratio"].reindex(blend.index)})
    out["blend / walk-mix"] = out[BLEND] / out["walk-mix"]
    return out.reset_index()


def _evidence_sentence(staged) -> str:
    """How many of the choices that change the fill (staged: [(what, chosen rows, ratio column)]) their validation
    intervals back, and the others with their numbers."""
    def trials(r):
        return "?" if pd.isna(r.trials) else int(r.trials)

    weak = [f"the {what} at {r.gap_s:.3g} s ({r[col]:.3f}x its plain option, interval {r.lo:.3f} to {r.hi:.3f}, "
            f"n={int(r.n)}, {trials(r)} trials: {str(r.evidence).split(' (')[0]})"  # too few's n: already there
            for what, t, col in staged for _, r in t.sort_values("gap").iterrows() if r.evidence != LOWER]
    strong = sum(int((t.evidence == LOWER).sum()) for _, t, _ in staged)
    total = sum(len(t) for _, t, _ in staged)
    if not total:
        return "No choice changes the fill, so there is no evidence to weigh."
    head = ("Each choice that changes the fill is the lowest mean on the validation placements; against its stage's "
            "plain option (the in-betweener alone, the root path as the blend has it, the gap whole, the blend "
            "unchecked, the in-betweener unreversed) ")
    if not weak:
        return head + (f"all {total} lie" if total > 1 else "it lies") + " lower by the interval's upper end."
    return head + f"{strong} of those {total} {'lies' if strong == 1 else 'lie'} lower by the interval's upper end; " \
        "not backed: " + "; ".join(weak) + "."


def _at_the_other(rest: int, what: str) -> str:
    """A stage sentence's tail for the gaps its choice leaves as they are (none: nothing)."""
    return f"; at the other {rest} gap{'' if rest == 1 else 's'} {what}" if rest else ""


def matching_summary(compare: pd.DataFrame, goal: pd.DataFrame, val: pd.DataFrame, k: int,
                     root_val: pd.DataFrame | None = None, split_val: pd.DataFrame | None = None,
                     agree_val: pd.DataFrame | None = None, reversal_val: pd.DataFrame | None = None) -> str:
    """A paragraph from Tables 26a-28: what was chosen on validation, and what the test split says."""
    chosen = val[val.chosen].sort_values("gap")
    picks = ", ".join(f"{r.gap_s:.3g} s: {r.weight:g}" for r in chosen.itertuples())
    cells = compare[compare["test set"] != "CMU"].dropna(subset=["blend / walk-mix"])  # CMU pools CMU 08 and 09
    c = cells.groupby("gap_s")[["walk-mix", BLEND, "motion matching", "blend / walk-mix"]].mean()
    # a k at the grid's edge says the grid may be too small: (4, 8) had every seed at 8
    ks = sorted(int(v) for v in val.k.unique()) if "k" in val else [k]
    edge = ("" if min(ks) < k < max(ks) else
            "; the largest the grid holds, so a larger k might score lower" if k == max(ks) else
            "; the smallest the grid holds, so a smaller k might score lower")
    grid = f" (grid: {', '.join(map(str, ks))}{edge})" if len(ks) > 1 and k in ks else ""
    lines = [f"Chosen on the validation trials: k = {k} candidates{grid}, blend weight per gap {picks} (0: the "
             f"in-betweener alone, 1: matching alone)."]
    staged = [("blend weight", chosen[chosen.weight > 0], "/ model")]
    if split_val is not None:
        staged.append(("pieces", split_val[split_val.chosen & (split_val.pieces > 1)], "/ blend"))
    if agree_val is not None:
        staged.append(("mirror check", agree_val[agree_val.chosen & (agree_val.option != "as it is")], "/ blend"))
    if reversal_val is not None:
        staged.append(("reversal weight", reversal_val[reversal_val.chosen & (reversal_val["reversal weight"] > 0)],
                       "/ blend"))
    if root_val is not None:
        staged.insert(1, ("root weight", root_val[root_val.chosen & (root_val["root weight"] > 0)], "/ blend"))
        rc = root_val[root_val.chosen].sort_values("gap")
        pulled = rc[rc["root weight"] > 0]
        if pulled.empty:
            lines.append("No weight toward the keyframes' straight line lowered the blend's validation error at any "
                         "gap, so its root path stays as it is.")
        else:
            rest = len(rc) - len(pulled)
            lines.append("Then the blend's horizontal root path is pulled toward the keyframes' straight line by " +
                         ", ".join(f"{r['root weight']:g} at {r['gap_s']:.3g} s ({r['/ blend']:.3f}x the blend's own "
                                   f"validation error)" for _, r in pulled.iterrows()) +
                         _at_the_other(rest, "it stays as it is") + ".")
    if split_val is not None:
        sc = split_val[split_val.chosen].sort_values("gap")
        cut = sc[sc.pieces > 1]
        if cut.empty:
            lines.append("Cutting a long gap into pieces (coarse to fine) lowered the blend's validation error at no "
                         "gap, so every gap stays whole.")
        else:
            rest = len(sc) - len(cut)
            lines.append("Then, coarse to fine, the blend's frames at evenly spaced points become keyframes and the "
                         "blend fills the pieces between them: " +
                         ", ".join(f"{int(r.pieces)} pieces at {r.gap_s:.3g} s ({r['/ blend']:.3f}x the blend's own "
                                   f"validation error, n={int(r.n)})" for _, r in cut.iterrows()) +
                         (f"; {rest} of the {len(sc)} long gaps scored {'stays' if rest == 1 else 'stay'} whole"
                          if rest else "") +
                         "; gaps shorter than the shortest scored stay whole.")
    if agree_val is not None:
        ac = agree_val[agree_val.chosen].sort_values("gap")
        on = ac[ac.option != "as it is"]
        if on.empty:
            lines.append("Checking the blend against its mirror image (their mean, or that mean pulled toward SLERP "
                         "where they disagree) lowered its validation error at no gap, so the blend stays as it is "
                         "and no second fill is computed.")
        else:
            rest = len(ac) - len(on)
            lines.append("Then the blend is checked against its mirror image: " +
                         ", ".join(f"{r.option} at {r.gap_s:.3g} s ({r['/ blend']:.3f}x the blend's own validation "
                                   f"error)" for _, r in on.iterrows()) +
                         _at_the_other(rest, "the blend as it is") +
                         "; where it is on, it doubles the fill's work.")
    if reversal_val is not None:
        rv = reversal_val[reversal_val.chosen].sort_values("gap")
        on = rv[rv["reversal weight"] > 0]
        if on.empty:
            lines.append("Averaging the in-betweener inside the blend with its answer for the motion played backwards "
                         "lowered the validation error at no gap, so no reversed fill is computed.")
        else:
            rest = len(rv) - len(on)
            lines.append("Last, the in-betweener inside the blend is moved toward its answer for the motion played "
                         "backwards: " +
                         ", ".join(f"by {r['reversal weight']:g} at {r.gap_s:.3g} s ({r['/ blend']:.3f}x the "
                                   f"blend's own validation error)" for _, r in on.iterrows()) +
                         _at_the_other(rest, "it stays as it is") +
                         "; each gap takes the option of the nearest length scored, its cut pieces included.")
    lines.append(_evidence_sentence(staged))
    lines.append("On the test split, the mean over protocols and test sets (CMU 08, CMU 09, Bandai) of each ratio to "
                 "SLERP: " + "; ".join(
        f"{s:.3g} s: walk-mix {r['walk-mix']:.3f}, blend {r[BLEND]:.3f}, matching alone {r['motion matching']:.3f}"
        for s, r in c.iterrows()) + ".")
    worse = cells[cells["blend / walk-mix"] > 1]
    above = "; ".join(f"{r['test set']} {r.protocol} {r.gap_s:.3g} s {r['blend / walk-mix']:.3f}x (n={int(r.n)}, "
                      f"{int(r.trials)} trial{'' if int(r.trials) == 1 else 's'})" for _, r in worse.iterrows())
    lines.append(f"The blend is below the walk-mix model in {int((cells['blend / walk-mix'] < 1).sum())} of "
                 f"{len(cells)} of those cells of Table 27" + (f"; above it in {len(worse)}: {above}." if len(worse)
                                                                 else "."))
    met = int(goal.met.sum())
    lines.append(f"The goals of Table 15, for the blend (Table 28: decided over every seed of the model, by the "
                 f"interval's upper end): {met} of {len(goal)} met.")
    return " ".join(lines)
