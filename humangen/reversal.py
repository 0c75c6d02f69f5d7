"""A fill averaged with its answer for the motion played backwards, and a choice between whole fills per gap.

Why (issue 19): the in-betweener trained on time-reversed clips too (training.inbetween's p_reverse: a reversed gap
is still a gap), so the fill of the reversed motion, reversed back, is a second answer to the same gap from the same
weights, seen from its other end. Motion matching cannot give one (its database holds no backward walking), so this
wraps the in-betweener alone, inside the blend; the mirror check (humangen.agreement) wraps the blend after it.

ReversalFill(fill, w), per gap (a, b) of g missing frames:
    one = fill(motion), two = reverse(fill(reverse(motion known up to frame b)))   both (g, J, 3, 3) and (g, 3)
    out = one moved toward two by w (rotations SLERPed, roots and translations lerped; w = 0.5: their mean)
The reversed fill sees what the forward one does, seen from the other end: the frames after b are hidden from it (as
the evaluation's protocols hide them), so a file whose every frame is known gets the answer the validation scored.
(A file at another rate than the model's, `rate`, keeps the few frames after b that resampling its keyframe reads:
fills.InbetweenFill's keyframe lies up to one model frame past b.) w is one number for every gap the call gets,
pieces of a cut gap (matching.SplitFill) included.

PerGap({w: fill}, table) picks, per gap the caller asks for, one whole fill (a blend built around ReversalFill(model,
w), or around the model as it is for w = 0) by the table's entry nearest in log gap length: so a gap's answer is
exactly the option that the validation stage (pipeline.longgaps.reversal_choice) scored for its length, its cut
pieces and mirror check included, with no setting in between that nobody scored. Nothing here trains. `save`/`load`
keep the table ([(gap seconds, w)]) in a small JSON file beside the model.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from . import choicefile
from .agreement import frames, toward
from .fills import check_gaps
from .motion import Motion

FORMAT = "humangen-reversal-1"
WEIGHTS = (0.0, 0.5)  # the validation grid: the fill as it is, the mean of the two answers


def reverse(motion: Motion) -> Motion:
    """The motion's frames in reverse order (an involution); unknown (NaN) frames stay unknown."""
    out = motion.copy()
    out.lrot, out.root_pos = motion.lrot[::-1].copy(), motion.root_pos[::-1].copy()
    if motion.joint_trans is not None:
        out.joint_trans = motion.joint_trans[::-1].copy()
    return out


def reverse_gaps(n_frames: int, gaps) -> list[tuple[int, int]]:
    """The same gaps (a, b) of an n_frames motion, on its reverse: frame i is frame n_frames - 1 - i there."""
    return [(n_frames - 1 - b, n_frames - 1 - a) for a, b in reversed(list(gaps))]


def _known_up_to(motion: Motion, b: int) -> Motion:
    """The motion with every frame after b unknown (NaN)."""
    out = motion.copy()
    out.lrot[b + 1:], out.root_pos[b + 1:] = np.nan, np.nan
    if out.joint_trans is not None:
        out.joint_trans[b + 1:] = np.nan
    return out


def _check_weight(w) -> float:
    if isinstance(w, (bool, str)) or not isinstance(w, (int, float)) or not 0.0 <= w <= 0.5:
        raise ValueError(f"reversal weight must be a number in [0, 0.5], got {w!r}")
    return float(w)


def _check_table(table) -> list[tuple[float, float]]:
    """[(gap seconds, weight)] sorted by gap; anything else (not pairs, a gap not finite and > 0, a weight outside
    [0, 0.5], one gap twice) is an error naming the table."""
    try:
        table = sorted((float(g), float(w)) for g, w in table)
    except (TypeError, ValueError):
        raise ValueError(f"reversal table must hold (gap seconds, weight) pairs, got {table!r}") from None
    gaps = [g for g, _ in table]
    if not table or len(set(gaps)) < len(gaps) or any(
            not (np.isfinite(g) and g > 0) or not 0.0 <= w <= 0.5 for g, w in table):
        raise ValueError("reversal table must hold at least one (gap seconds > 0, weight in [0, 0.5]) pair, one per "
                         f"gap, got {table!r}")
    return table


class ReversalFill:
    """`fill` moved toward its reversed answer by `weight` at every gap (the module docstring); weight 0: the fill
    as it is, with no reversed fill computed. rate: the frame rate the fill resamples a motion to (None: it fills
    at the motion's own)."""

    def __init__(self, fill, weight: float, name: str | None = None, rate: float | None = None):
        self.fill, self.weight, self.rate = fill, _check_weight(weight), rate
        self.name = name or getattr(fill, "name", "reversal")
        if hasattr(fill, "context"):
            self.context = fill.context  # evaluate() checks it against the protocol

    def __call__(self, motion: Motion, gaps, root: str = "lerp") -> Motion:
        check_gaps(motion.n_frames, gaps)
        one = self.fill(motion, gaps, root)
        if self.weight <= 0:
            return one
        out, n = one.copy(), motion.n_frames
        resampled = self.rate is not None and not np.isclose(motion.fps, self.rate)
        margin = int(np.ceil(motion.fps / self.rate)) if resampled else 0
        for a, b in gaps:
            if b - a < 2:
                continue
            # one gap per reversed call: what lies after b is the forward fill's unknown, and another gap's frames
            two = reverse(self.fill(reverse(_known_up_to(motion, b + margin)), reverse_gaps(n, [(a, b)]), root))
            f = slice(a + 1, b)
            lrot, root_pos, trans = toward(frames(one, f), frames(two, f), self.weight)
            out.lrot[f], out.root_pos[f] = lrot, root_pos
            if trans is not None:
                out.joint_trans[f] = trans
        return out


class PerGap:
    """One of several whole fills per gap (the module docstring): fills {weight: fill}, table [(gap seconds,
    weight)], each weight a key of fills; a gap's seconds are its missing frames over the frame rate, as the
    evaluation's gap_s counts them, and its entry the one nearest in log gap length (the shorter on a tie). A call
    asks each fill only for its own gaps."""

    def __init__(self, fills: dict, table, name: str | None = None):
        self.table = _check_table(table)
        missing = {w for _, w in self.table} - set(fills)
        if missing:
            raise ValueError(f"PerGap: the table names weights {sorted(missing)} that no fill is given for "
                             f"(fills for {sorted(fills)})")
        self.fills = dict(fills)
        self.name = name or getattr(next(iter(self.fills.values())), "name", "per gap")
        contexts = [f.context for f in self.fills.values() if hasattr(f, "context")]
        if contexts:
            self.context = max(contexts)

    def choice(self, gap_s: float) -> float:
        g, w = zip(*self.table)
        return w[int(np.argmin(np.abs(np.log(g) - np.log(gap_s))))]

    def __call__(self, motion: Motion, gaps, root: str = "lerp") -> Motion:
        check_gaps(motion.n_frames, gaps)
        by = {}
        for a, b in gaps:
            by.setdefault(self.choice(max(b - a - 1, 1) / motion.fps), []).append((a, b))
        if len(by) == 1:
            return self.fills[next(iter(by))](motion, gaps, root)
        out = motion.copy()
        for w, mine in by.items():
            part = self.fills[w](motion, mine, root)
            for a, b in mine:
                f = slice(a + 1, b)
                out.lrot[f], out.root_pos[f] = part.lrot[f], part.root_pos[f]
                if out.joint_trans is not None:
                    out.joint_trans[f] = part.joint_trans[f]
        return out


def save(path, table, meta: dict | None = None) -> Path:
    """Write the weight table and `meta` (e.g. the model and matching file it was chosen for) as JSON,
    atomically."""
    return choicefile.save(path, FORMAT, _check_table(table), meta)


def load(path) -> tuple[list[tuple[float, float]], dict]:
    """(table, meta) from save's file; a missing, unreadable or malformed one is an error naming it."""
    return choicefile.load(path, FORMAT, "reversal table", _check_table)
