"""The report as a Jupyter Book (jupyter-book 1.x: Sphinx, MyST-NB, sphinx-book-theme), built from an output folder.

    python -m humangen.pipeline.book --out build/smoke      # rebuild build/smoke/book/ from an existing run

`book/` holds the chapters' prose (MyST, no number typed in it); the build copies it into a folder under build/,
fills each chapter's markers from the run: its artefacts from the registry and the manifest (each exactly once,
under its section, figures and tables with the 2020 report's numbers), the named numbers of `numbers`
(substitutions such as {{ ratio_vae_step2 }}, and {{ ref_<key> }} for a reference to an artefact), the 2020
comparison of `compare2020` where it exists, and the executed notebooks of <out>/notebooks/ as pages of the
chapter they belong to. `jupyter-book build` then runs offline with warnings as errors, and the HTML replaces
<dest> in one rename.
"""
from __future__ import annotations

import argparse
import html as htmllib
import importlib.metadata
import json
import math
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd
import yaml

from .. import paths
from ..atomic import write_text
from . import numbers as numbers_mod
from . import registry
from .artifacts import read_manifest

SOURCE = paths.ROOT / "book"
# the chapter (a file of book/) each notebook's artefacts and executed copies belong to
CHAPTER_OF_NOTEBOOK = {"00_data": "data", "10_train": "models", "20_autoencoding": "models",
                       "30_inpainting": "protocol2020", "40_evaluation": "evaluation",
                       "41_inbetweening": "inbetweener", "42_walk_mix": "walkmix", "43_claims": "claims"}
OTHER_CHAPTER = "evaluation"  # where an artefact of a notebook not listed above goes
# a training's loss history is read from its figure; the table shows where it starts and ends
HISTORY_ROWS = 6
MAX_ROWS = 40  # longer tables (per-epoch histories) show their first and last rows
ANIMATION = (".gif",)


def chapter_of(notebook: str) -> str:
    return CHAPTER_OF_NOTEBOOK.get(notebook, OTHER_CHAPTER)


# --- tables ------------------------------------------------------------------------------------------------------
def _escape(text: str) -> str:
    """Text as literal MyST inline content."""
    out = str(text)
    for ch in "\\`*_[]<>{}|#$":
        out = out.replace(ch, "\\" + ch)
    return out


def _is_bold(v) -> bool:
    return isinstance(v, str) and len(v) > 4 and v.startswith("**") and v.endswith("**")


_NUMERIC = re.compile(r"[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?|[+-]?(inf|nan)", re.I)


def _number(v):
    """The cell as a float, or None when it is not a number (bold markers of older CSVs taken off). Labels that
    look like numbers stay text: a leading zero (subject "08") or an underscore (trial "02_01")."""
    if isinstance(v, bool):
        return None
    if isinstance(v, str):
        v = v.strip().strip("*")
        if not _NUMERIC.fullmatch(v) or re.match(r"[+-]?0\d", v):
            return None
        return float(v)
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def decimals(values, raw=()) -> int | None:
    """Fixed decimals for a numeric column: three significant digits of its smallest non-zero magnitude; None for
    a column of integers (integral values none of which a CSV wrote as "1.0" or "1e3")."""
    nums = [x for x in values if x is not None and math.isfinite(x)]
    written_as_float = any(isinstance(v, str) and re.search(r"[.eE]", v) for v in raw)
    if nums and all(float(x).is_integer() and abs(x) < 1e15 for x in nums) and not written_as_float:
        return None
    small = min((abs(x) for x in nums if x != 0), default=1.0)
    return int(min(8, max(0, 2 - math.floor(math.log10(small)))))


def _cell(v, num, places) -> str:
    if isinstance(v, bool) or (isinstance(v, str) and v.strip() in ("True", "False")):
        return "yes" if str(v).strip() == "True" else "no"
    if num is None:
        if v is None or (isinstance(v, float) and math.isnan(v)) or str(v).strip().lower() in ("nan", ""):
            return "–"
        return _escape(str(v).strip())
    if not math.isfinite(num):
        return "–" if math.isnan(num) else ("∞" if num > 0 else "−∞")
    return f"{int(num):,d}" if places is None else f"{num:.{places}f}"


def _header(c) -> str:
    c = str(c)
    return "" if c.startswith("Unnamed:") else _escape(c)


def table_block(df: pd.DataFrame, label: str, caption: str, best: str = "", literal: tuple = ()) -> str:
    """A MyST list-table: fixed decimals per numeric column, yes/no for booleans, "–" for missing values, bold
    where the CSV marked a cell **x** or, with best="min"/"max", the best value of each numeric column but the
    first. Columns named in `literal` are shown as they are (text already formatted)."""
    cols = list(df.columns)
    raw = [[r[c] for c in cols] for _, r in df.iterrows()]
    nums = [[None if c in literal else _number(v) for c, v in zip(cols, row)] for row in raw]
    places = [decimals([row[j] for row in nums], [row[j] for row in raw])
              if any(row[j] is not None for row in nums) else None for j in range(len(cols))]
    # columns of one family ("gap 2", "gap 8", ...; "mean c0", "mean c1") share the most precise of their decimals
    family = [re.sub(r"\d+", "#", str(c)) for c in cols]
    for j, f in enumerate(family):
        mates = [places[k] for k in range(len(cols)) if family[k] == f and places[k] is not None]
        if places[j] is not None and mates:
            places[j] = max(mates)
    bold = [[_is_bold(v) for v in row] for row in raw]
    if best in ("min", "max"):
        pick = min if best == "min" else max
        for j in range(1, len(cols)):
            col = [row[j] for row in nums if row[j] is not None and math.isfinite(row[j])]
            if col:
                b = pick(col)
                for i, row in enumerate(nums):
                    bold[i][j] = bold[i][j] or row[j] == b
    lines = [f":::{{list-table}} {caption}", ":header-rows: 1", f":name: {label}", "",
             "* - " + "\n  - ".join(_header(c) or " " for c in cols)]
    for i, row in enumerate(raw):
        cells = [_cell(v, nums[i][j], places[j]) for j, v in enumerate(row)]
        cells = [f"**{c}**" if bold[i][j] and c not in ("–", "") else c for j, c in enumerate(cells)]
        lines.append("* - " + "\n  - ".join(c or " " for c in cells))
    return "\n".join(lines) + "\n:::\n"


def _link(href: str, text: str) -> str:
    return f'<a href="{htmllib.escape(href)}">{htmllib.escape(text)}</a>'


# --- artefacts ---------------------------------------------------------------------------------------------------
def _made_by(a: registry.Artifact, e: dict, src: Path) -> str:
    """"Made by notebook X", linked to its executed copy when the book has it (10_train-vae for model vae)."""
    nb = e.get("notebook", a.notebook)
    stems = [p.stem for p in sorted((src / "notebooks").glob("*.ipynb"))]
    model = a.fields.get("model")
    hits = [s for s in stems if s == nb or (s.startswith(nb + "-") and (model is None or s == f"{nb}-{model}"))]
    return f"Made by notebook {{doc}}`{nb} <notebooks/{hits[0]}>`." if hits else f"Made by notebook `{nb}`."


def artefact_block(a: registry.Artifact, e: dict, out: Path, src: Path, rel_out: str) -> str:
    """One artefact as MyST: a numbered figure (its animations inline after it), a table, or a link to the file."""
    caption, made_by = e.get("caption", a.key), _made_by(a, e, src)
    if not (out / e["file"]).exists():
        return (f"({a.key})=\n:::{{admonition}} {_escape(caption)}\n:class: warning\nThe manifest lists "
                f"`{e['file']}` but the run folder does not hold it.\n:::\n")
    if a.kind == "figure":
        caption = _escape(caption)
        dest = src / "artefacts" / e["file"]
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(out / e["file"], dest)
        parts = [f":::{{figure}} artefacts/{e['file']}", f":name: {a.key}", f":alt: {a.key}", "",
                 f"{caption} {made_by}", ":::", ""]
        for x in e.get("extra", []):
            if not (out / x).exists():
                continue
            if Path(x).suffix.lower() in ANIMATION:
                shutil.copyfile(out / x, src / "artefacts" / x)
                what = f"Animation of {a.number}" if a.number else "Animation"
                text = caption[len(a.number) + 2:] if a.number and caption.startswith(a.number + ": ") else caption
                parts += [f":::{{figure}} artefacts/{x}", f":alt: {a.key} animation", "",
                          f"{what}: {text}", ":::", ""]
            else:
                parts += [_link(f"{rel_out}/{x}", Path(x).name), ""]
        return "\n".join(parts)
    if a.kind == "table" and (out / e["file"]).exists():
        df = pd.read_csv(out / e["file"], dtype=str, keep_default_na=False)
        if df.empty:  # a list-table needs rows: the label goes on a note instead
            return (f"({a.key})=\n:::{{admonition}} {_escape(caption)}\nThis run's table has no rows. {made_by} CSV: "
                    f"{_link(rel_out + '/' + e['file'], Path(e['file']).name)}\n:::\n")
        note, limit = "", HISTORY_ROWS if a.role == "history" else MAX_ROWS
        if len(df) > limit:
            note = (f"The first and last {limit // 2} of {len(df):,d} rows; all of them in "
                    f"{_link(rel_out + '/' + e['file'], Path(e['file']).name)}.\n\n")
            df = pd.concat([df.head(limit // 2), df.tail(limit // 2)])
        return (table_block(df, a.key, _escape(caption), getattr(a, "best", "") or "") + "\n" + note
                + f"{made_by} CSV: {_link(rel_out + '/' + e['file'], Path(e['file']).name)}\n")
    return (f"({a.key})=\n{_escape(caption)} {made_by} File: "
            f"{_link(rel_out + '/' + e['file'], Path(e['file']).name)}\n")


def chapter_artefacts(chapter: str, manifest: dict, out: Path, src: Path, rel_out: str) -> str:
    """The chapter's artefacts of this run, under their registry sections, in the registry's order."""
    parts = []
    sections = [(s, [a for a in registry.ARTIFACTS if a.section == s and a.key in manifest
                     and chapter_of(a.notebook) == chapter]) for s in registry.SECTIONS]
    sections = [(s, items) for s, items in sections if items]
    for section, items in sections:
        if len(sections) > 1:  # a chapter of one section is that section
            parts.append(f"## {section}\n")
        parts += [artefact_block(a, manifest[a.key], out, src, rel_out) for a in items]
    return "\n".join(parts) or ":::{note}\nThis run wrote none of this chapter's figures or tables.\n:::\n"


def reference_names(a: registry.Artifact) -> list[str]:
    """ref_<key>, and ref_<role>_<field values> (ref_loss_vae), which stays when a key is renamed."""
    names = [f"ref_{a.key}"]
    by_role = "_".join(["ref", a.role, *map(str, a.fields.values())])
    return names + ([by_role] if by_role not in names else [])


def references(manifest: dict) -> dict:
    """{{ ref_... }}: a link to the artefact with its report number ("Figure 4a", else its key) as the text."""
    refs = {}
    for a in registry.ARTIFACTS:
        text = f"{{ref}}`{a.number or a.key} <{a.key}>`" if a.key in manifest else numbers_mod.MISSING
        for name in reference_names(a):
            refs.setdefault(name, text)
    return refs


# --- generated blocks --------------------------------------------------------------------------------------------
def _compare2020():
    try:
        from . import compare2020
    except ImportError:
        return None
    return compare2020


_NOT_BUILT = (":::{admonition} Not built\n:class: warning\n`humangen.pipeline.compare2020` is not in this "
              "checkout, so this table is not built.\n:::\n")


def _frame(name: str, out: Path):
    """compare2020.<name>(out), or the admonition that says why there is no table."""
    mod = _compare2020()
    if mod is None or not hasattr(mod, name):
        return _NOT_BUILT
    try:
        df = getattr(mod, name)(out)
    except (FileNotFoundError, KeyError, ValueError) as e:  # a partial run: say so, build the rest
        return (f":::{{admonition}} Not built from this run\n:class: warning\n{_escape(f'{type(e).__name__}: {e}')}"
                "\n:::\n")
    named = isinstance(df.index, pd.MultiIndex) or df.index.name is not None
    return df.reset_index() if named else df.reset_index(drop=True)


def _dropdown(title: str, body: str) -> str:
    return f"::::{{admonition}} {title}\n:class: dropdown\n\n{body}\n::::\n"


def published_block(out: Path) -> str:
    """Tables 1a/1b/2: latent / SLERP, the report's and ours, per model and step; the full side-by-side table
    and every published value in dropdowns."""
    wide = _frame("inpaint_side_by_side", out)
    long = _frame("published_vs_ours", out)
    if isinstance(long, str):
        return long
    parts = []
    if not isinstance(wide, str):
        short = [c for c in ("model", "step", "latent / linear, 2020", "latent / linear, ours") if c in wide]
        parts.append(table_block(wide[short], "table_2020_ratios", "Latent in-painting loss over SLERP's per model "
                                 "and step: the 2020 report's (its Tables 1a, 1b, 2) and ours; below one, the model "
                                 "beats SLERP."))
        parts.append(_dropdown("Tables 1a, 1b and 2 side by side: every column",
                               table_block(wide, "table_2020_side_by_side", "The report's latent loss, linear loss "
                                           "and difference beside ours, and ours over the report's.")))
    parts.append(_dropdown("Every published value and ours", table_block(
        long, "table_published_vs_ours", "Each value the 2020 report published (data/report2020/published.csv) "
        "beside ours, with the cell it is read from and the ratio.", literal=("published_text",))))
    return "\n".join(parts)


def claims_block(out: Path) -> str:
    """One row per claim: the claim, the 2020 evidence, ours, the verdict; how each verdict is decided below."""
    df = _frame("claims_table", out)
    if isinstance(df, str):
        return df
    cols = [c for c in ("claim", "evidence_2020", "ours", "verdict") if c in df] or list(df.columns)
    shown = df[cols].rename(columns={"evidence_2020": "evidence in the 2020 report", "ours": "our run"})
    parts = [table_block(shown, "table_claims", "Each claim of the 2020 report: its evidence there, what our "
                         "run measured, and the verdict.")]
    if "rule" in df:
        ids = df["id"] if "id" in df else pd.Series(range(1, len(df) + 1))
        rules = "\n".join(f"- `{i}`: {_escape(r)}" for i, r in zip(ids, df["rule"]))
        parts.append(_dropdown("How each verdict is decided", rules))
    return "\n".join(parts)


def claims_count(out: Path) -> str:
    """One sentence: how many of the 2020 report's claims get each verdict in this run (the claims table's)."""
    df = _frame("claims_table", out)
    if isinstance(df, str) or "verdict" not in df:
        return "The claims of the 2020 report are not judged in this run."
    counts = _compare2020().verdict_counts(df)
    said = {"reproduces": "reproduce", "partly": "reproduce partly", "does not reproduce": "do not reproduce"}
    parts = [f"{int(counts.get(v, 0))} {said[v]}" for v in ("reproduces", "partly", "does not reproduce")]
    tested = int(counts.get(_compare2020().NOT_TESTED, 0))
    return (f"Of the 2020 report's {len(df)} claims, {parts[0]}, {parts[1]} and {parts[2]}; {tested} "
            f"{'is' if tested == 1 else 'are'} not tested here ({{doc}}`reproduces`).")


def claim_substitutions(out: Path) -> dict:
    """claim_<cNN>_verdict and claim_<cNN>_ours per claim of the claims table (the chapter on the report's open
    questions quotes them), and claims_wall_s: the claims' sweeps' training time in all (Table 20)."""
    df = _frame("claims_table", out)
    ids = pd.read_csv(paths.DATA / "report2020" / "claims.csv")["id"]
    subs = {f"claim_{str(c).split('_')[0]}_{k}": numbers_mod.MISSING for c in ids for k in ("verdict", "ours")}
    subs.update(claims_wall_s=numbers_mod.MISSING, claims_settings=numbers_mod.MISSING)
    if not isinstance(df, str) and "verdict" in df:
        for _, r in df.iterrows():
            short = str(r["id"]).split("_")[0]
            subs[f"claim_{short}_verdict"] = str(r["verdict"])
            subs[f"claim_{short}_ours"] = str(r["ours"])
    sweep = Path(out) / "tables" / "table_claims_sweep.csv"
    if sweep.exists():
        t = pd.read_csv(sweep)
        wall = float(t.loc[t["sweep"] != "paper", "wall s"].sum())
        subs["claims_wall_s"] = f"{wall / 60:.0f} minutes ({wall:,.0f} s of one core)"
        subs["claims_settings"] = str(int((t["sweep"] != "paper").sum()))
    return subs


def numbers_block(numbers: dict) -> str:
    def where(v):
        row = ", ".join(f"{c or 'first column'} = {x}" if c != "#" else f"row {x}" for c, x in v["row"].items())
        return f"{v['source']}: {row}; column {v['column']}"

    rows = [{"name": k, "value": v["text"], "what": v.get("what", ""), "from": where(v)}
            for k, v in sorted(numbers.items())]
    if not rows:
        return "This run has none of the named numbers.\n"
    return table_block(pd.DataFrame(rows), "table_numbers", "Every number in this book's text and the cell it "
                       "comes from (numbers.json).", literal=("value",))


def environment_block(out: Path) -> str:
    pins = []
    req = paths.ROOT / "requirements.txt"
    for line in (req.read_text().splitlines() if req.exists() else []):
        name = line.split("#")[0].strip().split("==")[0].strip()
        if name:
            try:
                pins.append((name, importlib.metadata.version(name)))
            except importlib.metadata.PackageNotFoundError:
                pins.append((name, "not installed"))
    lines = [f"Python {platform.python_version()} on {platform.system()} {platform.machine()}; the book built "
             "with these packages:", "", "```text"] + [f"{n}=={v}" for n, v in pins] + ["```", ""]
    t = out / "timings.txt"
    lines += (["The run's own timings (`timings.txt`, written by the pipeline):", "", "```text",
               t.read_text().strip(), "```", ""] if t.exists() else
              ["This run wrote no `timings.txt`.", ""])
    return "\n".join(lines)


def models_block(out: Path) -> str:
    """Which run trained each model of this run (models.json, written by the pipeline from the store), and the
    last `make reproduce` record when the run left one."""
    f = Path(out) / "models.json"
    if not f.exists():
        return "This run used no model store: it trained every model it needed.\n"
    rec = json.loads(f.read_text())
    rows = []
    for m in rec["models"]:
        p, r = m.get("provenance") or {}, m.get("recipe") or {}
        length = f"{r['epochs']} epochs" if "epochs" in r else f"{r['steps']} steps" if "steps" in r else "–"
        rows.append({"model": m["target"], "this run": m["this_run"], "training": length,
                     "batch": r.get("batch_size"), "lr": r.get("lr"), "parameters": m.get("parameters"),
                     "MB": (m.get("bytes") or 0) / 1e6, "trained": (p.get("date") or "–")[:10],
                     "commit": p.get("commit", "–"), "trained as": p.get("trained_as", m["target"]),
                     "wall s": p.get("wall_s"),
                     "steps/s": p.get("steps_per_s"), "threads": p.get("threads"),
                     "machine": p.get("machine", "–"), "torch": p.get("torch", "–")})
    text = [f"Every model comes from the model store `{rec['store']}` (`humangen/pipeline/modelstore.py`): this run "
            "loaded the ones marked loaded, verified by their SHA-256, and trained and stored the others. Which run "
            "trained each, as its store record says:", "",
            table_block(pd.DataFrame(rows), "table_model_store", "The models of this run: each one's training "
                        "settings (AdamW for the in-betweeners, Adam for the pose models), size, and the run that "
                        "trained it (the store's records).",
                        literal=("commit", "trained", "trained as", "machine", "torch", "training", "lr"))]
    rep = Path(out) / "reproduction.md"
    text += ["", "### The last reproduction", "",
             rep.read_text() if rep.exists() else "No `make reproduce` record is in this run's folder yet.", ""]
    return "\n".join(text)


def notebooks_of(chapter: str, out: Path) -> list[Path]:
    nb = Path(out) / "notebooks"
    found = sorted(nb.glob("*.ipynb")) if nb.is_dir() else []
    return [f for f in found if chapter_of(f.stem.split("-")[0]) == chapter]


def _copy_notebook(f: Path, dest: Path) -> None:
    """An executed notebook into the book; one run once per model ("10_train-vae") gets the model in its title, so
    the chapter's three pages of one notebook are told apart."""
    import nbformat

    nb = nbformat.read(f, as_version=4)
    suffix = f.stem.partition("-")[2]
    first = next((c for c in nb.cells if c.cell_type == "markdown"), None)
    if suffix and first is not None and first.source.startswith("# "):
        head, _, rest = first.source.partition("\n")
        first.source = f"{head}: {suffix}\n{rest}"
    nbformat.write(nb, dest)


def notebooks_block(chapter: str, out: Path) -> str:
    files = notebooks_of(chapter, out)
    if not files:
        return "The executed notebooks of this chapter are not in this run.\n"
    return ("The executed notebooks behind this chapter: "
            + ", ".join(f"{{doc}}`notebooks/{f.stem}`" for f in files) + ".\n")


# --- the build ---------------------------------------------------------------------------------------------------
def prepare(out: Path, src: Path, rel_out: str) -> dict:
    """Fill a copy of book/ in `src` from the run in `out`; returns the numbers."""
    out = Path(out)
    shutil.copytree(SOURCE, src, dirs_exist_ok=True, ignore=shutil.ignore_patterns("_build", ".*"))
    manifest = {k: v for k, v in read_manifest(out).items() if k in registry.BY_KEY}
    nums = numbers_mod.write(out)
    toc = yaml.safe_load((src / "_toc.yml").read_text())
    chapters = [c["file"] for c in toc.get("chapters", [])]
    for c in toc.get("chapters", []):
        nbs = notebooks_of(c["file"], out)
        if nbs:
            c["sections"] = [{"file": f"notebooks/{f.stem}"} for f in nbs]
            (src / "notebooks").mkdir(exist_ok=True)
            for f in nbs:
                _copy_notebook(f, src / "notebooks" / f.name)
    write_text(src / "_toc.yml", yaml.safe_dump(toc, sort_keys=False))
    cfg = yaml.safe_load((src / "_config.yml").read_text())
    subs = {**numbers_mod.substitutions(nums), **references(manifest), "claims_count": claims_count(out),
            **claim_substitutions(out)}
    cfg.setdefault("parse", {})["myst_substitutions"] = subs
    write_text(src / "_config.yml", yaml.safe_dump(cfg, sort_keys=False))
    blocks = {
        "numbers": lambda ch: numbers_block(nums),
        "environment": lambda ch: environment_block(out),
        "models": lambda ch: models_block(out),
        "published_vs_ours": lambda ch: published_block(out),
        "claims": lambda ch: claims_block(out),
        "notebooks": lambda ch: notebooks_block(ch, out),
        "artefacts": lambda ch: chapter_artefacts(ch, manifest, out, src, rel_out),
    }
    for ch in ["index"] + chapters:
        page = src / f"{ch}.md"
        text = page.read_text()
        for name, make in blocks.items():
            marker = f"<!-- {name} -->"
            if marker in text:
                text = text.replace(marker, make(ch))
        write_text(page, text)
    return nums


def _sphinx(src: Path, log: Path) -> None:
    cmd = [sys.executable, "-c", "from jupyter_book.cli.main import main; main()", "build", str(src), "--quiet",
           "-W", "--keep-going"]
    env = {**os.environ, "PYDEVD_DISABLE_FILE_VALIDATION": "1"}
    with open(log, "w") as f:
        rc = subprocess.run(cmd, cwd=src, stdout=f, stderr=subprocess.STDOUT, env=env).returncode
    if rc != 0:
        tail = "\n    ".join(log.read_text().strip().splitlines()[-15:])
        raise RuntimeError(f"jupyter-book build failed (exit {rc}); the log: {log}\n    {tail}")


def replace_dir(new: Path, dest: Path) -> None:
    """Put the folder `new` at `dest`: the old one is renamed aside, the new one renamed in, the old one removed
    (never a half-written `dest`)."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    staged = Path(tempfile.mkdtemp(dir=dest.parent, prefix=f".{dest.name}.", suffix=".tmp"))
    staged.rmdir()
    if new.stat().st_dev == dest.parent.stat().st_dev:
        os.rename(new, staged)
    else:  # another file system: copy next to dest first, so the step that makes it dest is still a rename
        shutil.copytree(new, staged)
    old = None
    if dest.exists():
        old = dest.with_name(f".{dest.name}.old.{os.getpid()}.tmp")
        os.rename(dest, old)
    os.rename(staged, dest)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def build_book(out: Path, dest: Path | None = None) -> Path:
    """Build the book of the run in `out` into `dest` (default <out>/book); returns dest/index.html."""
    out = Path(out).resolve()
    dest = Path(dest).resolve() if dest else out / "book"
    paths.BUILD.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(dir=paths.BUILD, prefix="book-"))
    try:
        src = work / "src"
        prepare(out, src, os.path.relpath(out, dest))
        _sphinx(src, work / "build.log")
        replace_dir(src / "_build" / "html", dest)
    except BaseException:
        print(f"book sources kept for inspection: {work}", file=sys.stderr)
        raise
    shutil.rmtree(work, ignore_errors=True)
    return dest / "index.html"


def main(argv=None) -> int:
    from .profiles import relative

    ap = argparse.ArgumentParser(prog="python -m humangen.pipeline.book", description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="reports", help="the run's output folder (default: reports)")
    ap.add_argument("--dest", default=None, help="where the HTML goes (default: <out>/book)")
    args = ap.parse_args(argv)
    out = Path(args.out) if Path(args.out).is_absolute() else paths.ROOT / args.out
    if not (out / "manifest.json").exists():
        raise SystemExit(f"{relative(out)}: no manifest.json (run the pipeline first)")
    t = time.perf_counter()
    index = build_book(out, Path(args.dest) if args.dest else None)
    print(f"book: {relative(index)} ({time.perf_counter() - t:.1f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
