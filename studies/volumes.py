"""Voronoi-volume analysis of the reference packings (paper Fig. 1 and Eq. 5).

    python -m studies.volumes --out results/volumes [--packing DIR ...] [--min-count 100]

Per packing (interior, non-rattler grains): global k-gamma fit of V_voro; fits per face class s by
moments (Eq. 4), least squares on the histogram and maximum likelihood, with error bars; the law
k_v = a s + b (weighted, chi^2/dof, errors Birge-scaled); chi per class (inverse-variance mean,
the same); KS of every fitted class against its moments fit and of the pooled volumes against the
count-weighted mixture of the class fits, each p-value from a parametric bootstrap that refits
every resample (studies.gof; the location V_min held). V_min: fixed V_min = 1.325 v_grain (the
paper's references) and fitted (3-parameter MLE of the global distribution, held fixed in the
KS resamples), both reported. Across packings: chi against phi and the constant A of
chi = A (1/phi - V_min/v_grain) (Eq. 5), a weighted mean of the packings' A with its chi^2/dof.
(No KS of the DEM against the elementary-cell sampler: its draws are the fitted Gamma itself,
k_v(s) exponential cells of mean chi, so such a test says nothing the fitted-law test does not.)
Writes volumes.json, volumes.md and fig1.png/pdf.
"""
from __future__ import annotations

import argparse
import os
import warnings

import numpy as np
from dem_reference.analysis import VMIN_OVER_VGRAIN
from ensembles.provenance import provenance, write_json_atomic
from ensembles.stats import fit_by_class, fit_mle, fit_moments, weighted_mean

from . import data, gof, paper, plots
from .args import at_least, packing_folder
from .plots import class_histograms

__all__ = ["VMIN_OVER_VGRAIN", "analyse_volumes", "equation_of_state", "main", "paper_record"]


def paper_record():
    """The paper's numbers this study compares with (volumes.json's "paper")."""
    t = lambda path: float(paper.target(path).value)  # noqa: E731
    return {"k_v": t("volumes.global_k_v"), "chi_over_d3": t("volumes.global_chi_over_d3"),
            "per_s_chi_over_d3": t("volumes.per_s_chi_over_d3"), "k_v_slope": t("volumes.k_v_of_s.slope"),
            "k_v_intercept": t("volumes.k_v_of_s.intercept"), "A_over_d3": t("references_in_paper.eos_A_over_d3")}


def analyse_volumes(folder, min_count=100, seed=0, ks_boot=gof.KS_BOOT):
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
    out = {"folder": data.label(folder), "P_wall": pk.meta.get("pressure"), "n": len(grains), "phi": phi,
           "d3": d3, "v_grain": vg, "by_vmin": {}}
    for name, vmin in vmins.items():
        g = fit_moments(v, vmin)
        fits = fit_by_class(v, s, methods=("moments", "lsq", "mle"), min_count=min_count, loc=vmin)
        line = fits.line("moments")
        chi = fits.weighted_theta("moments")
        labels = fits.labels("moments")
        ks = {c: gof.kgamma_ks(v[s == c], vmin, ks_boot, seed + int(c)) for c in labels}
        fitted = np.isin(s, labels)
        out["by_vmin"][name] = {
            "V_min_over_v_grain": vmin / vg,
            "global": {"k_v": g.k, "k_err": g.k_err, "chi_over_d3": g.theta / d3, "chi_err": g.theta_err / d3},
            "k_v_of_s": line.as_dict(),
            "chi_per_class_over_d3": chi.value / d3, "chi_per_class_err": chi.err / d3,
            "chi_per_class_fit": {"chi2": chi.chi2, "dof": chi.dof, "birge": chi.birge},
            "classes": [dict(row, theta_over_d3=row.get("theta", np.nan) / d3) if row["method"] else row
                        for row in fits.as_rows()],
            "ks_per_class_p": {c: t["p"] for c, t in ks.items()},
            "ks_per_class_D": {c: t["D"] for c, t in ks.items()},
            "ks_mixture_p": gof.kgamma_mixture_ks(v[fitted], s[fitted], vmin, ks_boot, seed)["p"],
            "ks_method": f"parametric bootstrap, {ks_boot} refitted resamples (seed {seed})",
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
    from the global fit; one A through every packing: the weighted line through the origin, which
    is the inverse-variance mean of the packings' A (``weighted_mean``: its chi^2 says whether a
    single A describes them, and its error is Birge-scaled when chi^2/dof > 1)."""
    rows = []
    for r in results:
        b = r["by_vmin"]["fixed"]["global"]
        x = 1.0 / r["phi"] - VMIN_OVER_VGRAIN
        rows.append({"P_wall": r["P_wall"], "phi": r["phi"], "x": x, "chi_over_d3": b["chi_over_d3"],
                     "chi_err": b["chi_err"], "A_over_d3": b["chi_over_d3"] / x, "A_err": b["chi_err"] / x})
    out = {"rows": rows, "paper_A_over_d3": paper_record()["A_over_d3"]}
    if len(rows) >= 2:
        a = weighted_mean([r["A_over_d3"] for r in rows], [r["A_err"] for r in rows])
        out.update(A_over_d3=a.value, A_err=a.err, chi2=a.chi2, ndof=a.dof, birge=a.birge)
    return out


def eos_lines(eos):
    lines = ["\nEquation of state (Eq. 5, V_min = 1.325 v_grain, global chi):", "",
             "| P_wall | phi | 1/phi - V_min/v_grain | chi/d^3 | A/d^3 |", "|---|---|---|---|---|"]
    for r in eos["rows"]:
        lines.append(f"| {r['P_wall']} | {r['phi']:.4f} | {r['x']:.4f} | {r['chi_over_d3']:.4f}({r['chi_err']:.4f}) | "
                     f"{r['A_over_d3']:.4f}({r['A_err']:.4f}) |")
    if "A_over_d3" in eos:
        lines.append(f"\nOne A through all packings: {eos['A_over_d3']:.4f}({eos['A_err']:.4f}) d^3, chi^2 = "
                     f"{eos['chi2']:.2f} for {eos['ndof']} dof (error x {eos['birge']:.2f}, the Birge ratio "
                     f"where chi^2/dof > 1; paper: {eos['paper_A_over_d3']} d^3).")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="granular-ensembles volumes", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/volumes", help="output folder (default: %(default)s)")
    ap.add_argument("--packing", nargs="*", default=None, type=packing_folder,
                    help="packing folders (default: every shipped reference packing)")
    ap.add_argument("--min-count", type=at_least(3, "a class fit needs 3 grains"), default=100,
                    help="fewest grains for a face class to be fitted (default: %(default)s)")
    args = ap.parse_args(argv)
    folders = data.folders(args.packing)
    os.makedirs(args.out, exist_ok=True)
    results = [analyse_volumes(f, args.min_count) for f in folders]
    ref = paper_record()
    lines = ["| P_wall | V_min | n | phi | k_v | chi/d^3 | k_v(s) slope | intercept | chi^2/dof (k_v(s)) | "
             "chi/d^3 per s | chi^2/dof (chi per s) | KS mixture p | smallest per-class KS p |",
             "|" + "---|" * 13,
             f"| paper 55.5 | 1.325 | 80000 | - | {ref['k_v']} | {ref['chi_over_d3']} | 2.9(1) | -19(2) | - | "
             "0.0085(4) | - | - | - |"]
    for res in results:
        figure(res, os.path.join(args.out, f"fig1_P{res['P_wall']}"))
        for name, b in res["by_vmin"].items():
            g, ln, cf = b["global"], b["k_v_of_s"], b["chi_per_class_fit"]
            lines.append(f"| {res['P_wall']} | {name} ({b['V_min_over_v_grain']:.3f}) | {res['n']} | {res['phi']:.4f} | "
                         f"{g['k_v']:.2f}({g['k_err']:.2f}) | {g['chi_over_d3']:.4f}({g['chi_err']:.4f}) | "
                         f"{ln['slope']:.2f}({ln['slope_err']:.2f}) | {ln['intercept']:.1f}({ln['intercept_err']:.1f}) | "
                         f"{ln['chi2']:.1f}/{ln['dof']} | "
                         f"{b['chi_per_class_over_d3']:.4f}({b['chi_per_class_err']:.4f}) | {cf['chi2']:.1f}/{cf['dof']} | "
                         f"{b['ks_mixture_p']:.3g} | {min(b['ks_per_class_p'].values()):.3g} |")
    lines.append("(Errors of the weighted line and mean: Birge-scaled where chi^2/dof > 1. KS p-values: "
                 f"parametric bootstrap refitting each of {gof.KS_BOOT} resamples; resolution "
                 f"{1 / (gof.KS_BOOT + 1):.3f}.)")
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
