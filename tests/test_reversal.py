"""The reversal (humangen.reversal): the reversed motion and gaps, the mean with the reversed answer, the weight
table, its file, the row cache's key and the validation stage's choice."""
import json

import numpy as np
import pandas as pd
import pytest

from humangen import evaluation as E
from humangen import reversal as R
from humangen.fills import fill_hold, fill_slerp
from humangen.motion import resample
from humangen.pipeline import longgaps, rowcache


@pytest.fixture(scope="module")
def walk(cmu):
    return resample(cmu.motions[cmu.train_ids[0]], 30.0)


def _gap(m, a=20, b=50, context=1):
    return E.visible(m, E.Window("t", a, b, context)), [(a, b)]


class Counted:
    def __init__(self, fill):
        self.fill, self.calls = fill, 0

    def __call__(self, motion, gaps, root="lerp"):
        self.calls += 1
        return self.fill(motion, gaps, root)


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
    out = R.ReversalFill(fill_slerp, [(1.0, 0.5)])(seen, gaps)
    ref = fill_slerp(seen, gaps, root="lerp")
    np.testing.assert_allclose(out.lrot[21:50], ref.lrot[21:50], atol=1e-6)
    np.testing.assert_allclose(out.root_pos, ref.root_pos, atol=1e-9)


def test_the_mean_lies_between_the_two_answers_and_known_frames_stay(walk):
    """Holding the last known pose forward is not time-symmetric: reversed, it holds the next keyframe instead; the
    mean of the two halves both errors against either and keeps every known frame."""
    seen, gaps = _gap(walk)
    one = fill_hold(seen, gaps, root="lerp")
    two = R.reverse(fill_hold(R.reverse(seen), R.reverse_gaps(seen.n_frames, gaps), root="lerp"))
    assert not np.allclose(one.lrot[21:50], two.lrot[21:50])
    out = R.ReversalFill(fill_hold, [(1.0, 0.5)])(seen, gaps)
    d1 = np.abs(out.root_pos[21:50] - one.root_pos[21:50]).max()
    d2 = np.abs(out.root_pos[21:50] - two.root_pos[21:50]).max()
    np.testing.assert_allclose(out.root_pos[21:50], (one.root_pos[21:50] + two.root_pos[21:50]) / 2, atol=1e-9)
    assert d1 == pytest.approx(d2)
    keep = np.r_[0:21, 50:walk.n_frames]
    np.testing.assert_array_equal(np.nan_to_num(out.lrot[keep]), np.nan_to_num(seen.lrot[keep]))


def test_weight_zero_computes_no_reversed_fill_and_several_gaps_each_get_their_weight(walk):
    seen, gaps = _gap(walk)
    counted = Counted(fill_hold)
    out = R.ReversalFill(counted, [(1.0, 0.0)])(seen, gaps)
    assert counted.calls == 1
    np.testing.assert_array_equal(np.nan_to_num(out.lrot), np.nan_to_num(fill_hold(seen, gaps).lrot))
    # two gaps in one call: a short one (weight 0 by the table) and a long one (0.5)
    gaps2 = [(10, 14), (40, 80)]
    both = E.visible_all(walk, [E.Window("t", a, b, 1) for a, b in gaps2])
    f = R.ReversalFill(fill_hold, [(0.1, 0.0), (1.0, 0.0), (2.0, 0.5)])
    assert f.weight(3 / 30) == 0.0 and f.weight(39 / 30) == pytest.approx(0.5 * np.log(39 / 30) / np.log(2.0))
    out = f(both, gaps2)
    held = fill_hold(both, gaps2)
    np.testing.assert_array_equal(out.lrot[11:14], held.lrot[11:14])
    assert not np.allclose(out.root_pos[41:80], held.root_pos[41:80])


@pytest.mark.parametrize("table", [[], [(1.0,)], [(0.0, 0.5)], [(1.0, 0.6)], [(1.0, -0.1)], [(1.0, 0.5), (1.0, 0.0)],
                                   [(float("nan"), 0.5)], "x"])
def test_a_bad_table_is_an_error_naming_it(table):
    with pytest.raises(ValueError, match="reversal table"):
        R.ReversalFill(fill_slerp, table)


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


def test_the_row_key_holds_the_table_the_inner_fill_and_the_code():
    a = rowcache.fill_key(R.ReversalFill(fill_slerp, [(1.0, 0.5)]))
    b = rowcache.fill_key(R.ReversalFill(fill_slerp, [(1.0, 0.25)]))
    assert a["reversal"] == {"function": "fill_slerp"} and a != b and a["code"]
    assert rowcache.fill_key(R.ReversalFill(object(), [(1.0, 0.5)])) is None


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
