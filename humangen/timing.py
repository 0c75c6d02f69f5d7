"""Step timing, for diagnosis only: how much of a fill's error would go if its steps fell when the reference's do.

`fit_timing` re-times a fill's joint positions to the reference's by dynamic time warping (DTW): the monotone
pairing of fill frames with reference frames, first with first and last with last, that least sums the mean joint
distance of the pairs, within a band of frames either side of the diagonal. Each reference frame then reads the
fill at the mean of the fill frames paired with it (linearly between frames). Given poses about the root, it fits
when the steps fall rather than how far along its path the body is. The pairing is chosen with the reference in
hand, so the error left is an optimistic estimate of what timing alone could remove (not a bound: the band limits
the pairing, and the mean of paired frames is not what the sum minimised), and never a fill. Neither scipy nor
pandas offers DTW; the recurrence is a few lines, run one anti-diagonal at a time.
"""
from __future__ import annotations

import numpy as np


def dtw_pairs(cost: np.ndarray, band: int) -> np.ndarray:
    """(n, m) pair costs -> the least-cost monotone path from (0, 0) to (n-1, m-1) with steps (1, 0), (0, 1),
    (1, 1) and |i - j| <= band (widened to |n - m| when the ends need it), as (steps, 2) index pairs."""
    cost = np.asarray(cost, dtype=float)
    if cost.ndim != 2 or not cost.size:
        raise ValueError(f"dtw_pairs: the costs must be a non-empty (n, m) array, got shape {cost.shape}")
    if not np.isfinite(cost).all():
        raise ValueError("dtw_pairs: the costs are not all finite")
    if isinstance(band, bool) or not isinstance(band, (int, np.integer)) or band < 0:
        raise ValueError(f"dtw_pairs: band must be an integer >= 0, got {band!r}")
    n, m = cost.shape
    band = max(int(band), abs(n - m))
    acc = np.full((n + 1, m + 1), np.inf)  # acc[i + 1, j + 1]: the least cost of a path ending at (i, j)
    acc[0, 0] = 0.0
    for d in range(n + m - 1):  # cells with i + j = d depend only on the two diagonals before
        i = np.arange(max(0, d - m + 1), min(n, d + 1))
        i = i[np.abs(2 * i - d) <= band]  # |i - j| <= band with j = d - i
        j = d - i
        prev = np.minimum(np.minimum(acc[i, j], acc[i, j + 1]), acc[i + 1, j])
        acc[i + 1, j + 1] = cost[i, j] + prev
    path, i, j = [(n - 1, m - 1)], n - 1, m - 1
    while i or j:  # back from the end; ties prefer the diagonal, then the fill's step
        steps = [(i - 1, j - 1), (i - 1, j), (i, j - 1)]
        i, j = min(((a, b) for a, b in steps if a >= 0 and b >= 0), key=lambda s: acc[s[0] + 1, s[1] + 1])
        path.append((i, j))
    return np.array(path[::-1])


def fit_timing(p: np.ndarray, ref: np.ndarray, band: int) -> np.ndarray:
    """p, ref (T, J, 3) -> p re-timed to ref (T, J, 3) by DTW within `band` frames (module docstring)."""
    return fit_timings(p, ref, [band])[0]


def fit_timings(p: np.ndarray, ref: np.ndarray, bands) -> list[np.ndarray]:
    """fit_timing for each band of `bands`, the pair costs (T fill x T reference) computed once for all."""
    p, ref = np.asarray(p, dtype=float), np.asarray(ref, dtype=float)
    if p.shape != ref.shape or p.ndim != 3:
        raise ValueError(f"fit_timing: p and ref must be (T, J, 3) alike, got {p.shape} and {ref.shape}")
    cost = np.linalg.norm(p[:, None] - ref[None, :], axis=-1).mean(-1)  # (T fill, T reference)
    out = []
    for band in bands:
        path = dtw_pairs(cost, band)
        at = np.bincount(path[:, 1], weights=path[:, 0], minlength=len(ref)) / np.bincount(path[:, 1],
                                                                                             minlength=len(ref))
        i0 = np.minimum(np.floor(at).astype(int), len(p) - 1)
        i1 = np.minimum(i0 + 1, len(p) - 1)
        f = (at - i0)[:, None, None]
        out.append((1 - f) * p[i0] + f * p[i1])
    return out
