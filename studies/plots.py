"""Figure panels shared by the studies."""
from __future__ import annotations

import numpy as np

from ensembles.stats import KGamma


def class_histograms(ax, fits, values, classes, scale=1.0, bins=30):
    """Per-class density histograms (points) with the moments fit (solid) and the least-squares
    fit (dotted), values divided by ``scale`` (the paper's Fig. 1 and 2, left)."""
    import matplotlib.pyplot as plt
    labels = fits.labels("moments")
    top = 0.0
    for col, c in zip(plt.cm.viridis(np.linspace(0, 1, len(labels))), labels):
        x = values[classes == c] / scale
        h, edges = np.histogram(x, bins=bins, density=True)
        ax.plot(0.5 * (edges[1:] + edges[:-1]), h, "o", ms=3, color=col, label=f"{c}")
        top = max(top, h.max())
        grid = np.linspace(edges[0], edges[-1], 200)
        for method, style in (("moments", "-"), ("lsq", ":")):
            f = fits.fits.get(method, {}).get(c)
            if f is not None:
                ax.plot(grid, KGamma(f.k, f.theta / scale, f.loc / scale).pdf(grid), style, color=col)
    ax.set_ylim(0, 1.3 * top)          # a k < 1 fit diverges at its location
    ax.set_ylabel("density")
    ax.legend(fontsize=7)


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
