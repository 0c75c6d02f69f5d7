"""The report's three pose models: sizes, layer order, forward, loss."""
import numpy as np
import pytest
import torch
from torch import nn

from humangen.models import MODELS, PoseAE, PoseVAE, build_model, count_parameters

# (encoder sizes after the input, decoder sizes before the output) as the report's code built them
SIZES = {"ae_large": ([1024, 64], [1024]), "ae_small": ([256, 256, 256, 256, 4], [256, 256, 256, 256]),
         "vae": ([256, 256, 256, 256], [256, 256, 256, 256])}
LATENT = {"ae_large": 64, "ae_small": 4, "vae": 8}


def dense(a, b):
    return a * b + b


def expected_parameters(name, d):
    enc, dec_hidden = SIZES[name]
    sizes = [d, *enc]
    n = sum(dense(a, b) for a, b in zip(sizes[:-1], sizes[1:]))
    if name == "vae":
        n += 2 * dense(enc[-1], LATENT[name])  # mu and logvar heads
    dsizes = [LATENT[name], *dec_hidden, d]
    return n + sum(dense(a, b) for a, b in zip(dsizes[:-1], dsizes[1:]))


@pytest.mark.parametrize("name", sorted(MODELS))
@pytest.mark.parametrize("d", [189, 198])
def test_parameter_count_matches_formula(name, d):
    assert count_parameters(build_model(name, d)) == expected_parameters(name, d)


def test_parameter_counts_by_hand():
    # 189 features: the cmu-walk data; written out so a formula slip cannot hide in both places
    assert count_parameters(build_model("ae_large", 189)) == (189 * 1024 + 1024) + (1024 * 64 + 64) + (
        64 * 1024 + 1024) + (1024 * 189 + 189)
    assert count_parameters(build_model("ae_small", 189)) == (189 * 256 + 256) + 3 * (256 * 256 + 256) + (
        256 * 4 + 4) + (4 * 256 + 256) + 3 * (256 * 256 + 256) + (256 * 189 + 189)


def layer_kinds(seq):
    return [("L", m.in_features, m.out_features) if isinstance(m, nn.Linear) else ("G", m.approximate)
            for m in seq]


@pytest.mark.parametrize("name", sorted(MODELS))
def test_gelu_placement_and_sizes(name):
    d = 189
    m = build_model(name, d)
    enc, dec_hidden = SIZES[name]
    sizes = [d, *enc]
    # encoder: Linear + exact GELU on every layer, the autoencoders' latent layer included
    want = []
    for a, b in zip(sizes[:-1], sizes[1:]):
        want += [("L", a, b), ("G", "none")]
    assert layer_kinds(m.encoder) == want
    # decoder: GELU between layers, last layer a plain Linear back to D
    dsizes = [LATENT[name], *dec_hidden, d]
    want = []
    for a, b in zip(dsizes[:-1], dsizes[1:]):
        want += [("L", a, b), ("G", "none")]
    assert layer_kinds(m.decoder) == want[:-1]
    assert isinstance(list(m.decoder)[-1], nn.Linear)
    if name == "vae":
        for head in (m.fc_mu, m.fc_logvar):
            assert (head.in_features, head.out_features) == (256, 8)
        assert not any(isinstance(x, nn.GELU) for x in [m.fc_mu, m.fc_logvar])
    else:
        assert not hasattr(m, "fc_mu")


@pytest.mark.parametrize("name", sorted(MODELS))
def test_shapes(name):
    d, b = 27, 5
    torch.manual_seed(0)
    m = build_model(name, d)
    x = torch.randn(b, d)
    z = m.encode(x)
    assert z.shape == (b, LATENT[name])
    assert m.decode(z).shape == (b, d)
    out = m(x)
    assert out["recon"].shape == (b, d)
    assert out["mu"].shape == (b, LATENT[name])
    if name == "vae":
        assert out["logvar"].shape == (b, LATENT[name])
    else:
        assert out["logvar"] is None
        assert (z > -0.2).all()  # a GELU output: the latent layer has its GELU


def test_vae_samples_in_training_uses_mu_in_eval():
    torch.manual_seed(0)
    m = build_model("vae", 27)
    x = torch.randn(4, 27)
    eps = torch.randn(4, 8)
    m.train()
    out = m(x, eps=eps)
    mu, lv = m.fc_mu(m.encoder(x)), m.fc_logvar(m.encoder(x))
    torch.testing.assert_close(out["recon"], m.decode(mu + eps * torch.exp(0.5 * lv)))
    a, b = m(x)["recon"], m(x)["recon"]
    assert not torch.equal(a, b)  # fresh noise each call
    m.eval()
    torch.testing.assert_close(m(x)["recon"], m.decode(mu))
    torch.testing.assert_close(m.encode(x), mu)
    torch.testing.assert_close(m(x, eps=eps)["recon"], m.decode(mu))  # eval ignores eps


def test_loss_against_hand_computation():
    rng = np.random.default_rng(1)
    x, r = rng.normal(size=(3, 6)), rng.normal(size=(3, 6))
    mu, lv = rng.normal(size=(3, 2)), rng.normal(size=(3, 2))
    mse = ((r - x) ** 2).sum()
    kld = -0.5 * (1 + lv - mu ** 2 - np.exp(lv)).sum()
    t = lambda a: torch.tensor(a)  # noqa: E731
    vae = build_model("vae", 6).double()
    got = vae.loss(t(x), {"recon": t(r), "mu": t(mu), "logvar": t(lv)})
    assert got["mse"].item() == pytest.approx(mse, rel=1e-12)
    assert got["kld"].item() == pytest.approx(kld, rel=1e-12)
    assert got["total"].item() == pytest.approx(mse + kld, rel=1e-12)
    ae = build_model("ae_small", 6).double()
    got = ae.loss(t(x), {"recon": t(r), "mu": t(mu), "logvar": None})
    assert got["mse"].item() == pytest.approx(mse, rel=1e-12)
    assert got["kld"].item() == 0.0 and got["total"].item() == pytest.approx(mse, rel=1e-12)


def test_paper_hparams():
    """The paper profile trains the pose models with the report's hyperparameters."""
    import yaml

    from humangen import paths

    models = yaml.safe_load((paths.PROFILES / "paper.yaml").read_text())["models"]
    assert models == {"ae_large": {"lr": 1e-5, "batch_size": 128, "epochs": 400},
                      "ae_small": {"lr": 1e-5, "batch_size": 8, "epochs": 400},
                      "vae": {"lr": 1e-5, "batch_size": 8, "epochs": 700}}


def test_bad_arguments():
    with pytest.raises(ValueError, match="unknown model 'ae_medium'"):
        build_model("ae_medium", 189)
    for bad in (0, -3, 2.5, True):
        with pytest.raises(ValueError, match="input_dim"):
            build_model("ae_small", bad)
    with pytest.raises(TypeError):
        PoseAE(189, (256,), 4)  # keyword-only
    with pytest.raises(TypeError):
        PoseVAE(189, (256,), 8)


@pytest.mark.parametrize("name", sorted(MODELS))
def test_layer_diagram_follows_the_model(tmp_path, name):
    from humangen.viz.diagram import _walk, layer_diagram

    m = build_model(name, 189)
    cols, heads = _walk(m)
    enc, dec_hidden = SIZES[name]
    if name == "vae":
        assert heads == (8, 8)
        assert [c.size for c in cols] == [189, *enc, 8, *dec_hidden, 189]
    else:
        assert heads is None
        assert [c.size for c in cols] == [189, *enc, *dec_hidden, 189]
    assert [c.role for c in cols].count("latent") == 1
    assert cols[-1].act is None and cols[-2].act == "GELU"  # the last decoder layer is linear
    p = layer_diagram(m, tmp_path / f"{name}.png", title=name)
    assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # a different model draws a different diagram: it is read off the modules
    other = PoseAE(input_dim=189, hidden=(64,), latent_dim=2)
    assert [c.size for c in _walk(other)[0]] == [189, 64, 2, 64, 189]
