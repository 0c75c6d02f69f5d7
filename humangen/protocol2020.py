"""The 2020 report's own measurements: its in-painting protocol (Tables 1a, 1b, 2), its autoencoding error
(Figures 6, 7, 11) and, measured instead of borrowed, the latent-space regularity its Figure 1 claims.

In-painting, as the report's code computed it: for step in 1, 2, 4, ..., 128, keyframes at 0, step, 2*step, ...;
every frame strictly between two keyframes is filled; frames after the last keyframe stay as they are. Error: MSE
over every entry of every model joint's local 4x4 transform, raw units, averaged over ALL frames of the motion
(keyframes and untouched tail included). "Linear" is per-joint SLERP; both methods take the true root translation.

Figure 1: the report expected a VAE's latent space to be "regular", so that the straight line between two
keyframes' codes passes near the codes of the real poses in between. `regularity_table` measures how far it is.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from .features import pose_features
from .fills import LatentFill, fill_slerp, keyframe_gaps
from .metrics import report_mse, report_mse_per_frame
from .motion import Motion

STEPS = [1, 2, 4, 8, 16, 32, 64, 128]


# --- Tables 1a, 1b, 2 ----------------------------------------------------------------------------------------------


def inpainting_table(motion: Motion, latent_fill, joint_idx, steps=STEPS) -> pd.DataFrame:
    """Columns: step, latent loss, linear (SLERP) loss, difference = linear - latent (positive: the model wins)."""
    rows = []
    for step in steps:
        gaps = keyframe_gaps(motion.n_frames, step)
        lat = report_mse(latent_fill(motion, gaps, root="true"), motion, joint_idx)
        lin = report_mse(fill_slerp(motion, gaps, root="true"), motion, joint_idx)
        rows.append({"step": step, "latent loss": lat, "linear loss": lin, "difference": lin - lat})
    return pd.DataFrame(rows)


def slerp_column(motion: Motion, joint_idx, steps=STEPS) -> pd.DataFrame:
    """The model-free part of the tables (deterministic: checked by nbval in the stored notebook)."""
    return pd.DataFrame([{"step": s, "linear loss": report_mse(fill_slerp(motion, keyframe_gaps(motion.n_frames, s)),
                                                               motion, joint_idx)} for s in steps])


# --- Figures 6, 7, 11 ----------------------------------------------------------------------------------------------


def autoencode_error(motions: dict[str, Motion], ref: Motion, joint_idx) -> pd.DataFrame:
    """Per-frame report MSE of each model's autoencoded motion against the reference: (T, models)."""
    return pd.DataFrame({name: report_mse_per_frame(m, ref, joint_idx) for name, m in motions.items()})


def jumpiness(errors: pd.DataFrame) -> pd.DataFrame:
    """How the per-frame error moves: mean error, and mean |frame-to-frame change| (the small AE's jumps)."""
    return pd.DataFrame({"mean error": errors.mean(), "mean |change| per frame": errors.diff().abs().mean(),
                         "max |change|": errors.diff().abs().max()})


# --- Figure 1, measured --------------------------------------------------------------------------------------------


def codes(fill: LatentFill, motions: list[Motion], chunk: int = 8192) -> np.ndarray:
    """(N, Z) codes (VAE: mu) of every frame of the motions, in order, through the model's OWN normaliser and joints
    (the features of all motions are joined before encoding, so a split encodes as one array)."""
    import torch

    x = np.concatenate([fill.normalizer(pose_features(m.lrot, m.skeleton.index(fill.joints), fill.rep))
                        for m in motions])
    fill.model.eval()
    with torch.no_grad():
        return np.concatenate([fill.model.encode(torch.as_tensor(x[i:i + chunk], dtype=torch.float32)).double().numpy()
                               for i in range(0, len(x), chunk)])


def pca(codes: np.ndarray, k: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Mean (Z,) and the top-k principal axes (k, Z) of the codes."""
    mean = codes.mean(0)
    _, _, vt = np.linalg.svd(codes - mean, full_matrices=False)
    axes = vt[:k]
    # a deterministic sign: the largest-magnitude entry of each axis positive
    signs = np.sign(axes[np.arange(k), np.abs(axes).argmax(1)])
    return mean, axes * signs[:, None]


def path_deviation(codes: np.ndarray, a: int, b: int, scale: float) -> float:
    """Mean distance of the true codes a..b from the straight latent path between codes[a] and codes[b], at the same
    fractions of time, divided by `scale` (e.g. the codes' overall std) so models with different latent sizes
    compare."""
    t = (np.arange(a, b + 1) - a) / (b - a)
    line = (1 - t)[:, None] * codes[a] + t[:, None] * codes[b]
    return float(np.linalg.norm(codes[a:b + 1] - line, axis=1).mean() / scale)


def regularity_table(codes_by_model: dict, test_codes_by_model: dict, gap: int, stride: int | None = None):
    """Per model: the mean path deviation over `gap`-frame stretches of each test motion's codes, relative to the
    training codes' RMS spread (0: real motion moves along straight latent lines, as latent in-painting assumes)."""
    rows = []
    for name, tr in codes_by_model.items():
        scale = float(np.sqrt(((tr - tr.mean(0)) ** 2).sum(1).mean()))
        devs = []
        for te in test_codes_by_model[name]:
            for a in range(0, len(te) - gap - 1, stride or gap):
                devs.append(path_deviation(te, a, a + gap, scale))
        rows.append({"model": name, "latent dims": tr.shape[1], "gap": gap, "paths": len(devs),
                     "mean deviation / spread": float(np.mean(devs)), "median": float(np.median(devs))})
    return pd.DataFrame(rows)
