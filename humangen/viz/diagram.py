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
    for a VAE the fc_mu / fc_logvar heads) to `path` (png, pdf or svg); returns the path. Long because it is one
    drawing: the columns, boxes and arrows share one coordinate layout computed at its top."""
    from matplotlib.figure import Figure  # no pyplot: no global backend or figure state
    from matplotlib.patches import FancyBboxPatch, Polygon, Rectangle

    cols, heads = _walk(model)
    vae = heads is not None
    biggest = max(c.size for c in cols)

    def height(n):  # log scale: 4 and 1024 both readable
        return 0.55 + 3.0 * math.log2(n) / math.log2(max(biggest, 2))

    # x positions: one slot per column; the VAE gets an extra slot for its two heads before z
    xs, x = [], 0.0
    for i, c in enumerate(cols):
        if vae and c.role == "latent":
            x += 1.35  # the heads' slot
        xs.append(x)
        x += 1.35
    w = 0.34
    fig = Figure(figsize=(1.05 * x + 1.2, 5.0), dpi=150)
    ax = fig.add_axes([0.01, 0.02, 0.98, 0.86 if title else 0.93])
    ax.set_axis_off()
    top = height(biggest) / 2

    def column(cx, n, role, cy=0.0, label=None):
        h = height(n)
        ax.add_patch(Rectangle((cx - w / 2, cy - h / 2), w, h, facecolor=COLORS[role], edgecolor=EDGES[role],
                               lw=1.2, zorder=3))
        cells = min(n, 8)
        for k in range(1, cells):  # a vector drawn as cells, as in the report's figure
            yy = cy - h / 2 + k * h / cells
            ax.plot([cx - w / 2, cx + w / 2], [yy, yy], color=EDGES[role], lw=0.5, zorder=4)
        ax.text(cx, cy - h / 2 - 0.12, f"{n}", ha="center", va="top", fontsize=8.5, zorder=5)
        if label:
            ax.text(cx, cy + h / 2 + 0.12, label, ha="center", va="bottom", fontsize=10, zorder=5,
                    fontstyle="italic")

    def band(x0, h0, y0, x1, h1, y1, text=None):
        # a Linear layer: a band from one vector's column to the next
        ax.add_patch(Polygon([(x0 + w / 2, y0 + h0 / 2), (x1 - w / 2, y1 + h1 / 2), (x1 - w / 2, y1 - h1 / 2),
                              (x0 + w / 2, y0 - h0 / 2)], closed=True, facecolor="#e9e9e9", edgecolor="#b5b5b5",
                             lw=0.6, alpha=0.85, zorder=1))
        if text:
            ax.text((x0 + x1) / 2, (y0 + y1) / 2, text, ha="center", va="center", fontsize=7, color="#333333",
                    zorder=2, rotation=90)

    hs = [height(c.size) for c in cols]
    lat = next(i for i, c in enumerate(cols) if c.role == "latent")
    hh = height(min(heads)) * 0.8 if vae else 0.0  # the heads, a little smaller so both fit beside the trunk
    head_off = hh / 2 + 0.2
    upper = max(top, head_off + hh / 2 + 0.55)  # room for the heads' labels
    for i, c in enumerate(cols):
        label = {"input": "x", "output": "x\u0302 = d(z)"}.get(c.role)
        if c.role == "latent":
            label = "z = \u03bc + \u03b5\u00b7\u03c3" if vae else "z = e(x)"
        column(xs[i], c.size, c.role, label=label)
        if c.act:  # the activation applied to this vector
            ax.add_patch(FancyBboxPatch((xs[i] - 0.27, -top - 0.72), 0.54, 0.26, boxstyle="round,pad=0.02",
                                        facecolor="#fff6d8", edgecolor="#b8a060", lw=0.7, zorder=3))
            ax.text(xs[i], -top - 0.59, c.act, ha="center", va="center", fontsize=7, zorder=4)
    for i in range(len(cols) - 1):
        a, b = cols[i], cols[i + 1]
        if vae and i + 1 == lat:
            # trunk -> mu and log-variance heads (two Linear layers) -> the sample z
            hx = (xs[i] + xs[i + 1]) / 2
            for sgn, n, name in ((1, heads[0], "\u03bc"), (-1, heads[1], "log \u03c3\u00b2")):
                y = sgn * head_off
                band(xs[i], hs[i], 0.0, hx, hh, y)
                ax.add_patch(Rectangle((hx - w / 2, y - hh / 2), w, hh, facecolor=COLORS["latent"],
                                       edgecolor=EDGES["latent"], lw=1.2, zorder=3))
                for k in range(1, min(n, 8)):
                    yy = y - hh / 2 + k * hh / min(n, 8)
                    ax.plot([hx - w / 2, hx + w / 2], [yy, yy], color=EDGES["latent"], lw=0.5, zorder=4)
                txt = f"{name}  ({n})\nLinear {a.size}\u2192{n}"
                ax.text(hx, y + sgn * (hh / 2 + 0.08), txt, ha="center", va="bottom" if sgn > 0 else "top",
                        fontsize=7.5, zorder=5)
                ax.annotate("", xy=(xs[i + 1] - w / 2, 0.0), xytext=(hx + w / 2, y),
                            arrowprops=dict(arrowstyle="-|>", color=EDGES["latent"], lw=1.0), zorder=2)
            ax.text((hx + xs[i + 1]) / 2 + 0.05, -head_off - 0.1, "\u03b5 ~ N(0, I)\neval: z = \u03bc",
                    ha="center", va="top", fontsize=6.5, color="#333333")
            continue
        band(xs[i], hs[i], 0.0, xs[i + 1], hs[i + 1], 0.0, f"Linear {a.size}\u2192{b.size}")

    # encoder / decoder brackets
    enc_x1 = xs[lat] if not vae else (xs[lat - 1] + xs[lat]) / 2
    for x0, x1, text in ((xs[0], enc_x1, "Encoder e"), (xs[lat], xs[-1], "Decoder d")):
        y = upper + 0.62
        ax.plot([x0, x0, x1, x1], [y - 0.08, y, y, y - 0.08], color="#555555", lw=1.0)
        ax.text((x0 + x1) / 2, y + 0.06, text, ha="center", va="bottom", fontsize=11)
    n_par = sum(p.numel() for p in model.parameters())
    if title:
        fig.suptitle(title, fontsize=12, y=0.985)
    note = f"{n_par:,} parameters; band = Linear layer"
    if any(c.act == "GELU" for c in cols):
        note += "; GELU = exact (erf) GELU"
    ax.text(xs[-1] + w / 2, -top - 1.05, note, ha="right", va="top", fontsize=7.5, color="#555555")
    ax.set_xlim(xs[0] - 0.6, xs[-1] + 0.6)
    ax.set_ylim(-max(top, upper) - 1.45, upper + 1.15)
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=path.suffix.lstrip(".") or "png", bbox_inches="tight", facecolor="white")
    return path
