"""Stored evaluation rows (pipeline.rowcache): the same rows as a fresh evaluation, bit for bit and in the same
order; read back without filling anything; another input is another entry; a damaged file is an error."""
import pandas as pd
import pytest

from humangen import evaluation as E
from humangen.datasets import load_dataset
from humangen.fills import fill_hold, fill_slerp
from humangen.pipeline import claims, modelstore, rowcache

GAPS = [4, 16]


@pytest.fixture(scope="module")
def ds():
    return load_dataset("cmu-walk")


def _methods(ds):
    return {"hold": fill_hold, "SLERP": fill_slerp, "PCA 4": claims.pca_fill(ds, 4)}


def test_stored_rows_are_the_evaluations_own(ds, tmp_path, monkeypatch):
    methods = _methods(ds)
    fresh = E.evaluate(ds, methods, GAPS, protocol="context", stride_scale=8.0)
    first = rowcache.evaluate(ds, methods, GAPS, "context", 8.0, store=tmp_path)
    pd.testing.assert_frame_equal(first, fresh, check_exact=True)
    assert len(list((tmp_path / "rows").glob("*.csv.gz"))) == 3

    def nothing(*a, **k):
        raise AssertionError("a stored method was evaluated again")

    monkeypatch.setattr(E, "evaluate", nothing)
    again = rowcache.evaluate(ds, methods, GAPS, "context", 8.0, store=tmp_path)
    pd.testing.assert_frame_equal(again, fresh, check_exact=True)
    # a subset in another order: the rows of evaluate's own order for that call
    two = rowcache.evaluate(ds, {"SLERP": fill_slerp, "hold": fill_hold}, GAPS, "context", 8.0, store=tmp_path)
    monkeypatch.undo()
    pd.testing.assert_frame_equal(two, E.evaluate(ds, {"SLERP": fill_slerp, "hold": fill_hold}, GAPS,
                                                  protocol="context", stride_scale=8.0), check_exact=True)


def test_another_input_is_another_entry_and_a_damaged_one_an_error(ds, tmp_path):
    base = rowcache.material(ds, "SLERP", fill_slerp, GAPS, "keyframes", 8.0)
    for other in (rowcache.material(ds, "SLERP", fill_slerp, [4], "keyframes", 8.0),
                  rowcache.material(ds, "SLERP", fill_slerp, GAPS, "context", 8.0),
                  rowcache.material(ds, "SLERP", fill_hold, GAPS, "keyframes", 8.0),
                  rowcache.material(ds, "SLERP", fill_slerp, GAPS, "keyframes", 4.0),
                  rowcache.material(claims.with_all_statistics(ds), "SLERP", fill_slerp, GAPS, "keyframes", 8.0)):
        assert modelstore.digest(other) != modelstore.digest(base)
    pca4, pca8 = claims.pca_fill(ds, 4), claims.pca_fill(ds, 8)
    assert rowcache.fill_key(pca4) != rowcache.fill_key(pca8)  # other weights
    assert rowcache.fill_key(object()) is None  # an unknown fill: always computed
    assert {"humangen/evaluation.py", "humangen/fills.py", "humangen/metrics.py", "humangen/retarget.py"} <= \
        set(base["code"])
    rowcache.evaluate(ds, {"SLERP": fill_slerp}, GAPS, "keyframes", 8.0, store=tmp_path)
    f = next((tmp_path / "rows").glob("*.csv.gz"))
    f.write_bytes(f.read_bytes()[:-8] + b"damaged!")
    with pytest.raises(modelstore.StoreError, match="do not verify"):
        rowcache.evaluate(ds, {"SLERP": fill_slerp}, GAPS, "keyframes", 8.0, store=tmp_path)


def test_whole_seconds_come_back_as_the_floats_they_were(ds, tmp_path):
    """A gap of exactly one second: its gap_s is 1.0 in every row, which the CSV writes as 1; read back it must stay
    a float, or a table of it prints otherwise than a computed one."""
    fps = ds.motions[ds.test_ids[0]].fps
    gap = int(fps)
    fresh = E.evaluate(ds, {"hold": fill_hold}, [gap], protocol="keyframes", stride_scale=4.0)
    assert (fresh.gap_s == 1.0).all() and fresh.gap_s.dtype == float
    rowcache.evaluate(ds, {"hold": fill_hold}, [gap], "keyframes", 4.0, store=tmp_path)
    again = rowcache.evaluate(ds, {"hold": fill_hold}, [gap], "keyframes", 4.0, store=tmp_path)
    pd.testing.assert_frame_equal(again, fresh, check_exact=True)
