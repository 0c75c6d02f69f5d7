"""The book's numbers: each one named, read from one cell (or the ratio of two cells of one row) of a CSV the run
wrote, and written to <out>/numbers.json, so the book's prose never carries a number typed by hand.

    numbers.json: {name: {"value": float, "text": "3.62", "source": "tables/x.csv", "row": {...}, "column": "..."}}

`row` selects one row: {column: value as written in the CSV} (all must match), {"#": i} the i-th row (negative from
the end), or {"": value} for the first column whatever its header. `column` is a header (matched without a trailing
unit, so "gap 32 (cm)" is still "gap 32"), or "a / b" for the ratio of two columns of that row; numbers.json records
the header as the CSV has it. A number whose file or row a run does not have is left out (the book then says "not
in this run"); one whose column is missing is reported too (a table's layout changed). tests/test_book.py reads every
number back from its cell.
"""
from __future__ import annotations

import itertools
import json
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from ..atomic import write_text
from ..evaluation import PROTOCOLS
from ..summaries import MIX_ABLATION_FROM_S
from . import registry
from .methods import CALIBRATIONS, ablation_label

NUMBERS = "numbers.json"
GAPS = (1, 2, 4, 8, 16, 32, 64, 128)
STEPS = (2, 4, 8, 16, 32, 64, 128)  # the report's steps with a gap (step 1 fills nothing)
MISSING = "(not in this run)"


@dataclass(frozen=True)
class Number:
    name: str
    source: str  # a CSV under the output folder
    row: dict
    column: str
    fmt: str = ".3g"  # a format spec, "yes/no" / "met/not met" for booleans, or "text": the cell as written
    what: str = ""

    def read(self, out: Path) -> tuple[float, str]:
        """The value and its header, from the CSV; KeyError / FileNotFoundError when the run does not have it."""
        return locate(Path(out) / self.source, self.row, self.column, text=self.fmt == "text")

    def text(self, value: float) -> str:
        if self.fmt == "text":
            return str(value)
        if "/" in self.fmt and not self.fmt.startswith("."):
            yes, no = self.fmt.split("/")
            return yes if value else no
        return format(int(round(value)), ",d") if self.fmt == "d" else format(value, self.fmt)


def _clean(v: str) -> str:
    return str(v).strip().strip("*").strip()


def _float(v: str) -> float:
    v = _clean(v)
    if v in ("True", "False"):
        return float(v == "True")
    return float(v)


def _same(a: str, b) -> bool:
    a, b = _clean(a), _clean(str(b))
    if a == b:
        return True
    try:  # 2 and 2.0 are the same step; "09" and "9" are not the same subject, so only when both are numbers
        return "." in a + b and float(a) == float(b)
    except ValueError:
        return False


class RowNotFound(KeyError):
    """The table has no such row (a profile with fewer gaps, models or steps): not a changed layout."""


def select_row(df: pd.DataFrame, row: dict) -> pd.Series:
    if "#" in row:
        return df.iloc[int(row["#"])]
    mask = pd.Series(True, index=df.index)
    for col, val in row.items():
        c = df.columns[0] if col == "" else column_of(df, col)
        mask &= df[c].map(lambda v: _same(v, val))
    hits = df[mask]
    if len(hits) != 1:
        raise (RowNotFound if not len(hits) else KeyError)(f"{len(hits)} rows match {row}")
    return hits.iloc[0]


def header_key(name) -> str:
    """A header (or row label) as matched here and in compare2020: lower case, no bold markers, no trailing unit
    ("(cm)", "[MSE]"), |x| read as abs x, runs of spaces as one."""
    n = re.sub(r"\s*[(\[][^()\[\]]*[)\]]\s*$", "", str(name).replace("*", "").strip().lower())
    return re.sub(r"\s+", " ", re.sub(r"\|([^|]+)\|", r"abs \1", n)).strip()


def column_of(df: pd.DataFrame, name: str) -> str:
    """The header of `df` that is `name`, exactly or as header_key matches it (a unit added to a header keeps it)."""
    if name in df.columns:
        return name
    hits = [c for c in df.columns if header_key(c) == header_key(name)]
    if len(hits) != 1:
        raise KeyError(f"no column {name!r} (the table has {list(df.columns)})")
    return hits[0]


def locate(csv: Path, row: dict, column: str, text: bool = False) -> tuple[float | str, str]:
    """The value and the header(s) it was read from ("a / b" for a ratio of two columns); text: the cell's text."""
    df = pd.read_csv(csv, dtype=str, keep_default_na=False)
    r = select_row(df, row)
    try:
        c = column_of(df, column)
        return (_clean(r[c]) if text else _float(r[c])), c
    except KeyError:
        if " / " not in column:
            raise
    a, b = (column_of(df, x) for x in column.split(" / "))
    return _float(r[a]) / _float(r[b]), f"{a} / {b}"


def cell_value(csv: Path, row: dict, column: str) -> float:
    return locate(csv, row, column)[0]


def _file(key: str) -> str:
    a = registry.BY_KEY.get(key)
    return a.file if a else f"tables/{key}.csv"


def specs() -> list[Number]:
    """Every named number; the files come from the registry (by role where the report's keys may change)."""
    out: list[Number] = []
    split = _file("table_data_split")
    for s in ("train", "test"):
        out += [Number(f"data_{s}_trials", split, {"split": s}, "trials", "d", f"{s} trials"),
                Number(f"data_{s}_frames", split, {"split": s}, "frames", "d", f"{s} frames"),
                Number(f"data_{s}_seconds", split, {"split": s}, "seconds", ".1f", f"{s} seconds")]
    for m in registry.MODELS:
        try:
            table = registry.find("inpaint_table", model=m).file
        except registry.RegistryError:
            continue
        for step in STEPS:
            out.append(Number(f"ratio_{m}_step{step}", table, {"step": step}, "latent loss / linear loss", ".3f",
                              f"{m} latent / SLERP loss at step {step}"))
        out.append(Number(f"difference_{m}_step2", table, {"step": 2}, "difference", ".2e",
                          f"{m} linear - latent loss at step 2"))
        out.append(Number(f"jumpiness_{m}", _file("table_autoencode_jumpiness"), {"": m},
                          "mean abs change per frame", ".2e", f"{m} mean change of autoencoding error per frame"))
    for m in ("ae_small", "vae"):
        out.append(Number(f"regularity_{m}", _file("table_eval_latent_regularity"), {"model": m},
                          "mean deviation / spread", ".3f", f"{m} latent path deviation / spread"))
    ratio, goal, subjects = (_file(k) for k in ("table_inbetween_ratio", "table_inbetween_goal",
                                                "table_inbetween_subjects"))
    out += [Number("gap_min", ratio, {"#": 0}, "gap", "d", "shortest gap"),
            Number("gap_max", ratio, {"#": -1}, "gap", "d", "longest gap")]
    for p in PROTOCOLS:
        for g in GAPS:
            out.append(Number(f"inbetween_ratio_{p}_gap{g}", ratio, {"protocol": p, "gap": g}, "ratio", ".3f",
                              f"in-betweener / SLERP, {p}, gap {g}"))
        out += [Number(f"inbetween_worst_{p}", goal, {"protocol": p}, "worst ratio, gaps >= 32", ".3f",
                       f"worst in-betweener / SLERP at long gaps, {p}"),
                Number(f"inbetween_goal_{p}", goal, {"protocol": p}, "goal, gaps >= 32", ".2f", f"goal, {p}"),
                Number(f"inbetween_met_{p}", goal, {"protocol": p}, "goal met", "met/not met", f"goal met, {p}"),
                Number(f"inbetween_verdict_{p}", goal, {"protocol": p}, "verdict", "text",
                       f"the goal's verdict (summaries' rules), {p}"),
                Number(f"inbetween_never_verdict_{p}", goal, {"protocol": p}, "never worse, verdict", "text",
                       f"never worse than SLERP: verdict, {p}"),
                Number(f"inbetween_never_worse_{p}", goal, {"protocol": p}, "never worse than SLERP", "yes/no",
                       f"never worse than SLERP, {p}"),
                Number(f"inbetween_seeds_{p}", goal, {"protocol": p}, "seeds", "d", f"training seeds, {p}"),
                Number(f"inbetween_seed_verdicts_{p}", goal, {"protocol": p}, "seed verdicts", "text",
                       f"each seed's verdict at long gaps, {p}"),
                Number(f"inbetween_worst_seedmin_{p}", goal, {"protocol": p}, "worst ratio, gaps >= 32, seed min",
                       ".3f", f"lowest seed's worst ratio at long gaps, {p}"),
                Number(f"inbetween_worst_seedmax_{p}", goal, {"protocol": p}, "worst ratio, gaps >= 32, seed max",
                       ".3f", f"highest seed's worst ratio at long gaps, {p}")]
        for subj in ("08", "09"):
            out.append(Number(f"subject{subj}_ratio_{p}_gap128", subjects, {"protocol": p, "subject": subj,
                                                                            "gap": 128}, "ratio", ".3f",
                              f"in-betweener / SLERP for subject {subj}, {p}, gap 128"))
    out += mix_specs()
    return out


MIX_MODELS = {"walk-mix": "mix", "CMU only": "cmu"}  # notebook 42's model names -> the numbers' name part
# Table 16's rows: model and calibration names -> the numbers' name parts (abl_<model>_<calibration>_<set>_<protocol>)
# (the profile's ablation cmu is "cmu30" here: "cmu" is notebook 41's CMU-only model)
ABLATION_MODELS = {**MIX_MODELS, ablation_label("small"): "small", ablation_label("cmu"): "cmu30",
                   ablation_label("tokens64"): "tokens64", ablation_label("steps6k"): "steps6k",
                   ablation_label("dropout3"): "dropout3", ablation_label("tempo"): "tempo",
                   ablation_label("uniform"): "uniform", ablation_label("subjects"): "subjects",
                   ablation_label("subjects12k"): "subjects12k", ablation_label("skate"): "skate"}
ABLATION_CALIBRATIONS = {label: short for _, label, short, *_ in CALIBRATIONS}
MIX_TEST_SETS = {"CMU": "cmu", "CMU 08": "cmu08", "CMU 09": "cmu09", "Bandai": "bandai"}


def mix_specs() -> list[Number]:
    """Notebook 42: each goal's worst ratio and verdict per model, the ratios at 1 s and 2 s per test set, and Table
    16's mean ratios per model, calibration, test set and protocol."""
    from ..summaries import mix_goal_names

    out = []
    goal, ratio, ablation = _file("table_mix_goal"), _file("table_mix_ratio"), _file("table_mix_ablation")
    for i, (*_, name) in enumerate(mix_goal_names(), start=1):
        for model, short in MIX_MODELS.items():
            out += [Number(f"mixgoal{i}_{short}_worst", goal, {"goal": name, "model": model}, "worst ratio", ".3f",
                           f"{model}: worst ratio, {name}"),
                    Number(f"mixgoal{i}_{short}_met", goal, {"goal": name, "model": model}, "met", "met/not met",
                           f"{model}: {name}"),
                    Number(f"mixgoal{i}_{short}_verdict", goal, {"goal": name, "model": model}, "verdict", "text",
                           f"{model}: {name}: verdict (summaries' rules)"),
                    Number(f"mixgoal{i}_{short}_hi", goal, {"goal": name, "model": model}, "hi", ".3f",
                           f"{model}: {name}: the deciding gap's interval upper end"),
                    Number(f"mixgoal{i}_{short}_seeds", goal, {"goal": name, "model": model}, "seeds", "d",
                           f"{model}: training seeds"),
                    Number(f"mixgoal{i}_{short}_seed_verdicts", goal, {"goal": name, "model": model},
                           "seed verdicts", "text", f"{model}: {name}: each seed's verdict"),
                    Number(f"mixgoal{i}_{short}_seedmin", goal, {"goal": name, "model": model}, "ratio, seed min",
                           ".3f", f"{model}: {name}: the deciding gap's lowest ratio over seeds"),
                    Number(f"mixgoal{i}_{short}_seedmax", goal, {"goal": name, "model": model}, "ratio, seed max",
                           ".3f", f"{model}: {name}: the deciding gap's highest ratio over seeds")]
        out.append(Number(f"mixgoal{i}_limit", goal, {"goal": name, "model": "walk-mix"}, "limit", ".2f",
                          f"limit, {name}"))
    for p in PROTOCOLS:
        for ts, tag in MIX_TEST_SETS.items():
            for model, short in MIX_MODELS.items():
                for seconds, sec in ((1.0, "1s"), (2.0, "2s"), (4.0, "4s")):  # by seconds: frames follow the rate
                    out.append(Number(f"mix_{short}_{tag}_{p}_{sec}", ratio, {"protocol": p, "test set": ts,
                                                                             "model": model, "gap_s": seconds},
                                      "ratio", ".3f", f"{model} / SLERP, {ts}, {p}, {sec}"))
            for (model, ms), (cal, cs) in itertools.product(ABLATION_MODELS.items(), ABLATION_CALIBRATIONS.items()):
                out.append(Number(f"abl_{ms}_{cs}_{tag}_{p}", ablation, {"model": model, "calibration": cal},
                                  f"{p}, {ts}", ".3f",
                                  f"{model} ({cal}) / SLERP, {ts}, {p}, gaps >= {MIX_ABLATION_FROM_S:g} s"))
    return (out + recipe_specs() + valset_specs() + oracle_specs() + parts_specs() + learned_root_specs()
            + footfall_specs() + fit_specs() + matching_specs())


# the paper profile's walk-mix ablations trained with three seeds
SEEDED_ABLATIONS = ("steps6k", "dropout3", "tempo", "uniform", "subjects", "subjects12k", "skate")


def recipe_specs() -> list[Number]:
    """Notebook 42's Table 24b: the mean validation error over the long gaps of each seed of the walk-mix recipe and
    of each seeded ablation (the paper profile's seeds), and each walk-mix ablation's verdict against the recipe it
    is judged against."""
    recipe = _file("table_mix_recipe_validation")
    out = [Number(f"recipe_{short}_seed{s}_cm", recipe, {"model": model, "seed": s}, "mean cm", ".2f",
                  f"{model}, seed {s}: mean validation error over the long gaps (cm)")
           for model, short in (("walk-mix", "mix"), *((ablation_label(a), a) for a in SEEDED_ABLATIONS))
           for s in (0, 1, 2)]
    # the ablations trained on walk-mix itself; a seeded one's seed 0 is recipe_<a>_seed0_cm above
    out += [Number(f"recipe_{a}_cm", recipe, {"model": ablation_label(a), "seed": 0}, "mean cm", ".2f",
                   f"{ablation_label(a)}, seed 0: mean validation error over the long gaps (cm)")
            for a in ("tokens64", "small")]
    out += [Number(f"recipe_{a}_verdict", recipe, {"model": ablation_label(a), "seed": 0}, "verdict", "text",
                   f"{ablation_label(a)}: against the seeds of the recipe it is judged against, on validation")
            for a in ("tokens64", "small", *SEEDED_ABLATIONS)]
    return out


def footfall_specs() -> list[Number]:
    """Notebook 42's Table 24 at the longest gap (120 frames, 4 s at 30 fps), per protocol: the reference's mean
    footfalls and those of the walk-mix model, of tokens64 and each seeded ablation (SEEDED_ABLATIONS), and of the
    blend with matching; all shipped seeds."""
    from .longgaps import BLEND

    long, out = _file("table_mix_long_gaps"), []
    models = {"walk-mix": "mix", BLEND: "blend", **{ablation_label(a): a for a in ("tokens64", *SEEDED_ABLATIONS)}}
    for p in PROTOCOLS:
        out.append(Number(f"feet120_reference_{p}", long, {"method": "walk-mix", "gap": 120, "protocol": p},
                          "reference footfalls", ".1f", f"the reference's footfalls in a 4 s gap, {p}"))
        out += [Number(f"feet120_{short}_{p}", long, {"method": m, "gap": 120, "protocol": p}, "footfalls", ".1f",
                       f"{m}: footfalls in a 4 s gap, {p}") for m, short in models.items()]
    return out


def valset_specs() -> list[Number]:
    """Notebook 42's Table 24d: the paper profile's validation trials per set (CMU's subject 06, Bandai's styles)
    and their placements and shares at the long gaps (30, 60 and 120 frames at 30 fps)."""
    sets, out = _file("table_mix_validation_sets"), []
    for ts, tag in (("CMU 06", "cmu06"), ("Bandai", "bandai")):
        out.append(Number(f"valset_{tag}_trials", sets, {"test set": ts}, "trials", "d",
                          f"validation trials of {ts}"))
        for g, p in itertools.product((30, 60, 120), PROTOCOLS):
            out += [Number(f"valset_{tag}_{g}_{p}", sets, {"test set": ts}, f"{g} {p}", "d",
                           f"{ts}: validation placements, gap {g}, {p}"),
                    Number(f"valset_{tag}_{g}_{p}_share", sets, {"test set": ts}, f"{g} {p} share", ".0%",
                           f"{ts}: share of the validation placements, gap {g}, {p}")]
    return out


def oracle_specs() -> list[Number]:
    """Notebook 42's Table 24e at 1, 2 and 4 s (30, 60 and 120 frames at 30 fps), for the paper profile's oracle
    sizes (longgaps.ORACLE_KS): each option's ratio to SLERP; the largest oracle's, the single stretches' and the
    mean's intervals and verdicts against the goal's 0.5x; the model's and the blend's paired ratio to the largest
    oracle with its interval and verdict; footfalls; the stretches each option of matching's reads."""
    from .longgaps import BLEND, ORACLE_KS
    from .placements import COUNT_STRETCHES, MEAN_STRETCHES, ONE_STRETCH, PHASE_STRETCHES, any_name, oracle_name

    t, out = _file("table_mix_stretch_oracle"), []
    oracles = {f"oracle{k}": oracle_name(k) for k in ORACLE_KS}
    largest = f"oracle{max(ORACLE_KS)}"
    options = {**oracles, "one": ONE_STRETCH, "any": any_name(max(ORACLE_KS)), "mean": MEAN_STRETCHES,
               "mix": "walk-mix", "blend": BLEND, "count": COUNT_STRETCHES, "phase": PHASE_STRETCHES}
    for g in (30, 60, 120):
        for tag, m in options.items():
            row = {"gap": g, "method": m}
            out.append(Number(f"oracle{g}_{tag}_ratio", t, row, "ratio", ".3f", f"{m}: ratio to SLERP, gap {g}, "
                              "validation"))
            if tag in ("count", "phase"):
                out += [Number(f"oracle{g}_{tag}_vs_mean", t, row, "/ mean of stretches", ".3f",
                               f"{m}: error over matching's mean's, gap {g}"),
                        *[Number(f"oracle{g}_{tag}_vs_mean_{c}", t, row, f"mean {c}", ".3f",
                                 f"{m}: {c} end of that ratio's interval, gap {g}") for c in ("lo", "hi")],
                        Number(f"oracle{g}_{tag}_vs_mean_verdict", t, row, "against mean of stretches", "text",
                               f"{m}: against the mean of the stretches, gap {g}")]
            if tag in (largest, "one", "any", "mean", "count", "phase"):
                out += [Number(f"oracle{g}_{tag}_{c}", t, row, c, ".3f", f"{m}: {c}, gap {g}") for c in ("lo", "hi")]
                out.append(Number(f"oracle{g}_{tag}_verdict", t, row, "against 0.5x", "text",
                                  f"{m}: the interval against 0.5x, gap {g}"))
            if tag in (largest, "one", "mean", "count", "phase"):
                out.append(Number(f"oracle{g}_{tag}_feet", t, row, "footfalls", ".1f", f"{m}: footfalls, gap {g}"))
            if tag in (*oracles, "mean", "any", "count", "phase"):
                out.append(Number(f"oracle{g}_{tag}_stretches", t, row, "stretches", "d",
                                  f"{m}: the candidates it reads, gap {g}"))
            if tag in ("mix", "blend"):
                out += [Number(f"oracle{g}_{tag}_vs_best", t, row, "/ best oracle", ".3f",
                               f"{m}: error over the largest oracle's, gap {g}"),
                        Number(f"oracle{g}_{tag}_vs_best_lo", t, row, "best oracle lo", ".3f",
                               f"{m}: lower end of that ratio's interval, gap {g}"),
                        Number(f"oracle{g}_{tag}_vs_best_hi", t, row, "best oracle hi", ".3f",
                               f"{m}: upper end of that ratio's interval, gap {g}"),
                        Number(f"oracle{g}_{tag}_vs_best_verdict", t, row, "against best oracle", "text",
                               f"{m}: against the largest oracle, gap {g}")]
        out += [Number(f"oracle{g}_reference_feet", t, {"gap": g, "method": "SLERP"}, "reference footfalls", ".1f",
                       f"the reference's footfalls, gap {g}"),
                Number(f"oracle{g}_n", t, {"gap": g, "method": "SLERP"}, "n", "d", f"placements, gap {g}"),
                Number(f"oracle{g}_trials", t, {"gap": g, "method": "SLERP"}, "trials", "d", f"trials, gap {g}")]
    return out


def parts_specs() -> list[Number]:
    """Notebook 42's Table 24f at 1, 2 and 4 s (30, 60 and 120 frames at 30 fps): per fill of
    longgaps.PART_METHODS and part (the timing parts at each band too), its ratio to SLERP's error with the interval
    and verdict against 0.5x; the root-alone rows' error along the chord, across it and up; n and trials per gap."""
    from .longgaps import (AS_FILLED, BAND_DIVISORS, PART_METHODS, POSE_ALONE, ROOT_ALONE, ROOT_AXES, SHAPE_ALONE,
                           TIMING_DIVISOR, TIMING_FITTED, band_part)

    t, out = _file("table_mix_error_parts"), []
    fill_tags = dict(zip(PART_METHODS, ("slerp", "mix", "match", "blend")))
    part_tags = {AS_FILLED: "filled", ROOT_ALONE: "root", POSE_ALONE: "pose"}
    for part, tag in ((TIMING_FITTED, "timed"), (SHAPE_ALONE, "shape")):  # timed8: the band at gap // 8
        part_tags.update({band_part(part, d): tag if d == TIMING_DIVISOR else f"{tag}{d}"
                          for d in BAND_DIVISORS})
    for g in (30, 60, 120):
        for m, ft in fill_tags.items():
            for part, pt in part_tags.items():
                row, name = {"gap": g, "method": m, "part": part}, f"parts{g}_{ft}_{pt}"
                out.append(Number(f"{name}_ratio", t, row, "ratio", ".3f", f"{m}, {part}: ratio to SLERP, gap {g}"))
                if (ft, pt) != ("slerp", "filled"):
                    out += [Number(f"{name}_{c}", t, row, c, ".3f", f"{m}, {part}: {c}, gap {g}") for c in ("lo", "hi")]
                    out.append(Number(f"{name}_verdict", t, row, "against 0.5x", "text",
                                      f"{m}, {part}: the interval against 0.5x, gap {g}"))
                if part == ROOT_ALONE:
                    out += [Number(f"{name}_{ax}", t, row, f"{ax} cm", ".1f", f"{m}: root error {ax}, gap {g}, cm")
                            for ax in ROOT_AXES]
        row = {"gap": g, "method": "SLERP", "part": AS_FILLED}
        out += [Number(f"parts{g}_n", t, row, "n", "d", f"placements, gap {g}"),
                Number(f"parts{g}_trials", t, row, "trials", "d", f"trials, gap {g}")]
    return out


def learned_root_specs() -> list[Number]:
    """Notebook 42's Tables 24g-24i at 1, 2 and 4 s: SLERP and the blend with the learned root path (as filled and
    the reference's pose on it), each ratio to SLERP with its interval and verdict and against the fill's own root
    path; the ridge's fit at 1 and 4 s per protocol (all its folds, and the Bandai and CMU 03 trials alone); the
    longest gap's straightness of the training and validation trials."""
    from .longgaps import AS_FILLED, BLEND, ROOT_ALONE, learned_name

    t, out = _file("table_mix_learned_root"), []
    for g in (30, 60, 120):
        for m, ft in (("SLERP", "slerp"), (BLEND, "blend")):
            for part, pt in ((AS_FILLED, "filled"), (ROOT_ALONE, "root")):
                row, name = {"gap": g, "method": learned_name(m), "part": part}, f"learned{g}_{ft}_{pt}"
                what = f"{learned_name(m)}, {part}"
                out += [Number(f"{name}_{c.replace(' ', '_')}", t, row, c, ".3f", f"{what}: {c}, gap {g}")
                        for c in ("ratio", "lo", "hi", "vs own root", "own lo", "own hi")]
                out += [Number(f"{name}_verdict", t, row, "against 0.5x", "text", f"{what}: against 0.5x, gap {g}"),
                        Number(f"{name}_own", t, row, "vs own verdict", "text", f"{what}: against its own root, "
                               f"gap {g}")]
    fit = _file("table_mix_root_fit")
    for p in PROTOCOLS:
        for g in (30, 120):
            row, name = {"protocol": p, "gap": g}, f"rootfit{g}_{p}"
            out += [Number(f"{name}_line", fit, row, "straight line cm", ".1f", f"straight line, folds, {p}, cm"),
                    Number(f"{name}_penalty", fit, row, "chosen penalty", "g", f"ridge penalty chosen, {p}"),
                    Number(f"{name}_trials", fit, row, "trials", "d", f"training trials, {p}")]
            for ts, tag in (("Bandai", "bandai"), ("CMU 03", "cmu03")):
                out += [Number(f"{name}_{tag}_{c.split()[0]}", fit, row, f"{ts}: {c}", f, f"{ts}: {c}, {p}, gap {g}")
                        for c, f in (("straight line cm", ".1f"), ("chosen cm", ".1f"), ("placements", "d"))]
    st = _file("table_mix_path_straightness")
    for split, ts, tag in (("train", "Bandai", "train_bandai"), ("train", "CMU 03", "train_cmu03"),
                           ("validation", "Bandai", "val_bandai")):
        row = {"split": split, "test set": ts}
        out += [Number(f"straight_{tag}_mean", st, row, "mean cm", ".1f", f"{split} {ts}: mean offset, cm"),
                Number(f"straight_{tag}_median", st, row, "median cm", ".1f", f"{split} {ts}: median offset, cm"),
                Number(f"straight_{tag}_n", st, row, "placements", "d", f"{split} {ts}: placements"),
                Number(f"straight_{tag}_trials", st, row, "trials", "d", f"{split} {ts}: trials")]
    return out


def fit_specs() -> list[Number]:
    """Notebook 42's Table 24c for the default recipe: its steps, training error on the longest gaps and validation
    ratios at the block that ends half way through its steps and at its last (fit_curve's FIT_BLOCKS)."""
    from .longgaps import FIT_BLOCKS

    fit, out = _file("table_mix_fit"), []
    for b, at in ((FIT_BLOCKS // 2, "half"), (FIT_BLOCKS, "last")):
        row = {"model": "walk-mix", "block": b}
        out += [Number(f"fit_mix_steps_{at}", fit, row, "steps", "d", f"walk-mix: optimiser steps, block {b}"),
                Number(f"fit_mix_train_{at}", fit, row, "train cm, long gaps", ".2f",
                       f"walk-mix: training error on the longest gaps (cm), block {b}")]
        out += [Number(f"fit_mix_val_{p}_{at}", fit, row, f"val {p}", ".3f",
                       f"walk-mix: validation ratio to SLERP, {p}, block {b}") for p in PROTOCOLS]
    return out


def matching_specs() -> list[Number]:
    """Notebook 42's motion matching: the evidence on validation for the blend weight and the pieces chosen at 2
    and 4 s (Tables 26a, 26c) and for the mirror check at 1, 2 and 4 s (Table 26d), the blend's and matching
    alone's ratios to SLERP at 1, 2 and 4 s per test set and protocol (Table 27), and each goal's verdict and worst ratio for the blend over the seeds (Table 28)."""
    from ..summaries import mix_goal_names
    from .longgaps import BLEND

    out = []
    # Tables 26a and 26c: the option chosen at 2 and 4 s, its error over its stage's plain option and that ratio's
    # interval's upper end on the validation placements, and the verdict the interval gives
    for key, stage in (("table_mix_matching_validation", "blend"), ("table_mix_split_validation", "split")):
        val, col = _file(key), "/ model" if stage == "blend" else "/ blend"
        for seconds, sec in ((2.0, "2s"), (4.0, "4s")):
            row = {"gap_s": seconds, "chosen": "True"}
            out += [Number(f"matchval_{stage}_{sec}_ratio", val, row, col, ".3f",
                           f"{stage} chosen at {sec} / its plain option, validation"),
                    Number(f"matchval_{stage}_{sec}_hi", val, row, "hi", ".3f",
                           f"{stage} chosen at {sec}: upper end of that ratio's interval"),
                    Number(f"matchval_{stage}_{sec}_evidence", val, row, "evidence", "text",
                           f"{stage} chosen at {sec}: the interval's verdict against the plain option")]
    # Table 26d: the mirror check's option chosen at 1, 2 and 4 s against the blend as it is, and the pull toward
    # SLERP at strength 1 there
    agree = _file("table_mix_agreement_validation")
    for seconds, sec in ((1.0, "1s"), (2.0, "2s"), (4.0, "4s")):
        row = {"gap_s": seconds, "chosen": "True"}
        pulled = {"gap_s": seconds, "option": "mirror mean, pull 1"}
        out += [Number(f"agreeval_{sec}_option", agree, row, "option", "text", f"mirror check chosen at {sec}"),
                Number(f"agreeval_{sec}_ratio", agree, row, "/ blend", ".3f",
                       f"mirror check chosen at {sec} / the blend as it is, validation"),
                Number(f"agreeval_{sec}_hi", agree, row, "hi", ".3f",
                       f"mirror check chosen at {sec}: upper end of that ratio's interval"),
                Number(f"agreeval_{sec}_evidence", agree, row, "evidence", "text",
                       f"mirror check chosen at {sec}: the interval's verdict against the blend as it is"),
                Number(f"agreeval_{sec}_pull", agree, pulled, "/ blend", ".3f",
                       f"the mirror mean pulled toward SLERP at strength 1, {sec} / the blend as it is, validation")]
    # Table 26e: the reversal's weight chosen at 1, 2 and 4 s against the blend as it is, and the mean of the two
    # answers (weight 0.5) there
    rev = _file("table_mix_reversal_validation")
    for seconds, sec in ((1.0, "1s"), (2.0, "2s"), (4.0, "4s")):
        row = {"gap_s": seconds, "chosen": "True"}
        mean = {"gap_s": seconds, "reversal weight": 0.5}
        out += [Number(f"revval_{sec}_weight", rev, row, "reversal weight", ".2g", f"reversal weight chosen at {sec}"),
                Number(f"revval_{sec}_evidence", rev, row, "evidence", "text",
                       f"reversal chosen at {sec}: the interval's verdict against the blend as it is"),
                Number(f"revval_{sec}_mean", rev, mean, "/ blend", ".3f",
                       f"the mean with the reversed answer, {sec} / the blend as it is, validation"),
                Number(f"revval_{sec}_mean_hi", rev, mean, "hi", ".3f",
                       f"the mean with the reversed answer, {sec}: upper end of that ratio's interval")]
    match, goal = _file("table_mix_matching"), _file("table_mix_matching_goal")
    for p in PROTOCOLS:
        for ts, tag in MIX_TEST_SETS.items():
            for seconds, sec in ((1.0, "1s"), (2.0, "2s"), (4.0, "4s")):
                for col, short in ((BLEND, "blend"), ("motion matching", "alone")):
                    out.append(Number(f"match_{short}_{tag}_{p}_{sec}", match,
                                      {"protocol": p, "test set": ts, "gap_s": seconds}, col, ".3f",
                                      f"{col} / SLERP, {ts}, {p}, {sec}"))
    for i, (*_, name) in enumerate(mix_goal_names(), start=1):
        out += [Number(f"matchgoal{i}_verdict", goal, {"goal": name}, "verdict", "text",
                       f"{BLEND}: {name}: verdict over the seeds"),
                Number(f"matchgoal{i}_worst", goal, {"goal": name}, "worst ratio", ".3f",
                       f"{BLEND}: worst ratio, {name}"),
                Number(f"matchgoal{i}_hi", goal, {"goal": name}, "hi, seed max", ".3f",
                       f"{BLEND}: {name}: the deciding gap's interval upper end, highest over seeds")]
    return out + subject_specs()


def subject_specs() -> list[Number]:
    """Notebook 42's Table 29: the walk-mix model's and the blend's ratio to SLERP per Bandai test style and CMU
    subject at 2 and 4 s, both protocols."""
    from .longgaps import BLEND

    subjects = _file("table_mix_subjects")
    out = []
    for model, short in (("walk-mix", "mix"), (BLEND, "blend")):
        for subject in ("CMU 08", "Bandai feminine", "Bandai musical", "Bandai sad"):
            tag = subject.split()[-1]
            for p in PROTOCOLS:
                for seconds, sec in ((2.0, "2s"), (4.0, "4s")):
                    row = {"model": model, "protocol": p, "subject": subject, "gap_s": seconds}
                    out.append(Number(f"subj_{short}_{tag}_{p}_{sec}", subjects, row, "ratio", ".3f",
                                      f"{model} / SLERP, {subject}, {p}, {sec}"))
    return out


def wall_time(out: Path) -> dict | None:
    """The last complete run's total wall time from timings.txt (the pipeline writes it), or None."""
    path = Path(out) / "timings.txt"
    if not path.exists():
        return None
    found = None
    for block in path.read_text().split("\n\n"):
        lines = block.strip().splitlines()
        head = lines[0] if lines and lines[0].startswith("#") else ""
        total = next((ln for ln in lines if ln.startswith("total (wall)")), None)
        if head and total and " only " not in head and "stopped" not in head:
            found = float(total.split()[-1].rstrip("s"))
    if found is None:
        return None
    return {"value": found, "text": f"{found / 60:.1f} min ({found:,.0f} s)", "source": "timings.txt",
            "row": {"": "total (wall)"}, "column": "wall s"}


def compute(out: Path, problems: list | None = None) -> dict:
    """Every number the run has; `problems` gets one line for each whose file exists but not its row or column
    (a table whose layout changed under its name)."""
    numbers = {}
    for n in specs():
        try:
            value, column = n.read(out)
        except (FileNotFoundError, RowNotFound):
            continue
        except (KeyError, ValueError, IndexError) as e:
            if problems is not None:
                problems.append(f"{n.name}: {n.source} row {n.row} column {n.column!r}: {e}")
            continue
        if not isinstance(value, str) and not math.isfinite(value):  # a verdict is text
            continue
        numbers[n.name] = {"value": value, "text": n.text(value), "source": n.source, "row": n.row,
                           "column": column, "what": n.what}
    wt = wall_time(out)
    if wt:
        numbers["run_wall_time"] = {**wt, "what": "the run's wall time"}
    return numbers


def write(out: Path) -> dict:
    """Compute every number the run allows and write <out>/numbers.json; returns them. A number whose table exists
    without its row or column is reported on stderr (the book then says it is not in this run)."""
    problems = []
    numbers = compute(out, problems)
    for p in problems:
        print(f"humangen book: number not found: {p}", file=sys.stderr)
    write_text(Path(out) / NUMBERS, json.dumps(numbers, indent=1, sort_keys=True) + "\n")
    return numbers


def substitutions(numbers: dict) -> dict:
    """Every number's text by name, and MISSING for every named number the run did not have."""
    subs = {n.name: MISSING for n in specs()}
    subs["run_wall_time"] = MISSING
    subs.update({k: v["text"] for k, v in numbers.items()})
    for p in PROTOCOLS:  # the in-betweener's ratio at every gap the run has, as one phrase
        have = [(g, numbers[f"inbetween_ratio_{p}_gap{g}"]["text"]) for g in GAPS
                if f"inbetween_ratio_{p}_gap{g}" in numbers]
        subs[f"inbetween_ratios_{p}"] = ", ".join(f"{t} at {g} frame{'s' if g > 1 else ''}" for g, t in have) \
            or MISSING
    subs.update(headlines(numbers))
    return subs


def headlines(numbers: dict) -> dict:
    """The summary's headline sentences, decided by the numbers (so a run that changes the answer changes them)."""
    v = {k: n["value"] for k, n in numbers.items()}
    out = {}
    cells = [v[k] for k in v if re.fullmatch(r"ratio_\w+_step\d+", k)]
    if cells:
        wins = sum(r < 1 for r in cells)
        out["headline_2020"] = ("The 2020 models do not beat SLERP." if not wins else
                                f"The 2020 models beat SLERP in only {wins} of the {len(cells)} model and step "
                                "cells of Tables 1a, 1b and 2." if wins < len(cells) / 2 else
                                f"The 2020 models beat SLERP in {wins} of the {len(cells)} model and step cells of "
                                "Tables 1a, 1b and 2.")
    flags = [v.get(f"inbetween_never_worse_{p}") for p in PROTOCOLS]
    worst = [v.get(f"inbetween_worst_{p}") for p in PROTOCOLS]
    if None not in flags + worst:
        out["headline_inbetween"] = (
            "A model that sees time does." if all(flags) and max(worst) < 1 else
            "A model that sees time is never worse than SLERP, but not better at every long gap." if all(flags)
            else "A model that sees time is not yet better than SLERP at every gap.")
    met = [v.get(f"inbetween_met_{p}") for p in PROTOCOLS]
    if None not in met:
        out["headline_goal"] = ("The goal we set is met." if all(met) else
                                "The goal we set is not reached." if not any(met) else
                                "The goal we set is reached in one protocol only.")
    from ..summaries import mix_goal_names

    n_goals = len(mix_goal_names())
    mine = [v.get(f"mixgoal{i}_mix_met") for i in range(1, n_goals + 1)]
    have = [m for m in mine if m is not None]
    if have:
        met = int(sum(have))
        out["headline_mix"] = (f"Trained on every walking dataset, the in-betweener meets {met} of the "
                               f"{len(have)} goals set for it{'' if len(have) == n_goals else ' that this run measures'}.")
    for k in ("headline_2020", "headline_inbetween", "headline_goal", "headline_mix"):
        out.setdefault(k, MISSING)
    return out
