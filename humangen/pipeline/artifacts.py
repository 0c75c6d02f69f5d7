"""Writing the registered artefacts of one notebook into an output folder, each recorded in the folder's manifest.

The book is assembled from the manifest, so every caption and file in it comes from the code that made it;
what a key may be, its caption and its number come from `registry`.
"""
from __future__ import annotations

import fcntl
import gzip
import json
import os
from pathlib import Path

import pandas as pd

from .. import paths
from ..atomic import atomic_path, write_text
from . import registry
from .registry import Artifact, RegistryError

MANIFEST = "manifest.json"


def out_dir(path: str | os.PathLike) -> Path:
    """An output folder; relative paths are taken from the project root, never the working folder."""
    p = Path(path)
    p = p if p.is_absolute() else paths.ROOT / p
    for sub in ("figures", "tables"):
        (p / sub).mkdir(parents=True, exist_ok=True)
    return p


def read_manifest(out: Path) -> dict:
    mpath = Path(out) / MANIFEST
    return json.loads(mpath.read_text()) if mpath.exists() else {}


def to_markdown(df: pd.DataFrame, floatfmt: str = ".6f", index: bool = False) -> str:
    """A GitHub-style Markdown table (pandas' to_markdown needs the optional `tabulate`)."""
    d = df.reset_index() if index else df

    def cell(v):
        return format(v, floatfmt) if isinstance(v, float) else str(v)

    head = "| " + " | ".join(str(c) for c in d.columns) + " |"
    sep = "|" + "|".join("---" for _ in d.columns) + "|"
    rows = ["| " + " | ".join(cell(v) for v in r) + " |" for r in d.itertuples(index=False)]
    return "\n".join([head, sep, *rows]) + "\n"


class Outputs:
    """Where one notebook's artefacts go: `dir` (the output folder) and the notebook that writes them.

    Every save names the artefact by role and fields (see registry.find) and passes the caption's values."""

    def __init__(self, dir: str | os.PathLike, notebook: str):
        self.dir = out_dir(dir)
        self.notebook = notebook

    def artifact(self, role: str, **values) -> Artifact:
        a = registry.find(role, **values)
        if a.notebook != self.notebook:
            raise RegistryError(f"{a.key} is registered as written by {a.notebook}, not {self.notebook}")
        return a

    def path(self, role: str, **values) -> Path:
        """The file an artefact is written to (for code that writes it itself, e.g. the layer diagram)."""
        return self.dir / self.artifact(role, **values).file

    def save_figure(self, fig, role: str, dpi: int = 110, **values) -> Path:
        """A matplotlib figure as figures/<key>.png, recorded; the figure is closed."""
        import matplotlib.pyplot as plt

        path = self.path(role, **values)
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi, bbox_inches="tight", format="png")
        plt.close(fig)
        return self.record_figure(path, role, **values)

    def record_figure(self, path: Path, role: str, extra: list[Path] | None = None, **values) -> Path:
        """Record a figure file written by other code (pyvista renders, GIFs: `extra`)."""
        a = self.artifact(role, **values)
        self._record(a, values, extra=[str(Path(e).relative_to(self.dir)) for e in (extra or [])])
        return path

    def save_table(self, df: pd.DataFrame, role: str, floatfmt: str = ".6f", index: bool = False,
                   **values) -> Path:
        """tables/<key>.csv and .md, recorded."""
        a = self.artifact(role, **values)
        csv = self.dir / a.file
        with atomic_path(csv) as tmp:
            df.to_csv(tmp, index=index)
        md = csv.with_suffix(".md")
        write_text(md, to_markdown(df, floatfmt=floatfmt, index=index))
        self._record(a, values, markdown=str(md.relative_to(self.dir)))
        return csv

    def save_rows(self, rows: pd.DataFrame, role: str, **values) -> Path:
        """Per-window evaluation rows as gzipped CSV (kept for anyone recomputing the summaries), recorded."""
        a = self.artifact(role, **values)
        path = self.dir / a.file
        # no time and no (temporary, random) file name in the gzip header: the same rows, the same bytes
        data = gzip.compress(rows.to_csv(index=False, float_format="%.6g").encode(), mtime=0)
        with atomic_path(path) as tmp:
            Path(tmp).write_bytes(data)
        self._record(a, values)
        return path

    def save_model(self, ck: dict, role: str, kind: str, **values) -> Path:
        """A small copy of a checkpoint (no optimiser state, RNG or history), recorded; in checkpoints.save's format,
        but serialised in memory first: torch names the archive inside after the file it writes, and the temporary
        file's name is random, so the same model would be other bytes on every run."""
        import io

        import torch

        from .. import checkpoints

        a = self.artifact(role, **values)
        small = {k: v for k, v in ck.items() if k not in ("optimizer", "rng", "history", "format", "torch")}
        small = {"format": checkpoints.FORMATS[kind], "torch": str(torch.__version__), **small}
        checkpoints.plain(small.get("config", {}), f"{a.file}: config")
        buf = io.BytesIO()
        torch.save(small, buf)
        path = self.dir / a.file
        with atomic_path(path) as tmp:
            Path(tmp).write_bytes(buf.getvalue())
        self._record(a, values)
        return path

    def save_with(self, role: str, write, **values) -> Path:
        """An artefact that `write(path)` writes (atomically itself), recorded."""
        a = self.artifact(role, **values)
        write(self.dir / a.file)
        self._record(a, values)
        return self.dir / a.file

    def save_bvh(self, motion, name: str) -> Path:
        """A motion as bvh/<name>.bvh, so in-painted motions open in Blender (not a report artefact)."""
        from ..io.bvh import write_bvh

        return write_bvh(motion, self.dir / "bvh" / f"{name}.bvh")

    def _record(self, a: Artifact, values: dict, **more) -> None:
        entry = {"kind": a.kind, "key": a.key, "file": a.file, "caption": a.full_caption(**values),
                 "notebook": self.notebook, **more}
        # Notebooks run in parallel processes: serialise the read-modify-write.
        mpath = self.dir / MANIFEST
        with open(self.dir / ".manifest.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            manifest = read_manifest(self.dir)
            manifest[a.key] = entry
            write_text(mpath, json.dumps(manifest, indent=1, sort_keys=True))


def prune(out: Path) -> list[str]:
    """Forget what a complete run no longer makes: manifest entries whose key the registry does not list (an
    artefact renamed or merged since an earlier run) and their files, unless a listed entry records the same file.
    Returns the files removed, relative to `out`."""
    out = Path(out)
    manifest = read_manifest(out)
    live = {k: e for k, e in manifest.items() if k in registry.BY_KEY}
    if len(live) == len(manifest):
        return []
    keep = {f for e in live.values() for f in [e["file"], *e.get("extra", [])]}
    removed = []
    for k, e in manifest.items():
        if k in live:
            continue
        files = [e.get("file", ""), *e.get("extra", [])]
        if e.get("kind") == "table" and files[0]:
            files.append(str(Path(files[0]).with_suffix(".md")))
        for f in files:
            if f and f not in keep and (out / f).is_file():
                (out / f).unlink()
                removed.append(f)
    write_text(out / MANIFEST, json.dumps(live, indent=1, sort_keys=True))
    return removed
