"""The validation placements of notebook 42's long-gap diagnosis, scored one at a time (Tables 24 and 24e): each
placement as the protocol sees it beside the reference's gap, and, for Table 24e, motion matching's candidate
stretches bent to the keyframes one at a time. Kept apart from humangen.pipeline.longgaps, which builds the tables,
so that the rows Table 24e stores in the row cache are keyed by this module's code and what it imports (the
evaluation, the fills, matching) and not by every table and caption of the report.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .. import evaluation as E
from ..fills import fill_slerp
from ..matching import MatchFill, MotionDatabase

ONE_STRETCH = "one stretch, lowest cost"
MEAN_STRETCHES = "mean of the stretches (matching)"
# as many stretches as matching's mean, chosen from all the candidates the oracles bend by one thing read from the
# truth: its step count (the stretches whose footfalls are nearest the reference's, ties by cost), or its step phase
# (those whose feet are down and up on the same frames as the reference's most often: when its feet are planted, not
# where its joints are)
COUNT_STRETCHES = "mean of the stretches with the reference's footfalls (oracle)"
PHASE_STRETCHES = "mean of the stretches in step with the reference (oracle)"


def oracle_name(k: int) -> str:
    return f"best of {k} stretches (oracle)"


def any_name(k: int) -> str:
    """The expected error of one of the k lowest-cost stretches drawn at random: their mean, not a draw."""
    return f"one of {k} stretches at random (expected)"


def placements(view, gap: int, context: int):
    """(trial, a, b) end to end over every scored trial of view (a Dataset): keyframes a and b = a + gap + 1,
    context frames before a."""
    for t in view.test_ids:
        n = view.motions[t].n_frames
        for a in range(context - 1, n - gap - 1, gap + 1):
            yield t, a, a + gap + 1


def footfalls(h: np.ndarray, threshold: float) -> int:
    """Contacts begun in a stretch of foot heights (T, feet): a frame below threshold after one above it."""
    down = h < threshold
    return int((down[1:] & ~down[:-1]).sum())


@dataclasses.dataclass
class Scored:
    """One validation placement: the protocol's view of it (seen), the keyframes a and b in it, the reference's
    joint positions in the gap (gap, J, 3) and root (gap, 3) in cm, and what footfalls need (foot joints, up axis,
    the reference's floor per foot, cm)."""

    trial: str
    a0: int
    seen: object
    a: int
    b: int
    pref: np.ndarray
    rref: np.ndarray
    horiz: list
    fj: list
    up: int
    floor: np.ndarray | None
    unit: float

    def positions(self, out) -> np.ndarray:
        """A fill's joint positions in the gap (gap, J, 3), cm."""
        return out.positions()[self.a + 1:self.b] * self.unit

    def error(self, p: np.ndarray) -> np.ndarray:
        """(gap,) mean joint position error per frame, cm."""
        return np.linalg.norm(p - self.pref, axis=-1).mean(axis=1)

    def footfalls(self, p: np.ndarray, threshold: float) -> int | None:
        return footfalls(p[:, self.fj, self.up] - self.floor, threshold) if self.fj else None

    def planted(self, p: np.ndarray, threshold: float) -> np.ndarray:
        """(gap, feet) True where a foot joint is below threshold over the reference's floor."""
        return p[:, self.fj, self.up] - self.floor < threshold


def scored_placements(view, gap: int, protocol: str, feet):
    """Scored for every placement of placements(), in its order."""
    context = E.PROTOCOLS[protocol]
    floors: dict = {}
    for t, a0, b0 in placements(view, gap, context):
        full = view.motions[t]
        unit, up = full.skeleton.unit_cm, full.up_axis
        fj = full.skeleton.index(list(feet)) if feet else []
        if fj and t not in floors:  # the reference's own floor, over the whole trial
            floors[t] = (full.positions()[:, fj, up] * unit).min(axis=0)
        ref = full[a0 - context + 1:b0 + 1]  # all the protocol may read, and the gap
        a, b = context - 1, context + gap
        yield Scored(t, a0, E.visible(ref, E.Window(t, a, b, context)), a, b, ref.positions()[a + 1:b] * unit,
                     ref.root_pos[a + 1:b] * unit, [k for k in range(3) if k != up], fj, up, floors.get(t), unit)


class Ranked(MatchFill):
    """Motion matching bending one of its k lowest-cost candidates alone (`pick`: 0 is the lowest) instead of
    averaging them, or averaging those a tuple `pick` names, as MatchFill averages its own; the search runs once per
    gap, whichever candidates are then picked. A pick beyond the candidates the database offers is an error:
    repeating the last one would bias every option read from them."""

    def __init__(self, db: MotionDatabase, k: int):
        super().__init__(db, k=k)
        self.pick, self._found = 0, (None, [])

    def candidates(self, qa, qb, va, disp, turn, length: float) -> list[tuple[int, int]]:
        key = (qa.tobytes(), qb.tobytes(), None if va is None else va.tobytes(), disp.tobytes(), float(turn), length)
        if self._found[0] != key:
            self._found = (key, super().candidates(qa, qb, va, disp, turn, length))
        found = self._found[1]
        picks = self.pick if isinstance(self.pick, tuple) else (self.pick,)
        if not picks or max(picks) >= len(found):
            raise ValueError(f"motion matching: the database offers {len(found)} candidates for a gap of "
                             f"{length:g} database frames; candidates {[i + 1 for i in picks]} were asked for")
        return [found[i] for i in picks]

    @property
    def found(self) -> list[tuple[int, int]]:
        """The candidates of the last search (start, length in database frames), lowest cost first; [] before one."""
        return self._found[1]


def oracle_options(sc: Scored, named: dict, ranked: Ranked, ks, threshold: float, k: int | None = None) -> dict:
    """longgaps.stretch_oracle's options at one placement: name -> {pos_cm, footfalls, reference footfalls};
    named: the fills (None: SLERP), then ranked's max(ks) candidates one at a time (ks sorted); with k and foot
    joints, two means of k of those candidates, each chosen by one thing read from the truth (COUNT_STRETCHES: those
    whose footfalls are nearest the reference's count; PHASE_STRETCHES: those whose feet are down and up on the same
    frames as the reference's most often; ties by cost); k <= max(ks), as stretch_oracle checks."""
    ref = sc.footfalls(sc.pref, threshold)

    def scored_at(pos) -> dict:
        return {"pos_cm": float(sc.error(pos).mean()), "footfalls": sc.footfalls(pos, threshold),
                "reference footfalls": ref}

    def scored(out) -> dict:
        return scored_at(sc.positions(out))

    gap = [(sc.a, sc.b)]
    got = {name: scored(fill_slerp(sc.seen, gap, root="lerp") if f is None else f(sc.seen, gap))
           for name, f in named.items()}
    told = k is not None and bool(sc.fj)
    ref_planted = sc.planted(sc.pref, threshold) if told else None
    cands, in_step = [], []
    for i in range(ks[-1]):
        ranked.pick = i
        pos = sc.positions(ranked(sc.seen, gap))
        cands.append(scored_at(pos))
        if told:  # the share of (frame, foot) cells planted or lifted as the reference's are
            in_step.append((sc.planted(pos, threshold) == ref_planted).mean())
        if i == 0 and len(ranked.found) < ks[-1]:  # the search has run: too few before bending them all
            raise ValueError(f"{sc.trial}, gap {sc.b - sc.a - 1} at frame {sc.a0}: motion matching: the database "
                             f"offers {len(ranked.found)} candidates, and {ks[-1]} were asked for")
    err = np.array([c["pos_cm"] for c in cands])
    if not np.isfinite(err).all():  # argmin would pick a NaN, and the mean would be NaN
        raise ValueError(f"{sc.trial}, gap {sc.b - sc.a - 1} at frame {sc.a0}: a bent candidate's error is not "
                         "finite")
    got[ONE_STRETCH] = cands[0]
    got[any_name(ks[-1])] = {"pos_cm": float(err.mean()), "reference footfalls": ref,
                             "footfalls": float(np.mean([c["footfalls"] for c in cands])) if sc.fj else None}
    for K in ks:
        got[oracle_name(K)] = cands[int(np.argmin(err[:K]))]
    if told:
        off = np.abs(np.array([c["footfalls"] for c in cands]) - ref)
        for name, order in ((COUNT_STRETCHES, np.argsort(off, kind="stable")),
                            (PHASE_STRETCHES, np.argsort(-np.array(in_step), kind="stable"))):
            ranked.pick = tuple(int(i) for i in order[:k])
            got[name] = scored(ranked(sc.seen, gap))
    return got
