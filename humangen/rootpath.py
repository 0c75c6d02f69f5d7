"""A learned root path, for diagnosis (issue 19): can what a protocol sees of a gap predict where the root goes
better than the straight line between the keyframes?

`RootRidge` is a ridge regression, one per gap length, from the keyframes' poses (and, where the protocol shows
them, the frames before the first) to the root's offset from that straight line at every gap frame, expressed along
the keyframes' horizontal chord, across it and up, so a walk's heading does not matter. Its penalty is chosen by
cross-validation over the training trials (folds of whole trials, seeded), never on the trials it is scored on.
Ridge, not a network: a closed-form fit takes seconds on two cores with numpy's solver and no optimiser, so a
negative answer cannot come from a training cut short; it says this linear fit, on these training trials, does not
predict the path, not that no model could.
"""
from __future__ import annotations

import numpy as np

from .fills import check_gaps, gap_frames

PENALTIES = (0.01, 0.1, 1.0, 10.0, 100.0)  # ridge penalty per training sample, on standardised features
FOLDS = 4
STRIDE = 4  # frames between the training placements of one trial


def chord_axes(ra: np.ndarray, rb: np.ndarray, up: int) -> np.ndarray:
    """(3, 3) rows: the horizontal chord's direction from root ra to rb, the direction across it, up (a chord under
    1e-6 long: forward taken as the first horizontal axis)."""
    u = np.eye(3)[up]
    d = rb - ra
    d = d - d[up] * u
    length = float(np.linalg.norm(d))
    f = d / length if length > 1e-6 else np.eye(3)[[k for k in range(3) if k != up][0]]
    return np.stack([f, np.cross(u, f), u])


def straight(motion, a: int, b: int) -> np.ndarray:
    """(b - a - 1, 3) the root's straight line from keyframe a to b, motion units (the lerp of fills' root="lerp")."""
    _, ka, kb, t = gap_frames([(a, b)])
    return (1 - t[:, None]) * motion.root_pos[ka] + t[:, None] * motion.root_pos[kb]


def features(motion, a: int, b: int, context: int) -> np.ndarray:
    """What a protocol with `context` frames before the gap (a included) sees, as one vector: the chord's length and
    rise, the root's rotation at a and b in the chord's axes, every other joint's local rotation there, and with
    context > 1 the root's mean and last velocity and its earlier positions about a, in the chord's axes."""
    r, up = motion.root_pos, motion.up_axis
    seen = [*range(a - context + 1, a + 1), b]
    if seen[0] < 0 or b >= motion.n_frames:
        raise ValueError(f"RootRidge: gap ({a}, {b}) with {context} context frames lies outside the motion's "
                         f"{motion.n_frames} frames")
    if not (np.isfinite(r[seen]).all() and np.isfinite(motion.lrot[[a, b]]).all()):
        raise ValueError(f"RootRidge: frames {seen} of the gap ({a}, {b}) must be known (finite)")
    ax = chord_axes(r[a], r[b], up)
    x = [np.linalg.norm((r[b] - r[a]) @ ax[:2].T), (r[b] - r[a])[up]]
    for k in (a, b):
        x += [*(ax @ motion.lrot[k, 0]).ravel(), *motion.lrot[k, 1:].ravel()]
    if context > 1:
        x += [*(ax @ (r[a] - r[a - context + 1]) / (context - 1)), *(ax @ (r[a] - r[a - 1])),
              *((r[a - context + 1:a] - r[a]) @ ax.T).ravel()]
    return np.asarray(x, dtype=float)


def offsets(motion, a: int, b: int) -> np.ndarray:
    """(3 * (b - a - 1),) the root's offset from the straight line at each gap frame, in the chord's axes."""
    ax = chord_axes(motion.root_pos[a], motion.root_pos[b], motion.up_axis)
    return ((motion.root_pos[a + 1:b] - straight(motion, a, b)) @ ax.T).ravel()


def _root_cm(e: np.ndarray, unit: float) -> float:
    """(placements, 3 * gap) root offsets -> their mean size over every gap frame, cm."""
    return float(np.linalg.norm(e.reshape(len(e), -1, 3), axis=-1).mean()) * unit


def _solve(z: np.ndarray, y: np.ndarray, penalty: float) -> np.ndarray:
    return np.linalg.solve(z.T @ z + penalty * len(z) * np.eye(z.shape[1]), z.T @ y)


class _Fit:
    """One gap length's ridge: feature scaling, target mean, weights."""

    def __init__(self, x: np.ndarray, y: np.ndarray, penalty: float):
        self.mu, self.sd = x.mean(0), x.std(0) + 1e-9
        self.ym = y.mean(0)
        self.w = _solve((x - self.mu) / self.sd, y - self.ym, penalty)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.ym + ((x - self.mu) / self.sd) @ self.w


class RootRidge:
    """fit() per gap length (missing frames) on training motions; predict() the root path of a gap of a fitted
    length. context: the protocol's frames before the gap (evaluation.PROTOCOLS)."""

    def __init__(self, context: int, penalties=PENALTIES, folds: int = FOLDS, stride: int = STRIDE, seed: int = 0):
        if isinstance(context, bool) or not isinstance(context, (int, np.integer)) or context < 1:
            raise ValueError(f"RootRidge: context must be an integer >= 1, got {context!r}")
        if not penalties or any(not (np.isfinite(p) and p > 0) for p in penalties):
            raise ValueError(f"RootRidge: penalties must be positive numbers, got {penalties!r}")
        if isinstance(folds, bool) or not isinstance(folds, int) or folds < 2:
            raise ValueError(f"RootRidge: folds must be an integer >= 2, got {folds!r}")
        if isinstance(stride, bool) or not isinstance(stride, int) or stride < 1:
            raise ValueError(f"RootRidge: stride must be an integer >= 1, got {stride!r}")
        self.context, self.penalties, self.folds, self.stride, self.seed = int(context), tuple(penalties), folds, \
            stride, seed
        self.fits: dict[int, _Fit] = {}
        # per gap: the straight line's root error and each penalty's cross-validated one (cm), the chosen penalty
        self.choice: list[dict] = []
        self.fold_trials: dict[int, list[list[str]]] = {}  # per gap: the trials of each fold

    def _samples(self, motions: dict, gap: int):
        x, y, g = [], [], []
        for i, m in enumerate(motions.values()):
            for a in range(self.context - 1, m.n_frames - gap - 1, self.stride):
                x.append(features(m, a, a + gap + 1, self.context))
                y.append(offsets(m, a, a + gap + 1))
                g.append(i)
        return np.array(x), np.array(y), np.array(g)

    def fit(self, motions: dict, gaps, sets: dict | None = None) -> "RootRidge":
        """motions: {trial: Motion} of one skeleton (the training side); gaps: missing-frame counts. sets: {trial:
        label} (e.g. the dataset's test set a trial would belong to): the choice rows then add, per label, the
        straight line's and the chosen penalty's fold error over that label's placements alone."""
        if not motions:
            raise ValueError("RootRidge.fit: no training motions")
        shapes = {t: np.shape(m.lrot)[1:] for t, m in motions.items()}
        first = next(iter(shapes))
        odd = [t for t, sh in shapes.items() if sh != shapes[first]]
        if odd:  # one feature vector per pose: every motion must share the skeleton
            raise ValueError(f"RootRidge.fit: trial {odd[0]!r} has rotations of shape {shapes[odd[0]]}, trial "
                             f"{first!r} {shapes[first]}: the motions must share one skeleton")
        bad = [g for g in gaps if isinstance(g, bool) or not isinstance(g, (int, np.integer)) or g < 1]
        if bad:
            raise ValueError(f"RootRidge.fit: gaps must be integers >= 1 (missing frames), got {bad[0]!r}")
        unit = next(iter(motions.values())).skeleton.unit_cm
        names = list(motions)
        label = np.array([(sets or {}).get(t, "") for t in names])
        for gap in gaps:
            x, y, g = self._samples(motions, int(gap))
            present = np.unique(g)
            if len(present) < self.folds:
                raise ValueError(f"RootRidge.fit: gap {gap} has placements in {len(present)} trials, fewer "
                                 f"than the {self.folds} folds")
            # whole trials per fold (a trial's placements overlap: split apart, they would leak), dealt among the
            # trials this gap has placements in, so every fold holds some; seeded per gap
            deal = np.random.default_rng([self.seed, int(gap)]).permutation(len(present)) % self.folds
            fold = np.full(len(motions), -1)
            fold[present] = deal
            self.fold_trials[int(gap)] = [sorted(names[i] for i in present[deal == k]) for k in range(self.folds)]
            pred = {p: np.empty_like(y) for p in self.penalties}
            for k in range(self.folds):
                tr, te = fold[g] != k, fold[g] == k
                for p in self.penalties:
                    pred[p][te] = _Fit(x[tr], y[tr], p)(x[te])
            cv = {p: _root_cm(pred[p] - y, unit) for p in self.penalties}
            best = min(cv, key=cv.get)
            row = {"gap": int(gap), "context": self.context, "samples": len(x), "trials": int(len(present)),
                   "straight line cm": _root_cm(y, unit), **{f"penalty {p:g} cm": v for p, v in cv.items()},
                   "chosen penalty": best}
            if sets is not None:
                for lab in sorted(set(label[present])):
                    sel = label[g] == lab
                    row.update({f"{lab}: placements": int(sel.sum()),
                                f"{lab}: straight line cm": _root_cm(y[sel], unit),
                                f"{lab}: chosen cm": _root_cm(pred[best][sel] - y[sel], unit)})
            self.choice.append(row)
            self.fits[int(gap)] = _Fit(x, y, best)
        return self

    def predict(self, motion, a: int, b: int) -> np.ndarray:
        """(b - a - 1, 3) the predicted root path of gap (a, b), motion units."""
        n = b - a - 1
        if n not in self.fits:
            raise ValueError(f"RootRidge: no fit for a gap of {n} missing frames (fitted: {sorted(self.fits)})")
        off = self.fits[n](features(motion, a, b, self.context)).reshape(n, 3)
        ax = chord_axes(motion.root_pos[a], motion.root_pos[b], motion.up_axis)
        return straight(motion, a, b) + off @ ax


class LearnedRoot:
    """`fill`'s answer with each gap's root path replaced by a RootRidge's prediction (root="lerp"; "true" keeps
    the reference's). A diagnostic fill: it answers only gaps of the lengths its ridge was fitted on."""

    def __init__(self, fill, ridge: RootRidge, name: str | None = None):
        self.fill, self.ridge = fill, ridge
        self.name = name or f"{getattr(fill, 'name', 'fill')}, learned root"
        if hasattr(fill, "context"):
            self.context = fill.context

    def __call__(self, motion, gaps, root: str = "lerp"):
        check_gaps(motion.n_frames, gaps)
        out = self.fill(motion, gaps, root)
        if root == "lerp":
            for a, b in gaps:
                if b - a > 1:
                    out.root_pos[a + 1:b] = self.ridge.predict(motion, a, b)
        return out
