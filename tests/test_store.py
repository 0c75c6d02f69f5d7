"""The model store (humangen.pipeline.modelstore): what the digest covers, verification, and that a stored model
is the model its training made."""
from __future__ import annotations

import copy
import json
import shutil
import textwrap

import pandas as pd
import pytest

from humangen import paths
from humangen.datasets import load_dataset
from humangen.evaluation import evaluate
from humangen.pipeline import models, modelstore, profiles, reproduce
from humangen.pipeline.modelstore import Store, StoreError, code_hash, differences, fingerprint_of

HP = {"epochs": 1, "batch_size": 128, "lr": 1e-4}


# --- the code fingerprint ----------------------------------------------------------------------------------------

SRC = '''
"""A module."""
import numpy as np


def f(x):
    """Scale x."""
    return 2 * x  # doubled
'''


def test_comments_docstrings_and_layout_keep_the_code_hash():
    edited = SRC.replace("# doubled", "# twice, as the paper does").replace('"""Scale x."""', '"""Twice x."""')
    edited = edited.replace("return 2 * x", "return (2 *\n            x)")
    assert code_hash(edited) == code_hash(SRC)
    assert code_hash(SRC.replace('"""A module."""\n', "")) == code_hash(SRC)


def test_an_edit_of_what_the_code_computes_changes_the_hash():
    assert code_hash(SRC.replace("2 * x", "3 * x")) != code_hash(SRC)
    assert code_hash(SRC.replace("def f(x):", "def f(x, y=1):")) != code_hash(SRC)


def _package(root, files):
    for name, text in files.items():
        p = root / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(textwrap.dedent(text))


def test_the_fingerprint_follows_imports_and_only_them(tmp_path):
    _package(tmp_path, {
        "humangen/__init__.py": "",
        "humangen/training/__init__.py": "",
        "humangen/training/run.py": "from .. import maths\nfrom ..io.reader import read\n\ndef go():\n"
                                    "    from ..viz.draw import show\n    return maths.k\n",
        "humangen/maths.py": "k = 1\n",
        "humangen/io/__init__.py": "",
        "humangen/io/reader.py": "def read():\n    return 0\n",
        "humangen/viz/__init__.py": "",
        "humangen/viz/draw.py": "def show():\n    pass\n",
        "humangen/unrelated.py": "z = 0\n",
    })
    fp = fingerprint_of(["humangen.training.run"], tmp_path)
    # viz is drawing, never what a training computes; io reads files, hashed by the data it returns (data_hash)
    assert set(fp) == {"humangen/__init__.py", "humangen/training/run.py", "humangen/maths.py"}
    (tmp_path / "humangen/unrelated.py").write_text("z = 1\n")
    (tmp_path / "humangen/viz/draw.py").write_text("def show():\n    return 1\n")
    (tmp_path / "humangen/io/reader.py").write_text("def read():\n    return 1\n")
    (tmp_path / "humangen/maths.py").write_text("# a comment\nk = 1\n")
    assert fingerprint_of(["humangen.training.run"], tmp_path) == fp
    (tmp_path / "humangen/maths.py").write_text("k = 2\n")
    changed = fingerprint_of(["humangen.training.run"], tmp_path)
    assert [m for m in fp if fp[m] != changed[m]] == ["humangen/maths.py"]


def test_the_real_trainings_fingerprint_their_code():
    pose, inb = modelstore.fingerprint("pose"), modelstore.fingerprint("inbetween")
    assert {"humangen/training/pose.py", "humangen/models/pose_ae.py", "humangen/datasets.py"} <= set(pose)
    assert not any(m.startswith(("humangen/io/", "humangen/retarget")) for m in {*pose, *inb})  # in `data`
    assert {"humangen/training/inbetween.py", "humangen/windows.py", "humangen/evaluation.py"} <= set(inb)
    assert "humangen/training/inbetween.py" not in pose  # a change to the in-betweener keeps the pose models
    assert "humangen/summaries.py" not in inb  # the report side of the evaluation: never what a training computes
    assert not any(m.startswith(("humangen/viz/", "humangen/pipeline/")) for m in {*pose, *inb})


def test_the_data_hash_covers_what_a_training_reads_and_not_where_it_lies():
    ds = load_dataset("cmu-walk")
    h = modelstore.data_hash(ds)
    assert h == modelstore.data_hash(load_dataset("cmu-walk", cache=False, progress=False))  # cache or files
    m = copy.deepcopy(ds)
    m._data_hash = None
    first = next(iter(m.motions.values()))
    first.source["path"] = "/elsewhere/" + str(first.source.get("path"))
    assert modelstore.data_hash(m) == h
    first.lrot[3, 2] = first.lrot[3, 2] @ first.lrot[3, 2]  # one rotation of one frame
    m._data_hash = None
    assert modelstore.data_hash(m) != h
    assert models.pose_material(ds, "vae", {"epochs": 1, "batch_size": 8, "lr": 1e-5}, 0)["data"] == h


def test_differences_name_what_changed():
    a = {"lr": 1e-4, "hp": {"max_tokens": 32, "w_rot": 0.5}, "code": {"humangen/windows.py": "1", "x.py": "2"}}
    b = {"lr": 2e-4, "hp": {"max_tokens": 48, "w_rot": 0.5}, "code": {"humangen/windows.py": "3", "x.py": "2"}}
    assert differences(a, b) == ["code of humangen/windows.py", "hp.max_tokens 32 -> 48", "lr 0.0001 -> 0.0002"]
    assert differences(a, a) == []


def test_the_inbetweeners_material_resolves_the_code_defaults():
    from humangen.training.inbetween import ARCH, DEFAULTS

    ds = load_dataset("cmu-walk")
    hp = {"steps": 3, "batch_size": 2, "lr": 1e-3, "threads": 2, "val_subjects": [], "arch": {"d_model": 32}}
    m = models.inbetween_material(ds, hp, 0)
    assert m["arch"] == {**ARCH, "d_model": 32} and m["hp"] == DEFAULTS
    assert m["max_gap"] == 128 and m["context"] == 10 and "threads" not in m and m["code"]
    # a default written out in the profile is the same request as the default left to the code
    assert models.inbetween_material(ds, {**hp, "max_gap": 128, "hp": {"max_tokens": DEFAULTS["max_tokens"]}}, 0) == m


# --- the store ---------------------------------------------------------------------------------------------------


def _small(tmp_path):
    root = tmp_path / "data"
    root.mkdir()
    for t in ("02_01", "08_01"):
        shutil.copy(paths.DATA / "cmu-walk" / t[:2] / f"{t}.bvh", root / f"{t}.bvh")
    return load_dataset("bvh-folder", cache=False, root=root, test="08_*", drop_first_frame=True,
                        joints=["Hips", "LeftUpLeg", "RightUpLeg", "Spine"])


@pytest.fixture(scope="module")
def stored(tmp_path_factory):
    """One smoke-sized pose model trained with a store: (dataset, store folder, the checkpoint training returned)."""
    tmp = tmp_path_factory.mktemp("store")
    ds = _small(tmp)
    ck = models.pose_checkpoint(ds, "ae_large", HP, tmp / "models", seed=0, progress=False, store=tmp / "store")
    return ds, tmp / "store", ck, tmp


def _no_training(monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("trained, though the store holds the model")

    monkeypatch.setattr(models, "_trainers", lambda: (refuse, refuse))


def test_a_stored_model_is_loaded_not_trained_and_fills_the_same(stored, tmp_path, monkeypatch):
    ds, store, ck, _ = stored
    _no_training(monkeypatch)
    # another clone: no build folder, only the committed store
    loaded = models.pose_checkpoint(ds, "ae_large", HP, tmp_path / "fresh", seed=0, progress=False, store=store)
    assert not (tmp_path / "fresh").exists()
    assert "optimizer" not in loaded and "rng" not in loaded
    from humangen.fills import LatentFill

    rows = [evaluate(ds, {"m": LatentFill.from_checkpoint(c, name="m")}, gaps=[2, 8], stride_scale=4.0,
                     with_l2p=False) for c in (ck, loaded)]
    assert len(rows[0]) > 0
    pd.testing.assert_frame_equal(rows[0], rows[1])  # the same tables from the stored model as from the trained one


def test_the_record_holds_the_provenance(stored):
    ds, store, _, _ = stored
    (rec,) = Store(store).records()
    p = rec["provenance"]
    assert rec["name"] == "ae_large" and rec["material"]["dataset_key"] == ds.key and rec["material"]["code"]
    assert p["optimizer_steps"] > 0 and p["wall_s"] > 0 and p["threads"] == 1 and p["torch"] and p["machine"]
    assert rec["sha256"] and rec["bytes"] == (store / rec["file"]).stat().st_size


def _copy_store(stored, tmp_path):
    dst = tmp_path / "copy"
    shutil.copytree(stored[1], dst)
    (rec,) = Store(dst).records()
    return dst, rec


def test_a_changed_file_is_an_error_naming_it_never_retrained(stored, tmp_path, monkeypatch):
    ds = stored[0]
    dst, rec = _copy_store(stored, tmp_path)
    f = dst / rec["file"]
    f.write_bytes(f.read_bytes()[:-10] + b"0123456789")
    _no_training(monkeypatch)
    with pytest.raises(StoreError, match=rec["file"] + ".*SHA-256"):
        models.pose_checkpoint(ds, "ae_large", HP, tmp_path / "m", seed=0, progress=False, store=dst)
    f.unlink()
    with pytest.raises(StoreError, match=rec["file"] + ": missing"):
        models.pose_checkpoint(ds, "ae_large", HP, tmp_path / "m", seed=0, progress=False, store=dst)


def test_an_edited_record_is_an_error(stored, tmp_path):
    ds = stored[0]
    dst, rec = _copy_store(stored, tmp_path)
    path = rec.pop("_record")
    rec["material"]["lr"] = 5.0
    path.write_text(json.dumps(rec))
    with pytest.raises(StoreError, match="does not hash"):
        Store(dst).record("ae_large", models.pose_material(ds, "ae_large", HP, 0))


def test_a_stale_model_is_retrained_with_the_reason(stored, tmp_path, capsys):
    ds = stored[0]
    dst, _ = _copy_store(stored, tmp_path)
    models.pose_checkpoint(ds, "ae_large", {**HP, "lr": 2e-4}, tmp_path / "m", seed=0, progress=False, store=dst)
    out = capsys.readouterr().out
    assert "ae_large: training (stale:" in out and "lr 0.0001 -> 0.0002" in out
    assert len(Store(dst).records()) == 2  # the new one beside the old; neither overwrote the other


def test_retrain_trains_again_and_gives_the_same_weights(stored, tmp_path):
    ds, _, ck, _ = stored
    dst, rec = _copy_store(stored, tmp_path)
    again = models.pose_checkpoint(ds, "ae_large", HP, tmp_path / "m", seed=0, progress=False, store=dst,
                                   retrain=True)
    assert reproduce.compare_weights(ck["model"], again["model"])["equal"]  # same machine, same thread count
    (new,) = Store(dst).records()
    assert new["digest"] == rec["digest"] and new["provenance"]["date"] >= rec["provenance"]["date"]


def test_compare_tables_counts_the_moved_cells(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    pd.DataFrame({"gap": [1, 2], "ratio": [0.5, 0.75]}).to_csv(a / "t.csv", index=False)
    pd.DataFrame({"gap": [1, 2], "ratio": [0.5, 0.8]}).to_csv(b / "t.csv", index=False)
    pd.DataFrame({"x": [1]}).to_csv(a / "same.csv", index=False)
    pd.DataFrame({"x": [1]}).to_csv(b / "same.csv", index=False)
    r = reproduce.compare_tables(a, b)
    assert (r["files"], r["equal"], r["differ"], r["cells_moved"]) == (2, 1, 1, 1)
    assert r["largest"][0]["column"] == "ratio" and r["largest"][0]["abs_diff"] == pytest.approx(0.05)


# --- the committed store matches the code ------------------------------------------------------------------------


def test_the_paper_store_holds_every_model_of_the_current_code_and_data():
    """What CI checks: a change to what a training computes cannot land without its model retrained into
    reports/store/ (make report RETRAIN=<model>) and reports/ regenerated."""
    status = models.store_status(profiles.resolve("paper"))
    missing = [f"{s['target']}: {s['why']}" for s in status if s["stored"] is None]
    assert not missing, "the model store is not current:\n  " + "\n  ".join(missing)
    # issue 16's budget for the paper's own models (the pose models and the two shipped in-betweeners); what later
    # issues added (extra seeds, ablations and their seeds, the claims' sweeps) grows with their trainings, so each
    # stored file is bounded instead: weights, statistics and the training log, never an optimiser's moments (which
    # would double an in-betweener's 2.3 MB of weights)
    prof = profiles.resolve("paper")
    extra = set(profiles.seed_targets(prof)) | {profiles.mix_target(a) for a in profiles.mix_ablations(prof)}
    paper = [s for s in status if not s["target"].startswith("claims_") and s["target"] not in extra]
    size = sum(s["stored"]["bytes"] for s in paper)
    assert size < 30e6, f"the paper models take {size / 1e6:.1f} MB"
    for s in status:
        limit = 5e6 if s["target"].startswith("inbetween") else 3e6
        assert s["stored"]["bytes"] < limit, f"{s['stored']['file']}: {s['stored']['bytes'] / 1e6:.1f} MB"


def test_the_reproduction_record_compares_models_and_tables(stored, tmp_path, monkeypatch):
    monkeypatch.setattr(paths, "BUILD", tmp_path / "build")  # the snapshot goes under build/
    dst, rec = _copy_store(stored, tmp_path)
    out = tmp_path / "out"
    (out / "tables").mkdir(parents=True)
    pd.DataFrame({"gap": [1], "ratio": [0.5]}).to_csv(out / "tables" / "t.csv", index=False)
    prof = {"name": "test", "store": str(dst)}
    before = reproduce.snapshot(prof, out)
    pd.DataFrame({"gap": [1], "ratio": [0.6]}).to_csv(out / "tables" / "t.csv", index=False)  # the run moved it
    path = reproduce.compare(before, prof, out, wall_s=12.0)
    record = json.loads(path.read_text())
    (m,) = record["models"]
    assert m["model"] == "ae_large" and m["equal"] and m["compared"] == "same inputs"
    assert record["tables"]["cells_moved"] == 1 and record["wall_s"] == 12.0
    md = path.with_suffix(".md").read_text()
    assert "| ae_large | same inputs | bit-equal |" in md and "| t.csv | 0 | ratio | 0.5 | 0.6 |" in md
