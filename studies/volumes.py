"""Voronoi-volume analysis of the reference packings (paper Fig. 1 and Eq. 5).

    python -m studies.volumes --out results/volumes [--packing DIR ...] [--min-count 100]

Per packing (interior, non-rattler grains): global k-gamma fit of V_voro; fits per face class s by
moments (Eq. 4), least squares on the histogram and maximum likelihood, with error bars; the law
k_v = a s + b; chi per class; one-sample KS of every fitted class and a two-sample KS of the
global distribution against the fitted per-class mixture. V_min: fixed V_min = 1.325 v_grain (the
paper's references) and fitted (3-parameter MLE of the global distribution), both reported.
Across packings: chi against phi and the constant A of chi = A (1/phi - V_min/v_grain) (Eq. 5).
The KS p-values (mixture and smallest per class) are against the sampler's draws.
Writes volumes.json, volumes.md and fig1.png/pdf.
"""
from __future__ import annotations

import argparse
import os
import warnings

import numpy as np
from scipy import stats

from dem_reference.analysis import VMIN_OVER_VGRAIN
from ensembles.provenance import provenance, write_json_atomic
from ensembles.stats import KGamma, fit_by_class, fit_mle, fit_moments
from ensembles.volumes import VoronoiCellModel

from . import data, paper, plots
from .plots import class_histograms

__all__ = ["VMIN_OVER_VGRAIN", "analyse_volumes", "equation_of_state", "main", "paper_record"]


def paper_record():
    """The paper's numbers this study compares with (volumes.json's "paper")."""
    t = lambda path: float(paper.target(path).value)  # noqa: E731
    return {"k_v": t("volumes.global_k_v"), "chi_over_d3": t("volumes.global_chi_over_d3"),
            "per_s_chi_over_d3": t("volumes.per_s_chi_over_d3"), "k_v_slope": t("volumes.k_v_of_s.slope"),
            "k_v_intercept": t("volumes.k_v_of_s.intercept"), "A_over_d3": t("references_in_paper.eos_A_over_d3")}


def analyse_volumes(folder, min_count=100, seed=0):
    pk, table = data.analysed(folder)
    grains = table.select(interior=True, rattler=False)
    v, s = grains.volume, grains.faces
    r = float(np.mean(table.radius))
    d3, vg = (2 * r) ** 3, 4.0 / 3.0 * np.pi * r ** 3
    vmins = {"fixed": VMIN_OVER_VGRAIN * vg}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        free = fit_mle(v, loc=None)
    vmins["fitted"] = free.loc
    phi = float(np.sum(4.0 / 3.0 * np.pi * grains.radius ** 3) / np.sum(v))
    out = {"folder": str(folder), "P_wall": pk.meta.get("pressure"), "n": len(grains), "phi": phi,
           "d3": d3, "v_grain": vg, "by_vmin": {}}
    for name, vmin in vmins.items():
        g = fit_moments(v, vmin)
        fits = fit_by_class(v, s, methods=("moments", "lsq", "mle"), min_count=min_count, loc=vmin)
        line = fits.line("moments")
        chi, chi_err = fits.weighted_theta("moments")
        ks = {}
        rng = np.random.default_rng(seed)
        mix = []
        ks2 = {}
        for c in fits.labels("moments"):
            f = fits.fits["moments"][c]
            x = v[s == c]
            ks[c] = float(stats.kstest(x, KGamma(f.k, f.theta, f.loc).cdf).pvalue)
            # the elementary-cell sampler at the class's fit: k_v(s) cells of excess volume chi
            # each, v_min = V_min / k_v(s) so that the location k_v v_min is the fixed V_min
            model = VoronoiCellModel({int(c): f.k}, f.theta, f.loc / f.k)
            draw = model.sample(np.full(len(x), int(c)), rng)
            ks2[c] = float(stats.ks_2samp(x, draw).pvalue)
            mix.append(draw)
        fitted = np.isin(s, fits.labels("moments"))
        out["by_vmin"][name] = {
            "V_min_over_v_grain": vmin / vg,
            "global": {"k_v": g.k, "k_err": g.k_err, "chi_over_d3": g.theta / d3, "chi_err": g.theta_err / d3},
            "k_v_of_s": {"slope": line.slope, "slope_err": line.slope_err,
                         "intercept": line.intercept, "intercept_err": line.intercept_err},
            "chi_per_class_over_d3": chi / d3, "chi_per_class_err": chi_err / d3,
            "classes": [dict(row, theta_over_d3=row.get("theta", np.nan) / d3) if row["method"] else row
                        for row in fits.as_rows()],
            "ks_per_class_p": ks, "ks2_sampler_per_class_p": ks2,
            "ks_mixture_p": float(stats.ks_2samp(v[fitted], np.concatenate(mix)).pvalue),
            "A_over_d3_from_eq5": (g.theta / d3) / (1.0 / phi - vmin / vg) if 1.0 / phi > vmin / vg else None,
        }
        out["by_vmin"][name]["_fits"] = fits
    out["_v"], out["_s"] = v, s
    return out


def figure(res, path_base):
    """Fig. 1: per-face-class histograms of V_voro / d^3 with their fits (left), k_v against s
    with our line and the paper's (right); V_min fixed at 1.325 v_grain."""
    fig, (ax, bx) = plots.figure(2, (11, 4.2))
    sel = res["by_vmin"]["fixed"]
    fits, v, s, d3 = sel["_fits"], res["_v"], res["_s"], res["d3"]
    class_histograms(ax, fits, v, s, d3, class_name="s")
    ax.set_xlabel(r"$V_{voro} / d^3$ (Voronoi volume in units of $d^3$)")
    ax.set_ylabel(r"probability density (per unit $V/d^3$)")
    x, k, e = fits.column("moments", "k")
    bx.errorbar(x, k, e, fmt="o", label=r"$k_v$ per face class (moments fit, 1$\sigma$)")
    line = fits.line("moments")
    bx.plot(x, line(x), "-", label=f"ours: k_v = {line.slope:.2f}({line.slope_err:.2f}) s {line.intercept:+.1f}")
    a, b = paper.target("volumes.k_v_of_s.slope").value, paper.target("volumes.k_v_of_s.intercept").value
    bx.plot(x, a * x + b, "--", label=paper.line_label("volumes.k_v_of_s", "s"))
    bx.set_xlabel("faces s (per Voronoi cell)")
    bx.set_ylabel(r"$k_v$ (dimensionless)")
    bx.legend(fontsize=8)
    fig.suptitle(f"P_wall = {res['P_wall']} Pa, {res['n']} interior grains, V_min = 1.325 v_grain")
    plots.save(fig, path_base)


CAPTION = ("Fig. 1. Left: histograms (points) of the Voronoi volume of the interior non-rattler "
           "grains per face class s, in units of d^3; solid lines: the k-gamma fit by moments "
           "(Eq. 4), dotted: the least-squares fit to the histogram, both with V_min = 1.325 v_grain. "
           "Right: k_v per face class (moments fit, 1-sigma error bars); solid: our weighted line "
           "k_v = a s + b; dashed: the paper's 2.9 s - 19.")


def equation_of_state(results):
    """Eq. 5 across packings (V_min = 1.325 v_grain): per packing A = chi / (1/phi - V_min/v_grain)
    from the global fit; one A through every packing (weighted, through the origin) and its chi^2,
    which says whether a single A describes them."""
    rows = []
    for r in results:
        b = r["by_vmin"]["fixed"]["global"]
        x = 1.0 / r["phi"] - VMIN_OVER_VGRAIN
        rows.append({"P_wall": r["P_wall"], "phi": r["phi"], "x": x, "chi_over_d3": b["chi_over_d3"],
                     "chi_err": b["chi_err"], "A_over_d3": b["chi_over_d3"] / x, "A_err": b["chi_err"] / x})
    out = {"rows": rows, "paper_A_over_d3": paper_record()["A_over_d3"]}
    if len(rows) >= 2:
        x = np.array([r["x"] for r in rows])
        y = np.array([r["chi_over_d3"] for r in rows])
        w = 1.0 / np.array([r["chi_err"] for r in rows]) ** 2
        a = float(np.sum(w * x * y) / np.sum(w * x * x))
        out.update(A_over_d3=a, A_err=float(1.0 / np.sqrt(np.sum(w * x * x))),
                   chi2=float(np.sum(w * (y - a * x) ** 2)), ndof=len(rows) - 1)
    return out


def eos_lines(eos):
    lines = ["\nEquation of state (Eq. 5, V_min = 1.325 v_grain, global chi):", "",
             "| P_wall | phi | 1/phi - V_min/v_grain | chi/d^3 | A/d^3 |", "|---|---|---|---|---|"]
    for r in eos["rows"]:
        lines.append(f"| {r['P_wall']} | {r['phi']:.4f} | {r['x']:.4f} | {r['chi_over_d3']:.4f}({r['chi_err']:.4f}) | "
                     f"{r['A_over_d3']:.4f}({r['A_err']:.4f}) |")
    if "A_over_d3" in eos:
        lines.append(f"\nOne A through all packings: {eos['A_over_d3']:.4f}({eos['A_err']:.4f}) d^3, chi^2 = "
                     f"{eos['chi2']:.2f} for {eos['ndof']} dof (paper: {eos['paper_A_over_d3']} d^3).")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/volumes", help="output folder (default: %(default)s)")
    ap.add_argument("--packing", nargs="*", default=None,
                    help="packing folders (default: every shipped reference packing)")
    ap.add_argument("--min-count", type=int, default=100,
                    help="fewest grains for a face class to be fitted (default: %(default)s)")
    args = ap.parse_args(argv)
    folders = data.folders(args.packing)
    os.makedirs(args.out, exist_ok=True)
    results = [analyse_volumes(f, args.min_count) for f in folders]
    ref = paper_record()
    lines = ["| P_wall | V_min | n | phi | k_v | chi/d^3 | k_v(s) slope | intercept | chi/d^3 per s | "
             "KS mixture p | smallest per-class KS p |",
             "|---|---|---|---|---|---|---|---|---|---|---|",
             f"| paper 55.5 | 1.325 | 80000 | - | {ref['k_v']} | {ref['chi_over_d3']} | 2.9(1) | -19(2) | 0.0085(4) | - | - |"]
    for res in results:
        figure(res, os.path.join(args.out, f"fig1_P{res['P_wall']}"))
        for name, b in res["by_vmin"].items():
            g, ln = b["global"], b["k_v_of_s"]
            lines.append(f"| {res['P_wall']} | {name} ({b['V_min_over_v_grain']:.3f}) | {res['n']} | {res['phi']:.4f} | "
                         f"{g['k_v']:.2f}({g['k_err']:.2f}) | {g['chi_over_d3']:.4f}({g['chi_err']:.4f}) | "
                         f"{ln['slope']:.2f}({ln['slope_err']:.2f}) | {ln['intercept']:.1f}({ln['intercept_err']:.1f}) | "
                         f"{b['chi_per_class_over_d3']:.4f}({b['chi_per_class_err']:.4f}) | {b['ks_mixture_p']:.3g} | "
                         f"{min(b['ks2_sampler_per_class_p'].values()):.3g} |")
    eos = equation_of_state(results)
    lines += eos_lines(eos)
    lines += plots.caption_lines("fig1_P*", CAPTION)
    with open(os.path.join(args.out, "volumes.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    clean = [{k: v for k, v in r.items() if not k.startswith("_")} for r in results]
    for r in clean:
        r["by_vmin"] = {n: {k: v for k, v in b.items() if not k.startswith("_")} for n, b in r["by_vmin"].items()}
    write_json_atomic(os.path.join(args.out, "volumes.json"), {"packings": clean, "paper": ref, "eos": eos,
                                                               "provenance": provenance(**vars(args))})
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
