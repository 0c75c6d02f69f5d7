"""The reversal (humangen.reversal): the reversed motion and gaps, the mean with the reversed answer, the weight
table, its file, the row cache's key and the validation stage's choice."""
import json

import numpy as np
import pandas as pd
import pytest

from humangen import evaluation as E
from humangen import reversal as R
from humangen.fills import fill_hold, fill_slerp
from humangen.pipeline import longgaps, rowcache

from test_agreement import Counted, _gap, walk  # noqa: F401 (walk: the fixture)


def test_reverse_is_an_involution_and_its_gaps_are_the_same_frames(walk):
    twice = R.reverse(R.reverse(walk))
    np.testing.assert_array_equal(twice.lrot, walk.lrot)
    np.testing.assert_array_equal(twice.root_pos, walk.root_pos)
    once = R.reverse(walk)
    np.testing.assert_array_equal(once.root_pos[0], walk.root_pos[-1])
    n = walk.n_frames
    gaps = [(3, 10), (20, 50)]
    back = R.reverse_gaps(n, gaps)
    assert back == [(n - 51, n - 21), (n - 11, n - 4)]  # still in order, each the same missing frames
    assert R.reverse_gaps(n, back) == gaps


def test_a_fill_that_commutes_with_reversal_is_left_as_it_is(walk):
    """SLERP of the reversed motion is the reverse of SLERP: the mean is SLERP's fill."""
    seen, gaps = _gap(walk)
    out = R.ReversalFill(fill_slerp, 0.5)(seen, gaps)
    ref = fill_slerp(seen, gaps, root="lerp")
    np.testing.assert_allclose(out.lrot[21:50], ref.lrot[21:50], atol=1e-6)
    np.testing.assert_allclose(out.root_pos, ref.root_pos, atol=1e-9)


def test_the_mean_lies_between_the_two_answers_and_known_frames_stay(walk):
    """Holding the last known pose forward is not time-symmetric: reversed, it holds the next keyframe instead;
    weight 0.5 gives their mean and keeps every known frame."""
    seen, gaps = _gap(walk)
    one = fill_hold(seen, gaps, root="lerp")
    two = R.reverse(fill_hold(R.reverse(seen), R.reverse_gaps(seen.n_frames, gaps), root="lerp"))
    assert not np.allclose(one.root_pos[21:50], two.root_pos[21:50])
    out = R.ReversalFill(fill_hold, 0.5)(seen, gaps)
    np.testing.assert_allclose(out.root_pos[21:50], (one.root_pos[21:50] + two.root_pos[21:50]) / 2, atol=1e-9)
    keep = np.r_[0:21, 50:walk.n_frames]
    for a, b in ((out.lrot, seen.lrot), (out.root_pos, seen.root_pos)):
        np.testing.assert_array_equal(np.nan_to_num(a[keep]), np.nan_to_num(b[keep]))


def test_the_reversed_fill_sees_nothing_after_the_gap(walk):
    """What follows keyframe b is what a forward fill does not read: a file whose every frame is known gets the
    answer a protocol that hides those frames gets, the one the validation scored."""
    class Reads:
        def __init__(self):
            self.seen = []

        def __call__(self, motion, gaps, root="lerp"):
            self.seen.append(np.isfinite(motion.root_pos[:, 0]).copy())
            return fill_slerp(motion, gaps, root)

    reads = Reads()
    R.ReversalFill(reads, 0.5)(walk, [(20, 50)])  # every frame known
    forward, backward = reads.seen
    assert forward.all()
    back = backward[::-1]  # in the motion's own frame order
    assert back[:51].all() and not back[51:].any()
    full = R.ReversalFill(fill_hold, 0.5)(walk, [(20, 50)])
    hidden = R.ReversalFill(fill_hold, 0.5)(E.visible(walk, E.Window("t", 20, 50, 10)), [(20, 50)])
    np.testing.assert_allclose(full.root_pos[21:50], hidden.root_pos[21:50], atol=1e-12)


def test_weight_zero_computes_no_reversed_fill_and_each_gap_is_reversed_alone(walk):
    seen, gaps = _gap(walk)
    counted = Counted(fill_hold)
    out = R.ReversalFill(counted, 0.0)(seen, gaps)
    assert counted.calls == 1
    np.testing.assert_array_equal(np.nan_to_num(out.lrot), np.nan_to_num(fill_hold(seen, gaps).lrot))
    gaps2 = [(10, 14), (40, 80)]
    both = E.visible_all(walk, [E.Window("t", a, b, 1) for a, b in gaps2])
    counted = Counted(fill_hold)
    out = R.ReversalFill(counted, 0.5)(both, gaps2)
    assert counted.calls == 3  # forward once, then each gap reversed alone
    for a, b in gaps2:
        alone = R.ReversalFill(fill_hold, 0.5)(E.visible(walk, E.Window("t", a, b, 1)), [(a, b)])
        np.testing.assert_allclose(out.root_pos[a + 1:b], alone.root_pos[a + 1:b], atol=1e-12)


@pytest.mark.parametrize("w", [-0.1, 0.6, True, "0.5", None])
def test_a_bad_weight_is_an_error(w):
    with pytest.raises(ValueError, match="reversal weight"):
        R.ReversalFill(fill_slerp, w)


@pytest.mark.parametrize("table", [[], [(1.0,)], [(0.0, 0.5)], [(1.0, 0.6)], [(1.0, -0.1)], [(1.0, 0.5), (1.0, 0.0)],
                                   [(float("nan"), 0.5)], "x"])
def test_a_bad_table_is_an_error_naming_it(table):
    with pytest.raises(ValueError, match="reversal table"):
        R.PerGap({0.0: fill_slerp, 0.5: fill_hold}, table)


def test_per_gap_asks_each_fill_for_its_own_gaps_by_the_nearest_length(walk):
    gaps2 = [(10, 14), (40, 80)]  # 3 and 39 missing frames at 30 fps: 0.1 s and 1.3 s
    both = E.visible_all(walk, [E.Window("t", a, b, 1) for a, b in gaps2])
    short, long = Counted(fill_slerp), Counted(fill_hold)
    f = R.PerGap({0.0: short, 0.5: long}, [(0.1, 0.0), (1.0, 0.0), (2.0, 0.5)])
    assert f.choice(1.3) == 0.0 and f.choice(1.5) == 0.5 and f.choice(10.0) == 0.5 and f.choice(0.01) == 0.0
    f = R.PerGap({0.0: short, 0.5: long}, [(0.1, 0.0), (1.0, 0.5)])
    out = f(both, gaps2)
    assert short.calls == long.calls == 1
    np.testing.assert_array_equal(out.lrot[11:14], fill_slerp(both, [(10, 14)], root="lerp").lrot[11:14])
    np.testing.assert_array_equal(out.root_pos[41:80], fill_hold(both, [(40, 80)], root="lerp").root_pos[41:80])
    with pytest.raises(ValueError, match="no fill is given"):
        R.PerGap({0.0: short}, [(1.0, 0.5)])


def test_save_load_round_trip_and_bad_files_name_the_file(tmp_path):
    p = R.save(tmp_path / "r.json", [(2.0, 0.5), (1.0, 0.0)], {"model": "abc"})
    table, meta = R.load(p)
    assert table == [(1.0, 0.0), (2.0, 0.5)] and meta == {"model": "abc"}
    with pytest.raises(FileNotFoundError, match="missing.json"):
        R.load(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    for text, what in (("{", "not a readable"), (json.dumps({"format": "other"}), "not a reversal table"),
                       (json.dumps({"format": R.FORMAT, "table": [[1.0, 2.0]]}), "weight in"),
                       (json.dumps({"format": R.FORMAT, "table": [[1.0, 0.5]], "meta": []}), "meta")):
        bad.write_text(text)
        with pytest.raises(ValueError, match=what) as e:
            R.load(bad)
        assert "bad.json" in str(e.value)


def test_the_row_key_holds_the_weight_the_table_the_inner_fills_and_the_code():
    a = rowcache.fill_key(R.ReversalFill(fill_slerp, 0.5))
    b = rowcache.fill_key(R.ReversalFill(fill_slerp, 0.25))
    assert a["reversal"] == {"function": "fill_slerp"} and a != b and a["code"]
    assert rowcache.fill_key(R.ReversalFill(object(), 0.5)) is None
    p = rowcache.fill_key(R.PerGap({0.0: fill_slerp, 0.5: R.ReversalFill(fill_slerp, 0.5)}, [(1.0, 0.5)]))
    q = rowcache.fill_key(R.PerGap({0.0: fill_slerp, 0.5: R.ReversalFill(fill_slerp, 0.5)}, [(1.0, 0.0), (2.0, 0.5)]))
    assert p["per_gap"]["0.5"] == a and p != q and p["code"]
    assert rowcache.fill_key(R.PerGap({0.0: object(), 0.5: fill_slerp}, [(1.0, 0.5)])) is None


def _rows(cms: dict) -> pd.DataFrame:
    """Validation rows of reversal_grid's methods: {(method, gap): [cm per placement]} over two protocols."""
    out = []
    for (method, gap), vals in cms.items():
        for p in ("keyframes", "context"):
            for i, v in enumerate(vals):
                out.append({"method": method, "protocol": p, "trial": f"t{i % 4}", "subject": "s", "gap": gap,
                            "gap_s": gap / 30, "a": i, "pos_cm": v})
    return pd.DataFrame(out)


def test_the_choice_takes_the_lowest_mean_per_gap_and_a_tie_keeps_the_blend():
    rng = np.random.default_rng(0)
    base = {g: rng.uniform(4, 6, 12) for g in (30, 60)}
    rows = _rows({**{("SLERP", g): 2 * base[g] for g in base}, **{(longgaps.BLEND, g): base[g] for g in base},
                  (longgaps.reversal_name(0.5), 30): base[30],  # a tie: nothing gained for a second fill
                  (longgaps.reversal_name(0.5), 60): 0.9 * base[60]})
    t, table = longgaps.reversal_choice(rows, (0.0, 0.5), n_boot=200)
    assert table == [(1.0, 0.0), (2.0, 0.5)]
    chosen = t[t.chosen].set_index("gap")
    assert chosen.loc[60, "/ blend"] == pytest.approx(0.9) and chosen.loc[30, "reversal weight"] == 0


def test_reversal_settings_read_the_profile():
    assert longgaps.reversal_settings({}) == R.WEIGHTS
    assert longgaps.reversal_settings({"matching": {"reversal": [0.25]}}) == (0.0, 0.25)
    for bad in ([0.7], "0.5", [True]):
        with pytest.raises(ValueError, match="mix.matching.reversal"):
            longgaps.reversal_settings({"matching": {"reversal": bad}})


def test_the_shipped_blend_is_the_option_the_stage_scored_for_each_gap(walk):
    """A gap cut into pieces asks the model about each piece's shorter length: the shipped blend must still be,
    per gap, exactly the grid's option of its table entry (a weight for the whole gap, pieces included)."""
    choice = longgaps.BlendChoice(8, [(1.0, 0.5)], [], [(0.5, 1), (1.0, 2)])
    grid = longgaps.reversal_grid({"keyframes": fill_hold}, fill_slerp, choice, (0.0, 0.5))["keyframes"]
    shipped = longgaps.blend_methods({"keyframes": fill_hold}, fill_slerp, choice.blend, with_matching=False,
                                     split_table=choice.split_table,
                                     reversal_table=[(0.5, 0.0), (1.0, 0.5)])["keyframes"][longgaps.BLEND]
    for (a, b), w in (((20, 32), 0.0), ((20, 50), 0.5)):  # 11 and 29 frames: 0.37 s and 0.97 s
        seen = E.visible(walk, E.Window("t", a, b, 1))
        want = grid[longgaps.reversal_name(w)](seen, [(a, b)])
        got = shipped(seen, [(a, b)])
        np.testing.assert_array_equal(got.lrot[a + 1:b], want.lrot[a + 1:b])
        np.testing.assert_array_equal(got.root_pos[a + 1:b], want.root_pos[a + 1:b])
    other = grid[longgaps.reversal_name(0.0)](seen, [(a, b)])
    assert not np.allclose(other.root_pos[a + 1:b], got.root_pos[a + 1:b])  # the reversal did act there
    plain = longgaps.blend_methods({"keyframes": fill_hold}, fill_slerp, choice.blend, with_matching=False,
                                   reversal_table=[(1.0, 0.0)])["keyframes"][longgaps.BLEND]
    assert not isinstance(plain, R.PerGap)  # a table that reverses nothing: the blend as it is, its rows reused


def test_seed_choices_and_the_summary_name_the_reversal():
    val = pd.DataFrame({"gap": [30, 60], "gap_s": [1.0, 2.0], "weight": [0.25, 0.25], "chosen": [True, True],
                        "/ model": [0.9, 0.8], "n": [10, 10], "lo": [0.8, 0.7], "hi": [0.95, 0.9],
                        "trials": [4, 4], "evidence": [longgaps.LOWER] * 2})
    rev = pd.DataFrame({"gap": [30, 30, 60, 60], "gap_s": [1.0, 1.0, 2.0, 2.0], "reversal weight": [0.0, 0.5] * 2,
                        "/ blend": [1.0, 1.01, 1.0, 0.98], "chosen": [True, False, False, True], "n": [10] * 4,
                        "lo": [1.0, 0.99, 1.0, 0.96], "hi": [1.0, 1.03, 1.0, 1.001], "trials": [4] * 4,
                        "evidence": ["plain", "undecided", "plain", "undecided"]})
    c = longgaps.BlendChoice(8, [(1.0, 0.25), (2.0, 0.25)], [], [], match_val=val, reversal_table=[(1.0, 0.0),
                             (2.0, 0.5)], reversal_val=rev)
    t = longgaps.seed_choices({0: c}).set_index("gap_s")
    assert t.loc[2.0, "reversal weight"] == 0.5 and t.loc[2.0, "reversed / blend"] == 0.98
    assert t.loc[1.0, "reversal weight"] == 0.0
    compare = pd.DataFrame({"test set": ["Bandai"], "protocol": ["keyframes"], "gap_s": [2.0], "n": [5], "trials": [3],
                            "walk-mix": [0.7], longgaps.BLEND: [0.65], "motion matching": [0.9],
                            "blend / walk-mix": [0.65 / 0.7]})
    goal = pd.DataFrame({"met": [False, True]})
    text = longgaps.matching_summary(compare, goal, val, 8, reversal_val=rev)
    assert "played backwards: by 0.5 at 2 s (0.980x the blend" in text and "the reversal weight at 2 s" in text
    off = rev.assign(chosen=rev["reversal weight"] == 0)
    assert "no reversed fill is computed" in longgaps.matching_summary(compare, goal, val, 8, reversal_val=off)
