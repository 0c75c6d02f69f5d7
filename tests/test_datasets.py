import shutil

import numpy as np
import pytest

from humangen import datasets, paths
from humangen.datasets import DatasetError, find_trial, load_dataset
from humangen.features import Normalizer, features_to_rotations, pose_features

from conftest import shipped
from test_bvh import SIX


@pytest.fixture
def tmp_cache(tmp_path, monkeypatch):
    monkeypatch.setattr(paths, "CACHE", tmp_path / "cache")
    return tmp_path / "cache"


def test_cmu_walk_counts_and_split(cmu):
    assert len(cmu.motions) == 32
    assert sum(m.n_frames for m in cmu.motions.values()) == 21647  # T-pose frame 0 dropped
    assert sorted({cmu.motions[t].source["subject"] for t in cmu.train_ids}) == ["02", "03", "05", "06", "07"]
    assert sorted({cmu.motions[t].source["subject"] for t in cmu.test_ids}) == ["08", "09"]
    assert cmu.test_ids[0] == cmu.spec.table_motion == "08_01"
    assert cmu.spec.unlike_motion == "09_12"
    s = cmu.summary()
    assert s.loc["train", "trials"] + s.loc["test", "trials"] == 32
    assert s.loc["train", "frames"] == cmu.split_features("train").shape[0]


def test_cmu_joint_selection(cmu):
    assert len(cmu.joints) == 21
    for left_out in ["LHipJoint", "RHipJoint", "LeftShoulder", "RightShoulder", "RThumb", "LeftFingerBase"]:
        assert left_out not in cmu.joints
    # every selected joint moves; every left-out static joint does not
    m = cmu.motions["08_01"]
    idx = cmu.joint_idx(m)
    assert (np.abs(m.lrot[:, idx] - np.eye(3)).max(axis=(0, 2, 3)) > 1e-3).all()
    for name in ["LHipJoint", "RHipJoint", "LeftShoulder", "RightShoulder"]:
        j = m.skeleton.names.index(name)
        assert np.abs(m.lrot[:, j] - np.eye(3)).max() < 1e-9


def test_shared_normalisation_is_one_3x3(cmu):
    x = cmu.split_features("train", normalized=False)
    mean, std = cmu.normalizer.block_stats()
    blocks = x.reshape(-1, 9)
    np.testing.assert_allclose(mean.ravel(), blocks.mean(0), atol=1e-12)
    np.testing.assert_allclose(std.ravel(), blocks.std(0), atol=1e-12)
    np.testing.assert_allclose(cmu.normalizer.mean.reshape(-1, 9), np.broadcast_to(blocks.mean(0), (21, 9)))
    xn = cmu.split_features("train")
    assert abs(xn.mean()) < 1e-6 and xn.shape == (16184, 189)
    # test data uses the training statistics
    te = cmu.split_features("test")
    np.testing.assert_allclose(te, cmu.normalizer(cmu.split_features("test", normalized=False)))


def test_features_round_trip(cmu):
    m = cmu.motions["08_02"]
    idx = cmu.joint_idx(m)
    for rep in ("matrix", "6d"):
        x = pose_features(m.lrot, idx, rep)
        assert x.shape == (m.n_frames, 21 * (9 if rep == "matrix" else 6))
        np.testing.assert_allclose(features_to_rotations(x, rep), m.lrot[:, idx], atol=1e-9)


def test_per_feature_and_6d_options(tmp_cache):
    ds = load_dataset("cmu-walk", rep="6d", norm="per-feature")
    x = ds.split_features("train")
    assert x.shape == (16184, 126)
    np.testing.assert_allclose(x.std(0)[x.std(0) > 0.5], 1.0, atol=1e-4)
    with pytest.raises(ValueError, match="normalisation"):
        Normalizer.fit(x, mode="bogus")


def test_cache_is_used_and_rebuilt_on_change(tmp_path, tmp_cache):
    root = tmp_path / "walk"
    (root / "a").mkdir(parents=True)
    for name in ("s1_01", "s1_02", "s2_01"):
        (root / "a" / f"{name}.bvh").write_text(SIX)
    kw = dict(root=root, subject=r"s(\d)_", test_subjects=["2"])
    ds = load_dataset("bvh-folder", **kw)
    assert ds.train_ids == ["a/s1_01", "a/s1_02"] and ds.test_ids == ["a/s2_01"]
    first = ds.cache_path
    assert first.exists() and len(list(tmp_cache.iterdir())) == 1
    again = load_dataset("bvh-folder", **kw)
    np.testing.assert_array_equal(again.split_features("train"), ds.split_features("train"))
    assert again.cache_path == first
    (root / "a" / "s1_01.bvh").write_text(SIX.replace("10 20 30", "11 20 30"))
    changed = load_dataset("bvh-folder", **kw)
    assert changed.cache_path != first
    assert not np.array_equal(changed.motions["a/s1_01"].lrot, ds.motions["a/s1_01"].lrot)
    # a parameter change is a new key too
    assert load_dataset("bvh-folder", norm="per-feature", **kw).cache_path not in (first, changed.cache_path)


def test_bvh_folder_pattern_split(tmp_path, tmp_cache):
    for name in ("walk_old_001", "walk_proud_001", "walk-back_old_001"):
        (tmp_path / f"{name}.bvh").write_text(SIX)
    ds = load_dataset("bvh-folder", root=tmp_path, test="*_old_*", cache=False)
    assert ds.test_ids == ["walk-back_old_001", "walk_old_001"] and ds.train_ids == ["walk_proud_001"]
    assert ds.motions["walk_old_001"].fps == 30.0


def test_bandai_folder_when_present(tmp_cache):
    folder = shipped("data/bandai-walk-1")
    ds = load_dataset("bvh-folder", root=folder, test=["*_old_*", "*_proud_*"], cache=False)
    assert len(ds.motions) == 75 and len(ds.test_ids) == 10
    assert sum(m.n_frames for m in ds.motions.values()) == 15498


def test_errors_name_the_problem(tmp_path, tmp_cache):
    with pytest.raises(DatasetError, match="unknown dataset 'nope'"):
        load_dataset("nope")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match=r"empty: no files match"):
        load_dataset("bvh-folder", root=tmp_path / "empty")
    with pytest.raises(DatasetError, match="folder not found"):
        load_dataset("bvh-folder", root=tmp_path / "missing")
    (tmp_path / "one").mkdir()
    (tmp_path / "one" / "x.bvh").write_text(SIX)
    with pytest.raises(DatasetError, match="no test trials"):
        load_dataset("bvh-folder", root=tmp_path / "one")
    with pytest.raises(DatasetError, match=r"x\.bvh: subject pattern"):
        load_dataset("bvh-folder", root=tmp_path / "one", subject=r"(\d+)_")
    (tmp_path / "one" / "y.bvh").write_text(SIX[:300])
    with pytest.raises(ValueError, match=r"y\.bvh"):
        load_dataset("bvh-folder", root=tmp_path / "one", test="y")
    with pytest.raises(DatasetError, match="AMASS CMU folder not found"):
        load_dataset("amass-cmu-walk", root=tmp_path / "amass")


def test_unknown_trial(cmu):
    with pytest.raises(DatasetError, match="'99_99' is not in dataset cmu-walk"):
        find_trial(cmu, "99_99")


def test_missing_joint_is_named(tmp_path, tmp_cache):
    for name in ("a", "b"):
        (tmp_path / f"{name}.bvh").write_text(SIX)
    with pytest.raises(KeyError, match="LeftFoot"):
        load_dataset("bvh-folder", root=tmp_path, test="b", joints=["Hips", "LeftFoot"])


def test_paper_trial_list_is_shipped():
    import pandas as pd

    df = pd.read_csv(paths.DATA / "paper-walk-trials.tsv", sep="\t", dtype=str)
    sel = df[df.paper_selected == "yes"]
    assert len(sel) == 80 and (sel.paper_split == "train").sum() == 72
    assert sel[sel.paper_split == "test"].trial.iloc[0] == "39_12"


def test_amass_cmu_walk_protocol_on_synthetic_download(tmp_path, tmp_cache):
    """The report's 80 trials and list-order split, read from files with AMASS's key layout."""
    import pandas as pd

    df = pd.read_csv(paths.DATA / "paper-walk-trials.tsv", sep="\t", dtype=str)
    rng = np.random.default_rng(0)
    for r in df[df.paper_selected == "yes"].itertuples():
        (tmp_path / r.subject).mkdir(exist_ok=True)
        np.savez(tmp_path / r.subject / f"{r.trial}_poses.npz", poses=rng.normal(0, 0.2, (5, 156)),
                 trans=rng.normal(size=(5, 3)), betas=np.zeros(16), mocap_framerate=120.0, gender="male")
    ds = load_dataset("amass-cmu-walk", root=tmp_path)
    assert len(ds.train_ids) == 72 and len(ds.test_ids) == 8
    assert ds.test_ids[0] == ds.spec.table_motion == "39_12"
    assert ds.split_features("train").shape == (72 * 5, 22 * 9)
    with pytest.raises(ValueError, match="joint offsets"):
        ds.motions["39_12"].positions()
    (tmp_path / "39" / "39_12_poses.npz").unlink()
    with pytest.raises(DatasetError, match="1 of the report's 80 trials are missing"):
        load_dataset("amass-cmu-walk", root=tmp_path)


def test_bad_folder_contents_and_parameters_are_named(tmp_path, tmp_cache):
    root = tmp_path / "mixed"
    root.mkdir()
    (root / "a_01.bvh").write_text(SIX)
    (root / "b_01.bvh").write_text(SIX.replace("JOINT Hips", "JOINT Pelvis"))
    with pytest.raises(DatasetError, match=r"b_01\.bvh: another skeleton than .*a_01\.bvh"):
        load_dataset("bvh-folder", root=root, test="b_*")
    (root / "b_01.bvh").write_text(SIX.replace("Frame Time: 0.0333333", "Frame Time: 0.01"))
    with pytest.raises(DatasetError, match=r"b_01\.bvh: 100 fps, but .*a_01\.bvh is at 30 fps"):
        load_dataset("bvh-folder", root=root, test="b_*")
    with pytest.raises(DatasetError, match="needs a group"):
        load_dataset("bvh-folder", root=root, subject=r"\d+_")
    with pytest.raises(DatasetError, match="not a valid regular expression"):
        load_dataset("bvh-folder", root=root, subject=r"(\d+_")
    with pytest.raises(DatasetError, match="takes no parameter 'tset'; it takes root, test"):
        load_dataset("bvh-folder", root=root, tset="b_*")


def test_hidden_files_are_never_trials(tmp_path, tmp_cache):
    """A write killed mid-way leaves a hidden temporary file: globbing must not take it for a trial."""
    for name in ("s_01", "s_02"):
        (tmp_path / f"{name}.bvh").write_text(SIX)
    (tmp_path / ".s_03.bvh.x1y2.bvh").write_text(SIX[:200])
    (tmp_path / ".hidden").mkdir()
    (tmp_path / ".hidden" / "s_04.bvh").write_text(SIX[:200])
    ds = load_dataset("bvh-folder", root=tmp_path, test="s_02")
    assert sorted(ds.motions) == ["s_01", "s_02"]


def test_walk_mix_needs_its_bandai_folder(tmp_path):
    """walk-mix reads the shipped Bandai walks by default, or a folder the user names; a wrong folder gets an error
    naming it and what to pass."""
    from humangen.datasets import DatasetError, get_spec

    assert any(t.subject == "bandai-sad" for t in get_spec("walk-mix").trials)
    with pytest.raises(DatasetError, match="not found.*bandai_root"):
        get_spec("walk-mix", bandai_root=tmp_path / "nowhere")
    (tmp_path / "dataset-1_walk_normal_001.bvh").write_text("not read: the split is decided by names")
    with pytest.raises(DatasetError, match="bandai-sad"):
        get_spec("walk-mix", bandai_root=tmp_path)


def test_walk_mix_is_one_body_at_one_rate():
    """CMU and Bandai trials on the shared body at 30 fps; the held-out Bandai styles are test in all four
    directions and no test style is in training; the validation style is on the training side."""
    from humangen import datasets
    from humangen.retarget import SHARED_JOINTS

    root = shipped("data/bandai-walk-1")
    ds = datasets.load_dataset("walk-mix", bandai_root=str(root), cache=False)
    assert {m.fps for m in ds.motions.values()} == {30.0}
    assert {tuple(m.skeleton.names) for m in ds.motions.values()} == {tuple(SHARED_JOINTS)}
    test = [t for t in ds.spec.trials if t.split == "test" and t.subject.startswith("bandai-")]
    assert {t.subject for t in test} == {f"bandai-{s}" for s in datasets.BANDAI_TEST_STYLES}
    assert {t.description.split(",")[0] for t in test} == {f"Bandai {d}" for d in
                                                          ("walk", "walk-back", "walk-left", "walk-right")}
    train_subjects = {t.subject for t in ds.spec.trials if t.split == "train"}
    assert not train_subjects & {t.subject for t in test}
    assert f"bandai-{datasets.BANDAI_VAL_STYLE}" in train_subjects and "06" in train_subjects
    assert {t.subject for t in ds.spec.trials if t.split == "test" and not t.subject.startswith("bandai")} == \
        {"08", "09"}
    # the same CMU trial as in cmu-walk, at a quarter of the frames (120 -> 30 fps)
    cmu = datasets.load_dataset("cmu-walk")
    assert abs(ds.motions["08_01"].n_frames - (cmu.motions["08_01"].n_frames - 1) / 4 - 1) <= 1


def test_walk_mix_cmu_only_is_the_same_cmu_on_the_same_body():
    """The ablation's dataset: walk-mix's CMU trials alone, the same split, ids and frames; sources is checked."""
    from humangen import datasets
    from humangen.datasets import DatasetError, get_spec

    full = get_spec("walk-mix")
    cmu = get_spec("walk-mix", sources=["cmu"])
    assert [(t.id, t.split) for t in cmu.trials] == [(t.id, t.split) for t in full.trials
                                                     if not t.subject.startswith("bandai-")]
    assert cmu.fps == full.fps and cmu.retarget and cmu.joints == full.joints
    for bad in (["bandai"], ["cmu", "amass"]):
        with pytest.raises(DatasetError, match="sources"):
            get_spec("walk-mix", sources=bad)
    assert datasets.WALK_MIX_SOURCES == ("cmu", "bandai")
