"""The figure of ``studies.cluster_fne`` (Fig. 2 from the sampler's side) and its caption."""
from __future__ import annotations

import numpy as np

from ensembles.stats import KGamma

from . import paper, plots
from .cluster_fne import DEM_ALL_MIN, DEM_SAME_MIN, MIN_FIT_GRAINS, MIN_PLOT_GRAINS, paper_record
from .cluster_fne_report import too_few


def _histograms(ax, p, z, classes, fits, what, why):
    """Per-class histograms of p (steps, sqrt(n) bins, 4-30) and the k-gamma of each class's fit
    (dashed); ``why`` written across the panel when no class has enough grains."""
    import matplotlib.pyplot as plt
    for col, c in zip(plt.cm.viridis(np.linspace(0, 1, max(len(classes), 1))), classes):
        x = p[..., z == c].ravel()
        h, e = np.histogram(x, bins=int(np.clip(np.sqrt(x.size), 4, 30)), density=True)
        ax.stairs(h, e, color=col, label=f"z={c}")
        f = fits.get(c)
        if f is not None:
            grid = np.linspace(e[0], e[-1], 200)
            ax.plot(grid, KGamma(f["k"], f["alpha_inv"]).pdf(grid), "--", color=col, lw=0.8)
    ax.set_xlabel("p (N), sum of a grain's normal contact forces")
    ax.set_ylabel("probability density (1/N)")
    ax.set_title(what, fontsize=9)
    if classes:
        plots.style_legend(ax, [("--", "k-gamma fit (moments)")], fontsize=7)
    else:
        plots.say_empty(ax, "No histogram: " + why)


def figure(results, path_base):
    """Fig. 2 from the sampler's side: per-z pressure histograms of the sampled networks and of
    the DEM (the same inner grains), each with its k-gamma fits (dashed); k against z with the
    fitted k_f(z) lines (sampler, DEM's whole interior) and the paper's; <p> alpha and the per-z
    alpha^-1 against z (sampled at the DEM's alpha, and rescaled to the alpha matching the DEM's
    mean p where the boundary is free), beside the DEM's. Classes too small to fit are named in
    the panels and the title."""
    fig, (ax, dx, bx, mx, tx) = plots.figure(5, (22, 4.6))
    res0 = results[0]
    classes = sorted(c for c in res0["sampled"] if res0["sampled"][c]["grains"] >= MIN_PLOT_GRAINS)
    why = too_few(res0, MIN_PLOT_GRAINS, "a histogram") or ""
    _histograms(ax, res0["_p"], res0["_z"], classes, res0["sampled"],
                f"sampled ({res0['boundary']} boundary)", why)
    _histograms(dx, res0["_dem_p"], res0["_z"], classes, res0["dem_same_grains"],
                "DEM, the same inner grains", why)
    alpha = res0["alpha"]
    x = np.array(sorted(res0["dem_interior"]), float)
    for i, (res, fmt) in enumerate(zip(results, ("o", "s", "^"))):
        _sampled_points(bx, mx, tx, res, fmt, f"C{i}", x, alpha)
    _dem_points(bx, mx, tx, res0, x, alpha)
    for a, ylabel, log in ((bx, "k (dimensionless, log axis)", True),
                           (mx, r"$\langle p \rangle \alpha$ (dimensionless; $\alpha$: the DEM's)", False),
                           (tx, r"$\alpha^{-1}$ per z (N, log axis)", True)):
        a.set_xlabel("contacts z (the DEM's, per grain)")
        a.set_ylabel(ylabel)
        if log:
            a.set_yscale("log")
        a.legend(fontsize=6)
    notes = [f"{r['boundary']}: {too_few(r)}" for r in results if too_few(r)]
    fig.suptitle(f"P_wall = {res0['P_wall']} Pa: cluster of {res0['grains']} grains "
                 f"({res0['inner_grains']} inner) at the DEM's alpha"
                 + "".join(f"\nnot fitted, {n}" for n in notes), fontsize=10)
    plots.save(fig, path_base)


def _sampled_points(bx, mx, tx, res, fmt, col, x, alpha):
    """One boundary's sampled k, <p> alpha and alpha^-1 per z (and its k_f(z) line) on the panels."""
    cs = sorted(res["sampled"])
    label = f"sampler, {res['boundary']} boundary"
    sam = [res["sampled"][c] for c in cs]
    bx.errorbar(cs, [v["k"] for v in sam], [v["k_err"] for v in sam], fmt=fmt, color=col, label=label)
    line = res.get("k_f_of_z_sampled")
    if line:
        bx.plot(x, line["slope"] * x + line["intercept"], "-", lw=0.8, color=col,
                label=f"{label}, fit: {line['slope']:.2f} z {line['intercept']:+.2f}")
    mx.plot(cs, [v["mean_p"] * alpha for v in sam], fmt, color=col, label=label)
    tx.errorbar(cs, [v["alpha_inv"] for v in sam], [v["alpha_inv_err"] for v in sam], fmt=fmt,
                color=col, label=f"{label}, DEM alpha")
    if "alpha_matching_mean_p" in res:
        r = res["mean_p_ratio_dem_over_sampled"]     # free: forces scale as 1 / alpha
        tx.errorbar(cs, [v["alpha_inv"] * r for v in sam], [v["alpha_inv_err"] * r for v in sam],
                    fmt=fmt, color=col, mfc="none", label=f"{label}, alpha matching <p>")


def _dem_points(bx, mx, tx, res0, x, alpha):
    """The DEM's per-z fits (whole interior, the cluster's inner grains), its k_f(z) line and the paper's."""
    for key, fmt, label in (("dem_interior", "kD", "DEM, whole interior"),
                            ("dem_same_grains", "kx", "DEM, the same inner grains")):
        dem = res0[key]
        cs = sorted(dem)
        bx.errorbar(cs, [dem[c]["k"] for c in cs], [dem[c]["k_err"] for c in cs], fmt=fmt, label=label)
        mx.plot(cs, [dem[c]["k"] * dem[c]["alpha_inv"] * alpha for c in cs], fmt, label=label)
        tx.errorbar(cs, [dem[c]["alpha_inv"] for c in cs], [dem[c]["alpha_inv_err"] for c in cs],
                    fmt=fmt, label=label)
    line = res0["k_f_of_z_dem"]
    bx.plot(x, line["slope"] * x + line["intercept"], "k-", lw=0.8,
            label=f"DEM interior, fit: {line['slope']:.2f} z {line['intercept']:+.2f}")
    ref = paper_record()
    bx.plot(x, ref["k_f_slope"] * x + ref["k_f_intercept"], "k--", label=paper.line_label("forces.k_f_of_z", "z"))
    if res0["P_wall"] == 55.5:
        tx.axhline(ref["per_z_alpha_inv_N"], color="k", ls="--", lw=0.8, label="paper (55.5 Pa)")


CAPTION = ("Sampler Fig. 2. Panels 1-2: per-z histograms (steps) of the pressure p per inner grain, "
           "sampled (all samples pooled) and the DEM's for the same grains; dashed: the k-gamma of "
           "each class's moments fit. Panel 3: k per z (log axis); markers: sampler per boundary, "
           "DEM whole interior (diamonds), DEM same inner grains (crosses); thin solid lines: "
           "fitted k_f(z) = a z + b (coloured: sampler, black: DEM interior); black dashed: the "
           "paper's 0.63 z - 0.5. Panel 4: <p> alpha per z. Panel 5: alpha^-1 per z (N, log axis), "
           "open markers: rescaled to the alpha matching the DEM's <p> (free boundary); dashed: the "
           "paper's per-z alpha^-1 at 55.5 Pa. A class is fitted with at least "
           f"{MIN_FIT_GRAINS} inner grains, drawn in panels 1-2 and the sampler's line with "
           f"{MIN_PLOT_GRAINS}; the DEM's fits need {DEM_SAME_MIN} (same grains) and "
           f"{DEM_ALL_MIN} (interior).")
