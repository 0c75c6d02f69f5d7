"""matplotlib figures: loss curves, per-frame error curves, small multiples of error against gap length, latent maps."""
from __future__ import annotations

import matplotlib

matplotlib.use("Agg")  # static backend: the interactive one shows nothing in a stored notebook
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

COLORS = {"train": "#1f77b4", "test": "#d62728"}


def loss_curves(history: pd.DataFrame, panels: list[tuple[str, str, str]], title: str, log: bool = True):
    """One axis per (train column, test column, y label); x is the epoch. Returns the figure."""
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 3.6), squeeze=False)
    for ax, (tr, te, label) in zip(axes[0], panels):
        ax.plot(history["epoch"], history[tr], label="train", color=COLORS["train"])
        ax.plot(history["epoch"], history[te], label="test", color=COLORS["test"])
        if log:
            ax.set_yscale("log")
        ax.set_xlabel("epoch")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.legend()
        ax.set_title(f"final: train {history[tr].iloc[-1]:.3g}, test {history[te].iloc[-1]:.3g}", fontsize=9)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def per_frame_errors(errors: pd.DataFrame, fps: float, title: str, ylabel: str, shade: tuple[int, int] | None = None):
    """One curve per model (column) over time; shade: the frames (first, last) a pose figure shows."""
    fig, ax = plt.subplots(figsize=(9, 3.6))
    for k, col in enumerate(errors.columns):
        style = method_style(f"latent {col}", k)
        ax.plot(np.arange(len(errors)) / fps, errors[col], label=col, lw=1, color=style["color"])
    if shade is not None:
        ax.axvspan(shade[0] / fps, (shade[1] + 1) / fps, color="0.5", alpha=0.25, lw=0, label="frames shown")
    ax.set_yscale("log")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    return fig


# Line styles that tell the methods apart even where their curves coincide (lerp, SLERP and a model close to it
# nearly do): SLERP is a thick solid line drawn underneath, lerp a dashed line with large hollow squares over it, the
# in-betweener a thin line with stars on top. Unknown methods cycle through the rest.
METHOD_STYLES = {
    "hold": dict(color="#7f7f7f", ls=":", marker="v"),
    "SLERP": dict(color="#1f77b4", ls="-", marker="o", lw=3.4, ms=5, zorder=2),
    "lerp": dict(color="#ff7f0e", ls="--", marker="s", mfc="none", mew=1.4, ms=9),
    "latent ae_large": dict(color="#2ca02c", ls="-.", marker="^"),
    "latent ae_small": dict(color="#9467bd", ls="-.", marker="D", ms=4),
    "latent vae": dict(color="#8c564b", ls="-.", marker="P"),
    "in-betweener": dict(color="#d62728", ls="-", marker="*", ms=6, lw=1.4),
}
_CYCLE = [dict(color=c, ls=ls, marker=m) for c, ls, m in
          zip(("#e377c2", "#17becf", "#bcbd22", "#393b79"), ("--", "-.", ":", "-"), ("X", "h", "<", ">"))]


def method_style(method: str, order: int = 0) -> dict:
    """matplotlib keyword arguments for one method's line, the same in every panel and figure."""
    style = dict(lw=1.5, ms=4.5, zorder=4 + order)
    style.update(METHOD_STYLES.get(method) or _CYCLE[order % len(_CYCLE)])
    return style


def _gap_axis(ax, gaps: list[int], fps: float):
    """x: gap length in seconds on a log2 axis with one tick per measured gap; the same gaps in frames on top."""
    secs = [g / fps for g in gaps]
    ax.set_xscale("log", base=2)
    ax.set_xticks(secs)
    # turned, so that neighbouring short gaps (0.0083, 0.017 s at 120 fps) do not run into each other
    ax.set_xticklabels([f"{s:.2g}" if s < 1 else f"{s:.1f}" for s in secs], fontsize=8, rotation=35, ha="right",
                       rotation_mode="anchor")
    ax.minorticks_off()
    ax.set_xlim(secs[0] / 1.3, secs[-1] * 1.3)
    top = ax.secondary_xaxis("top", functions=(lambda s: s * fps, lambda f: f / fps))
    top.set_xticks(gaps)
    top.set_xticklabels([str(g) for g in gaps], fontsize=7, color="0.35")
    top.minorticks_off()
    top.tick_params(length=2, pad=1)
    return top


def metric_panels(panels: list[dict], title: str, fps: float, methods: list[str] | None = None, cols: int = 3):
    """Small multiples of error against gap length: one panel per metric, every method in the same style in each.

    panels: dicts with `summary` (rows method, gap, mean, lo, hi of one metric), `label` (the panel title), `unit`
    (the y label) and `log_y`. x is the gap length in seconds (fps: the data's frame rate), frames on the top axis.
    The legend takes the first free panel slot (below the grid when there is none). Returns the figure."""
    import textwrap

    if not panels:
        raise ValueError("metric_panels: no metric to draw")
    methods = methods or list(dict.fromkeys(m for p in panels for m in p["summary"]["method"]))
    gaps = sorted({int(g) for p in panels for g in p["summary"]["gap"]})
    rows = -(-len(panels) // cols)
    spare = rows * cols > len(panels)
    fig, axes = plt.subplots(rows + (0 if spare else 1), cols, figsize=(3.6 * cols, 3.05 * rows + (0 if spare else 1)),
                             squeeze=False)
    flat = list(axes.ravel())
    handles = {}
    for ax, p in zip(flat, panels):
        df = p["summary"]
        for k, method in enumerate(methods):
            d = df[df["method"] == method].sort_values("gap")
            if d.empty:
                continue
            style = method_style(method, k)
            x = d["gap"].to_numpy(float) / fps
            (line,) = ax.plot(x, d["mean"], label=method, **style)
            ax.fill_between(x, d["lo"], d["hi"], color=style["color"], alpha=0.14, lw=0, zorder=1)
            handles.setdefault(method, line)
        if p.get("log_y"):
            ax.set_yscale("log")
        _gap_axis(ax, gaps, fps)
        ax.set_title("\n".join(textwrap.wrap(p["label"], 34)), fontsize=9, pad=16)
        ax.set_ylabel(p.get("unit") or "(unitless)", fontsize=8)
        ax.set_xlabel("gap (s)", fontsize=8)
        ax.tick_params(axis="y", labelsize=7.5)
        ax.grid(alpha=0.3, which="major")
    for ax in flat[len(panels):]:
        ax.set_axis_off()
    legend_ax = flat[len(panels)]
    legend_ax.legend(list(handles.values()), list(handles), loc="center", fontsize=9, frameon=False,
                     title="method (top axis: gap in frames)", title_fontsize=8.5)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return fig


def latent_maps(panels: list[dict], title: str):
    """One axis per model: 2D PCA of the training codes (grey), one real test stretch (dots, coloured by time) and
    the straight latent path between its two keyframes (dashed), the one latent in-painting decodes.
    panels: dicts with name, train (N, 2), true (G, 2), line (G, 2), note."""
    fig, axes = plt.subplots(1, len(panels), figsize=(5.4 * len(panels), 4.8), squeeze=False)
    for ax, p in zip(axes[0], panels):
        ax.scatter(p["train"][:, 0], p["train"][:, 1], s=2, c="0.75", alpha=0.4, lw=0, label="training poses")
        sc = ax.scatter(p["true"][:, 0], p["true"][:, 1], s=14, c=np.arange(len(p["true"])), cmap="viridis",
                        label="real in-between poses", zorder=3)
        ax.plot(p["line"][:, 0], p["line"][:, 1], "--", color="#d62728", lw=1.5, label="latent interpolation",
                zorder=4)
        ax.plot(*p["line"][[0, -1]].T, "o", color="#d62728", ms=6, zorder=5)
        ax.set_title(f"{p['name']}: {p['note']}", fontsize=9)
        ax.set_xlabel("PC 1")
        ax.set_ylabel("PC 2")
        fig.colorbar(sc, ax=ax, label="frame in gap", shrink=0.8)
        ax.legend(fontsize=7, loc="best")
    fig.suptitle(title)
    fig.tight_layout()
    return fig
