import numpy as np
import pytest

from humangen.timing import dtw_pairs, fit_timing, fit_timings


def _least_cost(c: np.ndarray, band: int) -> float:
    """The textbook DTW recurrence, one cell at a time."""
    n, m = c.shape
    band = max(band, abs(n - m))
    acc = np.full((n, m), np.inf)
    for i in range(n):
        for j in range(m):
            if abs(i - j) > band:
                continue
            before = [acc[i - 1, j - 1] if i and j else np.inf, acc[i - 1, j] if i else np.inf,
                      acc[i, j - 1] if j else np.inf]
            acc[i, j] = c[i, j] + (0.0 if i == j == 0 else min(before))
    return acc[-1, -1]


def _retimed(p: np.ndarray, ref: np.ndarray, band: int) -> np.ndarray:
    """The re-timing written out: each reference frame reads p at the mean of the fill frames paired with it."""
    cost = np.array([[np.linalg.norm(p[i] - ref[j], axis=-1).mean() for j in range(len(ref))] for i in range(len(p))])
    pairs = dtw_pairs(cost, band)
    out = np.empty_like(ref)
    for j in range(len(ref)):
        at = pairs[pairs[:, 1] == j, 0].mean()
        i0 = min(int(np.floor(at)), len(p) - 1)
        i1, f = min(i0 + 1, len(p) - 1), at - i0
        out[j] = (1 - f) * p[i0] + f * p[i1]
    return out


@pytest.mark.parametrize("shape, band", [((6, 6), 10), ((9, 5), 10), ((12, 12), 2), ((1, 4), 0), ((15, 15), 0)])
def test_the_pairs_are_the_least_cost_monotone_path(shape, band):
    c = np.random.default_rng(sum(shape) + band).random(shape)
    path = dtw_pairs(c, band)
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (shape[0] - 1, shape[1] - 1)
    steps = np.diff(path, axis=0)
    assert ((steps >= 0) & (steps <= 1)).all() and (steps.sum(1) >= 1).all()  # monotone, one frame at a time
    assert (np.abs(path[:, 0] - path[:, 1]) <= max(band, abs(shape[0] - shape[1]))).all()
    assert c[path[:, 0], path[:, 1]].sum() == pytest.approx(_least_cost(c, band), rel=1e-12)


def test_band_zero_keeps_the_frames_as_they_are():
    c = np.random.default_rng(0).random((8, 8))
    np.testing.assert_array_equal(dtw_pairs(c, 0), np.stack([np.arange(8)] * 2, axis=1))


def test_fitting_the_timing_undoes_a_change_of_tempo_and_leaves_a_match_alone():
    t = np.linspace(0, 4 * np.pi, 120)
    ref = np.stack([np.sin(t), np.cos(t), t / 10], axis=-1)[:, None] * np.ones((1, 3, 1))  # (120, 3 joints, 3)
    slow = np.stack([np.sin(0.9 * t), np.cos(0.9 * t), 0.9 * t / 10], axis=-1)[:, None] * np.ones((1, 3, 1))
    before = np.linalg.norm(slow - ref, axis=-1).mean()
    after = np.linalg.norm(fit_timing(slow, ref, 30) - ref, axis=-1).mean()
    assert after < 0.15 * before
    np.testing.assert_allclose(fit_timing(ref, ref, 30), ref, atol=1e-12)
    # several bands from one cost matrix: each as the module docstring's rule gives it, one band at a time
    many = fit_timings(slow, ref, [0, 5, 30])
    for band, got in zip([0, 5, 30], many):
        np.testing.assert_allclose(got, _retimed(slow, ref, band), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(many[0], slow)  # band 0 pairs each frame with itself
    errs = [np.linalg.norm(g - ref, axis=-1).mean() for g in many]
    assert errs[2] < errs[0] and fit_timings(slow, ref, []) == []


def test_bad_input_is_a_named_error():
    with pytest.raises(ValueError, match="band must be an integer >= 0"):
        dtw_pairs(np.ones((3, 3)), -1)
    with pytest.raises(ValueError, match="not all finite"):
        dtw_pairs(np.array([[1.0, np.nan], [1.0, 1.0]]), 1)
    with pytest.raises(ValueError, match="non-empty"):
        dtw_pairs(np.ones((0, 3)), 1)
    with pytest.raises(ValueError, match=r"\(T, J, 3\) alike"):
        fit_timing(np.ones((5, 2, 3)), np.ones((6, 2, 3)), 1)
