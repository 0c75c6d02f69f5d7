"""The report's figures: humangen.viz drawing composed with the data, the models and the registry's captions."""
from __future__ import annotations

import numpy as np

from .. import protocol2020
from ..datasets import Dataset
from ..motion import Motion
from .artifacts import Outputs


def layer(motion: Motion, color: str, label: str):
    """One skeleton overlay of a pose figure (colours: reference, model, slerp, or any matplotlib colour)."""
    from ..viz.poses import Layer

    return Layer(gpos=motion.positions(), bones=motion.skeleton.bones(), color=color, label=label)


def frames_between(start: int, stop: int, count: int = 10) -> list[int]:
    return [int(x) for x in np.linspace(start, stop, count).round()]


def gif_range(motion: Motion, start: int, seconds: float) -> range:
    """Frames start .. start + seconds of the motion (clipped), for an animation."""
    return range(start, min(motion.n_frames, start + max(2, int(round(seconds * motion.fps)))))


def pose_figure(out: Outputs, ds: Dataset, role: str, layers, frames, gif: range | None = None,
                title: str | None = None, **values):
    """A report-style strip of panels (five a row) and, for `gif` frames, an animated GIF beside it; recorded."""
    from ..viz.poses import pose_animation, pose_strip

    first = next(iter(ds.motions.values()))
    png = out.path(role, **values)
    pose_strip(layers, frames, png, cols=5, up=ds.spec.up, unit_cm=first.skeleton.unit_cm, title=title,
               panel_size=(300, 360))
    extra = []
    if gif is not None:
        step = max(1, int(round(first.fps / 30)))  # ~30 fps animation keeps GIFs small
        extra.append(pose_animation(layers, png.with_suffix(".gif"), fps=first.fps, step=step, up=ds.spec.up,
                                    unit_cm=first.skeleton.unit_cm, frames=gif))
    return out.record_figure(png, role, extra=extra, **values)


def gap_figure(out: Outputs, ds: Dataset, role: str, ref: Motion, slerp: Motion, filled: Motion, label: str,
               a: int, b: int, gif_seconds: float, **values):
    """One gap (keyframes a, b: caption values too) filled by a method (green) over the reference (white) and SLERP
    (blue)."""
    layers = [layer(ref, "reference", "reference"), layer(slerp, "slerp", "SLERP"), layer(filled, "model", label)]
    return pose_figure(out, ds, role, layers, frames_between(a, b, 10), gif=gif_range(ref, a, gif_seconds), a=a,
                       b=b, **values)


def layer_diagram(out: Outputs, net, model: str):
    """Figure 3: the layers of an instantiated model."""
    from ..models import count_parameters
    from ..viz.diagram import layer_diagram as draw

    png = draw(net, out.path("diagram", model=model), title=model)
    return out.record_figure(png, "diagram", model=model, params=count_parameters(net))


def loss_figure(out: Outputs, model: str, history):
    """The report's loss plot of one model (Figures 4a, 4b, 10): MSE, and for the VAE MSE and KLD."""
    from ..viz import plots

    number = out.artifact("loss", model=model).number
    if "train_kld" in history:
        panels = [("train_mse", "test_mse", "MSE (sum per pose)"), ("train_kld", "test_kld", "KLD (per pose)")]
        what = "VAE MSE and KLD"
    else:
        panels = [("train_loss", "test_loss", "MSE (sum per pose)")]
        what = f"{model} MSE"
    fig = plots.loss_curves(history, panels, f"{number}: {what} over epochs")
    return out.save_figure(fig, "loss", model=model, what=what, epochs=len(history))


def eval_figures(out: Outputs, role: str, results: dict, n_boot: int, seed: int, fps: float,
                 methods: list[str] | None = None) -> list:
    """Error against gap length per metric and protocol, all methods, with intervals (results: protocol ->
    per-window rows)."""
    from .. import evaluation as E
    from ..viz import plots

    files = []
    for metric, (label, unit) in E.METRICS.items():
        for p, df in results.items():
            if metric not in df or not df[metric].notna().any():
                continue
            s = E.summarize(df, metric, n_boot=n_boot, seed=seed)
            fig = plots.error_vs_gap(s, metric, f"{label}, {p} protocol", f"{label} ({unit})" if unit else label,
                                     log_y=bool((s["lo"] > 0).all()), methods=methods)
            files.append(out.save_figure(fig, role, metric=metric, protocol=p, fps=fps))
    return files


def latent_figure(out: Outputs, ds: Dataset, fills: dict, gap: int = 32):
    """Figure 1 measured: PCA maps of the codes and the regularity table. Returns (table, png)."""
    from ..viz import plots

    train = [ds.motions[t] for t in ds.train_ids]
    train_codes = {m: protocol2020.codes(f, train) for m, f in fills.items()}
    test_codes = {m: [protocol2020.codes(f, [ds.motions[t]]) for t in ds.test_ids] for m, f in fills.items()}
    reg = protocol2020.regularity_table(train_codes, test_codes, gap)
    out.save_table(reg, "table_eval_latent_regularity", gap=gap)
    panels = []
    a = 32 * 3
    t = np.linspace(0, 1, gap + 1)[:, None]
    for m, tr in train_codes.items():
        mean, axes = protocol2020.pca(tr)
        te = test_codes[m][0][a:a + gap + 1]
        line = (1 - t) * te[0] + t * te[-1]
        dev = reg.set_index("model").loc[m, "mean deviation / spread"]
        panels.append({"name": m, "train": (tr - mean) @ axes.T, "true": (te - mean) @ axes.T,
                       "line": (line - mean) @ axes.T, "note": f"mean deviation {dev:.3f} of spread"})
    fig = plots.latent_maps(panels, f"Figure 1 (measured): latent codes, first two principal components; "
                                    f"frames {a}..{a + gap} of {ds.test_ids[0]}")
    return reg, out.save_figure(fig, "fig01_latent_regularity", gap=gap)
