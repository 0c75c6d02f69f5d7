"""Evaluation on every motion of the test split: gaps of many lengths at many positions, two protocols.

Protocols (what a fill method may see around a gap of frames a+1 .. b-1):
- `keyframes` (the report's): only the pose before the gap (a) and the pose after it (b);
- `context` (LaFAN1-style, Harvey et al. 2020): the `context` frames a-context+1 .. a before the gap and frame b.
Everything else is wiped (NaN) before the method is called, so no method can peek at the answer.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .fills import Gap
from .motion import Motion

GAPS = [1, 2, 4, 8, 16, 32, 64, 128]
PROTOCOLS = {"keyframes": 1, "context": 10}  # frames known before the gap (a included)


@dataclass(frozen=True)
class Window:
    """One evaluation case: trial, keyframes a and b (b - a - 1 missing frames), known frames start .. a and b."""

    trial: str
    a: int
    b: int
    context: int

    @property
    def gap(self) -> Gap:
        return (self.a, self.b)

    @property
    def start(self) -> int:
        return self.a - self.context + 1


def gap_windows(trial: str, n_frames: int, gap: int, context: int, stride: int | None = None,
                margin: int = 2) -> list[Window]:
    """Non-overlapping-ish placements of a `gap`-frame hole in one motion, every `stride` frames (default: the
    gap plus its context, at least 8 frames) leaving `margin` frames at both ends for velocity-based measures."""
    if gap < 1 or context < 1:
        raise ValueError(f"gap and context must be >= 1, got gap={gap}, context={context}")
    stride = stride or max(8, gap + context)
    first = max(context - 1, margin)
    last = n_frames - 1 - margin - (gap + 1)
    return [Window(trial, a, a + gap + 1, context) for a in range(first, last + 1, stride)]


def visible(motion: Motion, w: Window) -> Motion:
    """The motion as a method may see it for window w: frames outside start .. a and b are NaN."""
    return visible_all(motion, [w])


# --- running -----------------------------------------------------------------------------------------------------

MARGIN = 2  # frames kept beyond the window on both sides, for the velocity-based measures (pop)
METRICS = {  # column: (label, unit)
    "pos_cm": ("mean joint position error", "cm"),
    "rot_deg": ("global rotation error", "degrees"),
    "report_mse": ("the report's local 4x4 MSE", "raw units"),
    "l2q": ("L2Q (LaFAN1)", ""),
    "l2p": ("L2P (LaFAN1)", ""),
    "npss": ("NPSS", ""),
    "skate": ("foot skating in the gap", "cm/s"),
    "pop": ("velocity jump at the gap boundaries beyond the reference's", "cm/s"),
}


def crop(motion: Motion, w: Window) -> tuple[Motion, Window]:
    """The frames w.start - MARGIN .. w.b + MARGIN, and the window in the crop's frame numbers."""
    lo = max(0, w.start - MARGIN)
    hi = min(motion.n_frames, w.b + MARGIN + 1)
    return motion[lo:hi], Window(w.trial, w.a - lo, w.b - lo, w.context)


def visible_all(motion: Motion, windows: list[Window]) -> Motion:
    """The motion with every frame that no window's protocol allows wiped to NaN."""
    out = motion.copy()
    hide = np.ones(motion.n_frames, dtype=bool)
    for w in windows:
        hide[w.start: w.a + 1] = False
        hide[w.b] = False
    out.lrot[hide] = np.nan
    out.root_pos[hide] = np.nan
    if out.joint_trans is not None:
        out.joint_trans[hide] = np.nan
    return out


def _scorers(ds, ref0: Motion, with_l2p: bool) -> dict:
    """metric -> score(pred crop, ref crop, window in crop frames, floor) for one dataset's test motions."""
    from . import metrics

    joint_idx = ds.joint_idx(ref0)
    feet = [f for f in ds.spec.feet if f in ref0.skeleton.names]
    fwd = ds.spec.forward_axis

    def gap(w):
        return np.arange(w.a + 1, w.b)

    out = {"pos_cm": lambda p, r, w, fl: metrics.joint_position_error_cm(p, r, gap(w)),
           "rot_deg": lambda p, r, w, fl: metrics.global_rotation_error_deg(p, r, gap(w), joints=joint_idx),
           "report_mse": lambda p, r, w, fl: metrics.report_mse(p, r, joint_idx, gap(w)),
           "l2q": lambda p, r, w, fl: metrics.l2q(p, r, gap(w), joints=joint_idx),
           "npss": lambda p, r, w, fl: (metrics.npss(p, r, gap(w), joints=joint_idx, forward_axis=fwd)
                                        if w.b - w.a - 1 >= 4 else np.nan)}
    if with_l2p:
        train = [ds.motions[t] for t in ds.train_ids]
        stats = metrics.position_stats(train, joints=joint_idx, forward_axis=fwd)
        # a joint that never moves (Bandai's joint_Root) has zero std: L2P cannot normalise it, and it carries nothing
        still = (stats[1].reshape(-1, 3) <= 0).any(axis=1)
        l2p_joints = [j for j, s in zip(joint_idx, still) if not s]
        if still.any():
            stats = metrics.position_stats(train, joints=l2p_joints, forward_axis=fwd)
        out["l2p"] = lambda p, r, w, fl: metrics.l2p(p, r, gap(w), stats, joints=l2p_joints, forward_axis=fwd)
    if feet:
        # speeds into and out of the gap both count
        out["skate"] = lambda p, r, w, fl: metrics.foot_skate(p, feet, np.arange(w.a, w.b), floor=fl)
    out["pop"] = lambda p, r, w, fl: metrics.pop(p, r, w.a + 1, w.b) if w.a + 1 >= 2 and w.b <= p.n_frames - 2 else np.nan
    return out


def _check_methods(methods: dict, protocol: str) -> int:
    if protocol not in PROTOCOLS:
        raise ValueError(f"protocol must be one of {list(PROTOCOLS)}, got {protocol!r}")
    context = PROTOCOLS[protocol]
    for name, fill in methods.items():
        if getattr(fill, "context", 1) > context:
            raise ValueError(f"method {name} reads {fill.context} frames before a gap; protocol {protocol} allows "
                             f"{context}")
    return context


def fill_windows(fill, name: str, ref: Motion, windows: list[Window], seen: Motion | None = None) -> Motion:
    """The reference with every window's gap filled by `fill`, which sees only what the windows' protocol allows
    (all placements in one call: they do not overlap); seen: visible_all(ref, windows) if already made."""
    from .motion import splice

    gaps = [w.gap for w in windows]
    filled = fill(visible_all(ref, windows) if seen is None else seen, gaps, root="lerp")
    gap_idx = np.concatenate([np.arange(w.a + 1, w.b) for w in windows])
    if not (np.isfinite(filled.lrot[gap_idx]).all() and np.isfinite(filled.root_pos[gap_idx]).all()):
        raise ValueError(f"method {name} left non-finite values in the gaps of {ref.name}: did it read frames its "
                         "protocol hides?")
    return splice(ref, filled, gaps)  # the known frames are the reference's; only the gaps come from the method


def evaluate(ds, methods: dict, gaps=GAPS, protocol: str = "keyframes", trials=None, stride_scale: float = 1.0,
             with_l2p: bool = True, metrics=None, progress=None) -> "pd.DataFrame":
    """One row per (method, trial, gap placement) with every metric (or those named in `metrics`) over the gap.

    methods: name -> fill(motion, gaps, root="lerp"); a method with a `context` attribute larger than the
    protocol allows is refused. Placements: gap_windows every round(max(8, gap + context) * stride_scale) frames.
    Each window is scored on its crop (MARGIN frames beyond it), with the dataset's up and forward axes.
    """
    import pandas as pd

    from .metrics import foot_floor
    from .progress import bar

    context = _check_methods(methods, protocol)
    trials = list(trials or ds.test_ids)
    ref0 = ds.motions[trials[0]]
    scorers = _scorers(ds, ref0, with_l2p and (metrics is None or "l2p" in metrics))
    if metrics is not None:
        unknown = set(metrics) - set(METRICS)
        if unknown:
            raise ValueError(f"unknown metrics {sorted(unknown)}; known: {list(METRICS)}")
        scorers = {k: v for k, v in scorers.items() if k in metrics}
    feet = [f for f in ds.spec.feet if f in ref0.skeleton.names]
    rows = []
    for trial, g in bar([(t, g) for t in trials for g in gaps], desc=f"evaluating ({protocol})", progress=progress):
        ref = ds.motions[trial]
        stride = int(round(max(8, g + context) * stride_scale))
        windows = gap_windows(trial, ref.n_frames, g, context, stride=max(stride, g + context))
        if not windows:
            continue
        floor = foot_floor(ref, feet) if feet and "skate" in scorers else None
        crops = [crop(ref, w) for w in windows]
        seen = visible_all(ref, windows)  # the same object for every method: they may share work on it
        for name, fill in methods.items():
            pred = fill_windows(fill, name, ref, windows, seen)
            for w, (r, wl) in zip(windows, crops):
                p, _ = crop(pred, w)
                rows.append({"method": name, "protocol": protocol, "trial": trial,
                             "subject": ref.source.get("subject", ""), "gap": g, "gap_s": g / ref.fps, "a": w.a,
                             **{k: score(p, r, wl, floor) for k, score in scorers.items()}})
    return pd.DataFrame(rows)
