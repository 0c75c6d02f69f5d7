"""Score an in-betweening checkpoint against SLERP the way the evaluation does: per gap length, both protocols.

    .venv/bin/python benchmarks/bench_inbetween.py build/inbetween/paper/checkpoint.pt            # test: 08, 09
    .venv/bin/python benchmarks/bench_inbetween.py CKPT --subjects 06 --out val.csv                # validation

The evaluation engine (humangen.evaluation.evaluate, position metric only) scores the model and SLERP
(fill_slerp, root="lerp") on the same gap windows, each wiped to what its protocol allows. Rows: protocol, gap,
subject (and "all"), windows, frames, SLERP cm, model cm, ratio = model / SLERP (window means; within one gap
length every window has the same frames, so these are the frame-weighted means too).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from humangen.datasets import load_dataset  # noqa: E402
from humangen.evaluation import GAPS, PROTOCOLS, evaluate  # noqa: E402
from humangen.fills import InbetweenFill, fill_slerp  # noqa: E402


def score(ckpt, ds, trials, gaps=GAPS, protocols=tuple(PROTOCOLS)) -> pd.DataFrame:
    rows = []
    for proto in protocols:
        methods = {"model": InbetweenFill.from_checkpoint(ckpt, context=PROTOCOLS[proto]), "SLERP": fill_slerp}
        rows.append(evaluate(ds, methods, gaps=list(gaps), protocol=proto, trials=trials, with_l2p=False,
                             metrics=("pos_cm",)))
    df = pd.concat(rows, ignore_index=True)
    df = df.pivot_table(index=["protocol", "gap", "subject", "trial", "a"], columns="method", values="pos_cm")
    df = df.reset_index()
    out = []
    for keys, grp in [(k, v) for k, v in df.groupby(["protocol", "gap", "subject"])] + \
            [((p, g, "all"), v) for (p, g), v in df.groupby(["protocol", "gap"])]:
        s, mo = grp["SLERP"].mean(), grp["model"].mean()
        out.append({"protocol": keys[0], "gap": keys[1], "subject": keys[2], "windows": len(grp),
                    "frames": len(grp) * keys[1], "slerp_cm": s, "model_cm": mo, "ratio": mo / s})
    return pd.DataFrame(out).sort_values(["protocol", "subject", "gap"]).reset_index(drop=True)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("checkpoint")
    ap.add_argument("--subjects", default="", help="comma-separated subjects (default: the test split)")
    ap.add_argument("--gaps", default=",".join(map(str, GAPS)))
    ap.add_argument("--out", default=None, help="CSV path (default: eval-<subjects>.csv beside the checkpoint)")
    ap.add_argument("--threads", type=int, default=1,
                    help="torch threads; batch-1 windows gain nothing from more, and more thrash beside a training run")
    args = ap.parse_args()
    import torch

    torch.set_num_threads(args.threads)
    ds = load_dataset("cmu-walk")
    subs = [s for s in args.subjects.split(",") if s]
    trials = [t.id for t in ds.spec.trials if (t.subject in subs if subs else t.split == "test")]
    t0 = time.perf_counter()
    res = score(args.checkpoint, ds, trials, [int(g) for g in args.gaps.split(",")])
    out = Path(args.out) if args.out else Path(args.checkpoint).parent / f"eval-{'-'.join(subs) or 'test'}.csv"
    res.to_csv(out, index=False)
    wide = res.pivot_table(index=["protocol", "subject"], columns="gap", values="ratio")
    cm = res[res.subject == "all"].pivot_table(index="protocol", columns="gap", values="slerp_cm")
    pd.set_option("display.width", 200)
    print("SLERP cm (all subjects):\n" + cm.round(3).to_string())
    print("model / SLERP:\n" + wide.round(3).to_string())
    print(f"{len(trials)} trials, {time.perf_counter() - t0:.0f} s; wrote {out}")


if __name__ == "__main__":
    main()
