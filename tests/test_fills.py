import numpy as np
import pytest
import torch

from humangen import rotations as rot
from humangen.features import Normalizer
from humangen.fills import LatentFill, fill_hold, fill_lerp, fill_slerp, gap_frames, keyframe_gaps
from humangen.metrics import report_mse


def test_keyframe_schedule_matches_the_report():
    assert keyframe_gaps(10, 4) == [(0, 4), (4, 8)]  # frame 9 after the last keyframe stays as it is
    assert keyframe_gaps(5, 1) == [(0, 1), (1, 2), (2, 3), (3, 4)]
    assert keyframe_gaps(5, 8) == []
    with pytest.raises(ValueError, match="step"):
        keyframe_gaps(10, 0)
    idx, a, b, t = gap_frames([(0, 4)])
    np.testing.assert_array_equal(idx, [1, 2, 3])
    np.testing.assert_allclose(t, [0.25, 0.5, 0.75])


@pytest.mark.parametrize("fill", [fill_slerp, fill_lerp, fill_hold])
def test_fills_touch_only_gap_frames(cmu, fill):
    m = cmu.motions["08_01"][:200]
    gaps = [(10, 30), (50, 51), (60, 100)]
    out = fill(m, gaps, root="lerp")
    inside = np.zeros(m.n_frames, bool)
    for a, b in gaps:
        inside[a + 1:b] = True
    np.testing.assert_array_equal(out.lrot[~inside], m.lrot[~inside])
    np.testing.assert_array_equal(out.root_pos[~inside], m.root_pos[~inside])
    assert not np.allclose(out.lrot[inside], m.lrot[inside])
    # every filled block is still a rotation
    r = out.lrot[inside]
    np.testing.assert_allclose(r @ np.swapaxes(r, -1, -2), np.broadcast_to(np.eye(3), r.shape), atol=1e-9)


def test_slerp_fill_is_per_joint_slerp_and_root_modes(cmu):
    m = cmu.motions["08_02"][:50]
    out = fill_slerp(m, [(0, 10)], root="lerp")
    np.testing.assert_allclose(out.lrot[4, 7], rot.slerp(m.lrot[0, 7], m.lrot[10, 7], [0.4])[0], atol=1e-10)
    np.testing.assert_allclose(out.root_pos[5], 0.5 * (m.root_pos[0] + m.root_pos[10]))
    true = fill_slerp(m, [(0, 10)], root="true")
    np.testing.assert_array_equal(true.root_pos, m.root_pos)
    with pytest.raises(ValueError, match="root"):
        fill_slerp(m, [(0, 10)], root="nope")
    with pytest.raises(ValueError, match="gap"):
        fill_slerp(m, [(0, 50)])


class _Identity(torch.nn.Module):
    """An 'autoencoder' whose code is the pose itself: latent lerp then equals lerp of the normalised features."""

    def encode(self, x):
        return x

    def decode(self, z):
        return z


def test_latent_fill_with_identity_model_equals_projected_lerp(cmu):
    m = cmu.motions["08_01"][:80]
    jidx = cmu.joint_idx(m)
    fill = LatentFill(model=_Identity(), normalizer=cmu.normalizer, joints=cmu.joints)
    gaps = keyframe_gaps(m.n_frames, 16)
    out = fill(m, gaps)
    lerp = fill_lerp(m, gaps)
    np.testing.assert_allclose(out.lrot[:, jidx], lerp.lrot[:, jidx], atol=1e-6)
    # joints the model does not see are SLERPed
    other = [j for j in range(m.skeleton.n_joints) if j not in jidx]
    np.testing.assert_allclose(out.lrot[:, other], fill_slerp(m, gaps).lrot[:, other], atol=1e-12)
    # autoencoding through the identity gives the motion back
    np.testing.assert_allclose(fill.autoencode(m).lrot, m.lrot, atol=1e-6)


def test_resample_keeps_the_frames_where_times_meet(cmu):
    from humangen.motion import resample

    m = cmu.motions["08_01"][:121]
    m30 = resample(m, 30.0)
    assert m30.fps == 30.0 and m30.n_frames == 31
    np.testing.assert_allclose(m30.lrot, m.lrot[::4], atol=1e-12)
    np.testing.assert_allclose(m30.root_pos, m.root_pos[::4], atol=1e-12)
    back = resample(m30, 120.0)
    assert back.n_frames == 121
    np.testing.assert_allclose(back.lrot[::4], m30.lrot, atol=1e-12)
    # between the kept frames: SLERP, so within the motion's own frame-to-frame change
    assert rot.geodesic_angle(back.lrot[2], m.lrot[2]).max() < rot.geodesic_angle(m.lrot[0], m.lrot[4]).max()
    m25 = resample(m, 25.0)  # a ratio that is not an integer
    assert m25.n_frames == 26 and np.isfinite(m25.lrot).all()
    with pytest.raises(ValueError, match="positive"):
        resample(m, 0.0)
