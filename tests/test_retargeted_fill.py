"""fills.RetargetedFill: a fill on one body used on another skeleton (CMU, Bandai Namco), and motion.bridge_unknown.

The inner fill here is SLERP on the shared body, so what is tested is the plumbing (retarget there, fill, back,
splice), not a model."""
import numpy as np
import pytest

from humangen import retarget as rt
from humangen.fills import RetargetedFill, fill_slerp
from humangen.io.bvh import read_bvh
from humangen.motion import bridge_unknown
from humangen.paths import DATA

CMU_FILE = DATA / "cmu-walk" / "08" / "08_01.bvh"
BANDAI_FILE = DATA / "bandai-walk-1" / "dataset-1_walk-left_sad_001.bvh"


def slerp_on(skeleton):
    calls = []

    def fill(motion, gaps, root="lerp"):
        calls.append(motion.skeleton.signature())
        return fill_slerp(motion, gaps, root=root)

    return fill, calls


@pytest.mark.parametrize("path, unit_cm, gap", [(CMU_FILE, 5.644, (120, 160)), (BANDAI_FILE, 1.0, (30, 40))])
def test_known_frames_are_the_inputs_and_the_gap_is_filled_on_the_shared_body(path, unit_cm, gap):
    m = read_bvh(path, unit_cm=unit_cm)[1:]
    inner, calls = slerp_on(rt.shared_body())
    out = RetargetedFill(inner, rt.shared_body())(m, [gap])
    assert calls == [rt.shared_body().signature()]  # the inner fill saw the shared body, not the file's skeleton
    a, b = gap
    keep = np.r_[0:a + 1, b:m.n_frames]
    assert np.array_equal(out.lrot[keep], m.lrot[keep]) and np.array_equal(out.root_pos[keep], m.root_pos[keep])
    if m.joint_trans is not None:
        assert np.array_equal(out.joint_trans[keep], m.joint_trans[keep])
    # SLERP on the shared body and back is close to SLERP on the file's own skeleton: the two SLERP local
    # rotations in differently aligned joint frames, and the joints the shared body lacks (Bandai's clavicles,
    # CMU's fingers) are SLERPed on the file's own skeleton (measured: below 1e-3 cm for CMU, 0.09 cm for Bandai
    # over these gaps); tolerance 1 cm, against gaps over which the body's
    # centre moves 52 and 13 cm, so a trajectory in the wrong place (Bandai's rides on its Hips translation) fails
    direct = fill_slerp(m, [gap], root="lerp")
    unit = m.skeleton.unit_cm
    err = np.linalg.norm(out.positions()[a + 1:b] - direct.positions()[a + 1:b], axis=-1).max() * unit
    moved = np.linalg.norm(m.positions()[b].mean(0) - m.positions()[a].mean(0)) * unit  # the body's centre
    assert err < 1.0 and moved > 10.0


def test_a_motion_on_the_models_body_goes_straight_to_the_fill():
    m = rt.to_shared(read_bvh(BANDAI_FILE, unit_cm=1.0))
    inner, calls = slerp_on(rt.shared_body())
    out = RetargetedFill(inner, rt.shared_body())(m, [(30, 40)])
    assert np.array_equal(out.lrot, fill_slerp(m, [(30, 40)], root="lerp").lrot) and len(calls) == 1


def test_an_unknown_skeleton_is_refused_with_the_supported_ones():
    from test_bvh import SIX

    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "six.bvh"
        p.write_text(SIX)
        m = read_bvh(p)
    inner, _ = slerp_on(rt.shared_body())
    with pytest.raises(rt.RetargetError, match="Supported skeletons"):
        RetargetedFill(inner, rt.shared_body())(m, [(0, m.n_frames - 1)])


def test_bridge_unknown_reads_only_known_frames():
    m = read_bvh(CMU_FILE, unit_cm=5.644)[1:200]
    seen = m.copy()
    seen.lrot[50:80], seen.root_pos[50:80] = np.nan, np.nan
    seen.lrot[:10], seen.root_pos[:10] = np.nan, np.nan
    out = bridge_unknown(seen)
    assert np.isfinite(out.lrot).all() and np.isfinite(out.root_pos).all()
    np.testing.assert_array_equal(out.lrot[10:50], m.lrot[10:50])  # known frames untouched
    np.testing.assert_allclose(out.lrot[50:80], fill_slerp(m, [(49, 80)]).lrot[50:80], atol=1e-9)  # SLERP between
    np.testing.assert_allclose(out.lrot[:10], np.broadcast_to(m.lrot[10], out.lrot[:10].shape), atol=1e-12)  # held
    everything = m.copy()
    everything.lrot[:] = np.nan
    with pytest.raises(ValueError, match="no known frame"):
        bridge_unknown(everything)
