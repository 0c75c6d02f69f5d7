"""What the blend's last two stages cost `humangen inpaint`: the default command (model, motion matching and, where
Tables 26d and 26e chose so, the mirror check and the reversal) against the same command with `--reversal none`
(the mirror check alone) and with `--agreement none` (neither: the shipped reversal was chosen on top of the shipped
check, so it goes with it), same run, same file and gaps; prints each one's best wall time and the ratios.

Where the check is on for a gap it fills the gap twice (the motion and its mirror image) and runs SLERP once more,
so its ratio lies below 2 when every gap is checked (reading the model and the database costs the same either way),
and near 1 when the shipped file turns the check off. The reversal runs the model alone a second time (not motion
matching), so its ratio lies nearer 1.

    .venv/bin/python benchmarks/bench_agreement.py [--repeats 3]
"""
from __future__ import annotations

import argparse
import contextlib
import io
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from humangen import cli, paths  # noqa: E402

FILE = paths.ROOT / "data" / "bandai-walk-1" / "dataset-1_walk_musical_001.bvh"  # a test style, 268 frames at 30 fps
GAPS = ("20:35", "50:80", "100:160", "170:260")  # 0.5, 1, 2 and 3 s


def _run(extra: list[str], out: Path) -> tuple[float, str]:
    args = ["inpaint", str(FILE), "-o", str(out)] + [a for g in GAPS for a in ("--frames", g)] + extra
    t = time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()) as said:
        code = cli.main(args)
    if code != 0:
        raise SystemExit(f"humangen inpaint {' '.join(args)} failed ({code})")
    return time.perf_counter() - t, said.getvalue()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    if not (cli.DEFAULT_MODEL.exists() and cli.DEFAULT_MATCH.exists()):
        raise SystemExit(f"{cli.DEFAULT_MODEL} and {cli.DEFAULT_MATCH} are written by the paper profile's notebook 42")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out.bvh"
        _run([], out)  # warm: imports, the model and the database read once
        # the shipped reversal was chosen on top of the shipped mirror check: --agreement none turns both off
        runs = {"default": [], "--reversal none": ["--reversal", "none"], "--agreement none": ["--agreement", "none"]}
        best = {name: float("inf") for name in runs}
        said = ""
        for _ in range(args.repeats):
            for name, extra in runs.items():
                t, text = _run(extra, out)
                best[name] = min(best[name], t)
                said = text if name == "default" else said
    checked = "checked against its mirror image" in said
    reversed_ = "played backwards" in said
    print(f"humangen inpaint {FILE.name}, gaps {', '.join(GAPS)} (best of {args.repeats}; each run reads the model "
          "and the database anew, as the command does):")
    for name, t in best.items():
        print(f"  {name:18s} {t:7.2f} s")
    print(f"  ratio --reversal none / --agreement none: {best['--reversal none'] / best['--agreement none']:.2f}x "
          f"(the mirror check: the default {'checks its blend' if checked else 'checks none of these gaps'})")
    print(f"  ratio default / --reversal none: {best['default'] / best['--reversal none']:.2f}x "
          f"(the reversal: the default {'reverses the model at some of these gaps' if reversed_ else 'reverses none'})")
    print(f"  ratio default / --agreement none: {best['default'] / best['--agreement none']:.2f}x (both stages)")

if __name__ == "__main__":
    main()
