"""Figure panels shared by the studies, and the caption each study prints beside its figures."""
from __future__ import annotations

import numpy as np

from ensembles.stats import KGamma

#: line styles of the per-class histogram panels (Fig. 1 and 2, left), explained in the captions
HIST_STYLES = (("moments", "-", "moments fit"), ("lsq", ":", "least-squares fit"))


def class_histograms(ax, fits, values, classes, scale=1.0, bins=30, class_name="s", log=False):
    """Per-class density histograms (points) with the moments fit (solid) and the least-squares
    fit (dotted), values divided by ``scale`` (the paper's Fig. 1 and 2, left). ``log``: a
    logarithmic density axis (every class visible beside a diverging k < 1 class)."""
    import matplotlib.pyplot as plt
    labels = fits.labels("moments")
    tops, lows = [], []
    for col, c in zip(plt.cm.viridis(np.linspace(0, 1, len(labels))), labels):
        x = values[classes == c] / scale
        h, edges = np.histogram(x, bins=bins, density=True)
        ax.plot(0.5 * (edges[1:] + edges[:-1]), h, "o", ms=3, color=col, label=f"{class_name} = {c}")
        tops.append(h.max())
        lows.append(h[h > 0].min())
        grid = np.linspace(edges[0], edges[-1], 200)
        for method, style, _ in HIST_STYLES:
            f = fits.fits.get(method, {}).get(c)
            if f is not None:
                ax.plot(grid, KGamma(f.k, f.theta / scale, f.loc / scale).pdf(grid), style, color=col)
    if log:
        ax.set_yscale("log")
        ax.set_ylim(0.5 * min(lows), 2.0 * max(tops))
    else:
        ax.set_ylim(0, 1.3 * max(tops))          # a k < 1 fit diverges at its location
    style_legend(ax, [(s, name) for _, s, name in HIST_STYLES], fontsize=7)


def style_legend(ax, styles, **kw):
    """The axis legend with one black proxy line per (linestyle, label) added after its entries."""
    from matplotlib.lines import Line2D
    handles, labels = ax.get_legend_handles_labels()
    for style, label in styles:
        handles.append(Line2D([], [], color="k", ls=style, lw=1))
        labels.append(label)
    ax.legend(handles, labels, **kw)


def say_empty(ax, why, width=34):
    """Write ``why`` across an empty panel (the reason it has no data), wrapped to ``width`` characters."""
    import textwrap
    ax.text(0.5, 0.5, "\n".join(textwrap.wrap(why, width)), transform=ax.transAxes, ha="center",
            va="center", fontsize=7, bbox={"boxstyle": "round", "fc": "w", "ec": "0.6"})


def caption_lines(name, text):
    """Markdown lines of a figure's caption (the study prints them and writes them to its .md)."""
    return ["", f"Figure {name}: {text}"]


def figure(ncols=2, size=(11, 4.2)):
    """A headless matplotlib figure with ``ncols`` panels."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt.subplots(1, ncols, figsize=size)


def save(fig, path_base):
    """Write ``path_base``.png and .pdf and close the figure."""
    import matplotlib.pyplot as plt
    fig.tight_layout()
    for ext in ("png", "pdf"):
        fig.savefig(f"{path_base}.{ext}", dpi=120)
    plt.close(fig)
