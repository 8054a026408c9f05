"""Pressure-per-grain analysis of the reference packings (paper Fig. 2, the DEM side).

    python -m studies.forces --out results/forces [--packing DIR ...] [--min-count 100]

Per packing (interior, non-rattler grains; p_i = sum of normal contact forces): global k-gamma
fit of p; fits per contact number z by moments (Eq. 9), least squares and maximum likelihood;
the law k_f = a z + b (weighted, chi^2/dof, errors Birge-scaled); alpha^-1 per class (inverse-
variance mean, the same) and alpha <p> against z; KS of every class against its moments fit, the
p-value from a parametric bootstrap that refits each resample (studies.gof).
Writes forces.json, forces.md and fig2_P*.png/pdf.
"""
from __future__ import annotations

import argparse
import os

from ensembles.provenance import provenance, write_json_atomic
from ensembles.stats import fit_by_class, fit_moments

from . import data, gof, paper, plots
from .args import at_least, packing_folder
from .plots import class_histograms


def paper_record():
    """The paper's numbers this study compares with (forces.json's "paper")."""
    t = lambda path: float(paper.target(path).value)  # noqa: E731
    return {"k": t("forces.global_k"), "alpha_inv_N": t("forces.global_alpha_inv"),
            "per_z_alpha_inv_N": t("forces.per_z_alpha_inv"), "k_f_slope": t("forces.k_f_of_z.slope"),
            "k_f_intercept": t("forces.k_f_of_z.intercept")}


def analyse_forces(folder, min_count=100, seed=0, ks_boot=gof.KS_BOOT):
    pk, table = data.analysed(folder)
    grains = table.select(interior=True, rattler=False)
    p, z = grains.pressure, grains.contacts
    g = fit_moments(p, 0.0)
    fits = fit_by_class(p, z, methods=("moments", "lsq", "mle"), min_count=min_count)
    line = fits.line("moments")
    ainv = fits.weighted_theta("moments")
    labels = fits.labels("moments")
    ks = {c: gof.kgamma_ks(p[z == c], 0.0, ks_boot, seed + int(c)) for c in labels}
    mean_p = [float(p[z == c].mean()) for c in labels]
    return {"folder": data.label(folder), "P_wall": pk.meta.get("pressure"), "n": len(grains),
            "global": {"k": g.k, "k_err": g.k_err, "alpha_inv": g.theta, "alpha_inv_err": g.theta_err},
            "k_f_of_z": line.as_dict(), "alpha_inv_per_class": ainv.value, "alpha_inv_per_class_err": ainv.err,
            "alpha_inv_per_class_fit": {"chi2": ainv.chi2, "dof": ainv.dof, "birge": ainv.birge},
            "alpha_mean_p_per_z": {c: mp / ainv.value for c, mp in zip(labels, mean_p)},
            "ks_per_class_D": {c: t["D"] for c, t in ks.items()},
            "ks_method": f"parametric bootstrap, {ks_boot} refitted resamples (seed {seed})",
            "classes": fits.as_rows(), "ks_per_class_p": {c: t["p"] for c, t in ks.items()},
            "_fits": fits, "_p": p, "_z": z}


def figure(res, path_base):
    """Fig. 2 (DEM): per-contact-class histograms of p with their fits, on a log density axis
    (left); k_f and alpha <p> against z with our line and the paper's (right)."""
    fig, (ax, bx) = plots.figure(2, (11, 4.2))
    fits = res["_fits"]
    class_histograms(ax, fits, res["_p"], res["_z"], 1.0, class_name="z", log=True)
    ax.set_xlabel("p (N), the sum of a grain's normal contact forces")
    ax.set_ylabel("probability density (1/N)")
    x, k, e = fits.column("moments", "k")
    bx.errorbar(x, k, e, fmt="o", label=r"$k_f$ per contact class (moments fit, 1$\sigma$)")
    line = fits.line("moments")
    bx.plot(x, line(x), "-", label=f"ours: k_f = {line.slope:.2f}({line.slope_err:.2f}) z {line.intercept:+.2f}")
    bx.plot(x, [res["alpha_mean_p_per_z"][int(c)] for c in x], "s",
            label=r"$\alpha \langle p \rangle$ per class ($\alpha$ of the class fit)")
    a, b = paper.target("forces.k_f_of_z.slope").value, paper.target("forces.k_f_of_z.intercept").value
    bx.plot(x, a * x + b, "--", label=paper.line_label("forces.k_f_of_z", "z"))
    bx.set_xlabel("contacts z (per grain)")
    bx.set_ylabel(r"$k_f$ and $\alpha \langle p \rangle$ (dimensionless)")
    bx.legend(fontsize=8)
    fig.suptitle(f"P_wall = {res['P_wall']} Pa, {res['n']} interior grains")
    plots.save(fig, path_base)


CAPTION = ("Fig. 2 (DEM). Left: histograms (points) of the pressure per grain p (sum of its normal "
           "contact forces, N) of the interior non-rattler grains per contact number z, on a "
           "logarithmic density axis so that the z = 2 class, whose fitted k < 1 density diverges "
           "at p = 0, does not flatten the others (a k-gamma tail is a straight line there); solid "
           "lines: the k-gamma fit by moments (Eq. 9), dotted: the least-squares fit to the "
           "histogram. Right: k_f per class (moments fit, 1-sigma error bars) and alpha <p> per "
           "class (squares); solid: our weighted line k_f = a z + b; dashed: the paper's 0.63 z - 0.5.")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="granular-ensembles forces", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/forces", help="output folder (default: %(default)s)")
    ap.add_argument("--packing", nargs="*", default=None, type=packing_folder,
                    help="packing folders (default: every shipped reference packing)")
    ap.add_argument("--min-count", type=at_least(3, "a class fit needs 3 grains"), default=100,
                    help="fewest grains for a contact class to be fitted (default: %(default)s)")
    args = ap.parse_args(argv)
    folders = data.folders(args.packing)
    os.makedirs(args.out, exist_ok=True)
    results = [analyse_forces(f, args.min_count) for f in folders]
    ref = paper_record()
    lines = ["| P_wall | n | k | alpha^-1 (N) | k_f(z) slope | intercept | chi^2/dof (k_f(z)) | "
             "alpha^-1 per z (N) | chi^2/dof (alpha^-1 per z) | smallest per-class KS p |", "|" + "---|" * 10,
             f"| paper 55.5 | 80000 | {ref['k']} | {ref['alpha_inv_N']} | 0.63(9) | -0.5(3) | - | 0.0036(2) | - | - |"]
    for res in results:
        figure(res, os.path.join(args.out, f"fig2_P{res['P_wall']}"))
        g, ln, af = res["global"], res["k_f_of_z"], res["alpha_inv_per_class_fit"]
        lines.append(f"| {res['P_wall']} | {res['n']} | {g['k']:.2f}({g['k_err']:.2f}) | "
                     f"{g['alpha_inv']:.3e}({g['alpha_inv_err']:.1e}) | {ln['slope']:.3f}({ln['slope_err']:.3f}) | "
                     f"{ln['intercept']:.2f}({ln['intercept_err']:.2f}) | {ln['chi2']:.1f}/{ln['dof']} | "
                     f"{res['alpha_inv_per_class']:.3e}({res['alpha_inv_per_class_err']:.1e}) | "
                     f"{af['chi2']:.1f}/{af['dof']} | {min(res['ks_per_class_p'].values()):.3g} |")
    lines.append("(Errors of the weighted line and mean: Birge-scaled where chi^2/dof > 1. KS p-values: "
                 f"parametric bootstrap refitting each of {gof.KS_BOOT} resamples; resolution "
                 f"{1 / (gof.KS_BOOT + 1):.3f}.)")
    lines += plots.caption_lines("fig2_P*", CAPTION)
    with open(os.path.join(args.out, "forces.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    clean = [{k: v for k, v in r.items() if not k.startswith("_")} for r in results]
    write_json_atomic(os.path.join(args.out, "forces.json"), {"packings": clean, "paper": ref,
                                                              "provenance": provenance(**vars(args))})
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
