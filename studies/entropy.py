"""Joint entropy across pressures and the equation of state (paper Fig. 4, Eqs. 12-14).

    python -m studies.entropy --out results/entropy --volumes V.json --forces F.json --link L.json

Reads the outputs of the volume, pressure and link studies (``reproduce`` runs them first). Per
packing: S_total/N of Eq. 12 at the packing's mean contact number <z> (interior, non-rattler
grains), with chi and alpha^-1 the inverse-variance means over its face and contact classes,
M_v, B, M_f, D its own laws, Lambda = 0.301 d (footnote 1) and p0 = e alpha_iso^-1 (footnote 2).
The paper does not say how alpha_iso is measured; our choice: the angoricity of the packing's
isostatic class, z = d + 1 = 4 grains (option ``--iso-class``). Across packings: is S/N
constant? (its weighted mean with chi^2 against a constant and the p-value, the spread max - min
per grain and per degree of freedom k_v + k_f; errors: the link study's bootstrap over grains);
the paper's "variation around 3%" is a relative variation (max - min) / |mean|, shown only where
it is defined: every S/N of one sign and the mean away from zero by 3 sigma. Fig. 4 left (S/N
against <z>) and right (ln alpha^-1 of each contact class z against ln chi of the face class
nearest s(z) = a z + b): one effective-variance line through every pressure (chi^2/dof, error
Birge-scaled; paper slope 2.94 +- 1.21 beside the expected M_v/M_f) and the line of each packing
alone (x takes only the two face classes s(z) reaches), and the alpha^-1 that Eq. 14 predicts
from each packing's chi beside the measured one.
dS/dz (Eq. 13) per packing, and its value under other reference scales (Lambda/d in 0.2, 0.301,
0.4; p0 from the z = 4 class or the global fit; studies.eq13): near zero under the default
choice by construction, so not evidence for the equation of state. Writes entropy.json,
entropy.md and fig4.png/pdf.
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
from ensembles.stats import linear_fit, weighted_mean

from . import eq13, paper, plots
from .args import at_least, existing_file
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
            "dS_dz_choices": eq13.per_packing(chi, alpha_inv, laws["M_v"], laws["M_f"], alpha_iso_inv,
                                              frc.alpha_inv.value, lnk.dS_dz_choices_err),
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


def constancy(rows, reps=None):
    """Is S/N constant across the packings? Its weighted mean (Birge-scaled error), chi^2 against
    that constant and the p-value, the spread max - min (per grain, and per degree of freedom
    k_v + k_f of a grain), and the paper's kind of relative variation (max - min) / |mean| only
    where it is defined (every S/N of one sign, |mean| > 3 sigma); None with one packing."""
    s = np.array([r["S_over_N"] for r in rows])
    errs = [r["S_over_N_err"] for r in rows]
    if len(rows) < 2:
        return None
    dof = float(np.mean([r["B"] - r["M_v"] * r["z_mean"] + r["M_f"] * r["z_mean"] - r["D"] for r in rows]))
    out = {"spread": float(np.ptp(s)), "dof_per_grain": dof, "spread_per_dof": float(np.ptp(s)) / dof}
    if not all(e is not None and e > 0 for e in errs):
        return {**out, "relative_variation": None, "why_undefined": "no bootstrap errors of S/N"}
    from scipy import stats
    m = weighted_mean(s, errs)
    out.update(weighted_mean=m.value, weighted_mean_err=m.err, chi2=m.chi2, ndof=m.dof, birge=m.birge,
               p_value=float(stats.chi2.sf(m.chi2, m.dof)))
    same_sign = bool(np.all(np.sign(s) == np.sign(m.value)))
    if same_sign and abs(m.value) > 3.0 * m.err:
        out.update(relative_variation=float(np.ptp(s) / abs(m.value)), why_undefined=None,
                   relative_variation_err=_ratio_err(reps))
    else:
        why = ("S/N changes sign across the pressures" if not same_sign
               else "the mean S/N is within 3 sigma of zero")
        out.update(relative_variation=None, why_undefined=why)
    return out


def _ratio_err(reps):
    """16-84% half-width of (max - min) / |mean| over the link study's bootstrap replicates,
    paired across the independent packings (None without replicates of one length)."""
    if not reps or any(x is None for x in reps) or len({len(x) for x in reps}) != 1:
        return None
    b = np.array(reps)
    q16, q84 = np.nanpercentile(np.ptp(b, axis=0) / np.abs(b.mean(axis=0)), [16, 84])
    return float(0.5 * (q84 - q16))


def fig4_lines(pts, pressures):
    """The effective-variance line through every pressure's (ln chi, ln alpha^-1) points, and the
    line of each packing alone (None where its points have fewer than 2 distinct x)."""
    arr = np.array([q[1:5] for q in pts])
    pooled = linear_fit(arr[:, 0], arr[:, 2], arr[:, 3], xerr=arr[:, 1])
    out = {**pooled.as_dict(), "points": len(pts), "per_packing": []}
    for p in pressures:
        a = np.array([q[1:5] for q in pts if q[0] == p])
        row = {"P_wall": p, "points": len(a), "distinct_x": int(len(np.unique(a[:, 0]))) if len(a) else 0}
        if row["distinct_x"] >= 2:
            row.update(linear_fit(a[:, 0], a[:, 2], a[:, 3], xerr=a[:, 1]).as_dict())
        out["per_packing"].append(row)
    return out


def analyse(vols, frcs, lnks, iso_class=4):
    by_p = lambda rs: {r.P_wall: r for r in rs}  # noqa: E731
    vols, frcs, lnks = (by_p([_typed(k, r) for r in rs]) for k, rs in
                        ((VolumesResult, vols), (ForcesResult, frcs), (LinkResult, lnks)))
    pressures = sorted(set(vols) & set(frcs) & set(lnks))
    rows = [per_packing(vols[p], frcs[p], lnks[p], iso_class) for p in pressures]
    reps = [r.pop("_reps") for r in rows]
    out = {"pressures": pressures, "iso_class": iso_class, "per_packing": rows,
           "constancy": constancy(rows, reps), "eq13_sensitivity": eq13.summary(rows)}
    pts = [(p, *q) for p in pressures for q in fig4_points(vols[p], frcs[p], lnks[p])]
    out["fig4_points"] = [dict(zip(("P_wall", "log_chi", "log_chi_err", "log_alpha_inv",
                                    "log_alpha_inv_err", "z", "s"), q)) for q in pts]
    out["fig4_slope"] = fig4_lines(pts, pressures) if len(pts) >= 3 and len(pressures) >= 2 else None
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
    f = res["fig4_slope"]
    for p in res["pressures"]:
        q = [d for d in res["fig4_points"] if d["P_wall"] == p]
        bars = bx.errorbar([d["log_chi"] for d in q], [d["log_alpha_inv"] for d in q],
                           [d["log_alpha_inv_err"] for d in q], [d["log_chi_err"] for d in q], fmt="o",
                           label=f"{p} Pa")
        _z_labels(bx, q)
        own = next((r for r in (f or {}).get("per_packing", []) if r["P_wall"] == p and "slope" in r), None)
        if own:
            xs = np.array([min(d["log_chi"] for d in q), max(d["log_chi"] for d in q)])
            bx.plot(xs, own["slope"] * xs + own["intercept"], ":", color=bars[0].get_color(),
                    label=f"{p} Pa alone: slope {own['slope']:.1f} +- {own['slope_err']:.1f}")
    if f:
        x = np.array([d["log_chi"] for d in res["fig4_points"]])
        xs = np.linspace(x.min(), x.max(), 10)
        bx.plot(xs, f["slope"] * xs + f["intercept"], "-", color="k",
                label=f"ours, all pressures: slope {f['slope']:.2f} +- {f['slope_err']:.2f} "
                      f"(chi^2/dof {f['chi2']:.0f}/{f['dof']}, error x {f['birge']:.1f})")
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
           "straight-line fit through the points of every pressure, its error scaled by the Birge "
           "ratio sqrt(chi^2/dof) (paper: slope 2.94 +- 1.21, expected M_v/M_f); dotted: the fit "
           "of each packing alone (its x takes only the two face classes s(z) reaches).")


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
    lines += constancy_lines(res.get("constancy"), ref["variation"])
    lines += fig4_lines_text(res["fig4_slope"], ref["slope"])
    lines += eq13.table_lines(res)
    return lines + plots.caption_lines("fig4", CAPTION)


def constancy_lines(c, paper_variation):
    """Report lines of ``constancy``: is S/N constant, its spread, and the paper's 3% where defined."""
    if c is None:
        return [f"\nS/N across pressures: needs >= 2 packings (paper: variation ~{paper_variation:.0%})."]
    lines = [f"\nS/N across pressures: spread max - min = {c['spread']:.3f} per grain, "
             f"{c['spread_per_dof']:.3f} per degree of freedom (k_v + k_f = {c['dof_per_grain']:.1f} per grain)."]
    if "chi2" in c:
        lines.append(f"Constant S/N? weighted mean {c['weighted_mean']:.3f} +- {c['weighted_mean_err']:.3f} "
                     f"(Birge-scaled), chi^2 = {c['chi2']:.2f} for {c['ndof']} dof against it "
                     f"(p = {c['p_value']:.3g}).")
    if c.get("relative_variation") is not None:
        e = c.get("relative_variation_err")
        lines.append(f"Relative variation (max - min) / |mean| = {c['relative_variation']:.3f}"
                     + ("" if e is None else f" +- {e:.3f}") + f" (paper ~{paper_variation:.0%}).")
    else:
        lines.append(f"The paper's relative variation (~{paper_variation:.0%}, (max - min) / |mean|) has "
                     f"no counterpart here: {c['why_undefined']}.")
    return lines


def fig4_lines_text(f, paper_slope):
    """Report lines of the Fig. 4 slopes: pooled (chi^2/dof, Birge-scaled) and per packing."""
    if f is None:
        return [f"Fig. 4 slope: needs >= 2 packings (paper {paper_slope[0]} +- {paper_slope[1]})."]
    lines = [f"Fig. 4 slope, all pressures: {f['slope']:.2f} +- {f['slope_err']:.2f} from {f['points']} (z, s(z)) "
             f"classes, chi^2 = {f['chi2']:.1f} for {f['dof']} dof (error x {f['birge']:.2f}, the Birge ratio) "
             f"(paper {paper_slope[0]} +- {paper_slope[1]}, expected M_v/M_f).",
             "Each packing alone (its points take only the face classes listed):"]
    for r in f["per_packing"]:
        lines.append(f"- {r['P_wall']} Pa: " + (f"slope {r['slope']:.2f} +- {r['slope_err']:.2f}, chi^2 = "
                     f"{r['chi2']:.1f} for {r['dof']} dof, {r['points']} points" if "slope" in r
                     else f"no line ({r['points']} points, {r['distinct_x']} distinct x)"))
    return lines


def _load(path):
    """The ``packings`` of a study's JSON; a file without them is a StudyRecordError."""
    with open(path) as fh:
        rec = json.load(fh)
    if not isinstance(rec, dict) or "packings" not in rec:
        raise StudyRecordError(f"{path}: not a study record (no 'packings'); give the JSON that "
                               "studies.volumes / forces / link wrote")
    return rec["packings"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="granular-ensembles entropy", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/entropy", help="output folder (default: %(default)s)")
    ap.add_argument("--volumes", required=True, type=existing_file, help="volumes.json of studies.volumes (required)")
    ap.add_argument("--forces", required=True, type=existing_file, help="forces.json of studies.forces (required)")
    ap.add_argument("--link", required=True, type=existing_file, help="link.json of studies.link (required)")
    ap.add_argument("--iso-class", type=at_least(1, "a contact number"), default=4,
                    help="contact number z of the isostatic class whose alpha^-1 sets p0 (default: %(default)s)")
    args = ap.parse_args(argv)
    try:
        res = analyse(_load(args.volumes), _load(args.forces), _load(args.link), args.iso_class)
    except (InvalidInputError, json.JSONDecodeError) as err:       # a wrong file or class: say which
        ap.error(str(err))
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
