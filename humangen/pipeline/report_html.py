"""report.html: every recorded artefact of an output folder under its section, in the registry's order, with the
caption and the notebook that made it."""
from __future__ import annotations

import html
from pathlib import Path

import pandas as pd

from ..atomic import write_text
from . import registry
from .artifacts import read_manifest

MAX_HTML_ROWS = 20
STYLE = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;line-height:1.4;color:#222}"
         "img{max-width:100%;border:1px solid #ddd} figure{margin:1.5em 0} figcaption{font-size:.92em;color:#444}"
         "table{border-collapse:collapse;font-size:.85em;margin:.5em 0} td,th{border:1px solid #ccc;"
         "padding:2px 6px;text-align:right} .src{color:#888;font-size:.85em}")


def _link(file: str) -> str:
    return f"<a href='{html.escape(file)}'>{html.escape(Path(file).name)}</a>"


def _entry(out: Path, e: dict) -> str:
    src = f"<div class='src'>made by notebooks/{html.escape(e['notebook'])}.ipynb</div>"
    key, caption = html.escape(e["key"]), html.escape(e["caption"])
    if e["kind"] == "figure":
        links = "".join(" " + _link(x) for x in e.get("extra", []))
        return (f"<figure><img src='{html.escape(e['file'])}' alt='{key}'><figcaption><b>{key}</b>: {caption}"
                f"{' Animation:' + links if links else ''}</figcaption>{src}</figure>")
    if e["kind"] != "table":  # per-window rows, a model: a link
        return f"<p><b>{key}</b>: {caption} {_link(e['file'])}</p>{src}"
    df = pd.read_csv(out / e["file"])
    more = ""
    if len(df) > MAX_HTML_ROWS:  # per-epoch histories: the first and last rows, the rest in the CSV
        more = f"<p>{len(df)} rows; first and last {MAX_HTML_ROWS // 2} shown, all in {_link(e['file'])}.</p>"
        df = pd.concat([df.head(MAX_HTML_ROWS // 2), df.tail(MAX_HTML_ROWS // 2)])
    return (f"<h3>{key}</h3><p>{caption}</p>" + more
            + df.to_html(index=False, float_format=lambda v: f"{v:.6g}", border=0) + src)


def build_html(out: Path, prof: dict | None = None) -> Path:
    manifest = read_manifest(out)
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>humangen report</title><style>{STYLE}"
             "</style></head><body>", "<h1>Generative model of human body motion for walking: a reproduction</h1>",
             "<p>Every figure and table below was written by the notebooks named under it, executed by "
             "<code>python -m humangen.pipeline</code>"
             + (f" with the <b>{html.escape(prof['name'])}</b> profile on dataset "
                f"<b>{html.escape(prof['dataset'])}</b>" if prof else "") + ".</p>"]
    for section in registry.SECTIONS:
        entries = [manifest[a.key] for a in registry.ARTIFACTS if a.section == section and a.key in manifest]
        if entries:
            parts.append(f"<h2>{html.escape(section)}</h2>")
            parts += [_entry(out, e) for e in entries]
    parts.append("</body></html>")
    path = Path(out) / "report.html"
    write_text(path, "\n".join(parts))
    return path
