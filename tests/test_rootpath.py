"""humangen.rootpath: the learned root path of Table 24g, on walks built by hand."""
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest

from humangen import rootpath as R
from humangen.pipeline import longgaps


def _walk(bend: float, frames: int = 90, speed: float = 2.0):
    """A motion by hand (up is y): the root walks along +x at `speed` cm a frame and bends sideways along the
    parabola z = bend * x^2; the one joint below the root leans by an angle proportional to the bend, so the bend
    can be read from any keyframe's pose."""
    t = np.arange(frames, dtype=float)
    x = speed * t
    root = np.stack([x, np.full_like(x, 90.0), bend * x ** 2], axis=1)  # (T, 3)
    a = 200.0 * bend  # radians, small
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
    for m, scale in (("SLERP", 1.0), (longgaps.learned_name("SLERP"), 1.5)):
        rows += _rows(m, longgaps.AS_FILLED, scale * slerp)
        rows += _rows(m, longgaps.ROOT_ALONE, 0.4 * scale * slerp)
    t = longgaps.learned_root_table(pd.DataFrame(rows), methods=("SLERP",), n_boot=200)
    assert set(t.part) == set(longgaps.ROOT_PARTS) and len(t) == 4
    learned = t[t.method == longgaps.learned_name("SLERP")].set_index("part")
    assert learned["vs own root"].to_numpy() == pytest.approx([1.5, 1.5])
    assert (learned["vs own verdict"] == "higher").all()  # every trial's error grew by half
    assert learned.loc[longgaps.ROOT_ALONE, "ratio"] == pytest.approx(0.6)
    assert t[t.method == "SLERP"]["vs own root"].isna().all()


def test_path_straightness_tells_a_bent_trial_from_a_straight_one():
    motions = {"s": _walk(0.0, frames=200), "b": _walk(1e-3, frames=200)}
    trials = [SimpleNamespace(id="s", split="train", subject="bandai-x"),
              SimpleNamespace(id="b", split="test", subject="09")]
    ds = SimpleNamespace(spec=SimpleNamespace(trials=trials), motions=motions)
    t = longgaps.path_straightness(ds, [], gap=60).set_index(["split", "test set"])
    assert t.loc[("train", "Bandai"), "mean cm"] < 1e-9
    assert t.loc[("test", "CMU 09"), "mean cm"] > 1.0 and t.loc[("test", "CMU 09"), "trials"] == 1
    assert t.loc[("test", "CMU 09"), "placements"] == len(range(0, 200 - 62 + 1, 4))
