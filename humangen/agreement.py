"""A fill checked against its own mirror image, and pulled toward SLERP where the two disagree.

Why (issue 19): the last round's Table 29 (the test split, by subject) found one style of walking unlike anything in
training (Bandai's `musical`) where the in-betweener alone is worse than SLERP at 2-4 s, while on the other styles
it removes a third to a half of SLERP's error. That finding came from the test split; what is done about it here is
chosen on the validation trials alone, so Table 29 no longer tests it untouched. A fill cannot see the reference, but it can see how sure it is: the models trained with left/right
mirroring, so the mirror image of the fill of the mirrored motion is a second answer to the same question. Where the
two agree, they are kept (averaged: Table 26d measures what that gains); where they differ as much as they differ
from SLERP, the fill knows little that SLERP does not, and is moved toward it (Table 26d measures that too).

AgreementFill, per gap of g missing frames:
    one = fill(motion), two = mirror(fill(mirror(motion)))          both (g, J, 3, 3) rotations and (g, 3) roots
    base = one moved toward two by m (rotations SLERPed, roots and translations lerped; m = 0.5: their mean)
    u = mean joint distance(one, two) / mean joint distance(base, SLERP's fill), over the gap's frames
    out = base moved toward SLERP's fill by min(1, s * u)
The mirror weight m and the strength s per gap come from a table ([(gap seconds, m, s)], each interpolated in log
gap length as the blend's weights are; m = s = 0: the fill as it is, and a call whose every gap is so computes no
mirror image) chosen on validation (pipeline.longgaps.agreement_choice). Nothing here trains. `save`/`load` keep
the table in a small JSON file beside the model.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from . import choicefile, rotations as rot
from .fills import check_gaps, fill_slerp
from .motion import Motion, mirror_motion
from .skeleton import forward_kinematics, lateral_axis, mirror_permutation

FORMAT = "humangen-agreement-1"
STRENGTHS = (0.0, 0.5, 1.0, 2.0)  # the validation grid's pulls toward SLERP, each on the mean of the two fills


def mirror(motion: Motion) -> Motion:
    """The motion reflected left/right (motion.mirror_motion, as the training's augmentation does it); an
    involution. A skeleton whose joint names do not pair up left/right is an error naming it."""
    sk = motion.skeleton
    perm = mirror_permutation(sk.names)
    if perm is None:
        raise ValueError(f"mirror: the skeleton's joint names ({', '.join(sk.names[:4])}, ...) have no left/right "
                         "pairs, so the motion has no mirror image (use a fill without the agreement check)")
    lat = lateral_axis(sk.offsets, perm)
    up = motion.up_axis
    world = lat if lat != up else next(a for a in range(3) if a != up)
    lrot, root, trans = mirror_motion(motion.lrot, motion.root_pos, motion.joint_trans, perm, lat, world)
    out = motion.copy()
    out.lrot, out.root_pos, out.joint_trans = lrot, root, trans
    return out


def _check_table(table) -> list[tuple[float, float, float]]:
    """[(gap seconds, mirror weight, strength)] sorted by gap; anything else (not triples, a gap not finite and > 0,
    a weight outside [0, 0.5], a strength negative or not finite, one gap twice) is an error naming the table."""
    try:
        table = sorted((float(g), float(m), float(s)) for g, m, s in table)
    except (TypeError, ValueError):
        raise ValueError(f"agreement table must hold (gap seconds, mirror weight, strength) triples, got {table!r}") \
            from None
    gaps = [g for g, _, _ in table]
    if not table or len(set(gaps)) < len(gaps) or any(
            not (np.isfinite(g) and g > 0) or not 0.0 <= m <= 0.5 or not (np.isfinite(s) and s >= 0)
            for g, m, s in table):
        raise ValueError("agreement table must hold at least one (gap seconds > 0, mirror weight in [0, 0.5], "
                         f"strength >= 0) triple, one per gap, got {table!r}")
    return table


def toward(a, b, w: float) -> tuple:
    """(lrot (n, J, 3, 3), root (n, 3), translations (n, J, 3) or None) of a moved toward b by w: rotations
    SLERPed, translations lerped."""
    (la, ra, ta), (lb, rb, tb) = a, b
    n, j = la.shape[:2]
    lrot = rot.slerp_pairs(la.reshape(-1, 3, 3), lb.reshape(-1, 3, 3), np.full(n * j, w)).reshape(n, j, 3, 3)
    return lrot, (1 - w) * ra + w * rb, None if ta is None else (1 - w) * ta + w * tb


def frames(m: Motion, f: slice) -> tuple:
    """The parts toward() moves, of m's frames f: (lrot, root, translations or None)."""
    return m.lrot[f], m.root_pos[f], None if m.joint_trans is None else m.joint_trans[f]


def _positions(m: Motion, parts) -> np.ndarray:
    """(n, J, 3) joint positions of frames' parts."""
    return forward_kinematics(m.skeleton, *parts)[1]


class MirrorPair:
    """fill's answer and its mirror image's, (one, two), remembering the last KEEP motions it was asked about: the
    evaluation hands every method the same motion object, so the strengths of a validation grid share one pair."""

    KEEP = 2

    def __init__(self, fill):
        self.fill = fill
        self._last: list = []  # [(motion, key, (one, two))], oldest first

    def __call__(self, motion: Motion, gaps, root: str) -> tuple[Motion, Motion]:
        key = (tuple(map(tuple, gaps)), root)
        for m, k, pair in self._last:
            if m is motion and k == key:
                return pair
        pair = (self.fill(motion, gaps, root), mirror(self.fill(mirror(motion), gaps, root)))
        self._last = (self._last + [(motion, key, pair)])[-self.KEEP:]  # holds the motion: its id stays its own
        return pair


class AgreementFill:
    """`fill` with its mirror check (the module docstring); table: [(gap seconds, mirror weight, strength)], a gap's
    seconds being its missing frames over the frame rate as the evaluation's gap_s counts them, interpolated in log
    gap length and clamped at its ends. `last` holds, after a call, each gap's (disagreement u, weight toward SLERP;
    NaN and 0 where it pulls nothing). pair: a MirrorPair of `fill` to share with other AgreementFills (a grid of
    settings); None: its own."""

    def __init__(self, fill, table, name: str | None = None, pair: MirrorPair | None = None):
        self.fill, self.table = fill, _check_table(table)
        self.pair = pair if pair is not None else MirrorPair(fill)
        self.name = name or getattr(fill, "name", "agreement")
        self.last: list[tuple[float, float]] = []
        if hasattr(fill, "context"):
            self.context = fill.context

    def setting(self, gap_s: float) -> tuple[float, float]:
        """(mirror weight, strength) at a gap of gap_s seconds."""
        g, m, s = zip(*self.table)
        x = np.log(gap_s)
        return float(np.interp(x, np.log(g), m)), float(np.interp(x, np.log(g), s))

    def __call__(self, motion: Motion, gaps, root: str = "lerp") -> Motion:
        check_gaps(motion.n_frames, gaps)
        settings = [self.setting(max(b - a - 1, 1) / motion.fps) for a, b in gaps]
        self.last = [(np.nan, 0.0)] * len(gaps)
        if not any(m > 0 or s > 0 for m, s in settings):
            return self.fill(motion, gaps, root)
        one, two = self.pair(motion, gaps, root)
        slerp = fill_slerp(motion, gaps, root)
        out = one.copy()
        for i, ((a, b), (m, s)) in enumerate(zip(gaps, settings)):
            if b - a < 2 or (m <= 0 and s <= 0):
                continue
            f = slice(a + 1, b)
            p1, p2, ps = frames(one, f), frames(two, f), frames(slerp, f)
            base = toward(p1, p2, m) if m > 0 else p1
            u, w = np.nan, 0.0
            if s > 0:
                x1, x2, xb, xs = (_positions(motion, p) for p in (p1, p2, base, ps))
                num = np.linalg.norm(x1 - x2, axis=-1).mean()
                den = np.linalg.norm(xb - xs, axis=-1).mean()
                u = float(num / den) if den > 1e-9 else 0.0  # the mean is SLERP's: nothing to move
                w = min(1.0, s * u)
            lrot, root_pos, trans = toward(base, ps, w) if w > 0 else base
            out.lrot[f], out.root_pos[f] = lrot, root_pos
            if trans is not None:
                out.joint_trans[f] = trans
            self.last[i] = (u, w)
        return out


def save(path, table, meta: dict | None = None) -> Path:
    """Write the strength table and `meta` (e.g. the model and matching file it was chosen for) as JSON,
    atomically."""
    return choicefile.save(path, FORMAT, _check_table(table), meta)


def load(path) -> tuple[list[tuple[float, float, float]], dict]:
    """(table, meta) from save's file; a missing, unreadable or malformed one is an error naming it."""
    return choicefile.load(path, FORMAT, "agreement table", _check_table)
