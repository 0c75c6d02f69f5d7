"""The claims' experiments (pipeline.claims) and the long-gap diagnosis (pipeline.longgaps) on the shipped data."""
import numpy as np
import pandas as pd
import pytest
import torch

from humangen import evaluation as E
from humangen.datasets import load_dataset
from humangen.features import Normalizer
from humangen.pipeline import claims, longgaps, modelstore, placements
from humangen.pipeline.profiles import resolve


@pytest.fixture(scope="module")
def ds():
    return load_dataset("cmu-walk")


def test_every_sweep_setting_is_the_base_with_one_entry_replaced():
    prof = resolve("paper")
    specs = claims.sweep_specs(prof)
    base = specs["claims_base"]
    assert base["hp"] == prof["claims"]["base"] and base["norm"] == "shared" and base["dataset"] == prof["dataset"]
    assert specs["claims_lr_1e-05"]["hp"] == {**base["hp"], "lr": 1e-5}
    assert specs["claims_norm_none"]["norm"] == "none" and specs["claims_norm_none"]["hp"] == base["hp"]
    cmu = specs["claims_data_walk-mix-cmu"]  # the same optimiser steps as walk-mix's 30 epochs
    assert cmu["dataset"] == "walk-mix" and cmu["dataset_args"] == {"sources": ["cmu"]} and cmu["hp"]["epochs"] == 115
    bad = {**prof, "claims": {**prof["claims"], "sweeps": {"width": [2]}}}
    with pytest.raises(ValueError, match="not a sweep"):
        claims.sweep_specs(bad)


def test_the_leaky_normaliser_sees_the_test_poses_and_is_another_request(ds):
    leak = claims.with_all_statistics(ds)
    assert not np.allclose(leak.normalizer.mean, ds.normalizer.mean)
    tr, te = (ds.split_features(s, normalized=False) for s in ("train", "test"))
    m_te = Normalizer.fit(te, mode=ds.normalizer.mode, rep=ds.rep).mean
    pooled = (len(tr) * ds.normalizer.mean + len(te) * m_te) / (len(tr) + len(te))  # means pool by their counts
    assert np.allclose(leak.normalizer.mean, pooled)
    assert modelstore.data_hash(leak) != modelstore.data_hash(ds)
    assert np.allclose(ds.split_features("train", normalized=False), tr)  # ds itself untouched


def test_pca_keeps_what_its_components_span(ds):
    full = claims.pca_fill(ds, ds.split_features("train").shape[1])
    few = claims.pca_fill(ds, 4)
    x = ds.split_features("test")
    assert claims.recon_mse(full, x) < 1e-8 < claims.recon_mse(few, x)
    with torch.no_grad():  # codes of decoded codes are the codes: a PCA's latent space is perfectly regular
        z = few.model.encode(torch.as_tensor(x[:50], dtype=torch.float32))
        assert torch.allclose(few.model.encode(few.model.decode(z)), z, atol=1e-4)
    m = ds.motions[ds.test_ids[0]]
    assert claims.autoencode_cm(full, ds, [ds.test_ids[0]]) < 0.05 < claims.autoencode_cm(few, ds, [ds.test_ids[0]])
    assert m.n_frames > 0


def test_joint_groups_find_the_legs_and_arms(ds):
    names = ds.motions[ds.test_ids[0]].skeleton.names
    legs = [names[i] for i in claims._group_joints(names, claims.GROUPS["legs"])]
    arms = [names[i] for i in claims._group_joints(names, claims.GROUPS["arms"])]
    assert {"LeftUpLeg", "RightFoot", "LeftToeBase"} <= set(legs) and "Spine" not in legs
    assert {"LeftArm", "RightForeArm", "LeftHand"} <= set(arms) and "LeftShoulder" not in arms
    t = claims.joint_group_table(ds, {"PCA 4": claims.pca_fill(ds, 4)}, [8], stride=400)
    slerp = t[t.method == "SLERP"]
    assert (slerp["to SLERP cm"] == 0).all() and (t["placements"] > 0).all()
    assert (t[t.method == "PCA 4"]["to reference cm"] > slerp["to reference cm"].to_numpy()).all()


def test_the_validation_view_reads_no_test_trial():
    mix = load_dataset("walk-mix", sources=["cmu"])
    view = longgaps.validation_view(mix, [t.id for t in mix.spec.trials if t.subject == "06"])
    assert set(view.test_ids) == {t.id for t in mix.spec.trials if t.subject == "06"}
    assert not set(view.motions) & set(mix.test_ids)
    with pytest.raises(ValueError, match="none of the validation trials"):
        longgaps.validation_view(mix, mix.test_ids)  # a test trial is never a validation one


def test_validation_sets_count_each_sets_placements_and_their_share():
    mix = load_dataset("walk-mix")
    ids = {s: [t.id for t in mix.spec.trials if t.split == "train" and t.subject in subj]
           for s, subj in (("CMU 06", {"06"}), ("Bandai", {"bandai-happy", "bandai-active"}))}
    view = longgaps.validation_view(mix, ids["CMU 06"] + ids["Bandai"])
    never = 10 ** 6  # longer than every trial: no placement
    t = longgaps.validation_sets(view, [30, never]).set_index("test set")
    assert len(t) == 2 and set(t.index) == set(ids)  # the two Bandai styles in one row
    for s, own in ids.items():
        alone = longgaps.validation_view(mix, own)  # the set's trials scored by themselves
        assert t.loc[s, "trials"] == len(own)
        for p, context in E.PROTOCOLS.items():
            assert t.loc[s, f"30 {p}"] == sum(1 for _ in placements.placements(alone, 30, context))
    assert (t["30 keyframes"] > 0).all() and t["30 keyframes share"].sum() == pytest.approx(1.0)
    assert (t[f"{never} context"] == 0).all() and t[f"{never} context share"].isna().all()


def test_stretch_oracle_bounds_choosing_among_the_candidates_it_bends(tmp_path, monkeypatch):
    from humangen.matching import MatchFill
    from humangen.pipeline import placements as P

    mix = load_dataset("walk-mix", sources=["cmu"])
    view = longgaps.validation_view(mix, [t.id for t in mix.spec.trials if t.subject == "06"])
    db = longgaps.match_database(view)
    # the first candidate alone and the mean of 2, also passed in as fills: the oracle's options must agree with them
    fills = {p: {"k=1": MatchFill(db, k=1), "k=2": MatchFill(db, k=2)} for p in E.PROTOCOLS}
    seen, told = [], []  # every candidate's error per placement, in the order the oracle bends them; the told means
    real = P.oracle_options

    def spy(sc, named, ranked, ks, threshold, k=None):
        got = real(sc, named, ranked, ks, threshold, k=k)
        gap = [(sc.a, sc.b)]

        def bent(pick):
            ranked.pick = pick
            return sc.positions(ranked(sc.seen, gap))

        cands = [bent(i) for i in range(ks[-1])]
        seen.append([float(sc.error(q).mean()) for q in cands])
        # the truth's step count: the lowest-cost candidates whose footfalls are nearest the reference's; its step
        # phase: the candidates planted on the reference's planted frames most often, ties by cost
        off = [abs(sc.footfalls(q, threshold) - sc.footfalls(sc.pref, threshold)) for q in cands]
        count = tuple(sorted(range(len(cands)), key=lambda i: (off[i], i))[:k])
        rest = [off[i] for i in range(len(cands)) if i not in count]
        # k of them always, none farther from the reference's count than one left out, the count itself where any has it
        assert len(count) == k and max(off[i] for i in count) <= min(rest, default=np.inf)
        assert off[count[0]] == min(off)
        in_step = [float((sc.planted(q, threshold) == sc.planted(sc.pref, threshold)).mean()) for q in cands]
        phase = tuple(sorted(range(len(cands)), key=lambda i: (-in_step[i], i))[:k])
        told.append({P.COUNT_STRETCHES: float(sc.error(bent(count)).mean()),
                     P.PHASE_STRETCHES: float(sc.error(bent(phase)).mean()),
                     "first k": float(sc.error(bent(tuple(range(k)))).mean()), "phase picks": phase})
        return got

    monkeypatch.setattr(P, "oracle_options", spy)
    rows, t = longgaps.stretch_oracle(view, db, [30], 2, fills, oracle_ks=(1, 2, 4), feet=mix.spec.feet, n_boot=50,
                                      store=tmp_path)
    monkeypatch.setattr(P, "oracle_options", real)
    stored = list((tmp_path / "rows").glob("stretch-oracle-*.csv.gz"))
    assert len(stored) == 1
    wide = rows.pivot_table(index=["protocol", "trial", "a"], columns="method", values="pos_cm", sort=False)
    assert len(wide) == len(seen) == sum(1 for p, c in E.PROTOCOLS.items() for _ in P.placements(view, 30, c)) > 0
    np.testing.assert_allclose(wide[P.ONE_STRETCH], wide["k=1"], rtol=1e-12)
    np.testing.assert_allclose(wide[P.oracle_name(1)], wide["k=1"], rtol=1e-12)
    np.testing.assert_allclose(wide[P.MEAN_STRETCHES], wide["k=2"], rtol=1e-12)
    # a tuple pick averages those candidates as matching averages its own k
    np.testing.assert_allclose([d["first k"] for d in told], wide["k=2"], rtol=1e-12)
    for name in (P.COUNT_STRETCHES, P.PHASE_STRETCHES):  # each told mean averages the candidates its rule names
        np.testing.assert_allclose(wide[name], [d[name] for d in told], rtol=1e-12)
    assert any(d["phase picks"] != (0, 1) for d in told)  # the phase's rule picks other than the lowest cost
    errs = np.array(seen)  # (placements, 4)
    for k in (1, 2, 4):  # each oracle is the least of the first k candidates' errors
        np.testing.assert_allclose(wide[P.oracle_name(k)], errs[:, :k].min(1), rtol=1e-12)
    np.testing.assert_allclose(wide[P.any_name(4)], errs.mean(1), rtol=1e-12)
    assert errs[:, 0].min() < errs[:, 0].max() and (errs.std(1) > 0).all()  # different stretches, not one repeated
    t = t.set_index("method")
    assert t.loc["SLERP", "ratio"] == 1.0 and t.loc["SLERP", "against 0.5x"] == "plain"
    assert t["oracle"].sum() == 5 and t.loc[P.oracle_name(4), "stretches"] == 4
    assert t.loc[P.oracle_name(4), "against best oracle"] == "plain" and t.loc[P.oracle_name(4), "/ best oracle"] == 1
    assert t.loc[P.MEAN_STRETCHES, "stretches"] == 2 and t.loc[P.any_name(4), "stretches"] == 4
    assert t.loc[P.COUNT_STRETCHES, "stretches"] == t.loc[P.PHASE_STRETCHES, "stretches"] == 2
    assert t.loc[P.MEAN_STRETCHES, "against mean of stretches"] == "plain"
    assert t.loc[P.COUNT_STRETCHES, "/ mean of stretches"] == pytest.approx(
        t.loc[P.COUNT_STRETCHES, "cm"] / t.loc[P.MEAN_STRETCHES, "cm"])
    for name, r in t.drop(index="SLERP").iterrows():  # the verdict follows the interval, unless too few decide
        v = r["against 0.5x"]
        assert v.startswith("too few") or v == ("above" if r.lo > 0.5 else "below" if r.hi < 0.5 else "undecided")
    summary = longgaps.oracle_summary(t.reset_index())
    assert summary.startswith(f"At 30 frames the best of 4 stretches, picked with the truth in hand, scores "
                              f"{t.loc[P.oracle_name(4), 'ratio']:.3f}")
    assert "Given one thing from the truth, against the mean of 2 stretches (paired): the mean of the stretches with " \
           "the reference's footfalls takes" in summary
    # a second run reads the rows back (no placement is filled again) and gives the same rows and table
    def never(*args):
        raise AssertionError("the stored rows were not read")

    monkeypatch.setattr(P, "oracle_options", never)
    again_rows, again = longgaps.stretch_oracle(view, db, [30], 2, fills, oracle_ks=(1, 2, 4), feet=mix.spec.feet,
                                                n_boot=50, store=tmp_path)
    pd.testing.assert_frame_equal(again.set_index("method"), t)
    pd.testing.assert_frame_equal(again_rows, rows, check_dtype=False)
    # what the rows are computed from is in their key: another threshold is computed again and stored beside
    monkeypatch.setattr(P, "oracle_options", real)
    longgaps.stretch_oracle(view, db, [30], 2, fills, oracle_ks=(1, 2, 4), feet=mix.spec.feet, threshold=3.0,
                            n_boot=50, store=tmp_path)
    assert len(list((tmp_path / "rows").glob("stretch-oracle-*.csv.gz"))) == 2
    for bad in (0, True, 2.0):
        with pytest.raises(ValueError, match="k must be an integer"):
            longgaps.stretch_oracle(view, db, [30], bad)
    with pytest.raises(ValueError, match=r"k=8 is more than the largest of oracle_ks \(4\)"):
        longgaps.stretch_oracle(view, db, [30], 8, oracle_ks=(1, 2, 4))
    for bad in ((0, 2), (2.5,), ()):
        with pytest.raises(ValueError, match="oracle_ks"):
            longgaps.stretch_oracle(view, db, [30], 4, oracle_ks=bad)
    with pytest.raises(ValueError, match=r"06_\d+, gap 30 at frame \d+: motion matching: the database offers \d+ "
                                         r"candidates, and 10000000 were asked for"):
        longgaps.stretch_oracle(view, db, [30], 4, oracle_ks=(10 ** 7,))
    ranked = P.Ranked(db, 2)
    assert ranked.found == []  # no search yet
    sc = next(P.scored_placements(view, 30, "keyframes", mix.spec.feet))
    ranked.pick = (0, 5)
    with pytest.raises(ValueError, match=r"offers 2 candidates for a gap of [\d.]+ database frames; candidates "
                                         r"\[1, 6\] were asked for"):
        ranked(sc.seen, [(sc.a, sc.b)])
    assert len(ranked.found) == 2  # the search ran, and its candidates are kept for the next pick
    ranked.pick = ()
    with pytest.raises(ValueError, match=r"candidates \[\] were asked for"):
        ranked(sc.seen, [(sc.a, sc.b)])
    assert longgaps.oracle_settings({}) == longgaps.ORACLE_KS
    assert longgaps.oracle_settings({"matching": {"oracle_ks": [16, 4, 16]}}) == (4, 16)
    for bad in ([], [0], [True], "16", [2.5]):
        with pytest.raises(ValueError, match="mix.matching.oracle_ks"):
            longgaps.oracle_settings({"matching": {"oracle_ks": bad}})


def _walk_placement(gap: int = 40, period: float = 20):
    """A placements.Scored by hand: the root walks 100 cm along +x (up is y) at a constant 90 cm height, two
    'feet' swing about it once every `period` frames; the keyframes are frames 0 and gap + 1."""
    from types import SimpleNamespace

    from humangen.pipeline import placements as P

    t = np.arange(gap + 2, dtype=float)
    root = np.stack([100 * t / (gap + 1), np.full_like(t, 90.0), np.zeros_like(t)], axis=1)  # (gap + 2, 3)

    def pose(t):  # (T, 3 joints, 3) about the root
        s = 10 * np.sin(2 * np.pi * t / period)
        z = np.zeros_like(t)
        return np.stack([np.stack([z, z, z], 1), np.stack([s, z - 40, z + 5], 1), np.stack([-s, z - 40, z - 5], 1)], 1)

    inside = slice(1, gap + 1)
    sc = P.Scored("t", 7, SimpleNamespace(root_pos=root), 0, gap + 1, (root[:, None] + pose(t))[inside],
                  root[inside], [0, 2], [], 1, None, 1.0)
    return sc, pose, t[inside]


def test_error_part_rows_split_a_known_root_offset_and_a_late_pose():
    sc, pose, t = _walk_placement()
    root = sc.rref + [1.0, 2.0, 3.0]  # 1 cm ahead, 2 cm high, 3 cm to the side, at every frame
    late = root[:, None] + pose(t - 3)  # the right steps, three frames late, on that root
    rows = {r["part"]: r for r in longgaps.error_part_rows(sc, "late", "keyframes", late, root)}
    assert set(rows) == set(longgaps.PARTS) and rows[longgaps.AS_FILLED]["method"] == "late"
    assert rows[longgaps.ROOT_ALONE]["method"] == longgaps.part_name("late", longgaps.ROOT_ALONE)
    assert rows[longgaps.ROOT_ALONE]["pos_cm"] == pytest.approx(np.sqrt(14), rel=1e-12)
    got = {ax: rows[longgaps.ROOT_ALONE][f"{ax} cm"] for ax in longgaps.ROOT_AXES}
    assert got == pytest.approx({"forward": 1.0, "lateral": 3.0, "vertical": 2.0}, rel=1e-12)
    assert all("forward cm" not in rows[k] for k in longgaps.PARTS if k != longgaps.ROOT_ALONE)
    assert rows[longgaps.AS_FILLED]["pos_cm"] == pytest.approx(float(sc.error(late).mean()), rel=1e-12)
    late_pose = rows[longgaps.POSE_ALONE]["pos_cm"]
    assert late_pose > 1.0
    assert late_pose == pytest.approx(float(sc.error(sc.rref[:, None] + pose(t - 3)).mean()), rel=1e-12)
    # re-timed, the late steps fall on the reference's (but at the pinned first frames): the root's offset is left
    timed = rows[longgaps.TIMING_FITTED]["pos_cm"]
    assert abs(timed - np.sqrt(14)) < 0.2 * (rows[longgaps.AS_FILLED]["pos_cm"] - np.sqrt(14))
    # and re-timed on the reference's root path, the late pose has the reference's shape: next to no error is left
    assert rows[longgaps.SHAPE_ALONE]["pos_cm"] < 0.2 * late_pose
    # the reference's own pose on the reference's root path is no error at all, whatever the root
    on_time = {r["part"]: r["pos_cm"] for r in longgaps.error_part_rows(sc, "x", "context", root[:, None] + pose(t),
                                                                        root)}
    assert on_time[longgaps.POSE_ALONE] == pytest.approx(0.0, abs=1e-9)
    assert on_time[longgaps.TIMING_FITTED] == pytest.approx(np.sqrt(14), rel=1e-9)
    assert on_time[longgaps.SHAPE_ALONE] == pytest.approx(0.0, abs=1e-9)


def test_timing_parts_at_each_band_shift_the_pose_only_as_far_as_the_band_lets_them():
    # one swing over three gaps: no lag aliases to a shorter one; bands of 5, 10 and 20 frames at gap/8, /4, /2
    sc, pose, t = _walk_placement(gap=40, period=120)
    assert [longgaps.timing_band(40, d) for d in longgaps.BAND_DIVISORS] == [5, 10, 20]
    assert longgaps.timing_band(3, 8) == 1
    root = sc.rref + [1.0, 2.0, 3.0]  # an offset root, as above: the re-timed parts keep it, the shapes do not
    late = root[:, None] + pose(t - 15)  # fifteen frames late: past the two narrower bands, inside the widest
    rows = {r["part"]: r["pos_cm"] for r in longgaps.error_part_rows(sc, "late", "keyframes", late, root)}
    narrow, chosen, wide = (rows[longgaps.band_part(longgaps.SHAPE_ALONE, d)] for d in longgaps.BAND_DIVISORS)
    assert wide < 0.5 * chosen and chosen < narrow < rows[longgaps.POSE_ALONE]
    timed = [rows[longgaps.band_part(longgaps.TIMING_FITTED, d)] - np.sqrt(14) for d in longgaps.BAND_DIVISORS]
    assert timed[2] < 0.5 * timed[1] and timed[1] < timed[0] < rows[longgaps.AS_FILLED] - np.sqrt(14)
    # the chosen band's parts keep their names; the others name their band; the table's order goes narrow to wide
    assert longgaps.band_part(longgaps.TIMING_FITTED, longgaps.TIMING_DIVISOR) == longgaps.TIMING_FITTED
    assert longgaps.PARTS[3:6] == tuple(longgaps.band_part(longgaps.TIMING_FITTED, d) for d in (8, 4, 2))
    assert longgaps.PARTS[6:] == tuple(f"{longgaps.SHAPE_ALONE}, band gap/{d}" if d != 4 else longgaps.SHAPE_ALONE
                                       for d in (8, 4, 2))
    assert list(rows) == list(longgaps.PARTS) and len(set(longgaps.PARTS)) == 9


def test_against_reads_the_intervals_far_ends():
    def ev(lo, hi, evidence="lower"):
        return {"lo": lo, "hi": hi, "evidence": evidence}

    assert longgaps._against(ev(0.6, 0.8), 0.5, plain=False) == "above"
    assert longgaps._against(ev(0.3, 0.45), 0.5, plain=False) == "below"
    assert longgaps._against(ev(0.45, 0.55), 0.5, plain=False) == "undecided"
    assert longgaps._against(ev(0.3, 0.45, "too few (n=3, 1 trial)"), 0.5, plain=False) == "too few (n=3, 1 trial)"
    assert longgaps._against(ev(1.0, 1.0), 0.5, plain=True) == "plain"


def test_error_parts_score_each_part_of_the_fills_asked_for():
    from humangen.fills import fill_slerp
    from humangen.matching import MatchFill
    from humangen.pipeline import placements as P

    mix = load_dataset("walk-mix", sources=["cmu"])
    view = longgaps.validation_view(mix, [t.id for t in mix.spec.trials if t.subject == "06"])
    match = MatchFill(longgaps.match_database(view), k=2)
    fills = {p: {"motion matching": match, "another": match} for p in E.PROTOCOLS}
    parts = []
    _, summary = longgaps.long_gap_tables(view, fills, [30], mix.spec.feet, parts=parts)
    rows = pd.DataFrame(parts)
    # only the fills of PART_METHODS give parts rows ("another" is scored by Table 24, not here)
    assert set(rows.method) == {longgaps.part_name(m, k) for m in ("SLERP", "motion matching") for k in longgaps.PARTS}
    filled = rows[rows.part == longgaps.AS_FILLED].groupby(["method", "protocol"]).pos_cm.mean()
    for _, r in summary[summary.method != "another"].iterrows():  # as filled is diagnose's own error
        assert filled[(r.method, r.protocol)] == pytest.approx(r["joint error cm"], rel=1e-12)
    by = rows.set_index(["method", "protocol", "a", "trial"]).pos_cm
    for p in E.PROTOCOLS:  # the rows belong to their placements: SLERP's root path alone, by hand
        for sc in P.scored_placements(view, 30, p, mix.spec.feet):
            root = fill_slerp(sc.seen, [(sc.a, sc.b)], root="lerp").root_pos[sc.a + 1:sc.b] * sc.unit
            assert by[("SLERP: " + longgaps.ROOT_ALONE, p, sc.a0, sc.trial)] == pytest.approx(
                np.linalg.norm(root - sc.rref, axis=1).mean(), rel=1e-12)
    t = longgaps.error_parts(parts, n_boot=50)
    assert len(t) == 2 * len(longgaps.PARTS) and (t.n == len(rows) // (2 * len(longgaps.PARTS))).all()
    first = t.iloc[0]
    assert (first.method, first.part, first.ratio, first["against 0.5x"]) == ("SLERP", longgaps.AS_FILLED, 1.0, "plain")
    t = t.set_index(["method", "part"])
    assert t.loc[("SLERP", longgaps.ROOT_ALONE), "cm"] < t.loc[("SLERP", longgaps.AS_FILLED), "cm"]
    assert np.isfinite(t.loc[("SLERP", longgaps.ROOT_ALONE), ["forward cm", "lateral cm", "vertical cm"]]).all()
    assert t.loc[("SLERP", longgaps.POSE_ALONE), ["forward cm"]].isna().all()
    words = longgaps.parts_summary(t.reset_index(), model="motion matching")
    assert words.startswith("At 30 frames the reference's own pose carried on SLERP's straight root path scores "
                            f"{t.loc[('SLERP', longgaps.ROOT_ALONE), 'ratio']:.3f}")
    # re-timed, its shape, its shape at the other bands: each fill named once in each, each band's own row
    assert words.count("motion matching 0.") == 3

    def said(band):
        x = t.loc[("motion matching", longgaps.band_part(longgaps.SHAPE_ALONE, band))]
        return f"{x.ratio:.3f} ({x.lo:.3f} to {x.hi:.3f}, n={int(x.n)}, {int(x.trials)} trials: {x['against 0.5x']})"

    assert words.endswith(f"motion matching {said(8)} at gap/8 and {said(2)} at gap/2 (gap/4: the sentence before).")


def test_footfalls_count_contacts_begun():
    h = np.array([[5.0], [1.0], [1.0], [4.0], [0.5], [6.0]])  # down at frames 1 and 4
    assert placements.footfalls(h, 2.5) == 2
    assert placements.footfalls(np.full((5, 2), 0.1), 2.5) == 0  # always down: no new contact


def _recipe_summary(means: dict) -> pd.DataFrame:
    """A long_gap_tables summary: method -> its joint error at (gap 30, 60) x both protocols (1 cm more at gap 60),
    3 placements a cell."""
    rows = [{"method": m, "gap": g, "protocol": p, "placements": 3, "joint error cm": e + (g == 60)}
            for m, e in {"SLERP": 20.0, **means}.items() for g in (30, 60) for p in ("keyframes", "context")]
    return pd.DataFrame(rows)


def test_an_ablation_replaces_the_default_only_when_all_its_seeds_lie_below_all_the_defaults():
    sn = longgaps.seed_name
    means = {sn("walk-mix", 0): 9.3, sn("walk-mix", 1): 9.0, sn("walk-mix", 2): 9.4,
             sn("low", 0): 8.9, sn("low", 1): 8.8,  # every seed below every default seed
             sn("beats-shipped", 0): 9.1, sn("beats-shipped", 1): 9.2,  # below seed 0, not seed 1: no effect
             sn("straddles", 0): 8.5, sn("straddles", 1): 9.6,
             sn("high", 0): 9.5, sn("high", 1): 9.6, sn("two", 0): 1.0, sn("lone", 0): 1.0}
    seeds = {"walk-mix": [0, 1, 2], "low": [0, 1], "beats-shipped": [0, 1], "straddles": [0, 1], "high": [0, 1],
             "two": [0], "lone": [0]}
    t = longgaps.recipe_table(_recipe_summary(means), "walk-mix", seeds, changes={"two": ["steps", "hp.max_tokens"]})
    v = t.groupby("model", sort=False).verdict.first()
    assert v["low"] == "below every seed of walk-mix: becomes the default"
    assert v["high"].startswith("above every seed")
    assert v["beats-shipped"].startswith("overlaps") and v["straddles"].startswith("overlaps")
    assert v["two"] == "changes 2 entries: not judged" and v["walk-mix"] == "the default recipe"
    assert v["lone"] == "one seed of lone: too few to decide"  # below every default seed, but one training
    assert t[t.model == "two"].changes.iloc[0] == "steps; hp.max_tokens" and t[t.model == "low"].changes.iloc[0] == ""
    row = t[(t.model == "low") & (t.seed == 1)].iloc[0]
    assert row["mean cm"] == pytest.approx(9.3) and row["60 context (n=3)"] == pytest.approx(9.8)
    text = longgaps.recipe_summary(t, "walk-mix")
    assert "walk-mix scores 9.500 to 9.900 cm (3 seeds)" in text and text.endswith("So the recipe of low should replace walk-mix's.")
    kept = longgaps.recipe_summary(t[t.model != "low"], "walk-mix")
    assert kept.endswith("So walk-mix's recipe stays the default.")
    one = longgaps.recipe_table(_recipe_summary(means), "walk-mix", {"walk-mix": [0], "low": [0, 1]})
    assert one.verdict.iloc[-1].startswith("one seed of walk-mix: too few")  # no seed range, nothing decided


def test_an_ablation_two_entries_from_the_default_is_judged_against_the_seeded_ablation_one_entry_from_it():
    sn = longgaps.seed_name
    means = {sn("walk-mix", 0): 9.0, sn("walk-mix", 1): 9.1, sn("short", 0): 9.4, sn("short", 1): 9.5,
             sn("short+x", 0): 9.2, sn("short+x", 1): 9.3,  # below every seed of short, above walk-mix's
             sn("short+y", 0): 9.45, sn("short+y", 1): 9.7}
    seeds = {"walk-mix": [0, 1], "short": [0, 1], "short+x": [0, 1], "short+y": [0, 1]}
    changes = {"short": ["steps"], "short+x": ["x"], "short+y": ["y"]}
    against = {"short+x": "short", "short+y": "short"}
    t = longgaps.recipe_table(_recipe_summary(means), "walk-mix", seeds, changes, against)
    v = t.groupby("model", sort=False).verdict.first()
    assert v["short+x"] == "below every seed of short: helps there (not yet tried on walk-mix)"
    assert v["short+y"] == "overlaps the seeds of short: no effect"
    assert v["short"].startswith("above every seed of walk-mix")
    assert t.groupby("model", sort=False)["judged against"].first().tolist() == ["", "walk-mix", "short", "short"]
    text = longgaps.recipe_summary(t, "walk-mix")
    assert "So walk-mix's recipe stays the default. short+x helps on the recipe of short: the change is worth " \
           "training on walk-mix's recipe" in text
    with pytest.raises(ValueError, match="no seeds of"):
        longgaps.recipe_table(_recipe_summary(means), "walk-mix", seeds, changes, {"short+x": "long"})
    # the same change tried on the default's recipe too: the verdict names that ablation, the summary its verdict
    means.update({sn("x", 0): 8.95, sn("x", 1): 9.05})
    t = longgaps.recipe_table(_recipe_summary(means), "walk-mix", {**seeds, "x": [0, 1]}, {**changes, "x": ["x"]},
                              against)
    v = t.groupby("model", sort=False).verdict.first()
    assert v["short+x"] == "below every seed of short: helps there; on walk-mix see the same change"
    assert v["x"] == "overlaps the seeds of walk-mix: no effect"
    same = t.groupby("model", sort=False)["same change on the default"].first()
    assert same["short+x"] == "x" and same["short+y"] == "" and same["x"] == ""
    text = longgaps.recipe_summary(t, "walk-mix")
    assert "worth training" not in text
    assert text.endswith("short+x helps on the recipe of short; the same change on walk-mix's recipe (x) reads: "
                         "overlaps the seeds of walk-mix: no effect.")


def test_recipe_bases_pick_the_seeded_ablation_one_entry_apart():
    prof = resolve("paper")
    prof["mix"]["ablations"] = {"steps6k": {"steps": 6000}, "tokens64": {"steps": 6000, "hp": {"max_tokens": 64}},
                                "wide": {"steps": 6000, "arch": {"d_model": 256}, "hp": {"max_tokens": 64}}}
    changes, against = longgaps.recipe_bases(prof, {"STEPS6K": [0, 1], "TOKENS64": [0]}, str.upper)
    assert changes["STEPS6K"] == ["steps 12000 -> 6000"] and "STEPS6K" not in against
    assert changes["TOKENS64"] == ['hp null -> {"max_tokens": 64}'] and against["TOKENS64"] == "STEPS6K"
    # one entry from tokens64 alone, which has one seed: not judged
    assert "WIDE" not in against and len(changes["WIDE"]) == 3
    assert longgaps.recipe_bases(prof, {"steps6k": [0]})[1] == {}  # no recipe with seeds to judge by


def test_the_recipe_rule_refuses_missing_duplicate_and_unpaired_cells():
    sn = longgaps.seed_name
    summ = _recipe_summary({sn("walk-mix", 0): 9.0, sn("walk-mix", 1): 9.2, sn("a", 0): 8.0})
    with pytest.raises(ValueError, match="no rows for"):
        longgaps.recipe_table(summ, "walk-mix", {"walk-mix": [0, 3]})
    with pytest.raises(ValueError, match="scored twice"):
        longgaps.recipe_table(pd.concat([summ, summ.tail(1)]), "walk-mix", {"walk-mix": [0, 1], "a": [0]})
    holes = summ.drop(index=summ.index[-1])  # a's last cell never scored
    with pytest.raises(ValueError, match="no error for"):
        longgaps.recipe_table(holes, "walk-mix", {"walk-mix": [0, 1], "a": [0]})
    other = summ.copy()
    other.loc[other.index[-1], "placements"] = 2
    with pytest.raises(ValueError, match="different placements"):
        longgaps.recipe_table(other, "walk-mix", {"walk-mix": [0, 1], "a": [0]})


def test_recipe_changes_name_what_an_ablation_changes():
    prof = resolve("paper")
    assert longgaps.recipe_changes(prof, "steps6k") == ["steps 12000 -> 6000"]
    assert longgaps.recipe_changes(prof, "tokens64") == ['hp null -> {"max_tokens": 64}', "steps 12000 -> 6000"]


# --- c24: the VQ-VAE ---------------------------------------------------------------------------------------------


def test_the_vqvae_quantises_and_passes_the_gradient_straight_through():
    from humangen.models.vqvae import PoseVQVAE

    torch.manual_seed(0)
    m = PoseVQVAE(input_dim=12, latent_dim=3, codes=5)
    m.set_codes(torch.arange(5), torch.randn(5, 3))
    x = torch.randn(20, 12)
    z = m.encode(x)
    assert all(any(torch.equal(r, c) for c in m.codebook) for r in z)  # every code is a codebook row
    out = m(x)
    m.loss(x, out)["total"].backward()
    assert m.encoder[-1].weight.grad.abs().sum() > 0  # the decoder's gradient reaches the encoder
    assert not m.codebook.requires_grad  # the codes move by moving averages only
    before = m.codebook.clone()
    m.ema_update(out["z_e"].detach(), out["idx"], decay=0.5)
    k = int(out["idx"][0])
    target = out["z_e"].detach()[out["idx"] == k].mean(0)
    assert (m.codebook[k] - target).norm() < (before[k] - target).norm()  # a chosen code moves toward its poses
    with pytest.raises(ValueError, match="at least 2 codes"):
        PoseVQVAE(input_dim=12, codes=1)


def test_the_vqvae_training_resumes_where_an_unbroken_run_ends(tmp_path):
    from humangen.training.vqvae import load_state, train_vqvae

    rng = np.random.default_rng(0)
    x, xt = rng.normal(size=(300, 12)), rng.normal(size=(60, 12))
    kw = dict(batch_size=16, lr=1e-3, seed=3, normalizer={"mode": "plain"}, codes=8, latent_dim=3, progress=False)
    a, ha = train_vqvae(x, xt, epochs=3, out_dir=tmp_path / "a", **kw)
    train_vqvae(x, xt, epochs=2, out_dir=tmp_path / "b", **kw)
    b, hb = train_vqvae(x, xt, epochs=3, out_dir=tmp_path / "b", **kw)
    assert all(torch.equal(a.state_dict()[k], b.state_dict()[k]) for k in a.state_dict())
    assert ha["test_mse"].tolist() == hb["test_mse"].tolist()
    from humangen import checkpoints

    ck = checkpoints.load(tmp_path / "a" / "checkpoint.pt", "pose")
    assert ck["config"]["model"] == "vqvae" and torch.equal(load_state(ck).codebook, a.codebook)
    for bad, match in (({"codes": 1000}, "more than the 300"), ({"decay": 1.0}, "decay"), ({"epochs": 0}, "epochs")):
        with pytest.raises(ValueError, match=match):
            train_vqvae(x, xt, **{**kw, "epochs": 1, "out_dir": tmp_path / "c", **bad})


def test_the_vqvae_is_a_claims_target_of_its_own_that_stales_no_other_model():
    from humangen.pipeline import models

    prof = resolve("paper")
    spec = claims.vqvae_spec(prof)[claims.VQVAE]
    assert spec["hp"] == prof["claims"]["base"] and spec["vq"]["codes"] == 512 and spec["model"] == "vqvae"
    assert claims.VQVAE in models.targets(prof) and claims.VQVAE not in claims.sweep_specs(prof)  # not a VAE sweep
    assert claims.vqvae_spec({**prof, "claims": None}) == {}
    with pytest.raises(ValueError, match="claims.vqvae sets"):
        claims.vqvae_spec({**prof, "claims": {**prof["claims"], "vqvae": {"width": 3}}})
    vq, pose = modelstore.fingerprint("vqvae"), modelstore.fingerprint("pose")
    assert {"humangen/training/vqvae.py", "humangen/models/vqvae.py"} <= set(vq)
    assert not {"humangen/training/vqvae.py", "humangen/models/vqvae.py"} & set(pose)
    assert "humangen/models/vqvae.py" not in modelstore.fingerprint("inbetween")


def _history(steps: int, train0: float, val0: float, flat_from: int) -> dict:
    """A training history: long-gap batches (g_hi 120) every other step whose pos_cm falls linearly, short ones
    (g_hi 8) at 1 cm, and a validation every 100 steps that falls until flat_from and stays flat after."""
    rows = []
    for s in range(1, steps + 1):
        long = s % 2 == 0
        row = {"step": s, "pos_cm": train0 * (1 - 0.5 * s / steps) if long else 1.0, "g_hi": 120 if long else 8}
        if s % 100 == 0:
            v = val0 * (1 - 0.2 * min(s, flat_from) / flat_from)
            row.update({"val_keyframes_g32": 9.0, "val_context_g32": 9.0, "val_keyframes_g64": v, "val_context_g64": v})
        rows.append(row)
    return {"history": rows}


def test_fit_curve_shows_training_error_falling_where_validation_is_flat():
    cks = {"m": {0: _history(1200, 10.0, 0.8, 600), 1: _history(1200, 12.0, 0.6, 600)}}
    c = longgaps.fit_curve(cks, blocks=6)
    assert c.steps.tolist() == [200, 400, 600, 800, 1000, 1200] and c.block.tolist() == [1, 2, 3, 4, 5, 6]
    assert (c.seeds == 2).all()
    assert (c["long gaps from"] == 90).all() and (c["val gap"] == 64).all()  # the longest gap both protocols share
    # steps 1001-1200 of the long batches: pos_cm = train0 (1 - s / 2400), s even; mean over both seeds
    s = np.arange(1002, 1201, 2)
    assert c["train cm, long gaps"].iloc[-1] == pytest.approx(np.mean([t * (1 - s / 2400) for t in (10.0, 12.0)]))
    last = c.iloc[-1]
    assert last["val keyframes"] == pytest.approx(0.7 * 0.8) and last["val keyframes, seed max"] == pytest.approx(0.64)
    assert last["val context, seed min"] == pytest.approx(0.48)
    text = longgaps.fit_summary(c, "m")
    assert text.startswith("From step 600 to step 1,200 (2 seeds), the training error of m on the batches whose "
                           "longest gap reaches 90 frames goes from")
    assert "(+0% on average)" in text and "keyframes 0.560 to 0.560" in text
    assert longgaps.fit_summary(c[c.steps == 200], "m") == "m: one block of steps with both errors, nothing to compare."
    # validation every 100 steps: in blocks of 50 steps every other block carries the last one forward
    fine = longgaps.fit_curve({"m": {0: _history(300, 10.0, 0.8, 600)}}, blocks=6)
    assert fine.steps.tolist() == [100, 150, 200, 250, 300]  # no validation in the first block yet
    at = (100, 100, 200, 200, 300)  # the step of the last validation by each block's end
    assert fine["val keyframes"].tolist() == pytest.approx([0.8 * (1 - 0.2 * s / 600) for s in at])
    with pytest.raises(ValueError, match="no training history"):
        longgaps.fit_curve({"m": {0: {"history": []}}})
    no_val = {"history": [{"step": 1, "pos_cm": 1.0, "g_hi": 4, "val_keyframes_g4": 1.0}]}
    with pytest.raises(ValueError, match="share no validated gap"):
        longgaps.fit_curve({"m": {0: no_val}})
