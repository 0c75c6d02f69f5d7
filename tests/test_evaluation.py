import numpy as np
import pandas as pd
import pytest

from humangen import evaluation as E
from humangen import summaries as S
from humangen.summaries import goal_table
from humangen.fills import fill_hold, fill_slerp


def test_gap_windows_do_not_overlap_and_fit():
    ws = E.gap_windows("t", 300, gap=16, context=10)
    assert ws and all(w.b - w.a - 1 == 16 for w in ws)
    assert all(w.start >= 0 and w.b <= 300 - 1 - E.MARGIN for w in ws)
    for w0, w1 in zip(ws, ws[1:]):
        assert w1.start > w0.b - 1  # the next window's known frames start after this gap
    with pytest.raises(ValueError):
        E.gap_windows("t", 300, gap=0, context=1)


def test_visible_hides_everything_but_the_known_frames(cmu):
    m = cmu.motions["08_01"][:100]
    w = E.Window("08_01", 40, 60, 10)
    v = E.visible(m, w)
    known = np.isfinite(v.lrot).all(axis=(1, 2, 3))
    np.testing.assert_array_equal(np.flatnonzero(known), list(range(31, 41)) + [60])


class _Peeker:
    """A dishonest method that copies the answer from the frames it should not see."""

    context = 1

    def __call__(self, motion, gaps, root="lerp"):
        return motion.copy()


def test_evaluation_cannot_be_cheated_and_scores_slerp(cmu):
    trials = ["08_02"]
    with pytest.raises(ValueError, match="method peek left non-finite values"):
        E.evaluate(cmu, {"peek": _Peeker()}, gaps=[4], protocol="keyframes", trials=trials, progress=False)
    df = E.evaluate(cmu, {"SLERP": fill_slerp, "hold": fill_hold}, gaps=[4, 32],
                    protocol="keyframes", trials=trials, stride_scale=4.0, with_l2p=False, progress=False)
    assert set(df["method"]) == {"SLERP", "hold"}
    assert df["pos_cm"].notna().all() and (df["gap_s"] == df["gap"] / 120).all()
    s = S.summarize(df, "pos_cm", n_boot=100)
    by = s.set_index(["method", "gap"])["mean"]
    assert by["SLERP", 32] < by["hold", 32] and by["SLERP", 4] < by["SLERP", 32]
    r = S.ratio_to(df, "SLERP", n_boot=100)
    assert r.set_index(["method", "gap"]).loc[("SLERP", 4), "ratio"] == pytest.approx(1.0)
    t = S.method_table(s)
    assert list(t.columns) == ["method", "pos_cm gap 4", "pos_cm gap 32"]
    assert t.drop(columns="method").dtypes.map(pd.api.types.is_float_dtype).all()  # numbers, no markup
    assert t.loc[t.method == "SLERP", "pos_cm gap 32"].item() == pytest.approx(by["SLERP", 32])
    best = S.best_per_gap(t)
    assert best.loc[t.method == "SLERP", "pos_cm gap 32"].item() and not best["method"].any()
    assert not best.loc[t.method == "hold", "pos_cm gap 32"].item()


def test_protocol_refuses_a_method_that_reads_more_context(cmu):
    class Wide:
        context = 10

        def __call__(self, motion, gaps, root="lerp"):
            return motion

    with pytest.raises(ValueError, match="reads 10 frames"):
        E.evaluate(cmu, {"wide": Wide()}, gaps=[4], protocol="keyframes", trials=["08_02"])
    with pytest.raises(ValueError, match="protocol"):
        E.evaluate(cmu, {}, protocol="nope")


def test_goal_table():
    """The far end decides: a mean within the goal whose interval reaches past it is not met; too few placements
    decide nothing."""
    r = pd.DataFrame({"protocol": ["keyframes"] * 3 + ["context"] * 3, "gap": [4, 32, 128] * 2,
                      "ratio": [0.9, 0.45, 0.5, 1.01, 0.3, 0.39], "lo": [0.8, 0.4, 0.45, 1.0, 0.25, 0.3],
                      "hi": [0.95, 0.48, 0.5, 1.02, 0.35, 0.45], "n": [40] * 6, "trials": [5] * 6})
    g = goal_table(r).set_index("protocol")
    assert bool(g.loc["keyframes", "goal met"]) and g.loc["keyframes", "worst ratio, gaps >= 32"] == 0.5
    assert not g.loc["context", "never worse than SLERP"] and not g.loc["context", "goal met"]
    r.loc[5, "ratio"] = 0.39  # context: its mean meets 0.4, its upper end (0.45) does not
    r.loc[3, ["ratio", "hi"]] = 0.9, 0.95
    g = goal_table(r).set_index("protocol")
    assert g.loc["context", "never worse than SLERP"] and not g.loc["context", "goal met"]
    assert g.loc["context", "verdict"] == "not met"
    r.loc[r.protocol == "keyframes", "n"] = [40, 40, 3]  # gap 128 on 3 placements: decides nothing
    g = goal_table(r).set_index("protocol")
    assert not g.loc["keyframes", "goal met"] and g.loc["keyframes", "verdict"] == "too few (n=3, 5 trials)"


def test_span_verdict_rules():
    cell = {"hi": 0.9, "limit": 1.0, "n": 40, "trials": S.MIN_TRIALS}
    assert S.span_verdict([cell])[0] == "met"
    assert S.span_verdict([cell, {**cell, "hi": 1.2}])[0] == "not met"  # one failing cell decides
    assert S.span_verdict([cell, {**cell, "n": S.MIN_PLACEMENTS - 1}])[0] == "too few"
    assert S.span_verdict([{**cell, "trials": 1}])[0] == "too few"  # one trial: one person's walk decides nothing
    assert S.span_verdict([{**cell, "trials": S.MIN_TRIALS - 1}])[0] == "too few"  # a bootstrap over too few trials
    assert S.span_verdict([{**cell, "n": 2}, {**cell, "hi": 1.2}])[0] == "not met"  # a failure outranks too few


def test_mix_ratios_and_goals_per_test_set():
    """walk-mix's test sets (CMU together and per subject, Bandai's styles together) and issue 10's goals: the worst
    ratio over each goal's gaps, met or missed by how much."""
    import pandas as pd

    from humangen.pipeline import tables

    rng = np.random.default_rng(0)
    rows = []
    for subject, factor in (("08", 0.5), ("09", 0.7), ("bandai-sad", 0.8), ("bandai-musical", 0.6)):
        for gap, sec in ((3, 0.1), (30, 1.0), (60, 2.0)):
            for a in range(24):
                base = 10.0 + rng.random()
                for method, v in (("SLERP", base), ("mix", base * factor), ("mix, gated", base * factor * 0.8),
                                  ("other", base)):
                    rows.append({"method": method, "protocol": "keyframes", "trial": f"{subject}_t{a % 3}",
                                 "subject": subject,
                                 "gap": gap, "gap_s": sec, "a": a, "pos_cm": v})
    ratios = tables.mix_ratios(pd.DataFrame(rows), ["mix", "mix, gated", "other"], n_boot=50, seed=0)
    r = ratios[(ratios.model == "mix") & (ratios.gap == 30)].set_index("test set")["ratio"]
    assert r["CMU 08"] == pytest.approx(0.5) and r["CMU 09"] == pytest.approx(0.7)
    assert 0.5 < r["CMU"] < 0.7 and 0.6 < r["Bandai"] < 0.8  # pooled placements, not a mean of subjects
    goal = S.mix_goal_table(ratios[ratios.model != "mix, gated"]).set_index(["goal", "model"])
    g = goal.loc[("CMU, keyframes: <= 0.5x SLERP at gaps >= 0.25 s", "mix")]
    assert not g["met"] and g["missed by"] == pytest.approx(g["hi"] - 0.5) and g["worst ratio"] > 0.5
    assert g["n"] == 48 and g["trials"] == 6
    # 0.7x pooled, but the interval resamples trials and two of the four are sad's at 0.8x: not shown to be <= 0.75
    b2 = goal.loc[("Bandai, keyframes: <= 0.75x SLERP at 2 s", "mix")]
    assert b2["ratio"] == pytest.approx(0.7, abs=0.02) and not b2["met"] and 0.75 < b2["hi"] <= 0.8 + 1e-9
    assert not goal.loc[("Bandai, keyframes: <= 0.6x SLERP at 1 s", "mix"), "met"]
    assert goal.loc[("CMU, keyframes: never worse than SLERP at every gap", "other"), "met"]  # a tie is not worse
    # one row per model and calibration, one column per protocol and test set, the gaps >= 0.25 s only
    ablation = tables.mix_ablation(ratios, from_s=0.25)
    assert list(ablation.columns[:2]) == ["model", "calibration"]
    assert list(zip(ablation.model, ablation.calibration)) == [("mix", "per gap"), ("mix", "on/off per gap"),
                                                               ("other", "per gap")]
    ab = ablation.set_index(["model", "calibration"])
    assert ab.loc[("mix", "per gap"), "keyframes, CMU 08"] == pytest.approx(0.5)
    assert ab.loc[("mix", "on/off per gap"), "keyframes, CMU 08"] == pytest.approx(0.4)
    assert ab.loc[("other", "per gap"), "keyframes, Bandai"] == pytest.approx(1.0)
    assert {"keyframes, CMU", "keyframes, CMU 09", "keyframes, Bandai"} <= set(ablation.columns)


def test_calibration_choices_list_each_models_factors_per_gap():
    from humangen.pipeline import tables

    def ck(gaps, kf, ctx):
        return {"config": {"calibration": {"gaps": gaps, "shrink_keyframes": kf, "shrink_context": ctx}}}

    t = tables.calibration_choices({("a", "per gap"): ck([1, 4], [0.0, 0.75], [0.0, 1.25]),
                                    ("b", "on/off per gap"): ck([2, 8, 32], [0.0, 1.0, 1.0], [1.0, 1.0, 0.0])})
    assert list(zip(t.model, t.calibration)) == [("a", "per gap")] * 2 + [("b", "on/off per gap")] * 2
    assert list(t["factor per gap (frames)"]) == ["1: 0.00, 4: 0.75", "1: 0.00, 4: 1.25",
                                                  "2: 0.00, 8: 1.00, 32: 1.00", "2: 1.00, 8: 1.00, 32: 0.00"]


def test_notebook42_method_names_split_back_into_model_and_calibration():
    from humangen.pipeline import methods, numbers

    labels = [methods.ablation_label(a) for a in ("cmu", "small", "longer_gaps")]
    for model in ["walk-mix", "CMU only", *labels]:
        for suffix, label, *_ in methods.CALIBRATIONS:
            assert methods.split_method(model + suffix) == (model, label)
    assert labels[-1] == "walk-mix, longer_gaps"
    for bad in ("gated", "uncalibrated"):  # would read as walk-mix's own calibrations
        with pytest.raises(ValueError, match="ends like a calibration"):
            methods.ablation_label(bad)
    # the book's numbers name every model and calibration notebook 42 writes into Table 16
    from humangen.pipeline.profiles import mix_ablations, resolve

    named = [methods.ablation_label(a) for a in mix_ablations(resolve("paper"))]  # the paper profile's, numbered
    assert set(numbers.ABLATION_MODELS) == {"walk-mix", "CMU only", *labels[:2], *named}
    assert set(numbers.ABLATION_CALIBRATIONS) == {label for _, label, *_ in methods.CALIBRATIONS}
    # Table 24b's numbers quote three seeds of each ablation the paper profile trains with seeds
    from humangen.pipeline.profiles import mix_target, seeds_of

    prof = resolve("paper")
    assert [a for a in mix_ablations(prof) if len(seeds_of(prof, mix_target(a))) == 3] == list(numbers.SEEDED_ABLATIONS)


def test_subject_ratios_split_the_pooled_test_sets_and_say_where_a_fill_loses():
    """Table 29: each test subject alone (a Bandai style, a CMU subject), intervals over its own trials, and the
    summary names the subject a model does worst on and every cell above SLERP with what the rules make of it."""
    import pandas as pd

    from humangen.pipeline import tables

    rng = np.random.default_rng(3)
    rows = []
    for subject, factor in (("08", 0.5), ("bandai-sad", 0.7), ("bandai-musical", 1.2)):
        for gap, sec in ((15, 0.5), (60, 2.0)):
            for a in range(6 if subject == "bandai-sad" else 12):  # six trials each
                base = 10.0 + rng.random()
                for method, v in (("SLERP", base), ("mix", base * factor * rng.uniform(0.95, 1.05)),
                                  ("other", base * 0.9)):
                    rows.append({"method": method, "protocol": "keyframes", "trial": f"{subject}_t{a % 6}",
                                 "subject": subject, "gap": gap, "gap_s": sec, "a": a, "pos_cm": v})
    rows = pd.DataFrame(rows)
    t = tables.subject_ratios({"mix": rows, "other": rows}, n_boot=200, seed=0)
    assert set(t.subject) == {"CMU 08", "Bandai sad", "Bandai musical"} and set(t.model) == {"mix", "other"}
    got = t.set_index(["model", "subject", "gap"])
    assert got.loc[("mix", "Bandai musical", 60), "ratio"] == pytest.approx(1.2, abs=0.03)
    assert got.loc[("mix", "Bandai musical", 60), "trials"] == 6 and got.loc[("mix", "Bandai sad", 60), "n"] == 6
    assert got.loc[("other", "Bandai sad", 15), "ratio"] == pytest.approx(0.9)
    # the same rows for one subject alone give the same interval: it resamples that subject's trials only
    alone = S.ratio_to(rows[rows.subject.eq("bandai-sad") & rows.gap.eq(60) & rows.method.isin(["SLERP", "mix"])],
                       n_boot=200, seed=0).set_index("method").loc["mix"]
    assert (alone.lo, alone.hi) == (got.loc[("mix", "Bandai sad", 60), "lo"], got.loc[("mix", "Bandai sad", 60), "hi"])
    text = tables.subject_summary(t)
    r = got.loc[("mix", "Bandai musical", 60)]
    assert f"Bandai musical keyframes 2 s ({r.ratio:.3f}x, interval {r.lo:.3f} to {r.hi:.3f}, n=12, 6 trials: worse " \
        "by its whole interval)" in text
    # a cell under the goals' placements or trials describes, it does not decide
    assert tables._above_verdict(r.where(r.index != "n", 9)) == "under 10 placements, too few to decide"
    assert tables._above_verdict(r.where(r.index != "trials", 1)) == f"under {S.MIN_TRIALS} trials, too few to decide"
    assert "other: alike on every subject in 1 cell; its mean error is never above SLERP's" in text
    assert "mix: of the 1 protocol and gap cell where its subjects differ, worst on Bandai musical in 1 and best " \
        "on CMU 08 in 1" in text


def test_subject_summary_counts_ties_and_says_what_it_lacks():
    import pandas as pd

    from humangen.pipeline import tables

    def cell(model, subject, ratio, gap_s=2.0, n=12, trials=6, lo=None, hi=None):
        return {"model": model, "protocol": "keyframes", "subject": subject, "gap": int(gap_s * 30), "gap_s": gap_s,
                "SLERP cm": 10.0, "ratio": ratio, "lo": ratio - 0.1 if lo is None else lo,
                "hi": ratio + 0.1 if hi is None else hi, "n": n, "trials": trials}

    t = pd.DataFrame([cell("m", "Bandai sad", 1.1), cell("m", "Bandai musical", 1.1), cell("m", "CMU 08", 0.5),
                      cell("m", "CMU 08", 0.9, gap_s=0.5), cell("m", "Bandai sad", 1.0003, gap_s=4.0),
                      cell("m", "CMU 08", 0.4, gap_s=4.0), cell("one", "CMU 08", 0.7)])
    text = tables.subject_summary(t, models=["m", "one", "none"])
    # two styles tied worst both count; a cell within the goals' tie tolerance is not above SLERP; 0.5 s is left out
    assert "worst on Bandai sad in 2, Bandai musical in 1" in text and "best on CMU 08 in 2" in text
    assert "Bandai sad keyframes 2 s (1.100x, interval 1.000 to 1.200, n=12, 6 trials: undecided)" in text
    assert "4 s (1.000x" not in text and "0.5 s" not in text
    assert "one: scored on one subject only (CMU 08, 1 cell)" in text and "none: no such cell." in text
    assert tables.subject_summary(t[t.gap_s < 1]) == "Per test subject, at the gaps of 1 s and longer (Table 29): " \
        "no cell to show."
    assert tables.subject_ratios({}, n_boot=10, seed=0).columns.tolist() == tables.COLUMNS_SUBJECTS
