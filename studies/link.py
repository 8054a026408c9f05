"""The s-z link of the reference packings (paper Fig. 3) and the linear laws of Eq. 12.

    python -m studies.link --out results/link [--packing DIR ...] [--n-boot 200]

Per packing (interior, non-rattler grains): the joint distribution of faces s and contacts z, the
mean s per z class with its error and the line s = a z + b; composed with k_v(s) (moments fits per
face class, V_min = 1.325 v_grain) it gives k_v(z) = -M_v z + B, and k_f(z) = M_f z - D from the
per-z pressure fits; M_v/M_f is the exponent of the equation of state (Eq. 14). Every weighted
line reports chi^2/dof and has its errors scaled by the Birge ratio where chi^2/dof > 1
(ensembles.stats.linear_fit). Errors of M_v, B, M_f, D and M_v/M_f: the larger of the first-order
propagation of those Birge-scaled lines and the bootstrap over grains (which carries the grains'
sampling noise but not a misfit of the classes to a line). The bootstrap also gives the errors of
S/N and of dS/dz (Eq. 13) under each reference choice of the entropy study. Also the correlation
of V_voro and p per grain (overall, and within z and s classes), which Eq. 11 assumes to vanish.
Writes link.json, link.md and fig3_P*.png/pdf.
"""
from __future__ import annotations

import argparse
import os

import numpy as np

from dem_reference.analysis import VMIN_OVER_VGRAIN
from ensembles.joint import bootstrap, class_means, compose_kv_of_z, joint_counts, linear_fit
from ensembles.errors import InvalidInputError
from ensembles.joint.entropy import LAMBDA_OVER_D, entropy_per_grain, entropy_slope, reference_pressure
from ensembles.provenance import provenance, write_json_atomic
from ensembles.stats import fit_by_class, fit_moments

from . import data, paper, plots
from .args import at_least, packing_folder
from .eq13 import choice_labels, ds_dz_choices

__all__ = ["MIN_BOOT", "VMIN_OVER_VGRAIN", "analyse_link", "entropy_statistic", "laws", "main",
           "paper_record"]

#: fewest bootstrap replicates: the sd of n replicates is itself uncertain by ~1/sqrt(2(n-1)),
#: 16% at 20 (an error bar known to worse than that is not worth a verdict); 1 gives NaN
MIN_BOOT = 20
ERROR_RULE = ("the larger of the first-order propagation of the Birge-scaled line fits and the "
              "bootstrap sd over grains")


def paper_record():
    """The paper's numbers this study compares with (link.json's "paper")."""
    t = lambda path: paper.target(path).value  # noqa: E731
    return {"s_of_z": (t("link.s_of_z.slope"), t("link.s_of_z.intercept")), "M_v": t("link.M_v"),
            "B": t("link.B"), "M_f": t("link.M_f"), "D": t("link.D"),
            "M_v_over_M_f": t("entropy.expected_slope_Mv_over_Mf")}


def laws(v, p, s, z, vmin, min_count, fits=False):
    """(M_v, B, M_f, D, s-line, k_v-line, k_f-line, cov) from per-grain arrays; with ``fits``
    also the per-class volume and pressure ClassFits."""
    keys, mean_s, sem, _ = class_means(s, z, min_count=min_count)
    s_line = linear_fit(keys, mean_s, np.maximum(sem, 1e-12))
    kv_fits = fit_by_class(v, s, methods=("moments",), min_count=min_count, loc=vmin)
    kf_fits = fit_by_class(p, z, methods=("moments",), min_count=min_count)
    kv, kf = kv_fits.line(), kf_fits.line()
    m_v, b, cov = compose_kv_of_z(kv, s_line)
    out = (m_v, b, kf.slope, -kf.intercept, s_line, kv, kf, cov)
    return out + (kv_fits, kf_fits) if fits else out


def entropy_statistic(v, p, s, z, vmin, d3, min_count, iso_class=4):
    """(M_v, B, M_f, D, S/N, dS/dz, dS/dz under each reference choice) of one (re)sample: S/N of
    Eq. 12 (and its slope, Eq. 13) at the mean z with chi and alpha^-1 the inverse-variance means
    over the classes (chi in d^3), Lambda = 0.301 d and p0 = e times the alpha^-1 of the
    z = ``iso_class`` grains (as ``studies.entropy``); then dS/dz for every (Lambda, p0) of
    ``studies.entropy.choice_labels`` (p0 also from the global fit of all the grains' p)."""
    m_v, b, m_f, d, *_, kv_fits, kf_fits = laws(v, p, s, z, vmin, min_count, fits=True)
    chi = kv_fits.weighted_theta().value / d3
    ainv = kf_fits.weighted_theta().value
    iso = kf_fits.fits["moments"].get(iso_class)
    if iso is None:
        return np.array([m_v, b, m_f, d] + [np.nan] * (2 + len(choice_labels())))
    p0 = reference_pressure(iso.theta)
    s_n = float(entropy_per_grain(z.mean(), chi, ainv, m_v, b, m_f, d, LAMBDA_OVER_D, p0))
    grid = ds_dz_choices(chi, ainv, m_v, m_f, iso.theta, fit_moments(p, 0.0).theta)
    return np.array([m_v, b, m_f, d, s_n, float(entropy_slope(chi, ainv, m_v, m_f, LAMBDA_OVER_D, p0)),
                     *grid])


def _first_order(m_v, m_f, kf, cov):
    """First-order errors of M_v, B (composed k_v(s) and s(z)), M_f, D (k_f(z)) and M_v/M_f from
    the lines' Birge-scaled covariances (the volume and force fits taken as independent)."""
    e_v, e_f = float(np.sqrt(cov[0, 0])), kf.slope_err
    return {"M_v": e_v, "B": float(np.sqrt(cov[1, 1])), "M_f": e_f, "D": kf.intercept_err,
            "M_v_over_M_f": abs(m_v / m_f) * float(np.hypot(e_v / m_v, e_f / m_f))}


def _boot_summary(reps, n_boot, seed):
    sd = lambda a: float(np.nanstd(a, ddof=1))  # noqa: E731
    return {"n_boot": n_boot, "sd": dict(zip(("M_v", "B", "M_f", "D"), reps[:, :4].std(axis=0, ddof=1).tolist())),
            "M_v_over_M_f_sd": float(np.std(reps[:, 0] / reps[:, 2], ddof=1)),
            "S_over_N_sd": sd(reps[:, 4]), "S_over_N_reps": reps[:, 4].tolist(), "dS_dz_sd": sd(reps[:, 5]),
            "dS_dz_choices_sd": [sd(reps[:, 6 + i]) for i in range(len(choice_labels()))], "seed": seed}


def analyse_link(folder, min_count=100, n_boot=200, seed=0):
    if isinstance(n_boot, bool) or not isinstance(n_boot, (int, np.integer)) or n_boot < MIN_BOOT:
        raise InvalidInputError(f"n_boot must be an int >= {MIN_BOOT} (the sd of fewer replicates is "
                                f"uncertain by more than 16%), got {n_boot!r}")
    pk, t = data.analysed(folder)
    g = t.select(interior=True, rattler=False)
    v, p, s, z = g.volume, g.pressure, g.faces, g.contacts
    vmin = VMIN_OVER_VGRAIN * 4.0 / 3.0 * np.pi * float(np.mean(t.radius)) ** 3
    m_v, b, m_f, d, s_line, kv, kf, cov = laws(v, p, s, z, vmin, min_count)
    d3 = (2 * float(np.mean(t.radius))) ** 3
    reps = bootstrap(lambda *a: entropy_statistic(*a, vmin, d3, min_count), [v, p, s, z], n_boot, seed)
    boot = _boot_summary(reps, n_boot, seed)
    first = _first_order(m_v, m_f, kf, cov)
    boot_sd = {**boot["sd"], "M_v_over_M_f": boot["M_v_over_M_f_sd"]}
    sv, zv, table = joint_counts(s, z)

    def corr_within(cls):
        out = {}
        for c in np.unique(cls):
            sel = cls == c
            if sel.sum() >= min_count:
                out[int(c)] = float(np.corrcoef(v[sel], p[sel])[0, 1])
        return out

    return {"folder": data.label(folder), "P_wall": pk.meta.get("pressure"), "n": len(g),
            "s_of_z": s_line.as_dict(), "k_v_of_s": kv.as_dict(), "k_f_of_z": kf.as_dict(),
            "M_v": m_v, "B": b, "M_v_err": first["M_v"], "B_err": first["B"],
            "M_f": m_f, "D": d, "M_f_err": first["M_f"], "D_err": first["D"],
            "M_v_over_M_f": m_v / m_f, "M_v_over_M_f_err": first["M_v_over_M_f"],
            "errors": {k: max(first[k], boot_sd[k]) for k in first}, "errors_rule": ERROR_RULE,
            "bootstrap": boot,
            "corr_V_p": {"all": float(np.corrcoef(v, p)[0, 1]), "within_z": corr_within(z),
                         "within_s": corr_within(s)},
            "joint": {"s": sv.tolist(), "z": zv.tolist(), "counts": table.tolist()}}


def figure(res, path_base):
    """Fig. 3: the joint counts of (z, s) as a heat map with its colour bar (left); mean s per z
    with our line and the paper's (right)."""
    fig, (ax, bx) = plots.figure(2, (10.5, 4))
    j = res["joint"]
    im = ax.imshow(np.array(j["counts"]), origin="lower", aspect="auto", cmap="viridis",
                   extent=(min(j["z"]) - 0.5, max(j["z"]) + 0.5, min(j["s"]) - 0.5, max(j["s"]) + 0.5))
    fig.colorbar(im, ax=ax, label="grains per (z, s) cell")
    ax.set_xlabel("contacts z (per grain)")
    ax.set_ylabel("faces s (per Voronoi cell)")
    ln = res["s_of_z"]
    x = np.array(j["z"], float)
    bx.plot(x, ln["slope"] * x + ln["intercept"], "-",
            label=f"ours: s = {ln['slope']:.3f}({ln['slope_err']:.3f}) z + {ln['intercept']:.2f}")
    a, b = paper.target("link.s_of_z.slope").value, paper.target("link.s_of_z.intercept").value
    bx.plot(x, a * x + b, "--", label=paper.line_label("link.s_of_z", "z"))
    counts = np.array(j["counts"])
    sv = np.array(j["s"], float)
    with np.errstate(invalid="ignore"):
        bx.plot(x, (sv[:, None] * counts).sum(0) / counts.sum(0), "o", label="mean s per z (all classes)")
    bx.set_xlabel("contacts z (per grain)")
    bx.set_ylabel("mean faces s (per Voronoi cell)")
    bx.legend(fontsize=8)
    fig.suptitle(f"P_wall = {res['P_wall']} Pa, {res['n']} interior grains")
    plots.save(fig, path_base)


CAPTION = ("Fig. 3. Left: number of interior non-rattler grains in each (contacts z, faces s) cell "
           "(colour bar: grains per cell). Right: mean s per z class (points, every class, also "
           "those below --min-count); solid: our weighted line s = a z + b through the classes "
           "with at least --min-count grains; dashed: the paper's -0.30 z + 15.9.")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="granular-ensembles link", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/link", help="output folder (default: %(default)s)")
    ap.add_argument("--packing", nargs="*", default=None, type=packing_folder,
                    help="packing folders (default: every shipped reference packing)")
    ap.add_argument("--min-count", type=at_least(3, "a class fit needs 3 grains"), default=100,
                    help="fewest grains for a class (s or z) to enter the fits (default: %(default)s)")
    ap.add_argument("--n-boot", type=at_least(MIN_BOOT, "the sd of fewer replicates is uncertain by > 16%"),
                    default=200,
                    help="bootstrap replicates over grains for the errors (default: %(default)s)")
    args = ap.parse_args(argv)
    folders = data.folders(args.packing)
    os.makedirs(args.out, exist_ok=True)
    results = [analyse_link(f, args.min_count, args.n_boot) for f in folders]
    lines = ["| P_wall | s(z) slope | intercept | chi^2/dof s(z) | chi^2/dof k_v(s) | chi^2/dof k_f(z) | "
             "M_v | B | M_f | D | M_v/M_f | corr(V, p) |", "|" + "---|" * 12,
             "| paper | -0.30(1) | 15.9(9) | - | - | - | 0.87(8) | 27(7) | 0.63(9) | 0.5(3) | 1.38 | 0 assumed |"]
    chi2_dof = lambda ln: f"{ln['chi2']:.1f}/{ln['dof']}"  # noqa: E731
    for r in results:
        figure(r, os.path.join(args.out, f"fig3_P{r['P_wall']}"))
        sz, e = r["s_of_z"], r["errors"]
        lines.append(f"| {r['P_wall']} | {sz['slope']:.3f}({sz['slope_err']:.3f}) | "
                     f"{sz['intercept']:.2f}({sz['intercept_err']:.2f}) | {chi2_dof(sz)} | {chi2_dof(r['k_v_of_s'])} | {chi2_dof(r['k_f_of_z'])} | "
                     f"{r['M_v']:.2f}({e['M_v']:.2f}) | {r['B']:.1f}({e['B']:.1f}) | {r['M_f']:.2f}({e['M_f']:.2f}) | "
                     f"{r['D']:.2f}({e['D']:.2f}) | {r['M_v_over_M_f']:.2f}({e['M_v_over_M_f']:.2f}) | "
                     f"{r['corr_V_p']['all']:.3f} |")
    with open(os.path.join(args.out, "link.md"), "w") as fh:
        fh.write("\n".join(lines + [f"(errors in parentheses: lines Birge-scaled where chi^2/dof > 1; M_v ... "
                                     f"M_v/M_f: {ERROR_RULE})"]
                           + plots.caption_lines("fig3_P*", CAPTION)) + "\n")
    write_json_atomic(os.path.join(args.out, "link.json"), {"packings": results, "paper": paper_record(),
                                                            "provenance": provenance(**vars(args))})
    print("\n".join(lines + plots.caption_lines("fig3_P*", CAPTION)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
