"""Motion matching (humangen.matching): the database, the fill, the blend, the file, and the row cache's keys."""
from dataclasses import replace

import numpy as np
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


def test_file_round_trip_gives_the_same_database(db, tmp_path, walks):
    path = M.save(tmp_path / "db.npz", db, 8, [(1.0, 0.5), (4.0, 0.75)])
    back, k, table, info = M.load(path, walks[0].skeleton)
    assert back.digest() == db.digest() and k == 8 and table == [(1.0, 0.5), (4.0, 0.75)]
    assert info["names"] == db.names
    assert not list(tmp_path.glob("*.tmp"))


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
    assert rowcache.fill_key(M.BlendFill(lambda m, g, root="lerp": m, one, [(1.0, 0.5)])) is None  # unknown fill
    assert "humangen/matching.py" in rowcache.fill_key(one)["code"]
