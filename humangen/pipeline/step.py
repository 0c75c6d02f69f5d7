"""One step of the pipeline in a process of its own (the runner starts it with the step's thread settings):

    python -m humangen.pipeline.step '{"kind": "train", "target": "vae", "profile": "paper", "out_dir": "reports"}'

A training trains (or finds) one model through the model cache; a notebook is executed with papermill into
<out>/notebooks/ and stored clean there. Failure: exit status 1 and one line on stderr saying where.
"""
from __future__ import annotations

import json
import sys

from .. import paths
from .profiles import relative, resolve


def train(spec: dict) -> None:
    from . import models

    prof = resolve(spec["profile"], out_dir=spec["out_dir"])
    models.train_target(prof, spec["target"], retrain=bool(spec.get("retrain")))


def notebook(spec: dict) -> None:
    import papermill as pm

    from .store import store_clean

    params = {"profile": spec["profile"], "out_dir": spec["out_dir"]}
    if spec.get("model"):
        params["model"] = spec["model"]
    src = paths.NOTEBOOKS / f"{spec['target']}.ipynb"
    out = resolve(spec["profile"], out_dir=spec["out_dir"])["out_dir"]
    dst = paths.ROOT / out / "notebooks" / (spec["target"] + (f"-{spec['model']}" if spec.get("model") else "")
                                            + ".ipynb")
    dst.parent.mkdir(parents=True, exist_ok=True)
    try:
        pm.execute_notebook(str(src), str(dst), parameters=params, cwd=str(paths.NOTEBOOKS), progress_bar=False,
                            kernel_name=spec.get("kernel"), request_save_on_cell_execute=False)
    except pm.PapermillExecutionError as e:
        store_clean(dst, keep_images=True)
        raise SystemExit(f"notebook {spec['target']} failed in cell {e.exec_count}: {e.ename}: {e.evalue}\n"
                         f"  the executed notebook with the traceback: {relative(dst)}") from None
    store_clean(dst, keep_images=True)


def main(argv=None) -> int:
    spec = json.loads((argv or sys.argv[1:])[0])
    {"train": train, "notebook": notebook}[spec["kind"]](spec)
    return 0


if __name__ == "__main__":
    sys.exit(main())
