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


def consecutive_frames(errors, count: int = 10) -> list[int]:
    """`count` consecutive frames around the largest frame-to-frame change of any column's per-frame error (the
    2020 report's Figures 6, 7, 11 show consecutive frames, so a jump is visible), inside the motion."""
    change = errors.diff().abs().max(axis=1).to_numpy()
    t = int(np.nanargmax(change)) if np.isfinite(change).any() else 0
    start = min(max(0, t - count // 2), max(0, len(errors) - count))
    return list(range(start, min(len(errors), start + count)))


def animation_note(gif: range, step: int, fps: float, n_frames: int) -> str:
    """The caption's sentence about an animation: which frames, which seconds of how long a motion, how played."""
    last = list(gif)[::step][-1] if len(gif) else gif.start  # the last frame the GIF really shows
    every = "every frame" if step == 1 else f"every {step}th frame"
    return (f"Animation (GIF beside the figure): frames {gif.start}..{last}, {gif.start / fps:.2f}-{last / fps:.2f} s "
            f"of the motion's {n_frames / fps:.1f} s, {every}, played in real time.")


def pose_figure(out: Outputs, ds: Dataset, role: str, layers, frames, gif: range | None = None,
                title: str | None = None, **values):
    """A report-style strip of panels (five a row) and, for `gif` frames, an animated GIF beside it whose frames and
    seconds the caption states (the value `animation`); recorded."""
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
        n_frames = min(len(lay.gpos) for lay in layers)
        values = {**values, "animation": animation_note(gif, step, first.fps, n_frames)}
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


# One axis scale per metric in every figure: log for the errors (they span decades over the gap lengths), linear
# for the velocity jump, which is a difference from the reference's and may be negative.
LINEAR_METRICS = ("pop",)


def eval_figures(out: Outputs, role: str, results: dict, n_boot: int, seed: int, fps: float, dataset: str,
                 methods: list[str] | None = None, what: str = "Every metric against gap length") -> list:
    """One small-multiples figure per protocol (results: protocol -> per-window rows): a panel per metric the rows
    have values for, every method with its bootstrap interval, gap length in seconds (frames on top)."""
    from .. import evaluation as E
    from .. import summaries as S
    from ..viz import plots

    files = []
    for p, df in results.items():
        panels = []
        for metric, (label, unit) in E.METRICS.items():
            if metric not in df or not df[metric].notna().any():
                continue  # foot skating needs feet the dataset names
            s = S.summarize(df, metric, n_boot=n_boot, seed=seed)
            panels.append({"summary": s, "label": label, "unit": unit, "log_y": metric not in LINEAR_METRICS,
                           "metric": metric})
        number = out.artifact(role, protocol=p).number
        fig = plots.metric_panels(panels, f"{number}: {what}, {p} protocol ({dataset})", fps, methods=methods)
        files.append(out.save_figure(fig, role, protocol=p, fps=fps, dataset=dataset, what=what,
                                     metrics=", ".join(x["metric"] for x in panels)))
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


def mix_ratio_figure(out: Outputs, role: str, ratios, goals, test_sets=("CMU", "CMU 08", "CMU 09", "Bandai")):
    """Each model / SLERP against gap length in seconds: a row per protocol, a column per test set, the paired
    95% interval shaded, 1 (SLERP) grey, each goal's limit red over its gaps (a bar where it is one gap)."""
    import matplotlib.pyplot as plt

    from .. import summaries as S

    protocols = list(dict.fromkeys(ratios["protocol"]))
    fig, axes = plt.subplots(len(protocols), len(test_sets), figsize=(4.2 * len(test_sets), 3.4 * len(protocols)),
                             sharex=True, squeeze=False)
    styles = {"CMU only": dict(color="#1f77b4", ls="--", marker="s", mfc="none"),  # as the caption says
              "walk-mix": dict(color="#2ca02c", ls="-", marker="o", lw=2)}
    for i, p in enumerate(protocols):
        for j, ts in enumerate(test_sets):
            ax = axes[i, j]
            d = ratios[(ratios.protocol == p) & (ratios["test set"] == ts)]
            for model, m in d.groupby("model", sort=False):
                m, style = m.sort_values("gap_s"), styles.get(model, {})
                band = ax.fill_between(m["gap_s"], m["lo"], m["hi"], color=style.get("color"), alpha=0.2, lw=0)
                ax.plot(m["gap_s"], m["ratio"], label=model, **{"color": band.get_facecolor()[0][:3], **style})
            ax.axhline(1.0, color="0.4", lw=1)
            xmin, xmax = (d["gap_s"].min(), d["gap_s"].max()) if len(d) else (0.1, 4.0)
            for set_, prot, lo, hi, limit in S.MIX_GOALS:
                if set_ != ts or prot not in (None, p) or limit >= 1:
                    continue
                if lo == hi:
                    ax.plot([lo], [limit], "r_", ms=16, mew=2)
                else:
                    ax.hlines(limit, max(lo, xmin), xmax, colors="r", linestyles=":")
            ax.set_xscale("log")
            ax.set_xticks(sorted(set(ratios["gap_s"].round(3))), minor=False)
            ax.set_xticklabels([f"{x:g}" for x in sorted(set(ratios["gap_s"].round(3)))], fontsize=8)
            ax.minorticks_off()
            ax.set_title(f"{ts}, {p}")
            ax.set_ylim(bottom=0)
            if j == 0:
                ax.set_ylabel("position error / SLERP's")
            if i == len(protocols) - 1:
                ax.set_xlabel("gap length (s)")
            ax.grid(alpha=0.3)
    axes[0, -1].legend(fontsize=8, loc="lower right")
    number = out.artifact(role).number
    fig.suptitle(f"{number}: trained on CMU only vs on every walking dataset, against SLERP (below 1: better)")
    fig.tight_layout()
    met = int(goals[goals.model == "walk-mix"]["met"].sum())  # recorded with the figure, beside the table's verdicts
    return out.save_figure(fig, role, sets=", ".join(test_sets), met=met)


def mix_bodies_figure(out: Outputs, role: str, motions: dict, seconds: float = 1.0):
    """Walks of different datasets on the shared body, one row each (humangen.retarget.figure_side_by_side)."""
    from ..retarget import figure_side_by_side

    png = figure_side_by_side(motions, out.path(role), seconds=seconds)
    return out.record_figure(png, role, walks=", ".join(motions), seconds=seconds)


def claims_vae_figure(out: Outputs, role: str, sweep, gaps, model: str = "vae", dataset: str = ""):
    """c23: each VAE's latent in-painting / SLERP against its autoencoding error on the test motions, one panel per
    gap, the interval's upper end as a bar; sweep: claims.sweep_table's rows."""
    import matplotlib.pyplot as plt

    sweep = sweep[sweep["data"] == "default"]  # the data settings are scored at another frame rate
    # a log axis of its own per panel: the ratios run from about 2 to 30 and fall with the gap
    fig, axes = plt.subplots(1, len(gaps), figsize=(4.4 * len(gaps), 3.8), sharey=False, squeeze=False)
    marks = {"base": "o", "paper": "*", "lr": "v", "batch_size": "^", "epochs": "s", "norm": "D", "data": "P"}
    for ax, g in zip(axes[0], gaps):
        for sweep_name, d in sweep.groupby("sweep", sort=False):
            x, y, hi = d["test cm"], d[f"ratio gap {g}"], d[f"hi gap {g}"]
            ax.errorbar(x, y, yerr=[0 * y, hi - y], fmt=marks.get(sweep_name, "o"), ms=8 if sweep_name == "paper"
                        else 6, capsize=2, label=sweep_name)
            for xi, yi, s in zip(x, y, d["setting"]):
                if s not in ("base", "paper"):
                    ax.annotate(str(s), (xi, yi), xytext=(4, 3), textcoords="offset points", fontsize=7)
        ax.axhline(1.0, color="r", lw=1)
        ax.set_yscale("log")
        ax.set_title(f"gap {g} frames")
        ax.set_xlabel(f"{model} autoencoding error, test (cm)")
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].set_ylabel("latent in-painting / SLERP (log)")
    axes[0, -1].legend(fontsize=8, loc="lower right")
    fig.suptitle(f"{out.artifact(role).number}: does a more accurate {model} in-paint? (below 1: better than SLERP)")
    fig.tight_layout()
    return out.save_figure(fig, role, model=model, dataset=dataset)


def long_gap_figure(out: Outputs, role: str, profile, model: str):
    """Where in a gap the error lies: mean joint position error (solid) and the root's horizontal error (dashed)
    against the position in the gap, SLERP grey and the model green; a column per gap, a row per protocol."""
    import matplotlib.pyplot as plt

    gaps, protocols = sorted(set(profile["gap"])), list(dict.fromkeys(profile["protocol"]))
    fig, axes = plt.subplots(len(protocols), len(gaps), figsize=(4.2 * len(gaps), 3.2 * len(protocols)),
                             sharex=True, sharey=True, squeeze=False)
    colours = {"SLERP": "0.45", model: "#2ca02c"}
    others = ["#1f77b4", "#ff7f0e", "#9467bd", "#d62728", "#8c564b", "#e377c2", "#17becf"]
    for name in dict.fromkeys(profile["method"]):  # one colour a method, its joints and root lines alike
        if name not in colours:
            colours[name] = others[(len(colours) - 2) % len(others)]
    for i, p in enumerate(protocols):
        for j, g in enumerate(gaps):
            ax = axes[i, j]
            d = profile[(profile.protocol == p) & (profile.gap == g)]
            for name, m in d.groupby("method", sort=False):
                c = colours.get(name, None)
                ax.plot(m["position"], m["joint error cm"], color=c, lw=2, label=f"{name}, joints")
                ax.plot(m["position"], m["root error cm"], color=c, ls="--", label=f"{name}, root (horizontal)")
            ax.set_title(f"gap {g} frames, {p}")
            ax.grid(alpha=0.3)
            if i == len(protocols) - 1:
                ax.set_xlabel("position in the gap (0: first missing frame, 1: last)")
            if j == 0:
                ax.set_ylabel("error (cm)")
    axes[0, 0].set_ylim(bottom=0)
    axes[0, -1].legend(fontsize=8)
    fig.suptitle(f"{out.artifact(role).number}: where the error of a long gap lies (validation trials only)")
    fig.tight_layout()
    return out.save_figure(fig, role, model=model)
