"""Property-based fuzzing of the readers on real inputs, mutated: every example either loads as a valid Motion or
raises the reader's own error (BVHError, AMASSError, ASFAMCError); never another exception, never a hang.

Budget: HUMANGEN_FUZZ_EXAMPLES examples in all (default 2,000, about what CI can spend), shared out by SHARE;
derandomised, so CI runs the same examples every time. `make fuzz` runs 50,000. A bug found here is fixed in the
reader and keeps a plain regression test in test_bvh / test_amass / test_asfamc.
"""
from __future__ import annotations

import os
import tempfile
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import fuzz_inputs as fz
from humangen.io.amass import AMASSError, read_amass
from humangen.io.asfamc import ASFAMCError, read_asfamc
from humangen.io.bvh import BVHError, parse_bvh, read_bvh, write_bvh

TOTAL = int(os.environ.get("HUMANGEN_FUZZ_EXAMPLES", "2000"))
SHARE = {"bvh_cmu": 0.2, "bvh_small": 0.3, "amass_motion": 0.25, "amass_model": 0.1, "asfamc": 0.15}
# Examples take 2-30 ms; the deadline is the hang guard, with room for a busy machine.
settings.register_profile("humangen-fuzz", derandomize=True, database=None, deadline=timedelta(milliseconds=500),
                          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
                          print_blob=False)
FUZZ = settings.get_profile("humangen-fuzz")


def budget(name: str):
    return settings(FUZZ, max_examples=max(1, round(TOTAL * SHARE[name])))


@pytest.fixture(scope="module")
def work():
    with tempfile.TemporaryDirectory(prefix="humangen-fuzz-") as d:
        yield Path(d)


# The folder of body models a motion's gender picks from: one tiny model per allowed gender.
@pytest.fixture(scope="module")
def models(work):
    for g in ("male", "female", "neutral"):
        (work / "smplh" / g).mkdir(parents=True)
        np.savez(work / "smplh" / g / "model.npz", **fz.body_model_arrays())
    return work / "smplh"


def _reason(e: Exception) -> str:
    """The message without the file and line, cut to its first words: a statistics bucket per kind of error."""
    msg = str(e).split(": ", 1)[-1]
    return " ".join(w for w in msg.split()[:4] if not any(c.isdigit() for c in w))


def _bvh_outcome(path: Path, text: bytes) -> None:
    try:
        m = read_bvh(fz.write(path, text))
    except BVHError as e:
        return event(f"refused: {_reason(e)}")
    event("loaded")
    fz.assert_valid_motion(m)
    # What loads must also write and read back (or be refused by the writer with the same error class).
    try:
        write_bvh(m, path.with_suffix(".out.bvh"))
    except BVHError:
        return
    m2 = read_bvh(path.with_suffix(".out.bvh"))
    assert m2.lrot.shape == m.lrot.shape and m2.skeleton.names == m.skeleton.names


CMU = fz.cmu_head(20)
SMALL = fz.SMALL_BVH.encode()


def test_unmutated_inputs_load():
    """The fuzzers' seeds are valid files: a mutation that breaks nothing must load."""
    fz.assert_valid_motion(parse_bvh(CMU.decode()))
    m = parse_bvh(fz.SMALL_BVH)
    fz.assert_valid_motion(m)
    assert m.joint_trans is not None and len(m.skeleton.end_sites) == 2


# Writing back a loaded motion converts rotations to Euler angles; at +-90 degrees scipy warns, rightly.
GIMBAL = pytest.mark.filterwarnings("ignore:Gimbal lock detected:UserWarning")


@GIMBAL
@budget("bvh_cmu")
@given(ops=fz.text_ops())
def test_fuzz_bvh_cmu(work, ops):
    _bvh_outcome(work / "cmu.bvh", fz.apply_text_ops(CMU, ops))


@GIMBAL
@budget("bvh_small")
@given(ops=fz.text_ops(), crlf=st.booleans(), bom=st.booleans())
def test_fuzz_bvh_small(work, ops, crlf, bom):
    text = SMALL.replace(b"\n", b"\r\n") if crlf else SMALL
    _bvh_outcome(work / "small.bvh", (b"\xef\xbb\xbf" if bom else b"") + fz.apply_text_ops(text, ops))


def _amass_outcome(path: Path, **kw) -> None:
    try:
        m = read_amass(path, **kw)
    except AMASSError as e:
        return event(f"refused: {_reason(e)}")
    event("loaded")
    fz.assert_valid_motion(m)


@budget("amass_motion")
@given(arrays=fz.array_ops(), raw=fz.byte_ops(), compressed=st.booleans(), with_model=st.booleans())
def test_fuzz_amass_motion(work, models, arrays, raw, compressed, with_model):
    d = fz.apply_array_ops(fz.amass_arrays(), arrays)
    data = fz.apply_byte_ops(fz.npz_bytes(d, compressed), raw)
    _amass_outcome(fz.write(work / "m_poses.npz", data), body_model=models if with_model else None)


@budget("amass_model")
@given(arrays=fz.array_ops(), raw=fz.byte_ops(), compressed=st.booleans())
def test_fuzz_amass_body_model(work, arrays, raw, compressed):
    motion = work / "plain_poses.npz"
    if not motion.exists():
        fz.write(motion, fz.npz_bytes(fz.amass_arrays(), False))
    d = fz.apply_array_ops(fz.body_model_arrays(), arrays)
    model = fz.write(work / "model.npz", fz.apply_byte_ops(fz.npz_bytes(d, compressed), raw))
    _amass_outcome(motion, body_model=model)


ASF_BYTES = fz.ASF.read_bytes()
AMC_BYTES = fz.amc_head(12)


@budget("asfamc")
@given(ops=fz.text_ops(), target=st.sampled_from(["asf", "amc"]))
def test_fuzz_asfamc(work, ops, target):
    asf = fz.apply_text_ops(ASF_BYTES, ops) if target == "asf" else ASF_BYTES
    amc = fz.apply_text_ops(AMC_BYTES, ops) if target == "amc" else AMC_BYTES
    try:
        m = read_asfamc(fz.write(work / "s.asf", asf), fz.write(work / "s.amc", amc))
    except ASFAMCError as e:
        return event(f"refused: {_reason(e)}")
    event("loaded")
    fz.assert_valid_motion(m)
