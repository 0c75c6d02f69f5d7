"""Scoring once: the evaluation's rows read from the store (humangen.pipeline.rowcache) against computed afresh,
same run, same methods, gaps and protocols; prints the ratio, and checks the two are the same rows bit for bit.

The methods are those every notebook scores and a latent fill of the report's kind (a PCA of the VAE's latent size,
so no trained model is needed): hold, lerp, SLERP, PCA 8, on cmu-walk's test split at the paper profile's gaps and
stride, both protocols.

    .venv/bin/python benchmarks/bench_rowcache.py [--repeats 3] [--stride-scale 2.0]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import pandas as pd  # noqa: E402

from humangen import evaluation as E  # noqa: E402
from humangen.datasets import load_dataset  # noqa: E402
from humangen.pipeline import claims, rowcache  # noqa: E402
from humangen.pipeline.methods import baselines  # noqa: E402
from humangen.pipeline.profiles import resolve  # noqa: E402


def score(ds, methods, gaps, stride, store) -> tuple[float, pd.DataFrame]:
    t = time.perf_counter()
    rows = pd.concat([rowcache.evaluate(ds, methods, gaps, p, stride, store=store) for p in E.PROTOCOLS],
                     ignore_index=True)
    return time.perf_counter() - t, rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--stride-scale", type=float, default=resolve("paper")["evaluation"]["stride_scale"])
    a = ap.parse_args()
    ds = load_dataset("cmu-walk")
    gaps = resolve("paper")["evaluation"]["gaps"]
    methods = baselines({"PCA 8": claims.pca_fill(ds, 8)})
    with tempfile.TemporaryDirectory() as store:
        fresh = min(score(ds, methods, gaps, a.stride_scale, None)[0] for _ in range(a.repeats))
        _, first = score(ds, methods, gaps, a.stride_scale, store)  # fills the store
        stored, rows = min((score(ds, methods, gaps, a.stride_scale, store) for _ in range(a.repeats)),
                           key=lambda r: r[0])
    pd.testing.assert_frame_equal(rows, first, check_exact=True)
    print(f"evaluation rows of {len(methods)} methods x {len(gaps)} gaps x {len(E.PROTOCOLS)} protocols on "
          f"{ds.name}'s test split ({len(rows)} rows, best of {a.repeats}): computed {fresh:.2f} s, read from the "
          f"store {stored:.2f} s: **{fresh / stored:.1f}x**, the same rows bit for bit")


if __name__ == "__main__":
    main()
