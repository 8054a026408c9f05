"""Pressure-per-grain analysis of the reference packings (paper Fig. 2, the DEM side).

    python -m studies.forces --out results/forces [--packing DIR ...] [--min-count 100]

Per packing (interior, non-rattler grains; p_i = sum of normal contact forces): global k-gamma
fit of p; fits per contact number z by moments (Eq. 9), least squares and maximum likelihood;
the law k_f = a z + b; alpha^-1 per class and alpha <p> against z; one-sample KS per class.
Writes forces.json, forces.md and fig2_P*.png/pdf.
"""
from __future__ import annotations

import argparse
import os

from scipy import stats

from ensembles.provenance import provenance, write_json_atomic
from ensembles.stats import KGamma, fit_by_class, fit_moments

from . import data, plots
from .plots import class_histograms

PAPER = {"k": 1.78, "alpha_inv_N": 4.78e-3, "per_z_alpha_inv_N": 0.0036, "k_f_slope": 0.63,
         "k_f_intercept": -0.5}


def analyse_forces(folder, min_count=100):
    pk, table = data.analysed(folder)
    m = table.interior & ~table.rattler
    p, z = table.pressure[m], table.contacts[m]
    g = fit_moments(p, 0.0)
    fits = fit_by_class(p, z, methods=("moments", "lsq", "mle"), min_count=min_count)
    line = fits.line("moments")
    ainv, ainv_err = fits.weighted_theta("moments")
    ks = {c: float(stats.kstest(p[z == c], KGamma(f.k, f.theta).cdf).pvalue)
          for c, f in fits.fits["moments"].items()}
    labels, mean_p = fits.labels("moments"), [float(p[z == c].mean()) for c in fits.labels("moments")]
    return {"folder": str(folder), "P_wall": pk.meta.get("pressure"), "n": int(m.sum()),
            "global": {"k": g.k, "k_err": g.k_err, "alpha_inv": g.theta, "alpha_inv_err": g.theta_err},
            "k_f_of_z": line.as_dict(), "alpha_inv_per_class": ainv, "alpha_inv_per_class_err": ainv_err,
            "alpha_mean_p_per_z": {c: mp / ainv for c, mp in zip(labels, mean_p)},
            "classes": fits.as_rows(), "ks_per_class_p": ks, "_fits": fits, "_p": p, "_z": z}


def figure(res, path_base):
    fig, (ax, bx) = plots.figure(2, (11, 4.2))
    fits = res["_fits"]
    class_histograms(ax, fits, res["_p"], res["_z"], 1.0)
    ax.set_xlabel("p (N) (legend: contacts z)")
    x, k, e = fits.column("moments", "k")
    bx.errorbar(x, k, e, fmt="o", label=r"$k_f$")
    bx.plot(x, fits.line("moments")(x), "-")
    bx.plot(x, [res["alpha_mean_p_per_z"][int(c)] for c in x], "s", label=r"$\alpha \langle p \rangle$")
    bx.plot(x, PAPER["k_f_slope"] * x + PAPER["k_f_intercept"], "--", label="paper: 0.63 z - 0.5")
    bx.set_xlabel("contacts z")
    bx.legend(fontsize=8)
    fig.suptitle(f"P_wall = {res['P_wall']} Pa, {res['n']} interior grains")
    plots.save(fig, path_base)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/forces")
    ap.add_argument("--packing", nargs="*", default=None, help="folders (default: the shipped packings)")
    ap.add_argument("--min-count", type=int, default=100)
    args = ap.parse_args(argv)
    folders = data.folders(args.packing)
    os.makedirs(args.out, exist_ok=True)
    results = [analyse_forces(f, args.min_count) for f in folders]
    lines = ["| P_wall | n | k | alpha^-1 (N) | k_f(z) slope | intercept | alpha^-1 per z (N) |",
             "|---|---|---|---|---|---|---|",
             f"| paper 55.5 | 80000 | {PAPER['k']} | {PAPER['alpha_inv_N']} | 0.63(9) | -0.5(3) | 0.0036(2) |"]
    for res in results:
        figure(res, os.path.join(args.out, f"fig2_P{res['P_wall']}"))
        g, ln = res["global"], res["k_f_of_z"]
        lines.append(f"| {res['P_wall']} | {res['n']} | {g['k']:.2f}({g['k_err']:.2f}) | "
                     f"{g['alpha_inv']:.3e}({g['alpha_inv_err']:.1e}) | {ln['slope']:.3f}({ln['slope_err']:.3f}) | "
                     f"{ln['intercept']:.2f}({ln['intercept_err']:.2f}) | "
                     f"{res['alpha_inv_per_class']:.3e}({res['alpha_inv_per_class_err']:.1e}) |")
    with open(os.path.join(args.out, "forces.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    clean = [{k: v for k, v in r.items() if not k.startswith("_")} for r in results]
    write_json_atomic(os.path.join(args.out, "forces.json"), {"packings": clean, "paper": PAPER,
                                                              "provenance": provenance(**vars(args))})
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
