"""Motion matching (humangen.matching): the database, the fill, the blend, the file, and the row cache's keys."""
import json
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from humangen import evaluation as E
from humangen import matching as M
from humangen.fills import fill_slerp
from humangen.motion import resample
from humangen.pipeline import rowcache


@pytest.fixture(scope="module")
def walks(cmu):
    """Two CMU training trials at 30 fps (a quarter of the frames: fast)."""
    return [resample(cmu.motions[t], 30.0) for t in cmu.train_ids[:2]]


@pytest.fixture(scope="module")
def db(walks, cmu):
    return M.MotionDatabase(walks, cmu.spec.forward_axis)


def _cm(a, b, frames):
    return float(np.linalg.norm(a.positions()[frames] - b.positions()[frames], axis=-1).mean() * a.skeleton.unit_cm)


def test_database_holds_every_motion_and_its_mirror_image(db, walks):
    assert db.n_frames == 2 * sum(m.n_frames for m in walks)
    assert np.unique(db.clip).size == 4
    s = db.starts(40)
    assert (db.clip[s] == db.clip[s + 40]).all() and s.size == sum(2 * (m.n_frames - 40) for m in walks)


def test_a_gap_in_a_database_motion_is_filled_with_its_own_frames(db, walks):
    """The stretch that was cut out is in the database: matching finds it and gives it back (float32 storage aside),
    where SLERP is centimetres off."""
    m = walks[0]
    a, b = 20, 20 + 45
    seen = E.visible(m, E.Window("t", a, b, 10))
    out = M.MatchFill(db, k=1)(seen, [(a, b)])
    gap = np.arange(a + 1, b)
    assert _cm(out, m, gap) < 0.05
    assert _cm(fill_slerp(seen, [(a, b)], root="lerp"), m, gap) > 1.0
    keep = np.r_[np.arange(0, a + 1), np.arange(b, m.n_frames)]
    np.testing.assert_array_equal(np.nan_to_num(out.lrot[keep]), np.nan_to_num(seen.lrot[keep]))


def test_the_fill_meets_both_keyframes_and_works_at_another_frame_rate(db, walks):
    m = resample(walks[1], 60.0)  # the database is at 30 fps
    a, b = 30, 30 + 80
    out = M.MatchFill(db, k=4)(E.visible(m, E.Window("t", a, b, 1)), [(a, b)])
    gap = np.arange(a + 1, b)
    assert np.isfinite(out.lrot[gap]).all() and np.isfinite(out.root_pos[gap]).all()
    # the first and last filled frames sit next to their keyframes: no jump at the seams
    step = np.linalg.norm(np.diff(out.positions()[a:b + 1], axis=0), axis=-1).max(-1) * m.skeleton.unit_cm
    assert step[0] < 3 * np.median(step) + 0.5 and step[-1] < 3 * np.median(step) + 0.5
    assert _cm(out, m, gap) < _cm(fill_slerp(E.visible(m, E.Window("t", a, b, 1)), [(a, b)], root="lerp"), m, gap)


def test_blend_weights_zero_and_one_are_the_two_fills_and_interpolate_in_log_gap(db, walks):
    m = walks[0]
    gaps = [(15, 45)]
    seen = E.visible(m, E.Window("t", 15, 45, 10))
    match = M.MatchFill(db, k=2)
    alone = match(seen, gaps)
    zero = M.BlendFill(fill_slerp, match, [(1.0, 0.0)])(seen, gaps)
    one = M.BlendFill(fill_slerp, match, [(1.0, 1.0)])(seen, gaps)
    np.testing.assert_array_equal(zero.lrot, fill_slerp(seen, gaps, root="lerp").lrot)
    np.testing.assert_allclose(one.lrot[16:45], alone.lrot[16:45], atol=1e-9)
    b = M.BlendFill(fill_slerp, match, [(0.5, 0.0), (2.0, 1.0)])
    assert b.weight(0.25) == 0.0 and b.weight(4.0) == 1.0 and b.weight(1.0) == pytest.approx(0.5)
    with pytest.raises(ValueError, match="blend table"):
        M.BlendFill(fill_slerp, match, [(1.0, 1.5)])


def test_root_table_pulls_the_roots_horizontal_path_toward_the_keyframes_straight_line(db, walks):
    m = walks[0]
    gaps = [(10, 35), (40, 42), (48, 80)]  # a one-frame gap between two long ones
    seen = E.visible_all(m, [E.Window("t", a, b, 3) for a, b in gaps])
    match = M.MatchFill(db, k=2)
    up = m.up_axis
    h = [k for k in range(3) if k != up]
    plain = M.BlendFill(fill_slerp, match, [(1.0, 0.5)])(seen, gaps)
    full = M.BlendFill(fill_slerp, match, [(1.0, 0.5)], root_table=[(1.0, 1.0)])(seen, gaps)
    half = M.BlendFill(fill_slerp, match, [(1.0, 0.5)], root_table=[(1.0, 0.5)])(seen, gaps)
    for a, b in gaps:
        gap = np.arange(a + 1, b)
        t = ((gap - a) / (b - a))[:, None]
        straight = (1 - t) * m.root_pos[a] + t * m.root_pos[b]
        np.testing.assert_allclose(full.root_pos[gap][:, h], straight[:, h], atol=1e-12)
        np.testing.assert_allclose(half.root_pos[gap][:, h], 0.5 * (plain.root_pos[gap][:, h] + straight[:, h]),
                                   atol=1e-12)
        np.testing.assert_array_equal(full.root_pos[gap][:, up], plain.root_pos[gap][:, up])  # the steps' bob stays
        if b - a > 2:
            assert np.abs(plain.root_pos[gap][:, h] - straight[:, h]).max() > 1e-3  # matching's path is not straight
    np.testing.assert_array_equal(full.lrot, plain.lrot)  # rotations untouched
    known = np.ones(m.n_frames, bool)
    for a, b in gaps:
        known[a + 1:b] = False
    np.testing.assert_array_equal(full.root_pos[known], seen.root_pos[known])  # every other frame is the input's

    # blend weight 0, root weight > 0: the first fill's rotations, its root pulled; the second fill never runs
    calls = []

    def second(motion, gaps, root="lerp"):
        calls.append(1)
        return fill_slerp(motion, gaps, root=root)

    alone = match(seen, gaps)
    pulled = M.BlendFill(match, second, [(1.0, 0.0)], root_table=[(1.0, 1.0)])(seen, gaps)
    assert not calls
    np.testing.assert_array_equal(pulled.lrot, alone.lrot)
    np.testing.assert_allclose(pulled.root_pos[11:35][:, h], fill_slerp(seen, gaps, root="lerp").root_pos[11:35][:, h],
                               atol=1e-12)
    # root="true" (the report's protocol): the reference's root stays
    true = M.BlendFill(fill_slerp, match, [(1.0, 0.0)], root_table=[(1.0, 1.0)])(m, gaps, root="true")
    np.testing.assert_array_equal(true.root_pos, m.root_pos)
    r = M.BlendFill(fill_slerp, match, [(1.0, 0.0)], root_table=[(0.5, 0.0), (2.0, 1.0)])
    assert r.root_weight(0.25) == 0.0 and r.root_weight(4.0) == 1.0 and r.root_weight(1.0) == pytest.approx(0.5)
    assert M.BlendFill(fill_slerp, match, [(1.0, 0.0)]).root_weight(4.0) == 0.0
    for bad in ([(1.0, -0.5)], [(float("nan"), 0.5)], [(float("inf"), 0.5)], [(1.0, 0.5), (1.0, 0.0)], [(1.0,)], [3]):
        with pytest.raises(ValueError, match="root table"):
            M.BlendFill(fill_slerp, match, [(1.0, 0.5)], root_table=bad)
    with pytest.raises(ValueError, match="blend table"):
        M.BlendFill(fill_slerp, match, [])


def test_root_choice_takes_each_gaps_lowest_error_on_validation_rows():
    from humangen.pipeline import longgaps as L

    # per (gap, protocol): SLERP 10 cm; the blend 6 cm at 1 s and 9 cm at 4 s; the straight root 7 and 8 cm
    cm = {"SLERP": (10, 10), L.root_name(0.0): (6, 9), L.root_name(0.5): (6.5, 8.5), L.root_name(1.0): (7, 8)}
    rows = pd.DataFrame([{"method": m, "gap": g, "gap_s": g / 30, "protocol": p, "pos_cm": v[i] + d,
                          "trial": f"t{d}", "a": 0}
                         for m, v in cm.items() for i, g in enumerate((30, 120)) for p in ("keyframes", "context")
                         for d in (-0.5, 0.5)])
    table, chosen = L.root_choice(rows)
    assert chosen == [(1.0, 0.0), (4.0, 1.0)]
    got = table[table.chosen].set_index("gap")
    assert got.loc[120, "ratio"] == pytest.approx(0.8) and got.loc[120, "/ blend"] == pytest.approx(8 / 9)
    assert (table.groupby("gap").chosen.sum() == 1).all() and set(table["n"]) == {4}
    # four placements on two trials: below the goals' minimum, so the evidence says too few, never lower
    assert set(table.loc[table["root weight"] > 0, "evidence"]) == {"too few (n=4, 2 trials)"}
    assert set(table.loc[table["root weight"] == 0, "evidence"]) == {L.PLAIN} and set(table.trials) == {2}


def test_choice_evidence_follows_the_verdict_rules_on_paired_placements():
    from humangen.pipeline import longgaps as L

    rng = np.random.default_rng(0)
    base = rng.uniform(5, 15, 40)  # placements' errors of the plain option, 10 trials x 4
    rows = []
    for m, f in {L.BLEND: lambda x: x, "lower": lambda x: 0.8 * x, "higher": lambda x: 1.2 * x,
                 # every other trial 0.7x, the rest 1.3x: about 1 over all, and the trials disagree
                 "noisy": lambda x: x * np.where(np.arange(x.size) // 4 % 2 == 0, 0.7, 1.3)}.items():
        for p in ("keyframes", "context"):
            rows += [{"method": m, "gap": 60, "gap_s": 2.0, "protocol": p, "trial": f"t{i // 4}", "a": i,
                      "pos_cm": v} for i, v in enumerate(f(base))]
    rows = pd.DataFrame(rows)
    ev = {m: L._evidence(rows, m, L.BLEND, 500, 0).iloc[0] for m in ("lower", "higher", "noisy", L.BLEND)}
    assert ev["lower"].evidence == L.LOWER and ev["lower"].hi < 1 and ev["lower"].lo == pytest.approx(0.8)
    assert ev["higher"].evidence == L.HIGHER and ev["higher"].lo > 1
    assert ev["noisy"].evidence == L.UNDECIDED and ev["noisy"].lo < 1 < ev["noisy"].hi
    assert ev[L.BLEND].evidence == L.PLAIN and ev["lower"].trials == 10
    again = L._evidence(rows, "noisy", L.BLEND, 500, 0).iloc[0]  # seeded: the same interval
    assert (again.lo, again.hi) == (ev["noisy"].lo, ev["noisy"].hi)
    # the statistic is _mean_cm's: each protocol's mean, then their mean, whatever the protocols' counts (here
    # 40 keyframes placements, 20 context ones, the option 0.8x on the first, 1.3x on the second)
    mixed = rows[(rows.method == L.BLEND) & ~((rows.protocol == "context") & (rows.a >= 20))]
    opt = mixed.assign(method="mixed", pos_cm=np.where(mixed.protocol == "keyframes", 0.8, 1.3) * mixed.pos_cm)
    both = pd.concat([mixed, opt])
    r = L._evidence(both, "mixed", L.BLEND, 500, 0).iloc[0]
    want = L._mean_cm(opt).iloc[0] / L._mean_cm(mixed).iloc[0]
    pooled = opt.pos_cm.mean() / mixed.pos_cm.mean()
    assert abs(want - pooled) > 0.01 and r.lo <= want <= r.hi and r.hi - r.lo < 0.2
    # the goals count placements per protocol: 40 + 9 is too few, whatever the total
    few = both[~((both.protocol == "context") & (both.a >= 9))]
    assert L._evidence(few, "mixed", L.BLEND, 100, 0).iloc[0].evidence == "too few (n=49, 10 trials)"
    # pairing by placement: shuffled rows give the same interval; a placement one method lacks is left out
    shuffled = L._evidence(both.sample(frac=1, random_state=1), "mixed", L.BLEND, 500, 0).iloc[0]
    assert (shuffled.lo, shuffled.hi) == (r.lo, r.hi)
    assert L._evidence(both.iloc[1:], "mixed", L.BLEND, 100, 0).iloc[0].trials == 10
    one_trial = both.assign(trial="t0")
    assert L._evidence(one_trial, "mixed", L.BLEND, 100, 0).iloc[0].evidence == "too few (n=60, 1 trial)"
    # enough placements of each protocol, but context's all in few trials: a resample could miss every one of them
    # (the statistic would then be keyframes' alone), so the goals' trial minimum holds per protocol too
    narrow = both.assign(trial=np.where(both.protocol == "context", "t" + (both.a % 2).astype(str), both.trial))
    assert L._evidence(narrow, "mixed", L.BLEND, 100, 0).iloc[0].evidence == "too few (n=60, 10 trials)"


def test_blend_choice_gives_every_weight_its_evidence_against_the_model_alone():
    from humangen.pipeline import longgaps as L

    rng = np.random.default_rng(1)
    base = rng.uniform(5, 15, 24)
    rows = []
    for m, f in {"SLERP": 2.0, "walk-mix": 1.0, L.blend_name(4, 0.5): 0.9, L.blend_name(4, 1.0): 1.1,
                 L.blend_name(8, 0.5): 0.85, L.blend_name(8, 1.0): 1.2}.items():
        for p in ("keyframes", "context"):
            rows += [{"method": m, "gap": g, "gap_s": g / 30, "protocol": p, "trial": f"t{i // 4}", "a": i,
                      "pos_cm": f * v} for g in (30, 60) for i, v in enumerate(base)]
    table, k, blend = L.blend_choice(pd.DataFrame(rows), "walk-mix", (4, 8), (0.0, 0.5, 1.0), 300, 0)
    assert len(table) == 2 * 3 * 2 and k == 8 and blend == [(1.0, 0.5), (2.0, 0.5)]
    assert set(table[table.weight == 0].evidence) == {L.PLAIN}
    got = table.set_index(["k", "weight", "gap"])
    # each k's options against the model alone, not against another k's (the lambda binds its own k)
    assert got.loc[(4, 0.5, 30), "/ model"] == pytest.approx(0.9) and got.loc[(8, 0.5, 30), "/ model"] == \
        pytest.approx(0.85)
    assert got.loc[(8, 1.0, 60), "evidence"] == L.HIGHER and got.loc[(8, 0.5, 60), "evidence"] == L.LOWER
    assert got.loc[(8, 0.5, 60), "lo"] == pytest.approx(0.85) and set(table.trials) == {6}


def test_memo_computes_once_per_motion_object(walks):
    calls = []

    def fill(motion, gaps, root="lerp"):
        calls.append(1)
        return fill_slerp(motion, gaps, root=root)

    memo = M.Memo(fill)
    m = walks[0]
    first = memo(m, [(3, 9)])
    first.lrot[:] = 0  # a caller's edit does not reach the next caller
    again = memo(m, [(3, 9)])
    assert len(calls) == 1 and np.isfinite(again.lrot).all() and not (again.lrot == 0).all()
    memo(m.copy(), [(3, 9)])
    assert len(calls) == 2
    # the last KEEP answers: the first motion's is still there after others, and the oldest goes first
    others = [m.copy() for _ in range(M.Memo.KEEP)]
    memo(others[0], [(3, 9)])
    memo(m, [(3, 9)])
    assert len(calls) == 3
    for o in others[1:]:
        memo(o, [(3, 9)])
    assert len(calls) == 3 + M.Memo.KEEP - 1
    memo(m, [(3, 9)])  # pushed out by the three newer ones and others[0]'s
    assert len(calls) == 3 + M.Memo.KEEP
    memo(m, [(3, 9)], root="true")  # another root: another answer
    assert len(calls) == 4 + M.Memo.KEEP


def test_file_round_trip_gives_the_same_database(db, tmp_path, walks):
    path = M.save(tmp_path / "db.npz", db, 8, [(1.0, 0.5), (4.0, 0.75)])
    back, k, table, info = M.load(path, walks[0].skeleton)
    assert back.digest() == db.digest() and k == 8 and table == [(1.0, 0.5), (4.0, 0.75)]
    assert info["names"] == db.names and info["root_table"] == []  # none given
    assert not list(tmp_path.glob("*.tmp"))
    path = M.save(tmp_path / "db.npz", db, 8, [(1.0, 0.5)], root_table=[(2.0, 0.0), (4.0, 1.0)])
    assert M.load(path, walks[0].skeleton)[3]["root_table"] == [(2.0, 0.0), (4.0, 1.0)]
    import time

    first = path.read_bytes()
    time.sleep(2.1)  # zip members stamped with the clock (two-second resolution) would differ now
    assert M.save(path, db, 8, [(1.0, 0.5)], root_table=[(2.0, 0.0), (4.0, 1.0)]).read_bytes() == first


def test_bad_files_and_inputs_are_named_errors(db, tmp_path, walks, cmu):
    with pytest.raises(FileNotFoundError, match="nothing.npz"):
        M.load(tmp_path / "nothing.npz", walks[0].skeleton)
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="bad.npz: not a readable"):
        M.load(bad, walks[0].skeleton)
    other = replace(walks[0].skeleton, names=[n + "_b" for n in walks[0].skeleton.names])
    path = M.save(tmp_path / "db.npz", db, 4, [(1.0, 0.5)])
    with pytest.raises(ValueError, match="another skeleton"):
        M.load(path, other)
    with pytest.raises(ValueError, match="k must be"):
        M.MatchFill(db, k=0)
    with pytest.raises(ValueError, match="at least one motion"):
        M.MotionDatabase([], cmu.spec.forward_axis)
    broken = walks[0].copy()
    broken.lrot[5] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        M.MotionDatabase([broken], cmu.spec.forward_axis)
    with pytest.raises(ValueError, match="fps"):
        M.MotionDatabase([walks[0], resample(walks[1], 60.0)], cmu.spec.forward_axis)
    long = walks[0]
    n = long.n_frames
    with pytest.raises(ValueError, match="no database clip holds"):
        M.MatchFill(M.MotionDatabase([walks[0][:40]], cmu.spec.forward_axis))(long, [(0, n - 1)])


def test_row_cache_keys_follow_what_matching_computes_with(db, walks, cmu):
    one, two = M.MatchFill(db, k=4), M.MatchFill(db, k=8)
    assert rowcache.fill_key(one) != rowcache.fill_key(two)
    assert rowcache.fill_key(M.Memo(one)) == rowcache.fill_key(one)
    other = M.MatchFill(M.MotionDatabase(walks[:1], cmu.spec.forward_axis), k=4)
    assert rowcache.fill_key(other) != rowcache.fill_key(one)
    a = M.BlendFill(fill_slerp, one, [(1.0, 0.5)])
    b = M.BlendFill(fill_slerp, one, [(1.0, 0.25)])
    assert rowcache.fill_key(a) != rowcache.fill_key(b) and rowcache.fill_key(a)["blend"][0] == {"function": "fill_slerp"}
    c = M.BlendFill(fill_slerp, one, [(1.0, 0.5)], root_table=[(4.0, 1.0)])
    assert rowcache.fill_key(c) != rowcache.fill_key(a) and "humangen/matching.py" in rowcache.fill_key(a)["code"]
    assert rowcache.fill_key(M.BlendFill(lambda m, g, root="lerp": m, one, [(1.0, 0.5)])) is None  # unknown fill
    assert "humangen/matching.py" in rowcache.fill_key(one)["code"]


def test_k_candidates_are_distinct_even_for_short_gaps(db):
    """Short gaps round several warps to one length: each length is searched once, so k means k stretches."""
    m = M.MatchFill(db, k=8)
    rel = db.rel[50]
    got = m.candidates(rel, db.rel[53], None, np.zeros(3), 0.0, 3.0)
    assert len(got) == 8 and len(set(got)) == 8


def test_a_frame_inside_another_gap_is_not_read(db, walks):
    """Adjacent gaps: frame a - 1 of the second gap lies in the first; its stale values must not steer the fill."""
    m = walks[0]
    fill = M.MatchFill(db, k=4)
    gaps = [(10, 21), (21, 50)]  # frame 20, before the second gap's keyframe 21, is missing
    one = fill(m, gaps)
    other = m.copy()
    other.lrot[11:21] = other.lrot[10]  # what the first gap held before: changed
    two = fill(other, gaps)
    np.testing.assert_array_equal(one.lrot[22:50], two.lrot[22:50])


def test_blend_weight_follows_missing_frames_over_the_rate(db, walks):
    """A gap of 30 missing frames at 30 fps is 1 s: the table's weight at 1 s applies (not 31 / 30 s)."""
    m = walks[0]
    seen = E.visible(m, E.Window("t", 10, 41, 10))
    match = M.MatchFill(db, k=2)
    table = [(1.0, 1.0), (31 / 30, 0.0)]  # 1 s: matching alone; a frame longer: SLERP alone
    out = M.BlendFill(fill_slerp, match, table)(seen, [(10, 41)])
    np.testing.assert_allclose(out.lrot[11:41], match(seen, [(10, 41)]).lrot[11:41], atol=1e-9)


def test_a_hidden_keyframe_or_another_root_mode_is_a_named_error(db, walks):
    m = walks[0]
    seen = E.visible(m, E.Window("t", 10, 30, 1))
    broken = seen.copy()
    broken.lrot[30] = np.nan
    with pytest.raises(ValueError, match="keyframe 30"):
        M.MatchFill(db)(broken, [(10, 30)])
    with pytest.raises(ValueError, match="root must be 'lerp'"):
        M.MatchFill(db)(seen, [(10, 30)], root="true")


def test_memo_recomputes_for_other_gaps_on_the_same_motion(walks):
    calls = []

    def fill(motion, gaps, root="lerp"):
        calls.append(tuple(gaps))
        return fill_slerp(motion, gaps, root=root)

    memo = M.Memo(fill)
    memo(walks[0], [(3, 9)])
    memo(walks[0], [(3, 12)])
    assert calls == [((3, 9),), ((3, 12),)]


def test_unpaired_names_and_no_mirror_round_trip(walks, tmp_path, cmu):
    flat = M.MotionDatabase(walks, cmu.spec.forward_axis, mirror=False)
    back, *_ = M.load(M.save(tmp_path / "flat.npz", flat, 4, [(1.0, 0.5)]), walks[0].skeleton)
    assert back.digest() == flat.digest() and not back.mirror and back.n_frames == sum(m.n_frames for m in walks)
    odd = replace(walks[0].skeleton, names=[f"j{i}" for i in range(walks[0].skeleton.n_joints)])  # no left/right
    motions = [replace(m, skeleton=odd) for m in walks]
    db = M.MotionDatabase(motions, cmu.spec.forward_axis, mirror=True)
    assert not db.mirror and db.n_frames == sum(m.n_frames for m in walks)
    back, *_ = M.load(M.save(tmp_path / "odd.npz", db, 4, [(1.0, 0.5)]), odd)
    assert back.digest() == db.digest()


def _rewrite(path, out, **change):
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    import json

    info = json.loads(bytes(arrays["info"]).decode())
    for k, v in change.items():
        if k in arrays and k != "info":
            arrays[k] = v
        elif v is None:
            info.pop(k)
        else:
            info[k] = v
    arrays["info"] = np.frombuffer(json.dumps(info).encode(), dtype=np.uint8)
    np.savez(out, **arrays)
    return out


@pytest.mark.parametrize("change, message", [
    ({"fps": 0}, "fps 0"), ({"k": 0}, "k 0"), ({"table": [[1.0, 2.0]]}, "blend table"), ({"frames": None}, "lacks"),
    ({"root_table": [[4.0, 2.0]]}, "root table"), ({"root_table": [[4.0]]}, "root table"),
    ({"names": ["a"]}, "names for clips"), ({"up": 5}, "up axis 5"), ({"quat": np.zeros((3, 4), np.float32)}, "arrays"),
])
def test_an_inconsistent_file_is_refused_naming_it(db, walks, tmp_path, change, message):
    good = M.save(tmp_path / "good.npz", db, 4, [(1.0, 0.5)])
    bad = _rewrite(good, tmp_path / "bad.npz", **change)
    with pytest.raises(ValueError, match=f"bad.npz.*{message}"):
        M.load(bad, walks[0].skeleton)


def test_a_file_written_before_root_tables_loads_with_none(db, walks, tmp_path):
    good = M.save(tmp_path / "good.npz", db, 4, [(1.0, 0.5)], root_table=[(4.0, 1.0)])
    old = _rewrite(good, tmp_path / "old.npz", root_table=None)
    with np.load(old) as z:
        assert "root_table" not in json.loads(bytes(z["info"]).decode())
    assert M.load(old, walks[0].skeleton)[3]["root_table"] == []


def test_a_truncated_file_is_refused_naming_it(db, walks, tmp_path):
    good = M.save(tmp_path / "good.npz", db, 4, [(1.0, 0.5)])
    cut = tmp_path / "cut.npz"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(ValueError, match="cut.npz: not a readable"):
        M.load(cut, walks[0].skeleton)


def test_the_profiles_matching_grid_is_checked():
    from humangen.pipeline import longgaps

    assert longgaps.match_settings({}) == (longgaps.MATCH_KS, longgaps.BLEND_WEIGHTS)
    assert longgaps.match_settings({"matching": {"ks": [8], "weights": [0, 0.5]}}) == ((8,), (0.0, 0.5))
    for bad, message in (({"k": [8]}, "unknown entries"), ({"ks": [0]}, "ks must be"), ({"ks": []}, "ks must be"),
                         ({"weights": [1.5]}, "weights must lie")):
        with pytest.raises(ValueError, match=message):
            longgaps.match_settings({"matching": bad})


def test_matching_summary_says_which_gaps_pull_the_root_and_by_how_much():
    from humangen.pipeline import longgaps as L

    compare = pd.DataFrame({"protocol": ["keyframes"] * 2, "test set": ["Bandai"] * 2, "gap": [30, 120],
                            "gap_s": [1.0, 4.0], "n": [10, 5], "trials": [3, 2], "walk-mix": [0.5, 0.9],
                            L.BLEND: [0.45, 0.8], "motion matching": [0.6, 0.85], "blend / walk-mix": [0.9, 0.8 / 0.9]})
    goal = pd.DataFrame({"met": [True, False]})
    val = pd.DataFrame({"gap": [30, 120], "gap_s": [1.0, 4.0], "weight": [0.5, 0.75], "chosen": [True, True],
                        "n": [49, 10], "trials": [6, 5], "/ model": [0.91, 0.89], "lo": [0.875, 0.794],
                        "hi": [0.946, 1.007], "evidence": [L.LOWER, L.UNDECIDED]})
    root = pd.DataFrame({"gap": [30, 30, 120, 120], "gap_s": [1.0, 1.0, 4.0, 4.0], "root weight": [0.0, 1.0] * 2,
                         "/ blend": [1.0, 1.1, 1.0, 0.924], "chosen": [True, False, False, True], "n": [49, 49, 10, 10],
                         "trials": [6, 6, 5, 5], "lo": [1.0, 1.08, 1.0, 0.843], "hi": [1.0, 1.12, 1.0, 0.992],
                         "evidence": [L.PLAIN, L.HIGHER, L.PLAIN, L.LOWER]})
    text = L.matching_summary(compare, goal, val, 8, root)
    assert "straight line by 1 at 4 s (0.924x the blend's own validation error); at the other 1 gap it stays as it is." \
        in text
    assert "1 of 2 met" in text
    # the blend weights and the root weight that change the fill: two lower by the interval, the 4 s weight not
    assert "2 of those 3 lie lower by the interval's upper end; not backed: the blend weight at 4 s (0.890x its " \
        "plain option, interval 0.794 to 1.007, n=10, 5 trials: undecided)." in text
    # after the stages' own sentences; with nothing that changes the fill, nothing to weigh
    assert text.index("lie lower") > text.index("straight line by 1")
    plain = L.matching_summary(compare, goal, val.assign(weight=0.0), 8, root.assign(chosen=[True, False] * 2))
    assert "No choice changes the fill" in plain
    none = root.assign(chosen=[True, False, True, False])
    assert "its root path stays as it is" in L.matching_summary(compare, goal, val, 8, none)
    assert "straight line" not in L.matching_summary(compare, goal, val, 8)


def test_matching_summary_says_when_k_lies_at_the_grids_edge():
    from humangen.pipeline import longgaps as L

    compare = pd.DataFrame({"protocol": ["keyframes"], "test set": ["Bandai"], "gap": [30], "gap_s": [1.0], "n": [10],
                            "trials": [3], "walk-mix": [0.5], L.BLEND: [0.45], "motion matching": [0.6],
                            "blend / walk-mix": [0.9]})
    goal = pd.DataFrame({"met": [False]})
    val = pd.DataFrame({"gap": [30] * 3, "gap_s": [1.0] * 3, "k": [4, 8, 16], "weight": [0.5] * 3,
                        "chosen": [False, True, False], "n": [49] * 3, "trials": [6] * 3, "/ model": [0.9] * 3,
                        "lo": [0.85] * 3, "hi": [0.95] * 3, "evidence": [L.LOWER] * 3})
    inside = L.matching_summary(compare, goal, val, 8)
    assert "k = 8 candidates (grid: 4, 8, 16), blend" in inside and "might score lower" not in inside
    assert "k = 16 candidates (grid: 4, 8, 16; the largest the grid holds, so a larger k might score lower), " \
        "blend" in L.matching_summary(compare, goal, val, 16)
    assert "k = 4 candidates (grid: 4, 8, 16; the smallest the grid holds, so a smaller k might score lower), " \
        "blend" in L.matching_summary(compare, goal, val, 4)
    assert "k = 8 candidates, blend" in L.matching_summary(compare, goal, val[val.k == 8], 8)  # a grid of one k
    assert "k = 12 candidates, blend" in L.matching_summary(compare, goal, val, 12)  # not the grid's: no claim


# --- coarse to fine (SplitFill) -------------------------------------------------------------------------------------


def test_split_fill_fills_the_pieces_between_the_coarse_fills_frames(db, walks):
    m = walks[0]
    gaps = [(10, 51), (60, 62), (70, 79)]  # 40 missing frames (1.33 s at 30 fps), one, and 8 (0.27 s)
    seen = E.visible_all(m, [E.Window("t", a, b, 3) for a, b in gaps])
    calls = []
    match = M.MatchFill(db, k=2)

    def fill(motion, gaps, root="lerp"):
        calls.append(list(gaps))
        return match(motion, gaps, root)

    split = M.SplitFill(fill, [(1.0, 4)])  # 4 at a second and longer
    out = split(seen, gaps)
    coarse = match(seen, gaps)
    # the long gap cut at 20, 30, 41 (a + i (b - a) / 4, rounded); the one-frame gap and the 0.27 s gap whole
    assert calls == [gaps, [(10, 20), (20, 30), (30, 41), (41, 51), (60, 62), (70, 79)]]
    for f in (20, 30, 41):
        np.testing.assert_array_equal(out.lrot[f], coarse.lrot[f])
        np.testing.assert_array_equal(out.root_pos[f], coarse.root_pos[f])
    np.testing.assert_array_equal(out.lrot[71:79], coarse.lrot[71:79])  # not cut: the coarse fill as it was
    assert np.abs(out.lrot[11:20] - coarse.lrot[11:20]).max() > 1e-6  # the pieces filled again
    known = np.ones(m.n_frames, bool)
    for a, b in gaps:
        known[a + 1:b] = False
    np.testing.assert_array_equal(out.lrot[known], seen.lrot[known])  # every other frame is the input's
    assert np.isfinite(out.lrot[~known]).all()
    # SLERP cut at SLERP's own frames is SLERP: the pieces lie on the same geodesic, the root on the same line
    s = M.SplitFill(fill_slerp, [(0.1, 4)])(seen, gaps, root="lerp")
    ref = fill_slerp(seen, gaps, root="lerp")
    np.testing.assert_allclose(s.lrot[~known], ref.lrot[~known], atol=1e-9)
    np.testing.assert_allclose(s.root_pos[~known], ref.root_pos[~known], atol=1e-9)


def test_split_fill_pieces_per_gap_and_its_table_checks():
    f = M.SplitFill(fill_slerp, [(1.0, 2), (4.0, 8)])
    assert f.pieces(0.5) == 1  # shorter than any gap scored: whole
    # the entry nearest in log gap length: a count that was scored, never one in between
    assert f.pieces(1.0) == 2 and f.pieces(1.9) == 2 and f.pieces(2.1) == 8 and f.pieces(10.0) == 8
    assert M.SplitFill(fill_slerp, []).pieces(4.0) == 1
    # cuts: evenly spaced, each piece keeps a frame of its own to fill; at another rate than the fill's, on its frames
    g = M.SplitFill(fill_slerp, [(0.01, 4)])
    assert g.cuts(10, 51, 30.0) == [10, 20, 30, 41, 51]
    assert g.cuts(0, 4, 30.0) == [0, 2, 4] and g.cuts(0, 3, 30.0) == [0, 3]  # 3 missing frames: 2 pieces; 2: whole
    assert M.SplitFill(fill_slerp, [(0.01, 8)]).cuts(0, 9, 30.0) == [0, 2, 4, 7, 9]  # 8 missing frames: 4 pieces
    h = M.SplitFill(fill_slerp, [(0.01, 4)], fps=30.0)
    assert h.cuts(99, 220, 120.0) == [99, 128, 160, 188, 220] and all(c % 4 == 0 for c in h.cuts(99, 220, 120.0)[1:-1])
    assert h.cuts(99, 220, 30.0) == g.cuts(99, 220, 30.0)  # at the fill's own rate: any frame
    odd = M.SplitFill(fill_slerp, [(0.01, 4)], fps=29.0)
    assert odd.cuts(0, 29, 30.0) == [0, 29]  # no frame inside shared with 29 fps: whole
    assert odd.cuts(0, 40, 30.0) == [0, 30, 40]  # one (frame 30 = 29 at 29 fps): every cut snaps to it
    for bad in ([(1.0, 0)], [(1.0, 1.5)], [(1.0, True)], [(float("nan"), 2)], [(1.0, 2), (1.0, 4)], [(1.0,)], [3],
                [(1.0, "2")], [(1.0, None)], "x", [("1", 2)], [(True, 2)], None):
        with pytest.raises(ValueError, match="split table"):
            M.SplitFill(fill_slerp, bad)
    for bad in (0, -30.0, float("nan"), True, "30"):
        with pytest.raises(ValueError, match="fps must be"):
            M.SplitFill(fill_slerp, [(1.0, 2)], fps=bad)


def test_split_choice_takes_each_gaps_lowest_error_on_validation_rows():
    from humangen.pipeline import longgaps as L

    # per (gap, protocol): the blend 6 cm at 1 s and 9 cm at 4 s; 2 pieces 6.5 and 8.5, 4 pieces 7 and 8
    cm = {"SLERP": (10, 10), L.split_name(1): (6, 9), L.split_name(2): (6.5, 8.5), L.split_name(4): (7, 8)}
    rows = pd.DataFrame([{"method": m, "gap": g, "gap_s": g / 30, "protocol": p, "pos_cm": v[i] + d,
                          "trial": f"t{d}", "a": 0}
                         for m, v in cm.items() for i, g in enumerate((30, 120)) for p in ("keyframes", "context")
                         for d in (-0.5, 0.5)])
    table, chosen = L.split_choice(rows, (2, 4))
    assert chosen == [(1.0, 1), (4.0, 4)] and all(isinstance(p, int) for _, p in chosen)
    got = table[table.chosen].set_index("gap")
    assert got.loc[120, "/ blend"] == pytest.approx(8 / 9) and got.loc[120, "ratio"] == pytest.approx(0.8)
    assert set(table.pieces) == {1, 2, 4} and (table.groupby("gap").chosen.sum() == 1).all()
    assert L.split_settings({}) == L.SPLIT_PIECES and L.split_settings({"matching": {"pieces": [4, 2]}}) == (1, 2, 4)
    for bad in ([0], [], [2.5], [True]):
        with pytest.raises(ValueError, match="pieces must be"):
            L.split_settings({"matching": {"pieces": bad}})


def test_split_grid_and_the_test_splits_blend_use_the_tables(db):
    from humangen.pipeline import longgaps as L

    match = M.MatchFill(db, k=2)
    grid = L.split_grid({"keyframes": fill_slerp}, match, [(1.0, 0.5)], [(4.0, 1.0)], pieces=(2, 4))
    fills = grid["keyframes"]
    assert list(fills) == ["SLERP", L.BLEND, L.split_name(2), L.split_name(4)]
    assert fills[L.split_name(4)].pieces(1.0) == 4 and fills[L.split_name(4)].fill.root_table == [(4.0, 1.0)]
    test = L.blend_methods({"keyframes": fill_slerp}, match, [(1.0, 0.5)], root_table=[(4.0, 1.0)],
                           split_table=[(1.0, 1), (4.0, 4)])["keyframes"]
    assert isinstance(test[L.BLEND], M.SplitFill) and test[L.BLEND].table == [(1.0, 1), (4.0, 4)]
    plain = L.blend_methods({"keyframes": fill_slerp}, match, [(1.0, 0.5)])["keyframes"]
    assert isinstance(plain[L.BLEND], M.BlendFill)
    whole = L.blend_methods({"keyframes": fill_slerp}, match, [(1.0, 0.5)], split_table=[(1.0, 1)])["keyframes"]
    assert isinstance(whole[L.BLEND], M.BlendFill)  # cuts nothing: the blend as it is, its rows reused


def test_split_tables_are_saved_keyed_and_summarised(db, walks, tmp_path):
    from humangen.pipeline import longgaps as L

    path = M.save(tmp_path / "db.npz", db, 8, [(1.0, 0.5)], split_table=[(1.0, 1), (4.0, 4)])
    assert M.load(path, walks[0].skeleton)[3]["split_table"] == [(1.0, 1), (4.0, 4)]
    old = _rewrite(path, tmp_path / "old.npz", split_table=None)
    assert M.load(old, walks[0].skeleton)[3]["split_table"] == []  # a file from before: no gap cut
    bad = _rewrite(path, tmp_path / "bad.npz", split_table=[[4.0, 0]])
    with pytest.raises(ValueError, match="bad.npz.*split table"):
        M.load(bad, walks[0].skeleton)
    blend = M.BlendFill(fill_slerp, M.MatchFill(db, k=2), [(1.0, 0.5)])
    a, b = M.SplitFill(blend, [(1.0, 4)]), M.SplitFill(blend, [(1.0, 2)])
    assert rowcache.fill_key(a) != rowcache.fill_key(b) and rowcache.fill_key(a)["split"] == rowcache.fill_key(blend)
    assert rowcache.fill_key(M.SplitFill(lambda m, g, root="lerp": m, [(1.0, 2)])) is None  # unknown inner fill

    compare = pd.DataFrame({"protocol": ["keyframes"] * 2, "test set": ["Bandai"] * 2, "gap": [30, 120],
                            "gap_s": [1.0, 4.0], "n": [10, 5], "trials": [3, 2], "walk-mix": [0.5, 0.9],
                            L.BLEND: [0.45, 0.8], "motion matching": [0.6, 0.85], "blend / walk-mix": [0.9, 0.8 / 0.9]})
    goal = pd.DataFrame({"met": [True, False]})
    val = pd.DataFrame({"gap": [30, 120], "gap_s": [1.0, 4.0], "weight": [0.5, 0.75], "chosen": [True, True],
                        "n": 10, "trials": 5, "/ model": [0.9, 0.8], "lo": [0.8, 0.7], "hi": [0.95, 0.9],
                        "evidence": L.LOWER})
    split = pd.DataFrame({"gap": [30, 30, 120, 120], "gap_s": [1.0, 1.0, 4.0, 4.0], "pieces": [1, 4] * 2, "n": 10,
                          "/ blend": [1.0, 1.1, 1.0, 0.85], "chosen": [True, False, False, True], "trials": 5,
                          "lo": [1.0, 1.05, 1.0, 0.7], "hi": [1.0, 1.2, 1.0, 0.95],
                          "evidence": [L.PLAIN, L.HIGHER, L.PLAIN, L.LOWER]})
    text = L.matching_summary(compare, goal, val, 8, None, split)
    assert "4 pieces at 4 s (0.850x the blend's own validation error, n=10); 1 of the 2 long gaps scored stays whole" \
        in text
    assert "all 3 lie lower by the interval's upper end." in text
    whole = split.assign(chosen=[True, False, True, False])
    assert "every gap stays whole" in L.matching_summary(compare, goal, val, 8, None, whole)
