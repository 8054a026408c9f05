"""Joint entropy across pressures and the equation of state (paper Fig. 4, Eqs. 12-14).

    python -m studies.entropy --out results/entropy --volumes V.json --forces F.json --link L.json

Reads the outputs of the volume, pressure and link studies (``reproduce`` runs them first). Per
packing: S_total/N of Eq. 12 at the packing's mean contact number <z> (interior, non-rattler
grains), with chi and alpha^-1 the inverse-variance means over its face and contact classes,
M_v, B, M_f, D its own laws, Lambda = 0.301 d (footnote 1) and p0 = e alpha_iso^-1 (footnote 2).
The paper does not say how alpha_iso is measured; our choice: the angoricity of the packing's
isostatic class, z = d + 1 = 4 grains (option ``--iso-class``). Across packings: the variation of
S/N (max - min over |mean|; paper ~3%; errors: the link study's bootstrap over grains, replicates
paired across the independent packings, 16-84% half-width; and a chi^2 test of a constant S/N), Fig. 4 left (S/N against <z>) and right (log alpha^-1 of
each contact class z against log chi of the face class nearest s(z) = a z + b, every pressure in
one fit; paper slope 2.94 +- 1.21 beside the expected M_v/M_f), and the alpha^-1 that Eq. 14
predicts from each packing's chi beside the measured one.
dS/dz (Eq. 13) per packing says how far the packing is from the entropy maximum in z (zero on
the equation of state). Writes entropy.json, entropy.md and fig4.png/pdf.
"""
from __future__ import annotations

import argparse
import json
import math
import os

import numpy as np

from ensembles.joint.entropy import (LAMBDA_OVER_D, entropy_per_grain, entropy_slope, eos_alpha_inv,
                                     force_entropy_per_dof, reference_pressure,
                                     volume_entropy_per_cell)
from ensembles.errors import InvalidInputError
from ensembles.provenance import provenance, write_json_atomic

from . import paper, plots
from .results import ForcesResult, LinkResult, StudyRecordError, VolumesResult

__all__ = ["StudyRecordError", "analyse", "fig4_points", "main", "paper_record", "per_packing", "report"]


def paper_record():
    """The paper's numbers this study compares with (entropy.json's "paper")."""
    t = lambda path: paper.target(path).value  # noqa: E731
    return {"variation": t("entropy.variation_over_pressures"), "slope": paper.target("entropy.eos_slope").as_tuple(),
            "M_v_over_M_f": t("entropy.expected_slope_Mv_over_Mf")}


def _typed(kind, rec):
    """A study record (dict) as its typed result; a typed result as it is."""
    return rec if isinstance(rec, kind) else kind.from_record(rec)


def per_packing(vol, frc, lnk, iso_class=4):
    """S/N and its parts for one packing (study results or JSON records of the same P_wall)."""
    vol, frc, lnk = _typed(VolumesResult, vol), _typed(ForcesResult, frc), _typed(LinkResult, lnk)
    chi = vol.chi_per_class.value                            # units of d^3
    alpha_inv = frc.alpha_inv_per_class.value
    z_mean = sum(c * n for c, n in frc.counts.items()) / sum(frc.counts.values())
    if iso_class not in frc.classes:
        raise InvalidInputError(f"P_wall {frc.P_wall}: no fitted z = {iso_class} class for alpha_iso")
    alpha_iso_inv = frc.classes[iso_class].theta.value
    p0 = reference_pressure(alpha_iso_inv)
    lam = LAMBDA_OVER_D                                      # in units of d
    laws = lnk.laws()
    s_n = float(entropy_per_grain(z_mean, chi, alpha_inv, Lambda=lam, p0=p0, **laws))
    return {"P_wall": frc.P_wall, "z_mean": z_mean, "chi_over_d3": chi, "alpha_inv": alpha_inv,
            "alpha_iso_inv": alpha_iso_inv, "p0": p0, **laws, "S_over_N": s_n,
            "S_over_N_err": lnk.S_over_N_err, "_reps": lnk.S_over_N_reps,
            "volume_term": float((-laws["M_v"] * z_mean + laws["B"]) * volume_entropy_per_cell(chi, lam)),
            "force_term": float((laws["M_f"] * z_mean - laws["D"]) * force_entropy_per_dof(alpha_inv, p0)),
            "eos_alpha_inv": float(eos_alpha_inv(chi, laws["M_v"], laws["M_f"], lam, p0)),
            "dS_dz": float(entropy_slope(chi, alpha_inv, laws["M_v"], laws["M_f"], lam, p0)),
            "dS_dz_err": lnk.dS_dz_err,
            "M_v_over_M_f": laws["M_v"] / laws["M_f"]}


def fig4_points(vol, frc, lnk):
    """(ln chi_s, err, ln alpha^-1_z, err, z, s) pairing each contact class z with the face class
    nearest s(z) of the packing's own line (natural logarithms; chi in d^3, alpha^-1 in N)."""
    vol, frc, lnk = _typed(VolumesResult, vol), _typed(ForcesResult, frc), _typed(LinkResult, lnk)
    a, b = lnk.s_of_z.slope.value, lnk.s_of_z.intercept.value
    pts = []
    for z, fit in sorted(frc.classes.items()):
        t, te = fit.theta.as_tuple()
        s = int(round(a * z + b))
        if s in vol.classes:
            c, ce = vol.classes[s].theta.as_tuple()
            pts.append((math.log(c), ce / c, math.log(t), te / t, z, s))
    return pts


def slope_fit(x, sx, y, sy, iters=20):
    """Straight line through points with errors in x and y (effective variance), slope and error."""
    slope = np.polyfit(x, y, 1)[0] if len(x) > 1 else np.nan
    for _ in range(iters):
        w = 1.0 / (sy ** 2 + (slope * sx) ** 2)
        a = np.vstack([x, np.ones_like(x)]).T
        cov = np.linalg.inv(a.T @ (w[:, None] * a))
        slope, icpt = cov @ a.T @ (w * y)
    return float(slope), float(np.sqrt(cov[0, 0])), float(icpt)


def analyse(vols, frcs, lnks, iso_class=4):
    by_p = lambda rs: {r.P_wall: r for r in rs}  # noqa: E731
    vols, frcs, lnks = (by_p([_typed(k, r) for r in rs]) for k, rs in
                        ((VolumesResult, vols), (ForcesResult, frcs), (LinkResult, lnks)))
    pressures = sorted(set(vols) & set(frcs) & set(lnks))
    rows = [per_packing(vols[p], frcs[p], lnks[p], iso_class) for p in pressures]
    s = np.array([r["S_over_N"] for r in rows])
    reps = [r.pop("_reps") for r in rows]
    var_err = None
    if len(rows) > 1 and all(x is not None for x in reps) and len({len(x) for x in reps}) == 1:
        b = np.array(reps)                  # (packings, replicates): independent packings, paired
        ratio = (b.max(axis=0) - b.min(axis=0)) / np.abs(b.mean(axis=0))
        q16, q84 = np.nanpercentile(ratio, [16, 84])     # robust: the ratio explodes as the mean -> 0
        var_err = float(0.5 * (q84 - q16))
    const = None
    errs = [r["S_over_N_err"] for r in rows]
    if len(rows) > 1 and all(e is not None and e > 0 for e in errs):
        w = 1.0 / np.array(errs) ** 2
        mean_w = float(np.sum(w * s) / np.sum(w))
        chi2 = float(np.sum(w * (s - mean_w) ** 2))
        from scipy import stats
        const = {"weighted_mean": mean_w, "chi2": chi2, "ndof": len(rows) - 1,
                 "p_value": float(stats.chi2.sf(chi2, len(rows) - 1))}
    out = {"pressures": pressures, "iso_class": iso_class, "per_packing": rows,
           "variation": float((s.max() - s.min()) / abs(s.mean())) if len(s) > 1 else None,
           "variation_err": var_err, "constancy": const,
           "spread": float(s.max() - s.min()) if len(s) > 1 else None,
           "dof_per_grain": float(np.mean([r["B"] - r["M_v"] * r["z_mean"] + r["M_f"] * r["z_mean"] - r["D"]
                                           for r in rows]))}
    pts = [(p, *q) for p in pressures for q in fig4_points(vols[p], frcs[p], lnks[p])]
    out["fig4_points"] = [dict(zip(("P_wall", "log_chi", "log_chi_err", "log_alpha_inv",
                                    "log_alpha_inv_err", "z", "s"), q)) for q in pts]
    if len(pts) >= 3 and len(pressures) >= 2:
        arr = np.array([q[1:5] for q in pts])
        slope, err, icpt = slope_fit(arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3])
        out["fig4_slope"] = {"slope": slope, "slope_err": err, "intercept": icpt, "points": len(pts)}
    else:
        out["fig4_slope"] = None
    return out


def figure(res, path_base):
    """Fig. 4: S/N against <z> per packing (left); ln alpha^-1_z against ln chi_s(z) of every
    pressure, each point labelled with its z, and one line through all (right)."""
    fig, (ax, bx) = plots.figure(2, (12, 4.4))
    rows = res["per_packing"]
    ax.errorbar([r["z_mean"] for r in rows], [r["S_over_N"] for r in rows],
                [r["S_over_N_err"] or 0.0 for r in rows], fmt="o",
                label=r"S/N per packing (bootstrap 1$\sigma$)")
    for r in rows:
        ax.annotate(f"{r['P_wall']} Pa", (r["z_mean"], r["S_over_N"]), fontsize=7)
    ax.set_xlabel(r"$\langle z \rangle$ (mean contacts per grain)")
    ax.set_ylabel(r"$S_{total} / N$ (units of $k_B$ per grain, Eq. 12)")
    ax.legend(fontsize=7)
    for p in res["pressures"]:
        q = [d for d in res["fig4_points"] if d["P_wall"] == p]
        bx.errorbar([d["log_chi"] for d in q], [d["log_alpha_inv"] for d in q],
                    [d["log_alpha_inv_err"] for d in q], [d["log_chi_err"] for d in q], fmt="o",
                    label=f"{p} Pa")
        _z_labels(bx, q)
    f = res["fig4_slope"]
    if f:
        x = np.array([d["log_chi"] for d in res["fig4_points"]])
        xs = np.linspace(x.min(), x.max(), 10)
        bx.plot(xs, f["slope"] * xs + f["intercept"], "-",
                label=f"ours, all pressures: slope {f['slope']:.2f} +- {f['slope_err']:.2f}")
    bx.set_xlabel(r"$\ln(\chi_s / d^3)$, s = s(z) of the packing's line")
    bx.set_ylabel(r"$\ln(\alpha^{-1}_z$ / 1 N)")
    bx.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    plots.save(fig, path_base)


def _z_labels(ax, points, close=0.05):
    """Label each Fig. 4 point with its z; points of one face class closer than ``close`` in
    ln alpha^-1 share one label (z=3,4) instead of overprinting."""
    by_s = {}
    for d in points:
        by_s.setdefault(d["s"], []).append(d)
    for group in by_s.values():
        group.sort(key=lambda d: d["log_alpha_inv"])
        runs = [[group[0]]]
        for d in group[1:]:
            if d["log_alpha_inv"] - runs[-1][-1]["log_alpha_inv"] < close:
                runs[-1].append(d)
            else:
                runs.append([d])
        for run in runs:
            ax.annotate("z=" + ",".join(str(d["z"]) for d in sorted(run, key=lambda d: d["z"])),
                        (run[-1]["log_chi"], run[-1]["log_alpha_inv"]), xytext=(3, 3),
                        textcoords="offset points", fontsize=6)


CAPTION = ("Fig. 4. Left: S_total/N of Eq. 12 per packing (points, labelled by P_wall; bars: "
           "bootstrap over grains) against its mean contact number. Right: natural logarithms "
           "(ln) of the angoricity alpha^-1 of each contact class z (N) against the compactivity "
           "chi of the face class nearest s(z) (d^3), one colour per pressure, each point labelled "
           "with its z; bars: 1-sigma of the moments fits. Solid line: one effective-variance "
           "straight-line fit through the points of every pressure (paper: slope 2.94 +- 1.21, "
           "expected M_v/M_f).")


def report(res):
    ref = paper_record()
    lines = ["| P_wall | <z> | chi/d^3 | alpha^-1 (N) | alpha_iso^-1 (N) | S/N | volume term | force term | "
             "dS/dz (Eq. 13) | alpha^-1 from Eq. 14 (N) | M_v/M_f |", "|" + "---|" * 11]
    for r in res["per_packing"]:
        err = "" if r.get("S_over_N_err") is None else f" +- {r['S_over_N_err']:.2g}"
        lines.append(f"| {r['P_wall']} | {r['z_mean']:.3f} | {r['chi_over_d3']:.4g} | {r['alpha_inv']:.3e} | "
                     f"{r['alpha_iso_inv']:.3e} | {r['S_over_N']:.4g}{err} | {r['volume_term']:.4g} | "
                     f"{r['force_term']:.4g} | {r['dS_dz']:.3f}"
                     + ("" if r.get("dS_dz_err") is None else f" +- {r['dS_dz_err']:.2g}")
                     + f" | {r['eos_alpha_inv']:.3e} | {r['M_v_over_M_f']:.2f} |")
    v = res["variation"]
    ve = "" if res.get("variation_err") is None else f" +- {res['variation_err']:.2f}"
    lines.append(f"\nVariation of S/N over pressures: {'needs >= 2 packings' if v is None else f'{v:.3f}{ve}'}"
                 f" (max - min over |mean|; paper ~{ref['variation']})"
                 + ("." if v is None else f"; max - min = {res['spread']:.3f} per grain, against "
                    f"k_v + k_f = {res['dof_per_grain']:.1f} degrees of freedom per grain: the entropy "
                    "per degree of freedom is near zero (chi near chi_RCP = Lambda^3/e, alpha^-1 near "
                    "alpha_iso^-1), so S/N is small and its relative variation large."))
    c = res.get("constancy")
    if c:
        lines.append(f"S/N constant across pressures? weighted mean {c['weighted_mean']:.3f}, chi^2 = "
                     f"{c['chi2']:.2f} for {c['ndof']} dof (p = {c['p_value']:.2f}).")
    f = res["fig4_slope"]
    lines.append("Fig. 4 slope: " + ("needs >= 2 packings" if f is None else
                 f"{f['slope']:.2f} +- {f['slope_err']:.2f} from {f['points']} (z, s(z)) classes")
                 + f" (paper {ref['slope'][0]} +- {ref['slope'][1]}, expected M_v/M_f).")
    return lines + plots.caption_lines("fig4", CAPTION)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/entropy", help="output folder (default: %(default)s)")
    ap.add_argument("--volumes", required=True, help="volumes.json of studies.volumes (required)")
    ap.add_argument("--forces", required=True, help="forces.json of studies.forces (required)")
    ap.add_argument("--link", required=True, help="link.json of studies.link (required)")
    ap.add_argument("--iso-class", type=int, default=4,
                    help="contact number z of the isostatic class whose alpha^-1 sets p0 (default: %(default)s)")
    args = ap.parse_args(argv)
    load = lambda path: json.load(open(path))["packings"]  # noqa: E731
    res = analyse(load(args.volumes), load(args.forces), load(args.link), args.iso_class)
    os.makedirs(args.out, exist_ok=True)
    figure(res, os.path.join(args.out, "fig4"))
    lines = report(res)
    with open(os.path.join(args.out, "entropy.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    write_json_atomic(os.path.join(args.out, "entropy.json"),
                      {**res, "paper": paper_record(), "provenance": provenance(**vars(args))})
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
