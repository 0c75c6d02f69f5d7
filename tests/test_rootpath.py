"""humangen.rootpath: the learned root path of Table 24g, on walks built by hand."""
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from humangen import rootpath as R
from humangen.pipeline import longgaps


def _walk(bend: float, frames: int = 90, speed: float = 2.0, lean: float | None = None):
    """A motion by hand (up is y): the root walks along +x at `speed` cm a frame and bends sideways along the
    parabola z = bend * x^2; the one joint below the root leans by an angle proportional to the bend, so the bend
    can be read from any keyframe's pose (lean: that angle instead, whatever the bend)."""
    t = np.arange(frames, dtype=float)
    x = speed * t
    root = np.stack([x, np.full_like(x, 90.0), bend * x ** 2], axis=1)  # (T, 3)
    a = 200.0 * bend if lean is None else lean  # radians, small
    lean = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    lrot = np.tile(np.eye(3), (frames, 3, 1, 1))  # (T, 3 joints, 3, 3)
    lrot[:, 1] = lean
    return SimpleNamespace(root_pos=root, lrot=lrot, up_axis=1, n_frames=frames,
                           skeleton=SimpleNamespace(unit_cm=1.0))


def test_chord_axes_are_orthonormal_along_the_horizontal_chord():
    ax = R.chord_axes(np.array([0.0, 5.0, 0.0]), np.array([3.0, 9.0, 4.0]), up=1)
    assert ax @ ax.T == pytest.approx(np.eye(3), abs=1e-12)
    assert ax[0] == pytest.approx([0.6, 0.0, 0.8]) and ax[2] == pytest.approx([0.0, 1.0, 0.0])
    same = R.chord_axes(np.zeros(3), np.array([0.0, 7.0, 0.0]), up=1)  # straight up: forward falls back to x
    assert same[0] == pytest.approx([1.0, 0.0, 0.0])


def test_a_straight_walk_has_no_offset_and_a_bend_has_one_across_the_chord():
    assert np.abs(R.offsets(_walk(0.0), 10, 41)).max() < 1e-9
    off = R.offsets(_walk(1e-3), 10, 41).reshape(-1, 3)  # forward, lateral, up
    assert np.abs(off[:, 1]).max() > 0.5 and np.abs(off[:, 2]).max() < 1e-9
    assert np.abs(off[:, 0]).max() < 0.2 * np.abs(off[:, 1]).max()


def test_the_ridge_learns_a_bend_the_pose_shows_and_the_folds_choose_its_penalty():
    rng = np.random.default_rng(3)
    train = {f"t{i}": _walk(b) for i, b in enumerate(rng.uniform(-1e-3, 1e-3, 12))}
    ridge = R.RootRidge(context=1, seed=0).fit(train, [30])
    (c,) = ridge.choice
    assert c["gap"] == 30 and c["trials"] == 12 and c["chosen penalty"] in R.PENALTIES
    assert c[f"penalty {c['chosen penalty']:g} cm"] == min(c[f"penalty {p:g} cm"] for p in R.PENALTIES)
    assert c[f"penalty {c['chosen penalty']:g} cm"] < 0.3 * c["straight line cm"]
    m = _walk(6e-4)  # a bend no training trial has
    truth = m.root_pos[21:51]
    line = R.straight(m, 20, 51)
    got = ridge.predict(m, 20, 51)
    assert got.shape == (30, 3)
    assert np.linalg.norm(got - truth, axis=1).mean() < 0.3 * np.linalg.norm(line - truth, axis=1).mean()
    with pytest.raises(ValueError, match=r"no fit for a gap of 29 missing frames \(fitted: \[30\]\)"):
        ridge.predict(m, 20, 50)


def test_folds_deal_whole_trials_among_those_a_gap_has_placements_in():
    train = {f"t{i}": _walk(b) for i, b in enumerate(np.linspace(-1e-3, 1e-3, 9))}
    train["short"] = _walk(0.0, frames=40)  # no placement of a 60-frame gap
    ridge = R.RootRidge(context=1, folds=4, seed=1).fit(train, [30, 60])
    for gap, trials in ((30, set(train)), (60, set(train) - {"short"})):
        folds = ridge.fold_trials[gap]
        assert len(folds) == 4 and all(folds)  # every fold holds a trial
        assert sorted(t for f in folds for t in f) == sorted(trials)  # each trial in exactly one fold


def test_the_context_protocol_reads_the_roots_before_the_gap_and_a_seed_repeats_the_choice():
    rng = np.random.default_rng(4)
    train = {f"t{i}": _walk(b, lean=0.0) for i, b in enumerate(rng.uniform(-1e-3, 1e-3, 12))}  # pose says nothing
    keyframes = R.RootRidge(context=1, seed=2).fit(train, [30])
    context = R.RootRidge(context=10, seed=2).fit(train, [30])
    # the bend shows only in the root's path before the gap
    assert context.choice[0][f"penalty {context.choice[0]['chosen penalty']:g} cm"] < 0.5 * \
        keyframes.choice[0][f"penalty {keyframes.choice[0]['chosen penalty']:g} cm"]
    assert R.RootRidge(context=10, seed=2).fit(train, [30]).choice == context.choice
    m = _walk(-5e-4, lean=0.0)
    got, truth = context.predict(m, 20, 51), m.root_pos[21:51]
    assert np.linalg.norm(got - truth, axis=1).mean() < 0.3 * np.linalg.norm(R.straight(m, 20, 51) - truth,
                                                                             axis=1).mean()


def test_the_choice_splits_the_fold_errors_by_set():
    train = {f"t{i}": _walk(b) for i, b in enumerate(np.linspace(-1e-3, 1e-3, 8))}
    sets = {t: "straight" if i % 2 else "bent" for i, t in enumerate(train)}
    (c,) = R.RootRidge(1).fit(train, [30], sets).choice
    assert c["bent: placements"] + c["straight: placements"] == c["samples"]
    mean = (c["bent: placements"] * c["bent: straight line cm"] + c["straight: placements"]
            * c["straight: straight line cm"]) / c["samples"]
    assert mean == pytest.approx(c["straight line cm"])


def test_the_ridge_refuses_unseen_frames_and_bad_settings():
    m = _walk(1e-4)
    m.root_pos[15] = np.nan  # inside the context the protocol would show
    with pytest.raises(ValueError, match="must be known"):
        R.features(m, 18, 40, context=5)
    with pytest.raises(ValueError, match="outside the motion"):
        R.features(m, 2, 40, context=5)
    for bad in ({"context": 0}, {"context": True}, {"context": 1, "penalties": (0.0,)},
                {"context": 1, "folds": 1}, {"context": 1, "stride": 0}):
        with pytest.raises(ValueError, match="RootRidge"):
            R.RootRidge(**bad)
    odd = _walk(0.0)
    odd.lrot = odd.lrot[:, :2]
    with pytest.raises(ValueError, match="trial 'odd' has rotations of shape .* one skeleton"):
        R.RootRidge(1).fit({"a": _walk(0.0), "odd": odd}, [30])
    for gap in (0, 2.5, True):
        with pytest.raises(ValueError, match="gaps must be integers >= 1"):
            R.RootRidge(1).fit({"a": _walk(0.0)}, [gap])
    with pytest.raises(ValueError, match="fewer than the 4 folds"):
        R.RootRidge(1).fit({"a": _walk(0.0), "b": _walk(1e-4)}, [30])


def test_learned_root_replaces_only_the_gaps_root_and_keeps_the_reference_on_request():
    train = {f"t{i}": _walk(b) for i, b in enumerate(np.linspace(-1e-3, 1e-3, 8))}
    ridge = R.RootRidge(1).fit(train, [30])
    m = _walk(5e-4)

    def inner(motion, gaps, root="lerp"):
        out = SimpleNamespace(**{**vars(motion), "root_pos": motion.root_pos.copy()})
        out.root_pos[21:51] = -1.0  # a fill's own root path, whatever it is
        return out

    f = R.LearnedRoot(inner, ridge)
    got = f(m, [(20, 51)])
    assert got.root_pos[21:51] == pytest.approx(ridge.predict(m, 20, 51))
    assert (got.root_pos[:21] == m.root_pos[:21]).all() and (got.root_pos[51:] == m.root_pos[51:]).all()
    assert (f(m, [(20, 51)], root="true").root_pos[21:51] == -1.0).all()
    assert f.name == "fill, learned root"


def _rows(method: str, part: str, cms) -> list[dict]:
    return [{"method": longgaps.part_name(method, part), "part": part, "protocol": p, "trial": f"t{i}", "a": a,
             "gap": 60, "pos_cm": v, **({f"{ax} cm": 0.0 for ax in longgaps.ROOT_AXES}
                                        if part == longgaps.ROOT_ALONE else {})}
            for i, v in enumerate(cms) for p in ("keyframes", "context") for a in (0, 61)]  # two per trial


def test_learned_root_table_pairs_each_learned_fill_with_its_own_root_path():
    rng = np.random.default_rng(0)
    slerp = 10 + rng.uniform(0, 1, 8)
    rows = []
    blend = longgaps.BLEND
    for m, scale in (("SLERP", 1.0), (longgaps.learned_name("SLERP"), 1.5), (blend, 0.5),
                     (longgaps.learned_name(blend), 0.4)):
        rows += _rows(m, longgaps.AS_FILLED, scale * slerp)
        rows += _rows(m, longgaps.ROOT_ALONE, 0.4 * scale * slerp)
    t = longgaps.learned_root_table(pd.DataFrame(rows), n_boot=200)
    assert set(t.part) == set(longgaps.ROOT_PARTS) and len(t) == 8
    learned = t[t.method == longgaps.learned_name("SLERP")].set_index("part")
    assert learned["vs own root"].to_numpy() == pytest.approx([1.5, 1.5])
    assert (learned["vs own verdict"] == "higher").all()  # every trial's error grew by half
    assert learned.loc[longgaps.ROOT_ALONE, "ratio"] == pytest.approx(0.6)
    # the blend's twin is paired with the blend, not with SLERP: 0.4 / 0.5, lower
    twin = t[t.method == longgaps.learned_name(blend)].set_index("part")
    assert twin["vs own root"].to_numpy() == pytest.approx([0.8, 0.8])
    assert (twin["vs own verdict"] == "lower").all()
    assert twin.loc[longgaps.AS_FILLED, "ratio"] == pytest.approx(0.4)
    assert t[t.method.isin(["SLERP", blend])]["vs own root"].isna().all()


def test_learned_root_fills_fit_on_training_trials_alone_and_name_a_missing_fill():
    trials = [SimpleNamespace(id=f"t{i}", split="train", subject="bandai-x") for i in range(6)]
    trials += [SimpleNamespace(id="v", split="test", subject="06")]  # validation_view's scored trial
    motions = {t.id: _walk(1e-4 * i) for i, t in enumerate(trials)}
    motions["v"] = _walk(1e-4, frames=20)  # too short for a gap of 30: read, it would fail the fit
    view = SimpleNamespace(spec=SimpleNamespace(trials=trials), motions=motions, train_ids=[f"t{i}" for i in range(6)],
                           test_ids=["v"])
    fills, names, choice = longgaps.learned_root_fills(view, {}, [30], methods=("SLERP",))
    assert names == [longgaps.learned_name("SLERP")] and set(fills) == set(longgaps.E.PROTOCOLS)
    assert (choice.trials == 6).all() and "CMU 06: placements" not in choice
    assert (choice["Bandai: placements"] == choice.samples).all()
    with pytest.raises(ValueError, match="no fill 'walk-mix \\+ matching' for protocol 'keyframes'"):
        longgaps.learned_root_fills(view, {}, [30])


def test_error_part_rows_without_timing_give_the_three_swaps_alone():
    from test_claims_experiments import _walk_placement

    sc, pose, t = _walk_placement()
    rows = longgaps.error_part_rows(sc, "m", "keyframes", sc.pref + 1.0, sc.rref + 1.0, timing=False)
    assert [r["part"] for r in rows] == [longgaps.AS_FILLED, longgaps.ROOT_ALONE, longgaps.POSE_ALONE]


def test_path_straightness_tells_a_bent_trial_from_a_straight_one():
    motions = {"s": _walk(0.0, frames=200), "b": _walk(1e-3, frames=200)}
    trials = [SimpleNamespace(id="s", split="train", subject="bandai-x"),
              SimpleNamespace(id="b", split="test", subject="03")]  # validation_view's scored split
    view = SimpleNamespace(spec=SimpleNamespace(trials=trials), motions=motions, test_ids=["b"])
    t = longgaps.path_straightness(view, gap=60)
    assert list(t.split) == ["train", "validation"]
    t = t.set_index(["split", "test set"])
    assert t.loc[("train", "Bandai"), "mean cm"] < 1e-9
    assert t.loc[("validation", "CMU 03"), "mean cm"] > 1.0 and t.loc[("validation", "CMU 03"), "trials"] == 1
    assert t.loc[("validation", "CMU 03"), "placements"] == len(range(0, 200 - 62 + 1, 4))
