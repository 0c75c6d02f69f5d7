"""The Jupyter Book: it builds from a small synthetic run, renders in headless Chromium, and holds every artefact
exactly once, every referenced figure and table, clean tables and numbers equal to their CSV cells."""
import json
import re
import shutil
import subprocess
import tempfile
from html.parser import HTMLParser
from pathlib import Path

import pytest

from humangen import paths
from humangen.pipeline import book, registry

REPORTS = paths.REPORTS


class _Values(dict):
    """Any caption value: a caption's fields as they are, every other value a "1" whatever its format."""

    def __missing__(self, key):
        return _One()


class _One:
    def __format__(self, spec):
        return "1"


def fake_run(out: Path, with_notebooks: bool = True) -> Path:
    """An output folder like a run's, for every registry artefact: the committed reports/ CSV where there is one
    (real tables and per-window rows; a table without one is left out), small generated images for figures and their animations,
    placeholders for per-window rows and models; the manifest of those, timings and one executed notebook."""
    from PIL import Image, ImageDraw

    manifest = {}
    for a in registry.ARTIFACTS:
        e = {"kind": a.kind, "key": a.key, "file": a.file, "notebook": a.notebook,
             "caption": (f"{a.number}: " if a.number else "") + a.caption.format_map(_Values(a.fields))}
        dest = out / a.file
        dest.parent.mkdir(parents=True, exist_ok=True)
        if a.kind in ("table", "rows"):  # the 2020 comparison reads the per-window rows too
            if not (REPORTS / a.file).exists():
                continue
            shutil.copyfile(REPORTS / a.file, dest)
        elif a.kind == "figure":
            e["extra"] = [str(Path(a.file).with_suffix(".gif"))] if (REPORTS / a.file).with_suffix(".gif").exists() \
                else []
            for f in [a.file, *e["extra"]]:
                im = Image.new("RGB", (160, 100), "white")
                ImageDraw.Draw(im).line([(10, 90), (150, 10)], fill="navy", width=4)
                im.save(out / f, format="GIF" if f.endswith(".gif") else "PNG")
        else:
            dest.write_bytes(b"placeholder")
        manifest[a.key] = e
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1))
    (out / "timings.txt").write_text("# 2026-01-01T00:00:00 profile smoke; 2 cores used; machine: test\n"
                                     "step cores planned s start s wall s\ntotal (wall)  42\n\n")
    if with_notebooks and (REPORTS / "notebooks" / "00_data.ipynb").exists():
        (out / "notebooks").mkdir(exist_ok=True)
        shutil.copyfile(REPORTS / "notebooks" / "00_data.ipynb", out / "notebooks" / "00_data.ipynb")
    return out


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    out = fake_run(tmp_path_factory.mktemp("run"))
    index = book.build_book(out)
    return out, index.parent


class _Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.imgs, self.ids, self.text, self.tables, self._in, self._skip = [], [], [], [], 0, 0
        self._cell = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.imgs.append(a.get("src", ""))
        if "id" in a:
            self.ids.append(a["id"])
        if tag in ("script", "style"):
            self._skip += 1
        if tag == "table":
            self.tables.append([])
            self._in += 1
        if tag in ("td", "th") and self._in:
            self._cell = []

    def handle_endtag(self, tag):
        if tag in ("script", "style"):
            self._skip -= 1
        if tag == "table":
            self._in -= 1
        if tag in ("td", "th") and self._cell is not None:
            self.tables[-1].append("".join(self._cell).strip())
            self._cell = None

    def handle_data(self, data):
        if not self._skip:
            self.text.append(data)
            if self._cell is not None:
                self._cell.append(data)


def _pages(dest: Path):
    for f in sorted(dest.rglob("*.html")):
        if "_static" in f.parts or f.name in ("search.html", "genindex.html"):
            continue
        p = _Page()
        p.feed(f.read_text())
        yield f, p


def test_book_builds_with_every_artefact_once(built):
    out, dest = built
    assert (dest / "index.html").exists()
    manifest = json.loads((out / "manifest.json").read_text())
    ids = [i for _, p in _pages(dest) for i in p.ids]
    for key in manifest:  # docutils writes a label's underscores as hyphens
        n = ids.count(key.replace("_", "-"))
        assert n == 1, f"{key} appears {n} times in the book"


def test_every_image_exists_and_figure_and_table_references_resolve(built):
    _, dest = built
    text, captions = [], set()
    for f, p in _pages(dest):
        for src in p.imgs:
            if not src.startswith(("http:", "https:", "data:")):
                assert (f.parent / src.split("#")[0].split("?")[0]).exists(), f"{f.name}: broken image {src}"
        body = " ".join(p.text)
        text.append(body)
        captions |= set(re.findall(r"\b((?:Figure|Table) \d+[a-z]?):", body))
    refs = set()
    for word, nums in re.findall(r"\b(Figure|Table)s? (\d+[a-z]?(?:(?:,? and |, )\d+[a-z]?)*)", " ".join(text)):
        refs |= {f"{word} {n}" for n in re.findall(r"\d+[a-z]?", nums)}  # "Figures 6, 7 and 11" too
    # "Table 1" (the 2020 report's name for Tables 1a and 1b together) resolves to its lettered parts
    missing = [r for r in refs if r not in captions and not any(re.fullmatch(re.escape(r) + "[a-z]", c)
                                                                for c in captions)]
    assert refs and not missing, f"references without a figure or table: {sorted(missing)}"


def test_rendered_tables_are_clean(built):
    _, dest = built
    cells = [c for _, p in _pages(dest) for t in p.tables for c in t]
    assert cells
    for bad in ("**", "Unnamed"):
        assert not [c for c in cells if bad in c], bad
    assert not [c for c in cells if re.search(r"\bnan\b", c, re.I)]


def _cell(csv: Path, row: dict, column: str, text: bool = False) -> float | str:
    """The cell read with plain pandas (not the code under test): rows matched on the CSV's text."""
    import pandas as pd

    df = pd.read_csv(csv, dtype=str, keep_default_na=False)
    if "#" in row:
        r = df.iloc[int(row["#"])]
    else:
        mask = pd.Series(True, index=df.index)
        for col, val in row.items():
            mask &= df[col or df.columns[0]] == str(val)
        (r,) = [x for _, x in df[mask].iterrows()]
    to = lambda v: float(v == "True") if v in ("True", "False") else float(v.strip("*"))  # noqa: E731
    if text:
        return r[column].strip("*").strip()
    if column in df.columns:
        return to(r[column])
    a, b = column.split(" / ")
    return to(r[a]) / to(r[b])


def test_numbers_equal_their_csv_cells(built):
    out, dest = built
    got = json.loads((out / "numbers.json").read_text())
    assert "ratio_vae_step2" in got and "inbetween_ratio_context_gap128" in got and got["run_wall_time"]["value"] == 42
    text = " ".join(" ".join(p.text) for _, p in _pages(dest))
    for name, n in got.items():
        if n["source"].endswith(".csv") and isinstance(n["value"], str):  # a verdict: the cell's text
            assert _cell(out / n["source"], n["row"], n["column"], text=True) == n["value"], name
        elif n["source"].endswith(".csv"):
            assert _cell(out / n["source"], n["row"], n["column"]) == pytest.approx(n["value"], rel=1e-12), name
        assert n["text"] in text, f"{name} ({n['text']}) is not in the book"
    page = _Page()  # the front page quotes the 2020 models' ratios and the in-betweener's
    page.feed((dest / "index.html").read_text())
    summary = " ".join(page.text)
    for name in ("ratio_ae_large_step2", "ratio_vae_step2", "inbetween_ratio_keyframes_gap128"):
        assert got[name]["text"] in summary, name


def test_chapter_prose_has_no_typed_number():
    for f in sorted((paths.ROOT / "book").glob("*.md")):
        text = f.read_text()
        text = re.sub(r"```.*?```", "", text, flags=re.S)  # commands
        text = re.sub(r"\{\{.*?\}\}|`[^`]*`|<!--.*?-->|\(\w+\)=", "", text)  # substitutions, code, markers
        text = text.replace("2020", "")  # the report's name ("the 2020 report")
        typed = re.findall(r".{0,20}\d.{0,20}", text)
        assert not typed, f"{f.name}: typed numbers in {typed}"


def test_front_page_renders_in_chromium(built, tmp_path):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("chromium is not installed (apt-get install chromium; .ci/run does)")
    from PIL import Image

    _, dest = built
    png = tmp_path / "front.png"
    subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                    "--disable-background-networking", "--disable-component-update", "--disable-sync",
                    f"--user-data-dir={tempfile.mkdtemp(dir=tmp_path)}", f"--screenshot={png}",
                    "--window-size=1200,1600", (dest / "index.html").as_uri()],
                   check=True, capture_output=True, timeout=120)
    im = Image.open(png).convert("RGB")
    colours = im.getcolors(im.width * im.height)
    top = max(c for c, _ in colours)
    assert top / (im.width * im.height) < 0.97, "the front page renders (nearly) blank"
    assert len(colours) > 20


def test_no_machine_paths_in_committed_reports_and_notebooks():
    try:
        files = subprocess.run(["git", "ls-files", "reports", "notebooks"], cwd=paths.ROOT, check=True,
                               capture_output=True, text=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    bad = []
    for f in files:
        p = paths.ROOT / f
        if p.suffix in (".png", ".gif", ".pt", ".gz") or not p.is_file():
            continue
        text = p.read_text(errors="replace")
        bad += [f"{f}: {m}" for m in sorted(set(re.findall(r"(?:/work/|/home/|/tmp/|/root/)\S{0,40}", text)))[:2]]
    assert not bad, "absolute machine paths:\n" + "\n".join(bad)


def test_table_block_formats_cells():
    import pandas as pd

    df = pd.DataFrame({"Unnamed: 0": ["02_01", "08"], "err": ["**0.083**", "nan"], "n": ["12", "1918"],
                       "ok": ["True", "False"], "tiny": ["7.33895e-05", "0.0002"]})
    md = book.table_block(df, "t", "caption")
    assert "- 02\\_01" in md and "- 08" in md  # labels stay text (escaped for MyST)
    assert "**0.0830**" in md and "–" in md and "1,918" in md and "yes" in md and "no" in md
    assert "0.0000734" in md and "0.0002000" in md and "e-05" not in md  # fixed decimals per column
    assert "Unnamed" not in md and "nan" not in md
    best = book.table_block(pd.DataFrame({"method": ["a", "b"], "gap 1": ["2.0", "1.5"]}), "t", "c", best="min")
    assert "**1.50**" in best and "**2.00**" not in best


def test_an_empty_table_keeps_its_label_on_a_note(tmp_path):
    a = next(x for x in registry.ARTIFACTS if x.key == "table_mix_fit")
    (tmp_path / "tables").mkdir()
    (tmp_path / "tables" / "fit.csv").write_text("model,steps\n")  # a header, no rows (a smoke run's Table 24c)
    md = book.artefact_block(a, {"file": "tables/fit.csv", "caption": "Table 24c: why."}, tmp_path, tmp_path, "..")
    assert md.startswith("(table_mix_fit)=\n:::{admonition} Table 24c: why.") and "has no rows" in md
    assert "list-table" not in md


def test_replace_dir_swaps_whole_folders(tmp_path):
    dest = tmp_path / "book"
    dest.mkdir()
    (dest / "old.html").write_text("old")
    new = tmp_path / "new"
    new.mkdir()
    (new / "index.html").write_text("new")
    book.replace_dir(new, dest)
    assert sorted(p.name for p in dest.iterdir()) == ["index.html"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["book"]  # nothing left beside it


def test_every_metric_and_method_is_defined_in_the_book():
    """The Metrics and methods chapter defines every metric the evaluation computes (by its label) and every
    method the tables name."""
    from humangen.evaluation import METRICS

    text = (paths.ROOT / "book" / "metrics.md").read_text().lower()
    missing = [key for key in METRICS if key.lower() not in text]  # each by its column name (`pos_cm`, `l2q`, ...)
    assert not missing, f"metrics.md does not define {missing}"
    for method in ("**hold**", "**lerp**", "**slerp**", "**latent**", "**in-betweener**", "**calibration",
                   "**gate**", "**placements.**", "**gap.**"):
        assert method in text, method
