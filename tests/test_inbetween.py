"""The sequence in-betweening model: shapes, exact SLERP at init, no peeking / no NaN leaks, resumable training."""
from dataclasses import replace

import numpy as np
import pytest
import torch

from humangen import checkpoints
from humangen.evaluation import Window, visible
from humangen.fills import InbetweenFill, fill_slerp
from humangen.motion import mirror_motion
from humangen.skeleton import Skeleton, mirror_permutation
from humangen.training import train_inbetween
from humangen.training.inbetween import Sampler, _batch, _clips, _item, build_model, losses
from humangen.training.scaffold import CHECKPOINT
from humangen.windows import WindowItem, build_windows, n_features


def load_checkpoint(path):
    return checkpoints.load(path, "inbetween")


def fill_from(model, ck_or_cfg, context):
    """The fill of a model in memory (train_inbetween's return) with its checkpoint's config."""
    return InbetweenFill(model=model, config=ck_or_cfg.get("config", ck_or_cfg), context=context)

TINY = dict(batch_size=4, lr=3e-3, seed=0, max_gap=16, context=4, threads=1,
            arch={"d_model": 16, "n_layers": 1, "n_heads": 2, "d_ff": 32},
            # max_tokens 6: gaps longer than that go through the interpolated-token path
            hp={"stat_batches": 2, "scale_windows": 8, "warmup": 2, "max_tokens": 6})


@pytest.fixture(scope="module")
def small(cmu):
    """cmu-walk with two short training trials, so a tiny run sets up in a second."""
    from humangen.datasets import Dataset

    keep = {"02_01", "07_01", "08_01", "09_12"}
    spec = replace(cmu.spec, trials=[t for t in cmu.spec.trials if t.id in keep])
    return Dataset(spec=spec, motions={k: v for k, v in cmu.motions.items() if k in keep},
                   normalizer=cmu.normalizer, rep=cmu.rep)


@pytest.fixture(scope="module")
def trained(small, tmp_path_factory):
    out = tmp_path_factory.mktemp("ib_trained")
    model, hist = train_inbetween(small, out_dir=out, steps=40, **TINY)
    return model, hist, out


def test_shapes(small, trained):
    model, _, out = trained
    cfg = load_checkpoint(out / CHECKPOINT)["config"]
    m = small.motions["08_01"]
    items = []
    for g in (3, 7):
        s, e = 20 - 3, 20 + g + 2
        kn = np.zeros(e - s, dtype=bool)
        kn[:4] = kn[-1] = True
        items.append(WindowItem(lrot=m.lrot[s:e], root=m.root_pos[s:e], known=kn, g=g, offsets=m.skeleton.offsets))
    b = build_windows(items, joint_idx=cfg["joint_idx"], parents=cfg["skeleton"]["parents"], context=4, fps=120.0,
                      up_axis=1, forward_axis=cfg["forward_axis"], max_tokens=5)
    k = len(cfg["joint_idx"])
    assert b.x.shape == (2, 4 + 5 + 1, n_features(k))  # the 7-frame gap is seen through 5 tokens
    assert b.pad[0, 4 + 3 + 1:].all() and not b.pad[1].any()
    assert b.gap.sum(1).tolist() == [3, 5]
    assert b.frame[0, :8].tolist() == list(range(8)) and b.frame[1, -1] == 4 + 7
    raw = model(b)
    assert raw.shape == (2, 10, k * 6 + 4)
    drot, droot, alpha = model.residual(raw, b.env, b.g)
    assert alpha.shape == (2, 10)
    assert drot.shape == (2, 10, k, 3, 3) and droot.shape == (2, 10, 3)
    # the residual vanishes where the envelope does: known frames and padding
    known = ~b.gap
    assert torch.equal(drot[torch.as_tensor(known)], torch.eye(3).expand(int(known.sum()), k, 3, 3))
    assert (droot[torch.as_tensor(known)] == 0).all()


def test_zero_init_is_exactly_slerp(small, tmp_path):
    model, _ = train_inbetween(small, out_dir=tmp_path, steps=0, **TINY)
    fill = fill_from(model, load_checkpoint(tmp_path / CHECKPOINT), context=4)
    m = small.motions["08_01"]
    gaps = [(10, 14), (30, 47), (60, 61), (100, 101 + 16)]
    got, ref = fill(m, gaps, root="lerp"), fill_slerp(m, gaps, root="lerp")
    assert np.array_equal(got.lrot, ref.lrot) and np.array_equal(got.root_pos, ref.root_pos)


def test_trained_changes_gap_only_and_reads_only_allowed_frames(small, trained):
    _, _, out = trained
    m = small.motions["09_12"]
    for ctx in (1, 4):
        fill = InbetweenFill.from_checkpoint(out / CHECKPOINT, context=ctx)
        w = Window("09_12", a=200, b=213, context=ctx)
        seen = visible(m, w)  # everything but frames a-ctx+1 .. a and b is NaN
        a, b = fill(seen, [w.gap]), fill(m, [w.gap])
        gap = slice(w.a + 1, w.b)
        assert np.isfinite(a.lrot[gap]).all() and np.isfinite(a.root_pos[gap]).all()
        assert np.array_equal(a.lrot[gap], b.lrot[gap]) and np.array_equal(a.root_pos[gap], b.root_pos[gap])
        # outside the gap the output is the input, untouched
        assert np.array_equal(b.lrot[:w.a + 1], m.lrot[:w.a + 1]) and np.array_equal(b.lrot[w.b:], m.lrot[w.b:])
        assert not np.array_equal(b.lrot[gap], fill_slerp(m, [w.gap]).lrot[gap])  # it learned something
    # a context-4 model under the keyframes protocol: the NaN context frames count as unknown
    full = InbetweenFill.from_checkpoint(out / CHECKPOINT, context=4)
    kf = Window("09_12", a=200, b=213, context=1)
    one = InbetweenFill.from_checkpoint(out / CHECKPOINT, context=1)
    assert np.array_equal(full(visible(m, kf), [kf.gap]).lrot, one(visible(m, kf), [kf.gap]).lrot, equal_nan=True)


def test_resume_equals_uninterrupted(small, tmp_path):
    cfg = dict(TINY, steps=5, checkpoint_every=2)
    ref_model, ref_hist = train_inbetween(small, out_dir=tmp_path / "a", **cfg)
    # interrupted after the first step (time limit), then rerun to the end
    m1, h1 = train_inbetween(small, out_dir=tmp_path / "b", time_limit_s=0.0, **cfg)
    assert len(h1) == 1 and load_checkpoint(tmp_path / "b" / CHECKPOINT)["step"] == 1
    model, hist = train_inbetween(small, out_dir=tmp_path / "b", **cfg)
    for (k, v), (k2, v2) in zip(ref_model.state_dict().items(), model.state_dict().items()):
        assert k == k2 and torch.equal(v, v2), k
    assert np.array_equal(ref_hist["loss"].to_numpy(), hist["loss"].to_numpy())
    ck = load_checkpoint(tmp_path / "b" / CHECKPOINT)
    assert ck["step"] == 5 and len(ck["history"]["loss"]) == 5
    # a checkpoint of another run is refused, not silently continued
    with pytest.raises(ValueError, match="another run"):
        train_inbetween(small, out_dir=tmp_path / "b", **dict(cfg, lr=1e-2))


def test_checkpoint_is_plain(trained):
    _, hist, out = trained
    ck = torch.load(out / CHECKPOINT, map_location="cpu", weights_only=True)
    assert {"model", "optimizer", "config", "stats", "step", "history"} <= set(ck)
    assert ck["step"] == 40 and list(ck["stats"]["feat_mean"].shape) == [n_features(21)]
    assert (out / "history.csv").exists() and len(hist) == 40


def test_smoke_training_reduces_loss(small, trained):
    model, _, out = trained
    cfg = load_checkpoint(out / CHECKPOINT)["config"]

    clips = _clips(small, cfg["train_ids"], None, 0, 0)
    sampler = Sampler(clips, max_gap=16, context=4, hp=cfg["hp"])
    batch = _batch(sampler.draw(torch.Generator().manual_seed(1), 64, (8, 16)), cfg)
    untrained = build_model(cfg)
    untrained.load_state_dict({**model.state_dict(), **{k: torch.zeros_like(v) for k, v in
                                                        model.state_dict().items() if k.startswith("net.head")}})
    with torch.no_grad():
        before, after = losses(untrained, batch, cfg)["pos_cm"], losses(model, batch, cfg)["pos_cm"]
    assert after < 0.9 * before


def test_wrong_skeleton_is_a_clear_error(small, trained):
    _, _, out = trained
    fill = InbetweenFill.from_checkpoint(out / CHECKPOINT)
    m = small.motions["08_01"]
    sk = m.skeleton
    renamed = replace(m, skeleton=Skeleton(names=["Root"] + sk.names[1:], parents=sk.parents, offsets=sk.offsets))
    with pytest.raises(ValueError, match="not the one the model was trained on"):
        fill(renamed, [(10, 20)])
    keep = list(range(sk.n_joints - 1))
    fewer = replace(m, lrot=m.lrot[:, keep], skeleton=Skeleton(names=sk.names[:-1], parents=sk.parents[:-1],
                                                                offsets=sk.offsets[:-1]))
    with pytest.raises(ValueError, match="30 joints"):
        fill(fewer, [(10, 20)])


def test_mirror_is_an_involution(small):
    m = small.motions["07_01"]
    perm = mirror_permutation(m.skeleton.names)
    assert perm is not None and [perm[p] for p in perm] == list(range(len(perm)))
    assert m.skeleton.names[perm[m.skeleton.names.index("LeftFoot")]] == "RightFoot"
    l1, r1, _ = mirror_motion(m.lrot, m.root_pos, None, perm, 0, 0)
    l2, r2, _ = mirror_motion(l1, r1, None, perm, 0, 0)
    assert np.allclose(l2, m.lrot) and np.allclose(r2, m.root_pos)
    assert np.allclose(np.linalg.det(l1), 1.0)


@pytest.mark.parametrize("feet_root", [False, True])
def test_fill_matches_the_training_path(small, trained, tmp_path, feet_root):
    """The fill (world frame, tokens interpolated to every frame) equals the canonical prediction the loss saw."""
    from humangen.models.inbetween import predict_canonical
    from humangen.windows import token_frames

    model, _, out = trained
    if feet_root:
        cfg_ = dict(TINY, hp={**TINY["hp"], "feet_root": True})
        model, _ = train_inbetween(small, out_dir=tmp_path, steps=10, **cfg_)
        out = tmp_path
    cfg = load_checkpoint(out / CHECKPOINT)["config"]
    m = small.motions["08_01"]
    c = cfg["context"]
    clip = _clips(small, ["08_01"], None, 0, 0)[0]
    for g in (5, 13):  # all frames are tokens / only 6 of 13 are
        a = 40
        item = _item(clip, a, g, c, c)
        b = _batch([item], cfg)
        with torch.no_grad():
            lrot, root, _ = predict_canonical(model, b, cfg, calibrated=True)
        got = fill_from(model, cfg, context=c)(m, [(a, a + g + 1)])
        tok = token_frames(c, g, cfg["max_tokens"])
        gap_tok = tok[(tok >= c) & (tok < c + g)]
        frames = a - c + 1 + gap_tok
        yaw = torch.as_tensor(b.yaw[0], dtype=torch.float32)
        world_root = root[0, :len(tok)][np.isin(tok, gap_tok)] @ yaw + torch.as_tensor(b.origin[0], dtype=torch.float32)
        world_hips = yaw.T @ lrot[0, :len(tok)][np.isin(tok, gap_tok)][:, 0]
        assert np.allclose(got.root_pos[frames], world_root.numpy(), atol=1e-4)
        assert np.allclose(got.lrot[frames, 0], world_hips.numpy(), atol=1e-5)
        assert np.allclose(got.lrot[frames, 3], lrot[0, :len(tok)][np.isin(tok, gap_tok)][:, 3].numpy(), atol=1e-5)


def test_calibration_on_held_out_trials(small, tmp_path):
    # the held-out trial cut short: validation and calibration run the evaluation engine over it 2 x (2 + 11) times
    short = replace(small, motions={**small.motions, "07_01": small.motions["07_01"][:160]})
    model, hist = train_inbetween(short, out_dir=tmp_path, steps=8, val_ids=["07_01"], **TINY)
    ck = load_checkpoint(tmp_path / CHECKPOINT)
    cal = ck["config"]["calibration"]
    assert ck["config"]["train_ids"] == ["02_01"] and cal["val_ids"] == ["07_01"]
    assert model.shrink.shape == (2, len(cal["gaps"])) and (model.shrink >= 0).all() and (model.shrink <= 1.25).all()
    # validated at the last step on the held-out trial: model / SLERP per protocol and gap, and their mean
    assert {"val_ratio", "val_keyframes_g1", "val_context_g16"} <= set(hist.columns)
    assert np.isfinite(hist["val_ratio"].iloc[-1]) and hist["val_ratio"].iloc[:-1].isna().all()
    # a factor other than 0 only where it beat SLERP by the margin
    for row in ("keyframes", "context"):
        for sh, gain in zip(cal[f"shrink_{row}"], cal[f"val_ratio_{row}"]):
            assert (sh == 0 and gain == 1) or gain < 0.99
    # the on/off gate, refitted on the same held-out trial: factors 0 or 1 only, 1 only where the raw correction
    # beat SLERP by the margin; the checkpoint it came from is left as it was
    from humangen.pipeline.models import gated_checkpoint

    before = {k: v.clone() for k, v in ck["model"].items()}
    gated = gated_checkpoint(ck, short)
    gcal = gated["config"]["calibration"]
    assert gcal["grid"] == [0.0, 1.0] and gcal["val_ids"] == ["07_01"] and cal["grid"][-1] == 1.25
    assert set(gcal["shrink_keyframes"] + gcal["shrink_context"]) <= {0.0, 1.0}
    for row in ("keyframes", "context"):
        for sh, gain in zip(gcal[f"shrink_{row}"], gcal[f"val_ratio_{row}"]):
            assert (sh == 0 and gain == 1) or (sh == 1 and gain < 0.99)
    assert np.allclose(gated["model"]["shrink"].numpy(), [gcal["shrink_keyframes"], gcal["shrink_context"]])
    assert all(torch.equal(before[k], v) for k, v in ck["model"].items()) and ck["config"]["calibration"] == cal
    with pytest.raises(ValueError, match="lacks the model's validation trials"):
        gated_checkpoint(ck, replace(small, motions={k: v for k, v in small.motions.items() if k != "07_01"}))
    # with a store the gate is fitted once, then loaded: the same calibration, no evaluation run again
    import humangen.training.inbetween as tib

    short = replace(short, key=ck["config"].get("dataset_key") or "short-07_01")  # a content key, as load_dataset gives
    kept = gated_checkpoint(ck, short, store=tmp_path / "store")
    assert kept["config"]["calibration"] == gcal
    real = tib.calibrate
    try:
        tib.calibrate = None  # a second fit would fail here
        again = gated_checkpoint(ck, short, store=tmp_path / "store")
    finally:
        tib.calibrate = real
    assert again["config"]["calibration"] == gcal and torch.equal(again["model"]["shrink"], kept["model"]["shrink"])
    # shrink 0 everywhere: a trained model is plain SLERP again, exactly
    model.shrink.zero_()
    m = small.motions["08_01"]
    gaps = [(10, 14), (30, 47)]
    got, ref = fill_from(model, ck, context=4)(m, gaps), fill_slerp(m, gaps, root="lerp")
    assert np.array_equal(got.lrot, ref.lrot) and np.array_equal(got.root_pos, ref.root_pos)


def test_bandai_joint_trans_skeleton_when_present(small, tmp_path):
    """30 fps, 22 joints, translation channels on every joint (joint_trans): trains and fills without NaN."""
    from conftest import shipped
    from humangen.datasets import Dataset, load_dataset

    folder = shipped("data/bandai-walk-1")
    full = load_dataset("bvh-folder", root=folder, test=["*_old_*", "*_proud_*"])
    longest = sorted(full.train_ids, key=lambda t: -full.motions[t].n_frames)[:2] + full.test_ids[:1]
    spec = replace(full.spec, trials=[t for t in full.spec.trials if t.id in longest])
    ds = Dataset(spec=spec, motions={k: full.motions[k] for k in longest}, normalizer=full.normalizer, rep=full.rep)
    model, _ = train_inbetween(ds, out_dir=tmp_path, steps=5, **TINY)
    m = ds.motions[ds.test_ids[0]]
    assert m.joint_trans is not None and m.fps == 30.0
    for ctx in (1, 4):
        fill = InbetweenFill.from_checkpoint(tmp_path / CHECKPOINT, context=ctx)
        w = Window(m.name, a=8, b=8 + 13, context=ctx)
        got = fill(visible(m, w), [w.gap])
        gap = slice(w.a + 1, w.b)
        assert np.isfinite(got.lrot[gap]).all() and np.isfinite(got.joint_trans[gap]).all()
        assert np.allclose(got.joint_trans[gap], fill_slerp(m, [w.gap], root="lerp").joint_trans[gap])
    with pytest.raises(ValueError, match="not the one the model was trained on"):
        InbetweenFill.from_checkpoint(tmp_path / CHECKPOINT)(small.motions["08_01"], [(10, 20)])


def test_z_up_data_trains_as_y_up(small, tmp_path):
    """The same motions in a Z-up world (root rotations and positions turned +90 deg about X, spec.up_axis=2, as
    AMASS): the same root axes are found, and the first step's losses are the same to float rounding."""
    from humangen.datasets import Dataset

    turn = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # +90 deg about X: y -> z, z -> -y
    motions = {}
    for k, m in small.motions.items():
        lrot = m.lrot.copy()
        lrot[:, 0] = turn @ m.lrot[:, 0]
        motions[k] = replace(m, lrot=lrot, root_pos=m.root_pos @ turn.T, up_axis=2)
    zup = Dataset(spec=replace(small.spec, up_axis=2), motions=motions, normalizer=small.normalizer, rep=small.rep)
    _, hy = train_inbetween(small, out_dir=tmp_path / "y", steps=1, **TINY)
    _, hz = train_inbetween(zup, out_dir=tmp_path / "z", steps=1, **TINY)
    cy, cz = (load_checkpoint(tmp_path / d / CHECKPOINT)["config"] for d in "yz")
    assert (cy["up_axis"], cz["up_axis"]) == (1, 2)
    assert (cz["forward_axis"], cz["lateral_axis"]) == (cy["forward_axis"], cy["lateral_axis"]) == (2, 0)
    np.testing.assert_allclose(cz["s_pos"], cy["s_pos"], rtol=1e-6)
    cols = ["loss", "pos_cm", "rot", "skate"]
    np.testing.assert_allclose(hz[cols].to_numpy(), hy[cols].to_numpy(), rtol=1e-5)


def test_unseen_frames_are_bridged_for_resampling_and_stay_unseen(small, trained):
    """A 120 fps model on a 30 fps motion whose unseen frames are NaN (as the evaluation passes them): resampling
    cannot take NaN, so the known frames are bridged, and the frames made of unseen ones are unknown again at the
    model's rate; the fill equals the one of the fully known motion, since the model reads only known frames
    (keyframes protocol: context 1) and both keyframes are known."""
    from humangen.fills import InbetweenFill
    from humangen.motion import resample

    _, _, out = trained
    fill = InbetweenFill.from_checkpoint(out / CHECKPOINT, context=1)
    m = resample(small.motions["08_01"][:240], 30.0)
    gaps = [(10, 20), (30, 42)]
    seen = m.copy()
    hidden = np.ones(m.n_frames, dtype=bool)
    for a, b in gaps:
        hidden[[a, b]] = False
    seen.lrot[hidden], seen.root_pos[hidden] = np.nan, np.nan
    a = fill(seen, gaps, root="lerp")
    b = fill(m, gaps, root="lerp")
    inside = np.concatenate([np.arange(x + 1, y) for x, y in gaps])
    assert np.isfinite(a.lrot[inside]).all()
    np.testing.assert_allclose(a.lrot[inside], b.lrot[inside], atol=1e-9)


def test_a_faster_file_never_lends_its_missing_frames_to_the_model(small, trained):
    """A 120 fps model on a 480 fps file (resampled down, as the 30 fps default model is on a CMU file): the frames
    inside a gap have numbers in a real file, and the result must not depend on them; keyframes that would come
    from inside another gap, or from past the last frame, are refused with a message saying why."""
    from humangen.fills import InbetweenFill
    from humangen.motion import resample

    _, _, out = trained
    fill = InbetweenFill.from_checkpoint(out / CHECKPOINT, context=1)
    m = resample(small.motions["08_01"][:200], 480.0)[:795]  # last frame 794: not on the 120 fps grid
    gaps = [(41, 97)]
    junk = m.copy()
    junk.lrot[42:97] = junk.lrot[0]  # garbage where the frames are missing
    junk.root_pos[42:97] = 1e3
    np.testing.assert_allclose(fill(junk, gaps).lrot[42:97], fill(m, gaps).lrot[42:97], atol=1e-9)
    with pytest.raises(ValueError, match="must be known"):
        fill(m, [(9, 19), (19, 30)])  # the first gap's end keyframe would be frame 20, inside the second gap
    with pytest.raises(ValueError, match="past the motion's last frame"):
        fill(m, [(m.n_frames - 31, m.n_frames - 1)])


def _reference_forward(net, x, pad):
    """The network as nn.TransformerEncoder computes it from the same parameters (the path before the written-out
    forward)."""
    return net.head(net.norm(net.encoder(net.embed(x), src_key_padding_mask=pad)))


def _padded_input(seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(5, 17, 50, generator=g)
    pad = torch.zeros(5, 17, dtype=torch.bool)
    pad[1, 12:] = True
    pad[3, 5:] = True
    return x, pad


def test_network_forward_equals_the_transformer_encoder():
    from humangen.models.inbetween import InbetweenNet

    torch.manual_seed(0)
    net = InbetweenNet(n_in=50, n_out=20, dropout=0.1).double()
    torch.nn.init.normal_(net.head.weight)  # zero at init: the outputs would be equal trivially
    x, pad = _padded_input()
    x = x.double()
    net.eval()
    with torch.no_grad():
        ours, ref = net(x, pad), _reference_forward(net, x, pad)
    assert (ours - ref)[~pad].abs().max() < 1e-10
    # gradients with dropout off (train mode): the same to float64 rounding
    net.train()
    net.dropout = 0.0
    for layer in net.encoder.layers:
        layer.dropout.p = layer.dropout1.p = layer.dropout2.p = 0.0
        layer.self_attn.dropout = 0.0
    w = torch.randn(5, 17, 20, dtype=torch.float64) * (~pad)[..., None]
    params = list(net.parameters())
    ga = torch.autograd.grad((net(x, pad) * w).sum(), params)
    gb = torch.autograd.grad((_reference_forward(net, x, pad) * w).sum(), params)
    for a, b in zip(ga, gb):
        assert torch.allclose(a, b, rtol=1e-9, atol=1e-9)


def test_dropout_masks_rate_scale_and_determinism():
    from humangen.models.inbetween import _Masks

    torch.manual_seed(3)
    m = _Masks(0.1, torch.device("cpu"))
    x = torch.ones(400, 1000)
    y = m(x)
    dropped = (y == 0).float().mean().item()
    assert abs(dropped - 0.1) < 0.003  # 400k draws: 0.1 +- 0.0005 (1 sigma)
    kept = y[y != 0]
    assert torch.allclose(kept, torch.full_like(kept, 1 / (1 - round(0.1 * 65536) / 65536)))
    assert abs(y.mean().item() - 1.0) < 0.005  # inverted dropout keeps the mean
    # the masks follow torch's global RNG: the same seed gives the same masks, another seed others
    torch.manual_seed(3)
    assert torch.equal(_Masks(0.1, torch.device("cpu"))(x), y)
    torch.manual_seed(4)
    assert not torch.equal(_Masks(0.1, torch.device("cpu"))(x), y)


def test_dropout_acts_in_training_only():
    from humangen.models.inbetween import InbetweenNet

    torch.manual_seed(0)
    net = InbetweenNet(n_in=50, n_out=20, dropout=0.1)
    torch.nn.init.normal_(net.head.weight)
    x, pad = _padded_input(1)
    net.train()
    a, b = net(x, pad), net(x, pad)
    assert not torch.equal(a, b)
    net.eval()
    assert torch.equal(net(x, pad), net(x, pad))


def test_dropout_sits_where_the_transformer_layer_puts_it(monkeypatch):
    """Four masks per layer, in nn.TransformerEncoderLayer's order: the attention weights (B, H, T, T), after the
    attention (B, T, D), after the GELU (B, T, d_ff), after the feed-forward (B, T, D)."""
    from humangen.models import inbetween as mi

    shapes = []

    def record(self, x):
        shapes.append(tuple(x.shape))
        return x

    monkeypatch.setattr(mi._Masks, "__call__", record)
    torch.manual_seed(0)
    net = mi.InbetweenNet(n_in=50, n_out=20, d_model=16, n_layers=2, n_heads=4, d_ff=24, dropout=0.1)
    x, pad = _padded_input(2)
    net.train()
    net(x, pad)
    b, t = x.shape[:2]
    assert shapes == [(b, 4, t, t), (b, t, 16), (b, t, 24), (b, t, 16)] * 2
