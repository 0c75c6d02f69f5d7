"""Motion matching's search: MatchFill as the code runs it against the path it replaced, same run, same gaps; prints
the ratio and checks the two fills are equal bit for bit.

The replaced path (`PerLength` below) computed the start-pose, end-pose and start-velocity costs of every candidate
once per candidate length (five warps: five times per gap), the turn's yaw from all nine entries of each candidate's
heading-to-heading rotation, and sorted every candidate's cost to take the k lowest. The code computes each pose
cost over the database once per gap and reads it at every length's starts and ends, the yaw from the four entries
it reads, and the k lowest from a partition (ties kept in order, as the stable sort keeps them). Notebook 42 runs
this search on every placement of every blend it scores, one thread: most of its cold time.

The database and k are the shipped ones (reports/models/inbetween_mix_match.npz, written by notebook 42); the gaps
are placed on its validation trials (the file records them), 8, 30, 60 and 120 frames, each with one and with ten
known frames before it.

    .venv/bin/python benchmarks/bench_matching.py [--repeats 3]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from humangen import evaluation as E  # noqa: E402
from humangen import matching as M  # noqa: E402
from humangen import paths  # noqa: E402
from humangen import rotations as rot  # noqa: E402
from humangen.datasets import load_dataset  # noqa: E402
from humangen.retarget import shared_body  # noqa: E402

GAPS = (8, 30, 60, 120)
SHIPPED = paths.ROOT / "reports" / "models" / "inbetween_mix_match.npz"


class PerLength(M.MatchFill):
    """MatchFill with the candidates' costs computed per candidate length and fully sorted, as before."""

    def candidates(self, qa, qb, va, disp, turn, length):
        db = self.db
        costs, starts, lens = [], [], []
        for lc in sorted({max(2, int(round(length * w))) for w in self.warps}):
            s = db.starts(lc)
            if not s.size:
                continue
            e = s + lc
            c = ((db.rel[s] - qa) ** 2).mean(1) + ((db.rel[e] - qb) ** 2).mean(1)
            if va is not None:
                c += M.W_VEL * ((db.vel[s] - va) ** 2).mean(1)
            d = np.einsum("sij,sj->si", db.H[s], db.root[e] - db.root[s]) * db.skeleton.unit_cm
            d[:, rot.CANONICAL_UP] = 0.0
            c += ((d - disp) ** 2).sum(1) / max(length, 1.0)
            dy = M._yaw(np.einsum("sij,skj->sik", db.H[e], db.H[s])) - turn
            c += M.W_TURN * np.angle(np.exp(1j * dy)) ** 2 + M.W_WARP * np.log(lc / length) ** 2
            costs.append(c)
            starts.append(s)
            lens.append(np.full(s.size, lc))
        c, s, lc = np.concatenate(costs), np.concatenate(starts), np.concatenate(lens)
        best = np.argsort(c, kind="stable")[:self.k]
        return [(int(s[i]), int(lc[i])) for i in best]


def placements(ds, trials):
    """(seen motion, gap) pairs: every gap length spread over each trial, one and ten known frames before it."""
    out = []
    for t in trials:
        m = ds.motions[t]
        for g in GAPS:
            for a in range(10, m.n_frames - g - 2, 3 * g + 7):
                for ctx in (1, 10):
                    out.append((E.visible(m, E.Window(t, a, a + g + 1, ctx)), (a, a + g + 1)))
    return out


def timed(fill, cases) -> tuple[float, list]:
    t = time.perf_counter()
    outs = [fill(seen, [gap]) for seen, gap in cases]
    return time.perf_counter() - t, outs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    if not SHIPPED.is_file():
        sys.exit(f"{SHIPPED}: not found (notebook 42 writes it: make report)")
    db, k, _, info = M.load(SHIPPED, shared_body())
    ds = load_dataset("walk-mix", progress=False)
    cases = placements(ds, info["meta"]["validation"])
    new, old = M.MatchFill(db, k=k), PerLength(db, k=k)
    t_new = t_old = np.inf
    for _ in range(a.repeats):  # interleaved, best of each: a busy moment slows both
        t, outs_old = timed(old, cases)
        t_old = min(t_old, t)
        t, outs_new = timed(new, cases)
        t_new = min(t_new, t)
    same = all(np.array_equal(x.lrot, y.lrot, equal_nan=True) and np.array_equal(x.root_pos, y.root_pos, equal_nan=True)
               for x, y in zip(outs_new, outs_old))
    print(f"motion matching, k={k}, database {db.n_frames} frames, {len(cases)} gaps ({', '.join(map(str, GAPS))} "
          f"frames) on {len(info['meta']['validation'])} validation trials, best of {a.repeats}:")
    print(f"  the path before (costs per candidate length, full sort) {t_old:.2f} s, the code {t_new:.2f} s: "
          f"{t_old / t_new:.2f}x; "
          f"fills bit-equal: {same}")
    if not same:
        sys.exit("the two searches gave different fills")


if __name__ == "__main__":
    main()
