"""The README's results summary, written from the files a run left in reports/ (never typed by hand).

    python -m humangen.pipeline.readme          # rewrite the block between the markers in README.md
    python -m humangen.pipeline.readme --check  # fail if README.md's block differs from what reports/ says

The paper-profile run calls it when it writes into reports/; a test checks the committed README against reports/.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

from .. import paths
from ..atomic import write_text

BEGIN = "<!-- results: written by python -m humangen.pipeline.readme from reports/; do not edit by hand -->"
END = "<!-- end of results -->"
TABLES = {"ae_large": ("table1a", "table1a_inpaint_ae_large"), "ae_small": ("table1b", "table1b_inpaint_ae_small"),
          "vae": ("table2", "table2_inpaint_vae")}
STEPS = (2, 8, 32, 128)


def _published() -> pd.DataFrame:
    return pd.read_csv(paths.DATA / "report2020" / "published.csv", dtype={"value": str, "step": str})


def table_2020(reports: Path) -> str:
    """Latent / SLERP loss ratio per model and step: the 2020 report's published value against ours."""
    pub = _published().set_index("key")["value"].astype(float)
    rows = ["| model | step | latent / SLERP, 2020 report | latent / SLERP, ours | ours beats SLERP |",
            "|---|---|---|---|---|"]
    for model, (table, key) in TABLES.items():
        ours = pd.read_csv(reports / "tables" / f"{key}.csv").set_index("step")
        for step in STEPS:
            theirs = pub[f"{table}_{model}_step_{step}"] / pub[f"{table}_linear_step_{step}"]
            ratio = ours.loc[step, "latent loss"] / ours.loc[step, "linear loss"]
            rows.append(f"| {model} | {step} | {theirs:.3g} | {ratio:.3g} | "
                        f"{'yes' if ours.loc[step, 'difference'] > 0 else 'no'} |")
    return "\n".join(rows)


def table_goal(reports: Path) -> str:
    goal = pd.read_csv(reports / "tables" / "table_inbetween_goal.csv")
    seeds = "seeds" in goal
    rows = ["| protocol | never worse than SLERP | worst ratio to SLERP, gaps >= 32 frames (upper end) | "
            + ("over the seeds | " if seeds else "") + "goal | verdict |",
            "|---|---|---|" + ("---|" if seeds else "") + "---|---|"]
    for _, r in goal.iterrows():
        spread = (f"{r['worst ratio, gaps >= 32, seed min']:.3f} to {r['worst ratio, gaps >= 32, seed max']:.3f} "
                  f"({int(r['seeds'])} seeds) | ") if seeds else ""
        rows.append(f"| {r['protocol']} | {r['never worse, verdict']} | "
                    f"{r['worst ratio, gaps >= 32']:.3f} ({r['worst upper end, gaps >= 32']:.3f}) | {spread}"
                    f"{r['goal, gaps >= 32']:.2f} | {r['verdict']} |")
    return "\n".join(rows)


def table_mix(reports: Path) -> str | None:
    """Notebook 42's goals: the walk-mix model against each, with the CMU-only model's value beside it."""
    path = reports / "tables" / "table_mix_goal.csv"
    if not path.exists():
        return None
    goal = pd.read_csv(path)
    cmu = goal[goal.model == "CMU only"].set_index("goal")["worst ratio"]
    seeds = "seeds" in goal
    mpath = reports / "tables" / "table_mix_matching_goal.csv"  # the blend with motion matching (Table 28)
    match = pd.read_csv(mpath).set_index("goal") if mpath.exists() else None
    rows = ["| goal (model / SLERP position error) | walk-mix: deciding gap, ratio [95% interval], n | "
            + ("over the seeds | " if seeds else "") + "CMU-only model, worst | verdict (walk-mix) |"
            + (" walk-mix + matching: deciding gap, ratio [interval], verdict |" if match is not None else ""),
            "|---|---|" + ("---|" if seeds else "") + "---|---|" + ("---|" if match is not None else "")]
    for _, r in goal[goal.model == "walk-mix"].iterrows():
        other = f"{cmu[r['goal']]:.3f}" if r["goal"] in cmu else ""
        spread = (f"{r['ratio, seed min']:.3f} to {r['ratio, seed max']:.3f} ({int(r['seeds'])} seeds) | "
                  if seeds else "")
        blend = ""
        if match is not None and r["goal"] in match.index:
            m = match.loc[r["goal"]]
            blend = f" {m['at gap s']:g} s: {m['ratio']:.3f} [{m['lo']:.3f}, {m['hi']:.3f}], {m['verdict']} |"
        rows.append(f"| {r['goal']} | {r['at gap s']:g} s: {r['ratio']:.3f} [{r['lo']:.3f}, {r['hi']:.3f}], "
                    f"n={int(r['n'])} in {int(r['trials'])} trial{'' if int(r['trials']) == 1 else 's'} | {spread}"
                    f"{other} | {r['verdict']} |{blend}")
    return "\n".join(rows)


def wall_time(reports: Path) -> str:
    """The last complete run's total from timings.txt (runs of some steps only, or stopped ones, do not count)."""
    found = None
    for run in (reports / "timings.txt").read_text().split("\n\n"):
        lines = run.strip().splitlines()
        head = lines[0] if lines and lines[0].startswith("#") else ""
        total = next((ln for ln in lines if ln.startswith("total (wall)")), None)
        if head and total and " only " not in head and "stopped" not in head:
            found = head.lstrip("# "), float(total.split()[-1].rstrip("s"))
    if found is None:
        return ("no complete run is recorded in `reports/timings.txt` (the committed reports/ were assembled from "
                "partial runs)")
    head, seconds = found
    return f"{seconds / 60:.1f} min ({seconds:.0f} s) of wall time: {head}"


def block(reports: Path = paths.REPORTS) -> str:
    return "\n".join([
        BEGIN, "",
        f"`make report` (paper profile), last complete run: {wall_time(reports)}.", "",
        "The 2020 protocol (Tables 1a, 1b, 2: one test motion, local 4x4 MSE over all frames; the report's values on "
        "AMASS from `data/report2020/published.csv`, ours on `cmu-walk` from `reports/tables/`):", "",
        table_2020(reports), "",
        "The in-betweener on every test motion, mean joint position error against SLERP's "
        "(`reports/tables/table_inbetween_goal.csv`):", "",
        table_goal(reports), "",
        *(["Trained on every walking dataset (notebook 42; CMU's and Bandai Namco's held-out people at 30 fps, "
           "`reports/tables/table_mix_goal.csv`; the last column: the model blended with motion matching, "
           "`humangen inpaint`'s default, over the same seeds, each blended by the tables chosen for it on validation, "
           "`reports/tables/table_mix_matching_goal.csv`):", "",
           mix, ""] if (mix := table_mix(reports)) else []),
        END])


def rewrite(readme: Path = paths.ROOT / "README.md", reports: Path = paths.REPORTS) -> bool:
    """Replace the block between the markers; True when README.md changed."""
    text = readme.read_text()
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{readme}: no results block (a line {BEGIN!r} ... {END!r}) to write into")
    head, rest = text.split(BEGIN, 1)
    new = head + block(reports) + rest.split(END, 1)[1]
    if new != text:
        write_text(readme, new)
    return new != text


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m humangen.pipeline.readme", description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="fail if README.md's block is not what reports/ says")
    args = ap.parse_args(argv)
    readme = paths.ROOT / "README.md"
    if args.check:
        text = readme.read_text()
        if block() not in text:
            print(f"{readme}: the results block differs from reports/ (run python -m humangen.pipeline.readme)",
                  file=sys.stderr)
            return 1
        return 0
    print("README.md results block " + ("rewritten" if rewrite(readme) else "already up to date"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
