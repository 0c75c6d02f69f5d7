import numpy as np
import pandas as pd
import pytest
import torch

from humangen import protocol2020 as P
from humangen.features import Normalizer
from humangen.fills import LatentFill, fill_slerp, keyframe_gaps
from humangen.metrics import report_mse


class _Codes(torch.nn.Module):
    """An 'autoencoder' whose code is the normalised pose itself."""

    def encode(self, x):
        return x

    decode = encode


def _identity_fill(ds):
    return LatentFill(model=_Codes(), normalizer=Normalizer.fit(ds.split_features("train", False)),
                      joints=list(ds.joints))


def test_inpainting_table_columns_and_difference(cmu):
    m = cmu.motions["08_01"][:300]
    jidx = cmu.joint_idx(m)
    t = P.inpainting_table(m, _identity_fill(cmu), jidx, steps=[1, 8, 64])
    assert list(t.columns) == ["step", "latent loss", "linear loss", "difference"]
    # step 1 replaces nothing: both errors are zero
    assert t.loc[0, "latent loss"] == 0 and t.loc[0, "linear loss"] == 0
    np.testing.assert_allclose(t["difference"], t["linear loss"] - t["latent loss"])
    lin = report_mse(fill_slerp(m, keyframe_gaps(m.n_frames, 64)), m, jidx)
    assert t.loc[2, "linear loss"] == pytest.approx(lin)
    assert (t["linear loss"].diff().dropna() > 0).all()  # longer gaps, larger errors
    assert P.slerp_column(m, jidx, [1, 8, 64])["linear loss"].tolist() == t["linear loss"].tolist()


def test_jumpiness_of_a_steady_and_a_jumpy_error():
    errors = pd.DataFrame({"steady": [1.0, 1.0, 1.0, 1.0], "jumpy": [0.0, 2.0, 0.0, 2.0]})
    j = P.jumpiness(errors)
    assert j.loc["steady", "mean |change| per frame"] == 0 and j.loc["jumpy", "max |change|"] == 2
    assert j.loc["jumpy", "mean error"] == 1


def test_codes_use_the_fills_own_normaliser_and_joints(cmu):
    fill = _identity_fill(cmu)
    m = cmu.motions["08_01"][:20]
    z = P.codes(fill, [m, m])
    assert z.shape == (40, 9 * len(cmu.joints))
    np.testing.assert_allclose(z[:20], fill.normalizer(cmu.features("08_01", normalized=False)[:20]), atol=1e-6)


def test_a_straight_latent_path_has_no_deviation_and_a_bent_one_does():
    t = np.linspace(0, 1, 34)[:, None]  # 34 codes: one 32-frame stretch (regularity_table leaves the last)
    straight = np.hstack([t, 2 * t])
    assert P.path_deviation(straight, 0, 32, 1.0) == pytest.approx(0, abs=1e-12)
    bent = np.hstack([t, np.sin(np.pi * t)])
    assert P.path_deviation(bent, 0, 32, 1.0) > 0.5
    train = np.random.default_rng(0).normal(size=(500, 2))
    reg = P.regularity_table({"line": train, "arc": train}, {"line": [straight], "arc": [bent]}, gap=32)
    r = reg.set_index("model")
    assert r.loc["line", "paths"] == 1 and r.loc["line", "mean deviation / spread"] < 1e-9
    assert r.loc["arc", "mean deviation / spread"] > r.loc["line", "mean deviation / spread"]


def test_pca_axes_are_orthonormal_with_a_fixed_sign():
    x = np.random.default_rng(1).normal(size=(200, 4)) * [5, 2, 1, 0.1]
    mean, axes = P.pca(x)
    np.testing.assert_allclose(axes @ axes.T, np.eye(2), atol=1e-12)
    _, flipped = P.pca(-x)
    np.testing.assert_allclose(flipped, axes, atol=1e-12)
    assert (axes[np.arange(2), np.abs(axes).argmax(1)] > 0).all()
