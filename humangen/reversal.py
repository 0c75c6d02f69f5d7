"""A fill averaged with its answer for the motion played backwards.

Why (issue 19): the in-betweener trained on time-reversed clips too (training.inbetween's p_reverse: a reversed gap
is still a gap), so the fill of the reversed motion, reversed back, is a second answer to the same gap from the same
weights, seen from its other end. Motion matching cannot give one (its database holds no backward walking), so this
wraps the in-betweener alone, inside the blend; the mirror check (humangen.agreement) wraps the blend after it.

ReversalFill, per gap of g missing frames:
    one = fill(motion), two = reverse(fill(reverse(motion)))           both (g, J, 3, 3) rotations and (g, 3) roots
    out = one moved toward two by w (rotations SLERPed, roots and translations lerped; w = 0.5: their mean)
The weight w per gap comes from a table ([(gap seconds, w)], interpolated in log gap length as the blend's weights
are; w = 0: the fill as it is, and a call whose every gap is so computes no reversed fill) chosen on validation
(pipeline.longgaps.reversal_choice). Nothing here trains. `save`/`load` keep the table in a small JSON file beside
the model.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .agreement import _frames, _toward
from .atomic import write_text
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
    """`fill` averaged with its reversed answer (the module docstring); table: [(gap seconds, weight toward the
    reversed answer)], a gap's seconds being its missing frames over the frame rate as the evaluation's gap_s counts
    them, interpolated in log gap length and clamped at its ends."""

    def __init__(self, fill, table, name: str | None = None):
        self.fill, self.table = fill, _check_table(table)
        self.name = name or getattr(fill, "name", "reversal")
        if hasattr(fill, "context"):
            self.context = fill.context  # evaluate() checks it against the protocol

    def weight(self, gap_s: float) -> float:
        g, w = zip(*self.table)
        return float(np.interp(np.log(gap_s), np.log(g), w))

    def __call__(self, motion: Motion, gaps, root: str = "lerp") -> Motion:
        check_gaps(motion.n_frames, gaps)
        weights = [self.weight(max(b - a - 1, 1) / motion.fps) for a, b in gaps]
        one = self.fill(motion, gaps, root)
        if not any(w > 0 for w in weights):
            return one
        two = reverse(self.fill(reverse(motion), reverse_gaps(motion.n_frames, gaps), root))
        out = one.copy()
        for (a, b), w in zip(gaps, weights):
            if b - a < 2 or w <= 0:
                continue
            f = slice(a + 1, b)
            lrot, root_pos, trans = _toward(_frames(one, f), _frames(two, f), w)
            out.lrot[f], out.root_pos[f] = lrot, root_pos
            if trans is not None:
                out.joint_trans[f] = trans
        return out


def save(path, table, meta: dict | None = None) -> Path:
    """Write the weight table and `meta` (e.g. the model and matching file it was chosen for) as JSON,
    atomically."""
    info = {"format": FORMAT, "table": [[float(g), float(w)] for g, w in _check_table(table)],
            "meta": dict(meta or {})}
    path = Path(path)
    write_text(path, json.dumps(info, indent=1, default=str) + "\n")
    return path


def load(path) -> tuple[list[tuple[float, float]], dict]:
    """(table, meta) from save's file; a missing, unreadable or malformed one is an error naming it."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: reversal table not found")
    try:
        info = json.loads(path.read_text())
    except (OSError, ValueError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: not a readable reversal table ({type(e).__name__}: {e})") from None
    if not isinstance(info, dict) or info.get("format") != FORMAT:
        raise ValueError(f"{path}: not a reversal table (format "
                         f"{info.get('format') if isinstance(info, dict) else None!r}, expected {FORMAT!r})")
    try:
        table = _check_table(info.get("table"))
    except ValueError as e:
        raise ValueError(f"{path}: {e}") from None
    meta = info.get("meta", {})
    if not isinstance(meta, dict):
        raise ValueError(f"{path}: its meta must be a mapping, got {type(meta).__name__}")
    return table, meta
