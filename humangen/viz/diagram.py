"""Figure 3 of the report: the autoencoder's layer diagram, drawn from an instantiated model.

The diagram walks the model's modules (the Linear layers' sizes, the GELUs after them, the latent layer, the VAE's
mu and log-variance heads), so it shows what the code builds, never a hand-typed description of it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from ..atomic import atomic_path

# The report's palette: input orange, latent blue, output green; hidden layers in lighter tints of their side.
COLORS = {"input": "#fbd9a0", "enc": "#fde9c8", "latent": "#bcd6f5", "dec": "#d5ecc8", "output": "#a9d99a"}
EDGES = {"input": "#c8861a", "enc": "#c8a46a", "latent": "#4a7bbf", "dec": "#7fae6b", "output": "#4f9a3c"}


@dataclass
class _Col:
    size: int
    role: str  # input, enc, latent, dec, output
    act: str | None  # activation applied to this column's values ("GELU") or None


def _walk(model):
    """(columns, heads): the vector sizes along the network; heads = (mu, logvar) sizes for a VAE."""
    from torch import nn

    def stack(seq, where):
        """[(in, out, activation name or None)] of a Sequential of Linear layers and activations."""
        out, mods = [], list(seq)
        for i, m in enumerate(mods):
            if isinstance(m, nn.Linear):
                nxt = mods[i + 1] if i + 1 < len(mods) else None
                act = None if nxt is None or isinstance(nxt, nn.Linear) else type(nxt).__name__
                if isinstance(nxt, nn.GELU) and nxt.approximate != "none":
                    act = f"GELU ({nxt.approximate})"
                out.append((m.in_features, m.out_features, act))
            elif any(True for _ in m.children()):
                raise TypeError(f"layer_diagram: {where}[{i}] is {type(m).__name__}; only Linear layers and "
                                "activations can be drawn")
        return out

    enc, dec = stack(model.encoder, "encoder"), stack(model.decoder, "decoder")
    if not enc or not dec:
        raise TypeError("layer_diagram: the model needs Linear layers in encoder and decoder")
    cols = [_Col(enc[0][0], "input", None)]
    for i, (_, o, act) in enumerate(enc):
        last = i == len(enc) - 1
        cols.append(_Col(o, "latent" if last and not getattr(model, "variational", False) else "enc", act))
    heads = None
    if getattr(model, "variational", False):
        heads = (model.fc_mu.out_features, model.fc_logvar.out_features)
        cols.append(_Col(heads[0], "latent", None))  # the sample z = mu + eps * sigma
    for i, (_, o, act) in enumerate(dec):
        cols.append(_Col(o, "output" if i == len(dec) - 1 else "dec", act))
    return cols, heads


def layer_diagram(model, path, title: str | None = None) -> Path:
    """Draw `model`'s layer diagram (a PoseAE or PoseVAE: encoder and decoder Sequentials of Linear + GELU, and
    for a VAE the fc_mu / fc_logvar heads) to `path` (png, pdf or svg); returns the path.

    The layout is vertical (data flows down: input at the top, output at the bottom), one row per vector and a band
    per Linear layer, so the figure keeps the same width whatever the depth and stays legible at page width (about
    1,000 px at 150 dpi). Long because it is one drawing: the rows, boxes and arrows share one layout."""
    from matplotlib.figure import Figure  # no pyplot: no global backend or figure state
    from matplotlib.patches import FancyBboxPatch, Polygon, Rectangle

    cols, heads = _walk(model)
    vae = heads is not None
    biggest = max(c.size for c in cols)
    lat = next(i for i, c in enumerate(cols) if c.role == "latent")

    def width(n):  # log scale: 4 and 1024 both readable
        return 0.5 + 2.9 * math.log2(max(n, 2)) / math.log2(max(biggest, 2))

    step, bar = 0.62, 0.24  # vertical distance between rows, a row's height (inches: the axes are 1:1)
    ys, y = [], 0.0
    for c in cols:
        if vae and c.role == "latent":
            y -= step * 1.25  # the heads' row
        ys.append(y)
        y -= step
    x_lo, x_hi = -3.0, 4.3
    y_hi, y_lo = 0.75 + (0.35 if title else 0.0), ys[-1] - 0.75
    fig = Figure(figsize=(x_hi - x_lo, y_hi - y_lo), dpi=150)
    ax = fig.add_axes([0, 0, 1, 1])
    ax.set_axis_off()
    ax.set_xlim(x_lo, x_hi)
    ax.set_ylim(y_lo, y_hi)

    def row(cx, cy, n, role, w=None):
        w = w or width(n)
        ax.add_patch(Rectangle((cx - w / 2, cy - bar / 2), w, bar, facecolor=COLORS[role], edgecolor=EDGES[role],
                               lw=1.2, zorder=3))
        cells = min(n, 8)
        for k in range(1, cells):  # a vector drawn as cells, as in the report's figure
            xx = cx - w / 2 + k * w / cells
            ax.plot([xx, xx], [cy - bar / 2, cy + bar / 2], color=EDGES[role], lw=0.5, zorder=4)
        return w

    def band(x0, w0, y0, x1, w1, y1, text=None, tx=None):
        # a Linear layer: a band from one vector's row down to the next
        ax.add_patch(Polygon([(x0 - w0 / 2, y0 - bar / 2), (x0 + w0 / 2, y0 - bar / 2), (x1 + w1 / 2, y1 + bar / 2),
                              (x1 - w1 / 2, y1 + bar / 2)], closed=True, facecolor="#e9e9e9", edgecolor="#b5b5b5",
                             lw=0.6, alpha=0.85, zorder=1))
        if text:
            ax.text(tx if tx is not None else max(w0, w1) / 2 + 0.15, (y0 + y1) / 2, text, ha="left", va="center",
                    fontsize=9, color="#333333", zorder=2)

    names = {"input": "x", "output": "x\u0302 = d(z)"}
    for i, c in enumerate(cols):
        w = row(0.0, ys[i], c.size, c.role)
        ax.text(-w / 2 - 0.12, ys[i], f"{c.size}", ha="right", va="center", fontsize=10, zorder=5)
        label = names.get(c.role)
        if c.role == "latent":
            label = "z = \u03bc + \u03b5\u00b7\u03c3" if vae else "z = e(x)"
        right = w / 2 + 0.12
        if c.act:  # the activation applied to this vector
            ax.add_patch(FancyBboxPatch((right, ys[i] - 0.11), 0.62, 0.22, boxstyle="round,pad=0.02",
                                        facecolor="#fff6d8", edgecolor="#b8a060", lw=0.7, zorder=3))
            ax.text(right + 0.31, ys[i], c.act, ha="center", va="center", fontsize=8.5, zorder=4)
            right += 0.75
        if label:
            ax.text(right, ys[i], label, ha="left", va="center", fontsize=11, fontstyle="italic", zorder=5)
    for i in range(len(cols) - 1):
        a, b = cols[i], cols[i + 1]
        if vae and i + 1 == lat:
            # trunk -> mu and log-variance heads (two Linear layers) -> the sample z
            hy = (ys[i] + ys[i + 1]) / 2
            hw = width(min(heads)) * 0.8
            for sgn, n, name in ((-1, heads[0], "\u03bc"), (1, heads[1], "log \u03c3\u00b2")):
                hx = sgn * (hw / 2 + 0.25)
                band(sgn * width(a.size) / 4, width(a.size) / 2, ys[i], hx, hw, hy)  # each head from its half
                row(hx, hy, n, "latent", hw)
                ax.text(hx + sgn * (hw / 2 + 0.1), hy, f"{name} ({n})\nLinear {a.size}\u2192{n}",
                        ha="left" if sgn > 0 else "right", va="center", fontsize=8.5, zorder=5)
                ax.annotate("", xy=(0.0, ys[i + 1] + bar / 2), xytext=(hx, hy - bar / 2),
                            arrowprops=dict(arrowstyle="-|>", color=EDGES["latent"], lw=1.0), zorder=2)
            ax.text(-width(b.size) / 2 - 0.55, ys[i + 1], "\u03b5 ~ N(0, I)\neval: z = \u03bc", ha="right",
                    va="center", fontsize=8, color="#333333")
            continue
        band(0.0, width(a.size), ys[i], 0.0, width(b.size), ys[i + 1], f"Linear {a.size}\u2192{b.size}")

    # encoder / decoder brackets on the left
    enc_y1 = ys[lat] if not vae else (ys[lat - 1] + ys[lat]) / 2
    bx = x_lo + 0.55
    for y0, y1, text in ((ys[0], enc_y1, "Encoder e"), (ys[lat], ys[-1], "Decoder d")):
        ax.plot([bx + 0.08, bx, bx, bx + 0.08], [y0, y0, y1, y1], color="#555555", lw=1.0)
        ax.text(bx - 0.08, (y0 + y1) / 2, text, ha="right", va="center", fontsize=11, rotation=90)
    n_par = sum(p.numel() for p in model.parameters())
    if title:
        ax.text((x_lo + x_hi) / 2, y_hi - 0.2, title, ha="center", va="top", fontsize=13)
    note = f"{n_par:,} parameters; band = Linear layer"
    if any(c.act == "GELU" for c in cols):
        note += "; GELU = exact (erf) GELU"
    ax.text((x_lo + x_hi) / 2, y_lo + 0.25, note, ha="center", va="center", fontsize=8.5, color="#555555")
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", facecolor="white")
    return path
