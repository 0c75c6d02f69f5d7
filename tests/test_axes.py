"""The up axis comes from the data: a motion and the same motion turned to Z-up give the same metrics and fills."""
from dataclasses import replace

import numpy as np
import pytest

from humangen import metrics as M
from humangen import paths
from humangen.fills import InbetweenFill, fill_hold, fill_lerp, fill_slerp
from humangen.motion import Motion
from humangen import rotations as rot
from humangen.rotations import axis_angle_to_matrix

R_X90 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # +90 deg about X: Y-up becomes Z-up
GAPS = [(20, 53), (70, 79), (100, 110)]


def z_up(m: Motion) -> Motion:
    """The same motion in a Z-up world: the root's rotation and position turned, up_axis set."""
    out = m.copy()
    out.lrot[:, 0] = R_X90 @ m.lrot[:, 0]
    out.root_pos = m.root_pos @ R_X90.T
    return replace(out, up_axis=2)


def turned_back(m: Motion) -> Motion:
    out = m.copy()
    out.lrot[:, 0] = R_X90.T @ m.lrot[:, 0]
    out.root_pos = m.root_pos @ R_X90
    return replace(out, up_axis=1)


@pytest.fixture(scope="module")
def pair(cmu):
    ref = cmu.motions["08_01"][:160]
    pred = fill_slerp(ref, GAPS, root="lerp")
    return ref, pred


def test_facing_rotation_is_y_up_and_faces_the_target():
    rng = np.random.default_rng(0)
    r = axis_angle_to_matrix(rng.normal(size=(20, 3)))
    for up, target in [(1, 2), (1, 0), (2, 2), (2, 0), (0, 2)]:
        f = rot.facing_rotation(r, up, 2, target_axis=target)
        np.testing.assert_allclose(f @ np.swapaxes(f, -1, -2), np.broadcast_to(np.eye(3), f.shape), atol=1e-12)
        np.testing.assert_allclose(f @ np.eye(3)[up], np.broadcast_to([0, 1, 0], (20, 3)), atol=1e-12)
        fwd = (f @ r)[..., :, 2]  # the root's forward axis in the canonical frame
        fwd[:, 1] = 0
        np.testing.assert_allclose(fwd / np.linalg.norm(fwd, axis=-1, keepdims=True),
                                   np.broadcast_to(np.eye(3)[target], (20, 3)), atol=1e-9)
    with pytest.raises(ValueError, match="horizontal"):
        rot.facing_rotation(r, 1, 2, target_axis=1)


def test_metrics_do_not_depend_on_the_up_axis(cmu, pair):
    ref, pred = pair
    gap = np.arange(21, 53)
    feet = cmu.spec.feet
    train = [cmu.motions[t][:300] for t in cmu.train_ids[:3]]
    stats = M.position_stats(train, joints=cmu.joint_idx())
    stats_z = M.position_stats([z_up(t) for t in train], joints=cmu.joint_idx())
    np.testing.assert_allclose(stats_z[0], stats[0], atol=1e-9)  # canonical frames are Y-up for both
    values = {}
    for name, (p, r, st) in {"y": (pred, ref, stats), "z": (z_up(pred), z_up(ref), stats_z)}.items():
        values[name] = [M.joint_position_error_cm(p, r, gap), M.global_rotation_error_deg(p, r, gap),
                        M.l2q(p, r, gap), M.l2p(p, r, gap, st, joints=cmu.joint_idx()), M.npss(p, r, gap),
                        M.foot_skate(p, feet, gap), M.foot_skate(p, feet, gap, floor=M.foot_floor(r, feet)),
                        M.pop(p, r, 21, 53)]
    np.testing.assert_allclose(values["z"], values["y"], rtol=1e-9, atol=1e-9)
    # the axis matters: scoring the Z-up motion as if it were Y-up gives another foot skate
    zp = z_up(pred)
    assert M.foot_skate(zp, feet, gap, up_axis=1) != pytest.approx(values["y"][5])


@pytest.mark.parametrize("fill", [fill_hold, fill_lerp, fill_slerp])
def test_interpolation_fills_turn_with_the_motion(pair, fill):
    ref, _ = pair
    a = fill(ref, GAPS, root="lerp")
    b = turned_back(fill(z_up(ref), GAPS, root="lerp"))
    np.testing.assert_allclose(b.lrot, a.lrot, atol=1e-12)
    np.testing.assert_allclose(b.root_pos, a.root_pos, atol=1e-9)


def test_inbetweener_fill_turns_with_the_motion(pair):
    ckpt = paths.REPORTS / "models" / "inbetween.pt"
    if not ckpt.exists():
        pytest.skip("no committed in-betweener")
    ref, _ = pair
    for context in (1, 10):
        fill = InbetweenFill.from_checkpoint(ckpt, context=context)
        a = fill(ref, GAPS, root="lerp")
        b = turned_back(fill(z_up(ref), GAPS, root="lerp"))
        assert not np.allclose(a.lrot, fill_slerp(ref, GAPS).lrot, atol=1e-6)  # the model does change the gaps
        np.testing.assert_allclose(b.lrot, a.lrot, atol=1e-6)
        np.testing.assert_allclose(b.root_pos, a.root_pos, atol=1e-6)
