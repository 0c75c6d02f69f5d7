"""The mirror check (humangen.agreement): the mirror image, the pull toward SLERP, the strength table, its file,
and the row cache's key."""
import json

import numpy as np
import pandas as pd
import pytest

from humangen import agreement as A
from humangen import evaluation as E
from humangen.fills import fill_hold, fill_slerp
from humangen.motion import resample
from humangen.pipeline import rowcache


@pytest.fixture(scope="module")
def walk(cmu):
    return resample(cmu.motions[cmu.train_ids[0]], 30.0)


def _gap(m, a=20, b=50, context=1):
    return E.visible(m, E.Window("t", a, b, context)), [(a, b)]


class Counted:
    """A fill that counts its calls."""

    def __init__(self, fill):
        self.fill, self.calls = fill, 0

    def __call__(self, motion, gaps, root="lerp"):
        self.calls += 1
        return self.fill(motion, gaps, root)


def test_mirror_is_an_involution_and_mirrors_the_positions(walk):
    twice = A.mirror(A.mirror(walk))
    np.testing.assert_allclose(twice.lrot, walk.lrot, atol=1e-12)
    np.testing.assert_allclose(twice.root_pos, walk.root_pos, atol=1e-12)
    once = A.mirror(walk)
    assert not np.allclose(once.positions(), walk.positions())
    # the root is reflected in the world across one horizontal axis: the other two coordinates stay
    same = np.isclose(once.root_pos, walk.root_pos).all(axis=0)
    assert same.sum() == 2 and same[walk.up_axis]
    np.testing.assert_allclose(once.root_pos[:, ~same], -walk.root_pos[:, ~same])


def test_a_fill_that_commutes_with_the_mirror_is_left_as_it_is(walk):
    """SLERP of the mirror image is the mirror image of SLERP: the two answers agree (u = 0), nothing moves."""
    seen, gaps = _gap(walk)
    out = A.AgreementFill(fill_slerp, [(1.0, 0.5, 4.0)])(seen, gaps)
    ref = fill_slerp(seen, gaps, root="lerp")
    np.testing.assert_allclose(out.lrot[21:50], ref.lrot[21:50], atol=1e-6)
    np.testing.assert_allclose(out.root_pos, ref.root_pos, atol=1e-9)


def test_disagreement_moves_the_fill_toward_slerp_by_its_strength(walk):
    """A fill whose mirror image answers differently (the pose held on one side, SLERP on the other) is averaged,
    then pulled toward SLERP by min(1, s * u); the known frames stay."""

    def lopsided(motion, gaps, root="lerp"):  # not mirror-symmetric: a biased root height
        out = fill_hold(motion, gaps, root)
        out.root_pos[:, 0] += np.where(np.isfinite(motion.root_pos[:, 0]), 0.0, 5.0)
        return out

    seen, gaps = _gap(walk)
    slerp = fill_slerp(seen, gaps, root="lerp")
    errs = []
    for s in (0.0, 0.5, 1.0, 100.0):
        f = A.AgreementFill(lopsided, [(1.0, 0.5, s)])
        out = f(seen, gaps)
        errs.append(np.linalg.norm(out.positions()[21:50] - slerp.positions()[21:50], axis=-1).mean())
        keep = np.r_[0:21, 50:walk.n_frames]
        np.testing.assert_array_equal(np.nan_to_num(out.lrot[keep]), np.nan_to_num(seen.lrot[keep]))
        if s > 0:
            u, w = f.last[0]
            assert u > 0 and w == pytest.approx(min(1.0, s * u))
    assert errs[0] > errs[1] > errs[2] >= errs[3] - 1e-9
    assert errs[3] < 1e-6  # weight 1: SLERP's fill


def test_strength_zero_is_the_fill_alone_and_computes_no_mirror_image(walk):
    seen, gaps = _gap(walk)
    inner = Counted(fill_hold)
    out = A.AgreementFill(inner, [(0.5, 0.0, 0.0), (4.0, 0.0, 0.0)])(seen, gaps)
    assert inner.calls == 1
    np.testing.assert_array_equal(out.lrot, fill_hold(seen, gaps, "lerp").lrot)


def test_strengths_of_a_grid_share_one_pair(walk):
    seen, gaps = _gap(walk)
    inner = Counted(fill_hold)
    pair = A.MirrorPair(inner)
    for s in (0.5, 1.0, 2.0):
        A.AgreementFill(inner, [(1.0, 0.5, s)], pair=pair)(seen, gaps)
    assert inner.calls == 2  # the motion and its mirror image, once


def test_the_table_is_interpolated_in_log_gap_length_and_clamped():
    f = A.AgreementFill(fill_slerp, [(1.0, 0.0, 0.0), (4.0, 0.5, 2.0)])
    assert f.setting(0.1) == (0.0, 0.0) and f.setting(8.0) == (0.5, 2.0)
    assert f.setting(2.0) == pytest.approx((0.25, 1.0))


@pytest.mark.parametrize("table", [[], [(0.0, 0.5, 1.0)], [(1.0, 0.5, -1.0)], [(1.0, 0.6, 1.0)],
                                   [(1.0, -0.1, 0.0)], [(1.0, 0.5, np.nan)], [(1.0, 0.5, 1.0), (1.0, 0.5, 2.0)],
                                   [(1.0, 1.0)], ["x"], None])
def test_a_bad_table_is_an_error_naming_it(table):
    with pytest.raises(ValueError, match="agreement table"):
        A.AgreementFill(fill_slerp, table)


def test_a_skeleton_with_no_left_right_pairs_has_no_mirror_image(walk):
    from dataclasses import replace

    sk = replace(walk.skeleton, names=[f"j{i}" for i in range(walk.skeleton.n_joints)])
    m = walk.copy()
    m.skeleton = sk
    with pytest.raises(ValueError, match="no left/right pairs"):
        A.mirror(m)


def test_the_file_round_trips_and_a_bad_one_is_an_error_naming_it(tmp_path):
    p = A.save(tmp_path / "a.json", [(4.0, 0.5, 2.0), (1.0, 0.0, 0.5)], {"model": "abc"})
    table, meta = A.load(p)
    assert table == [(1.0, 0.0, 0.5), (4.0, 0.5, 2.0)] and meta == {"model": "abc"}
    with pytest.raises(FileNotFoundError, match="not found"):
        A.load(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    for text, what in (("{", "not a readable"), (json.dumps({"format": "other"}), "not an agreement table"),
                       (json.dumps({"format": A.FORMAT, "table": [[1.0, 0.5, -2.0]]}), "strength >= 0"),
                       (json.dumps({"format": A.FORMAT, "table": [[1.0, 0.5, 1.0]], "meta": 3}), "meta")):
        bad.write_text(text)
        with pytest.raises(ValueError, match=what) as e:
            A.load(bad)
        assert str(bad) in str(e.value)


def test_the_row_cache_keys_the_table_and_the_inner_fill():
    a = rowcache.fill_key(A.AgreementFill(fill_slerp, [(1.0, 0.5, 1.0)]))
    b = rowcache.fill_key(A.AgreementFill(fill_slerp, [(1.0, 0.5, 2.0)]))
    c = rowcache.fill_key(A.AgreementFill(fill_hold, [(1.0, 0.5, 1.0)]))
    assert a and b and c and len({json.dumps(x, sort_keys=True) for x in (a, b, c)}) == 3
    assert rowcache.fill_key(A.AgreementFill(lambda m, g, r="lerp": m, [(1.0, 0.5, 1.0)])) is None


def test_the_mean_option_is_halfway_between_the_fill_and_its_mirror_image(walk):
    seen, gaps = _gap(walk)

    def lopsided(motion, gaps, root="lerp"):
        out = fill_hold(motion, gaps, root)
        out.root_pos[21:50, 0] += 4.0
        return out

    out = A.AgreementFill(lopsided, [(1.0, 0.5, 0.0)])(seen, gaps)
    one, two = lopsided(seen, gaps), A.mirror(lopsided(A.mirror(seen), gaps))
    assert not np.allclose(one.root_pos[21:50], two.root_pos[21:50])
    np.testing.assert_allclose(out.root_pos[21:50], (one.root_pos[21:50] + two.root_pos[21:50]) / 2)


def test_agreement_choice_takes_each_gaps_lowest_error_and_the_test_blend_uses_its_table():
    from humangen.pipeline import longgaps as L

    options = L.agreement_options((0.0, 1.0))
    assert options == {"as it is": (0.0, 0.0), "mirror mean": (0.5, 0.0), "mirror mean, pull 1": (0.5, 1.0)}
    # per (gap, protocol): the blend 6 cm at 1 s and 9 cm at 4 s; the mean 5.8 and 9.2; pulled 7 and 8
    cm = {"SLERP": (10, 10), L.agreement_name("as it is"): (6, 9), L.agreement_name("mirror mean"): (5.8, 9.2),
          L.agreement_name("mirror mean, pull 1"): (7, 8)}
    rows = pd.DataFrame([{"method": m, "gap": g, "gap_s": g / 30, "protocol": p, "pos_cm": v[i] + d,
                          "trial": f"t{d}", "a": 0}
                         for m, v in cm.items() for i, g in enumerate((30, 120)) for p in ("keyframes", "context")
                         for d in (-0.5, 0.5)])
    table, chosen = L.agreement_choice(rows, (1.0,))
    assert chosen == [(1.0, 0.5, 0.0), (4.0, 0.5, 1.0)]
    got = table[table.chosen].set_index("gap")
    assert got.loc[120, "/ blend"] == pytest.approx(8 / 9) and got.loc[30, "option"] == "mirror mean"
    assert (table.groupby("gap").chosen.sum() == 1).all()
    assert L.agreement_settings({}) == (0.0, 0.5, 1.0, 2.0)
    assert L.agreement_settings({"matching": {"strengths": [2]}}) == (0.0, 2.0)
    for bad in ([-1], [True], ["1"], 3, [float("nan")]):
        with pytest.raises(ValueError, match="strengths must be"):
            L.agreement_settings({"matching": {"strengths": bad}})
    grid = L.agreement_grid({"keyframes": fill_slerp}, fill_hold, [(1.0, 0.5)], strengths=(1.0,))["keyframes"]
    assert list(grid) == ["SLERP", *map(L.agreement_name, options)]
    assert grid[L.agreement_name("mirror mean")].pair is grid[L.agreement_name("mirror mean, pull 1")].pair
    test = L.blend_methods({"keyframes": fill_slerp}, fill_hold, [(1.0, 0.5)], agreement_table=chosen)["keyframes"]
    assert isinstance(test[L.BLEND], A.AgreementFill) and test[L.BLEND].table == chosen
    off = L.blend_methods({"keyframes": fill_slerp}, fill_hold, [(1.0, 0.5)],
                          agreement_table=[(1.0, 0.0, 0.0)])["keyframes"]
    assert not isinstance(off[L.BLEND], A.AgreementFill)  # checks nothing: the blend as it is, its rows reused


def test_every_gap_of_one_call_is_checked_on_its_own(walk):
    """The evaluation fills all of a motion's placements in one call: each gap gets its own u and weight, and a
    gap the table leaves alone keeps the fill's frames."""

    def lopsided(motion, gaps, root="lerp"):
        out = fill_hold(motion, gaps, root)
        out.root_pos[:, 0] += np.where(np.isfinite(motion.root_pos[:, 0]), 0.0, 3.0)
        return out

    gaps = [(2, 6), (10, 40), (44, 85)]  # 0.1, 1 and 1.3 s at 30 fps (the walk is 86 frames)
    seen = walk.copy()
    for a, b in gaps:
        seen.lrot[a + 1:b], seen.root_pos[a + 1:b] = np.nan, np.nan
    f = A.AgreementFill(lopsided, [(0.1, 0.0, 0.0), (1.0, 0.5, 0.0), (1.3, 0.5, 4.0)])
    out = f(seen, gaps)
    plain = lopsided(seen, gaps)
    np.testing.assert_array_equal(out.root_pos[3:6], plain.root_pos[3:6])  # 0.1 s: as it is
    assert np.isnan(f.last[0][0]) and f.last[1] == (f.last[1][0], 0.0) and np.isnan(f.last[1][0])  # mean, no pull
    assert f.last[2][1] > 0  # 1.3 s: pulled
    assert not np.allclose(out.root_pos[11:40], plain.root_pos[11:40])
    known = np.ones(walk.n_frames, bool)
    for a, b in gaps:
        known[a + 1:b] = False
    np.testing.assert_array_equal(out.lrot[known], plain.lrot[known])


def test_an_option_that_only_ties_the_blend_leaves_it_as_it_is():
    """Every option of the mirror check costs a second fill: a tie within float noise (a mirror-symmetric blend)
    keeps the blend as it is."""
    from humangen.pipeline import longgaps as L

    cm = {"SLERP": 10.0, L.agreement_name("as it is"): 6.0, L.agreement_name("mirror mean"): 6.0 * (1 - 1e-12),
          L.agreement_name("mirror mean, pull 1"): 7.0}
    rows = pd.DataFrame([{"method": m, "gap": 30, "gap_s": 1.0, "protocol": p, "pos_cm": v + d, "trial": f"t{d}",
                          "a": 0} for m, v in cm.items() for p in ("keyframes", "context") for d in (-0.5, 0.5)])
    table, chosen = L.agreement_choice(rows, (1.0,))
    assert chosen == [(1.0, 0.0, 0.0)] and table.chosen.sum() == 1


def test_matching_summary_names_the_gaps_the_mirror_check_changes():
    from humangen.pipeline import longgaps as L

    compare = pd.DataFrame({"protocol": ["keyframes"] * 2, "test set": ["Bandai"] * 2, "gap": [30, 120],
                            "gap_s": [1.0, 4.0], "n": [10, 5], "trials": [3, 2], "walk-mix": [0.5, 0.9],
                            L.BLEND: [0.45, 0.8], "motion matching": [0.6, 0.85], "blend / walk-mix": [0.9, 0.8 / 0.9]})
    goal = pd.DataFrame({"met": [True, False]})
    val = pd.DataFrame({"gap": [30, 120], "gap_s": [1.0, 4.0], "weight": [0.5, 0.75], "chosen": [True, True],
                        "n": 10, "trials": 5, "/ model": [0.9, 0.8], "lo": [0.8, 0.7], "hi": [0.95, 0.9],
                        "evidence": L.LOWER})
    agree = pd.DataFrame({"gap": [30, 30, 120, 120], "gap_s": [1.0, 1.0, 4.0, 4.0],
                          "option": ["as it is", "mirror mean"] * 2, "n": 10, "/ blend": [1.0, 0.99, 1.0, 1.01],
                          "chosen": [False, True, True, False], "trials": 5, "lo": [1.0, 0.98, 1.0, 0.99],
                          "hi": [1.0, 0.995, 1.0, 1.03], "evidence": [L.PLAIN, L.LOWER, L.PLAIN, L.UNDECIDED]})
    text = L.matching_summary(compare, goal, val, 8, None, None, agree)
    assert "checked against its mirror image: mirror mean at 1 s (0.990x the blend's own validation error); at the " \
        "other 1 gap the blend as it is; where it is on, it doubles the fill's work." in text
    assert "all 3 lie lower by the interval's upper end." in text
    off = agree.assign(chosen=[True, False, True, False])
    assert "lowered its validation error at no gap" in L.matching_summary(compare, goal, val, 8, None, None, off)


def test_seed_choices_lists_each_seeds_tables_per_gap():
    from humangen.pipeline import longgaps as L

    val = pd.DataFrame({"gap_s": [1.0, 4.0], "chosen": [True, True], "/ model": [0.9, 0.8]})
    root = pd.DataFrame({"gap_s": [1.0, 1.0, 4.0, 4.0], "root weight": [0.0, 0.5] * 2, "/ blend": [1.0, 1.1, 1.0, 0.9],
                         "chosen": [True, False, False, True]})
    split = pd.DataFrame({"gap_s": [4.0, 4.0], "pieces": [1, 4], "/ blend": [1.0, 0.85], "chosen": [False, True]})
    agree = pd.DataFrame({"gap_s": [1.0, 4.0], "option": ["mirror mean", "as it is"], "/ blend": [0.99, 1.0],
                          "chosen": [True, True]})
    one = L.BlendChoice(8, [(1.0, 0.25), (4.0, 0.5)], [(1.0, 0.0), (4.0, 0.5)], [(4.0, 4)], [(1.0, 0.5, 0.0)],
                        val, root, split, agree)
    two = L.BlendChoice(4, [(1.0, 0.5), (4.0, 0.75)], [], [])
    t = L.seed_choices({0: one, 1: two}).set_index(["seed", "gap_s"])
    assert t.loc[(0, 4.0), "k"] == 8 and t.loc[(0, 4.0), "root weight"] == 0.5 and t.loc[(0, 4.0), "pieces"] == 4
    assert t.loc[(0, 1.0), "pieces"] == 1 and t.loc[(0, 1.0), "mirror check"] == "mirror mean"
    assert t.loc[(0, 4.0), "mirror / blend"] == 1.0 and t.loc[(0, 4.0), "pieces / blend"] == 0.85
    # a seed whose stages' tables are not kept: its choices still shown, the ratios unknown
    assert t.loc[(1, 4.0), "blend weight"] == 0.75 and t.loc[(1, 4.0), "k"] == 4
    assert np.isnan(t.loc[(1, 4.0), "root / blend"])
