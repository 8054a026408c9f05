"""Reproduce the paper's numbers from the shipped packings: one table, ours beside the paper's.

    granular-ensembles reproduce --out results
    granular-ensembles reproduce --out results_tilt --packing data/packings/P*_N10000_tilt   # other references

Runs the volume (Fig. 1), pressure (Fig. 2) and s-z link (Fig. 3) studies on every shipped
packing, then writes ``paper_table.csv`` / ``paper_table.md`` / ``reproduce.json``: each number
the paper reports at P_wall = 55.5 Pa with its 1-sigma error, ours with ours, the chi^2/dof of
the weighted fits behind ours (their errors are Birge-scaled where chi^2/dof > 1), the distance in
combined sigma and whether they agree within 2. The entropy study (Fig. 4, Eqs. 12-14) runs on
the same results; numbers that need several pressures (the entropy variation and the slope of
Fig. 4) are computed over the shipped pressures, and listed as pending while only one is shipped;
the paper's relative entropy variation is compared only where it is defined (S/N of one sign,
away from zero), else the row says why and gives the chi^2 of a constant S/N instead.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os

import dem_reference
from ensembles.provenance import provenance, write_json_atomic

from . import entropy, forces, link, paper, volumes
from .args import at_least, packing_folder
from .results import EntropyResult, ForcesResult, LinkResult, Value, VolumesResult, fits_of

#: the table's rows: quantity -> its dotted path in studies/paper_targets.json (studies.paper)
ROWS = {
    "global k_v": "volumes.global_k_v", "global chi/d^3": "volumes.global_chi_over_d3",
    "per-s chi/d^3": "volumes.per_s_chi_over_d3",
    "k_v(s) slope": "volumes.k_v_of_s.slope", "k_v(s) intercept": "volumes.k_v_of_s.intercept",
    "global k (pressure)": "forces.global_k", "global alpha^-1 (N)": "forces.global_alpha_inv",
    "per-z alpha^-1 (N)": "forces.per_z_alpha_inv", "k_f(z) slope": "forces.k_f_of_z.slope",
    "k_f(z) intercept": "forces.k_f_of_z.intercept",
    "s(z) slope": "link.s_of_z.slope", "s(z) intercept": "link.s_of_z.intercept",
    "M_v": "link.M_v", "B": "link.B", "M_f": "link.M_f", "D": "link.D",
    "M_v/M_f": "entropy.expected_slope_Mv_over_Mf",
    "entropy variation over pressures": "entropy.variation_over_pressures",
    "Fig. 4 slope (log alpha^-1 vs log chi)": "entropy.eos_slope",
    "Eq. 5 A/d^3 (the paper's references)": "references_in_paper.eos_A_over_d3",
}
NOTE = ("Errors: 1 sigma. Every weighted line or mean behind a number of ours reports chi^2/dof, and "
        "its error is multiplied by the Birge ratio sqrt(chi^2/dof) where that exceeds 1; M_v, B, M_f, "
        "D and M_v/M_f take the larger of that propagated error and the bootstrap over grains. "
        "Distance: |ours - paper| / sqrt(err_ours^2 + err_paper^2), a missing paper error counted as 0.")
PENDING = ("entropy variation over pressures", "Fig. 4 slope (log alpha^-1 vs log chi)",
           "Eq. 5 A/d^3 (the paper's references)")


def paper_values():
    """{quantity: Value} of the paper, in the table's order."""
    return {key: paper.target(path) for key, path in ROWS.items()}


def ours(vol: VolumesResult, frc: ForcesResult, lnk: LinkResult):
    """{quantity: Value} of one packing's study results."""
    return {
        "global k_v": vol.k_v, "global chi/d^3": vol.chi, "per-s chi/d^3": vol.chi_per_class,
        "k_v(s) slope": vol.k_v_of_s.slope, "k_v(s) intercept": vol.k_v_of_s.intercept,
        "global k (pressure)": frc.k, "global alpha^-1 (N)": frc.alpha_inv,
        "per-z alpha^-1 (N)": frc.alpha_inv_per_class,
        "k_f(z) slope": frc.k_f_of_z.slope, "k_f(z) intercept": frc.k_f_of_z.intercept,
        "s(z) slope": lnk.s_of_z.slope, "s(z) intercept": lnk.s_of_z.intercept,
        "M_v": lnk.M_v, "B": lnk.B, "M_f": lnk.M_f, "D": lnk.D, "M_v/M_f": lnk.M_v_over_M_f,
    }


def agree(p, pe, o, oe):
    """Within 2 combined sigma (a missing paper error counts as 0)."""
    return abs(o - p) <= 2.0 * math.hypot(pe or 0.0, oe or 0.0)


def n_sigma(p, pe, o, oe):
    """|ours - paper| in combined sigma (a missing error counts as 0); None without any error."""
    s = math.hypot(pe or 0.0, oe or 0.0)
    return abs(o - p) / s if s > 0 else None


def run_studies(out, n_boot, packings=None):
    """Run the four studies into ``out``/<study> on ``packings`` (folders; None: the shipped
    ones); their output folders by name."""
    sub = {name: os.path.join(out, name) for name in ("volumes", "forces", "link", "entropy")}
    given = ["--packing", *map(str, packings)] if packings else []
    volumes.main(["--out", sub["volumes"]] + given)
    forces.main(["--out", sub["forces"]] + given)
    link.main(["--out", sub["link"], "--n-boot", str(n_boot)] + given)
    entropy.main(["--out", sub["entropy"]] + [a for name in ("volumes", "forces", "link")
                                              for a in (f"--{name}", os.path.join(sub[name], f"{name}.json"))])
    return sub


def _load(sub, name):
    with open(os.path.join(sub[name], f"{name}.json")) as fh:
        return json.load(fh)


def our_values(sub):
    """(P_wall of the table, {quantity: Value}, EntropyResult) from the studies' JSON files."""
    vol_json = _load(sub, "volumes")
    per_p = {r["P_wall"]: r for r in vol_json["packings"]}
    frc = {r["P_wall"]: r for r in _load(sub, "forces")["packings"]}
    lnk = {r["P_wall"]: r for r in _load(sub, "link")["packings"]}
    ent = EntropyResult.from_record(_load(sub, "entropy"))
    at = 55.5 if 55.5 in per_p else sorted(per_p)[0]
    mine = ours(VolumesResult.from_record(per_p[at]), ForcesResult.from_record(frc[at]),
                LinkResult.from_record(lnk[at]))
    if ent.variation is not None:
        mine["entropy variation over pressures"] = ent.variation
    eos = vol_json["eos"]
    if "A_over_d3" in eos:
        mine["Eq. 5 A/d^3 (the paper's references)"] = Value.of(eos, "A_over_d3", "A_err",
                                                                 fits_of(("A", eos)))
    if ent.fig4_slope is not None:
        mine["Fig. 4 slope (log alpha^-1 vs log chi)"] = ent.fig4_slope
    return at, mine, ent


def _row(key, target, at, ours=None, note=""):
    pv, pe = target.as_tuple()
    ov, oe = (None, None) if ours is None else ours.as_tuple()
    return {"quantity": key, "paper": pv, "paper_err": pe, "ours": ov, "ours_err": oe,
            "chi2_dof": "" if ours is None else ours.chi2_text(), "P_wall": at,
            "n_sigma": None if ov is None else n_sigma(pv, pe, ov, oe),
            "agree_2sigma": None if ov is None or (oe is None and pe is None) else agree(pv, pe, ov, oe),
            "note": note}


def _variation_note(ent):
    """Why the entropy variation row has no number of ours, and the test of a constant S/N."""
    c = ent.constancy or {}
    const = (f"; S/N constant? chi^2 {c['chi2']:.3g}/{c['ndof']} (p = {c['p_value']:.2g}), spread "
             f"{c['spread']:.2f} per grain = {c['spread_per_dof']:.2f} per degree of freedom") if "chi2" in c else ""
    return f"not defined: {ent.why_undefined}{const}"


def table_rows(at, mine, ent, pressures=None):
    """One row per paper number: ours beside it, chi^2/dof of our fits, the distance in sigma,
    agreement within 2 sigma, or why there is no number of ours (pending, not defined).
    ``pressures``: those of the packings used (default: the shipped ones)."""
    rows = []
    used = dem_reference.available() if pressures is None else sorted(pressures)
    pending = f"pending: needs all five pressures (used: {used})"
    for key, target in paper_values().items():
        across = key in PENDING
        where = "all" if across else at
        if key in mine:
            rows.append(_row(key, target, where, mine[key], f"across {ent.pressures} Pa" if across else ""))
        elif key == "entropy variation over pressures" and ent.why_undefined:
            rows.append(_row(key, target, where, note=_variation_note(ent)))
        else:
            rows.append(_row(key, target, None, note=pending))
    return rows


def markdown(rows):
    md = ["| quantity | paper | ours | chi^2/dof of our fits | distance (sigma) | agree (2 sigma) | note |",
          "|---|---|---|---|---|---|---|"]
    for r in rows:
        theirs = f"{r['paper']:.4g}" + (f" +- {r['paper_err']:.2g}" if r["paper_err"] else "")
        mine_s = ("-" if r["ours"] is None else f"{r['ours']:.4g}"
                  + (f" +- {r['ours_err']:.2g}" if r["ours_err"] is not None else ""))
        dist = "" if r["n_sigma"] is None else f"{r['n_sigma']:.1f}"
        verdict = "" if r["agree_2sigma"] is None else ("yes" if r["agree_2sigma"] else "no")
        md.append(f"| {r['quantity']} | {theirs} | {mine_s} | {r['chi2_dof']} | {dist} | {verdict} | {r['note']} |")
    return md


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="granular-ensembles reproduce", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results", help="output folder (default: %(default)s)")
    ap.add_argument("--n-boot", default=200,
                    type=at_least(link.MIN_BOOT, "the sd of fewer replicates is uncertain by > 16%"),
                    help=f"bootstrap replicates of the link study, >= {link.MIN_BOOT} (default: %(default)s)")
    ap.add_argument("--packing", nargs="+", default=None, type=packing_folder,
                    help="packing folders, one per pressure (default: the five shipped packings), "
                         "e.g. another reference set such as data/packings/P*_N10000_tilt")
    args = ap.parse_args(argv)
    sub = run_studies(args.out, args.n_boot, args.packing)
    at, mine, ent = our_values(sub)
    pressures = sorted(r["P_wall"] for r in _load(sub, "volumes")["packings"])
    rows = table_rows(at, mine, ent, pressures)
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "paper_table.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["quantity", "paper", "paper_err", "ours", "ours_err", "chi2_dof",
                                           "n_sigma", "P_wall", "agree_2sigma", "note"])
        w.writeheader()
        w.writerows(rows)
    md = markdown(rows)
    with open(os.path.join(args.out, "paper_table.md"), "w") as fh:
        which = "Shipped packings" if args.packing is None else \
            "Packings " + ", ".join(r["folder"] for r in _load(sub, "volumes")["packings"])
        fh.write(f"{which} at P_wall = {pressures} Pa; table at {at} Pa.\n\n")
        fh.write("\n".join(md + ["", NOTE]) + "\n")
    write_json_atomic(os.path.join(args.out, "reproduce.json"),
                      {"rows": rows, "provenance": provenance(**vars(args))})
    print("\n".join(md + ["", NOTE]))
    print(f"wrote {args.out}/paper_table.{{csv,md}}, reproduce.json and the figures under {args.out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
