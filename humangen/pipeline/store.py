"""Notebooks stored clean: the executed copies the pipeline writes, and the source notebooks with the outputs of a
smoke run (for nbval and for readers on the web).

    python -m humangen.pipeline.store            # execute every notebooks/NN_*.ipynb with its own defaults, in place
    python -m humangen.pipeline.store --clean reports/notebooks/*.ipynb   # clean executed copies again

Clean means: no execution timings or papermill metadata, no stderr (warnings name machine paths), no progress bars
or widgets, and paths inside the project written relative to it, so the committed notebooks only change when a
result does. The source notebooks keep no embedded images (the figures are files under the output folder; a
notebook shows them when run; the one exception is notebook 00's HTML5 player, whose frames live inside its HTML
and whose ids are digests, so it too is byte-equal from run to run); the executed copies of a run keep their
figures (PNG and GIF, written without timestamps), so reports/notebooks/ opens in JupyterLab, and the book's
notebook pages show every figure.
"""
from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path

import nbformat

from .. import paths
from ..atomic import atomic_path

KEEP_MIME = ("text/plain", "text/html", "text/markdown")
IMAGES = ("image/png", "image/gif", "image/jpeg")
# an object's default repr, e.g. a pandas Styler's beside its HTML: its memory address changes every run
_ADDRESS_REPR = re.compile(r"<[\w.]+ (object )?at 0x[0-9a-f]+>")


def _relative(text):
    root = str(paths.ROOT) + os.sep
    if isinstance(text, list):
        return [t.replace(root, "") for t in text]
    return text.replace(root, "")


def _clean_output(out, keep_images: bool = False):
    """The output as it is stored, or None to drop it."""
    if out.output_type == "stream":
        if out.name == "stderr":
            return None
        out.text = _relative(out.text)
    elif out.output_type in ("display_data", "execute_result"):
        keep = KEEP_MIME + (IMAGES if keep_images else ())
        data = {k: (v if k in IMAGES else _relative(v)) for k, v in out.data.items() if k in keep}
        if not data or set(data) == {"text/plain"} and "<IPython.core.display" in str(data["text/plain"]):
            return None
        plain = "".join(data.get("text/plain", ""))
        if len(data) > 1 and _ADDRESS_REPR.fullmatch(plain.strip()):
            del data["text/plain"]
        out.data = data
        out.metadata = {}
    return out


def clean(nb, keep_images: bool = False) -> None:
    nb.metadata.pop("papermill", None)
    nb.metadata.pop("widgets", None)
    for cell in nb.cells:
        cell.metadata.pop("papermill", None)
        cell.metadata.pop("execution", None)
        cell.source = _relative(cell.source)  # papermill's injected parameters, when given absolute paths
        if "injected-parameters" in cell.metadata.get("tags", []):
            cell.id = "injected-parameters"  # papermill gives it a random id every run
        if cell.cell_type == "code":
            cell.outputs = [o for o in (_clean_output(o, keep_images) for o in cell.get("outputs", [])) if o is not None]


def store_clean(path: Path, keep_images: bool = False) -> None:
    nb = nbformat.read(path, as_version=4)
    clean(nb, keep_images)
    with atomic_path(path) as tmp:
        nbformat.write(nb, tmp)


def store(names: list[str] | None = None, timeout: int = 1800) -> None:
    """Execute the source notebooks with their own defaults (the smoke profile) and store them clean, in place."""
    from nbclient import NotebookClient

    os.environ["HUMANGEN_PROGRESS"] = "0"
    files = sorted(paths.NOTEBOOKS.glob("[0-9][0-9]_*.ipynb"))
    for f in [f for f in files if not names or f.stem in names]:
        print(f"executing {f.name} ...", flush=True)
        nb = nbformat.read(f, as_version=4)
        NotebookClient(nb, timeout=timeout, kernel_name="python3",
                       resources={"metadata": {"path": str(paths.NOTEBOOKS)}}).execute()
        clean(nb)
        with atomic_path(f) as tmp:
            nbformat.write(nb, tmp)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m humangen.pipeline.store", description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="notebook stems (default: all)")
    ap.add_argument("--clean", nargs="+", metavar="IPYNB", help="only clean these executed notebooks, in place")
    args = ap.parse_args(argv)
    if args.clean:
        for f in args.clean:
            store_clean(Path(f), keep_images=True)
    else:
        store(args.names)
    return 0


if __name__ == "__main__":
    sys.exit(main())
