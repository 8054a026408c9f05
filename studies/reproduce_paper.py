"""Reproduce the paper's numbers from the shipped packings: one table, ours beside the paper's.

    granular-ensembles reproduce --out results

Runs the volume (Fig. 1), pressure (Fig. 2) and s-z link (Fig. 3) studies on every shipped
packing, then writes ``paper_table.csv`` / ``paper_table.md`` / ``reproduce.json``: each number
the paper reports at P_wall = 55.5 Pa with its 1-sigma error, ours with ours, and whether they agree
within 2 combined sigma. The entropy study (Fig. 4, Eqs. 12-14) runs on the same results; numbers
that need several pressures (the entropy variation and the slope of Fig. 4) are computed over the
shipped pressures, and listed as pending while only one is shipped.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os

import dem_reference
from ensembles.provenance import provenance, write_json_atomic

from . import entropy, forces, link, volumes

#: the paper's section-4 values (value, 1-sigma or None), from shared/paper_targets.json
PAPER = {
    "global k_v": (14, None), "global chi/d^3": (0.0146, None), "per-s chi/d^3": (0.0085, 0.0004),
    "k_v(s) slope": (2.9, 0.1), "k_v(s) intercept": (-19, 2),
    "global k (pressure)": (1.78, None), "global alpha^-1 (N)": (4.78e-3, None),
    "per-z alpha^-1 (N)": (0.0036, 0.0002), "k_f(z) slope": (0.63, 0.09), "k_f(z) intercept": (-0.5, 0.3),
    "s(z) slope": (-0.30, 0.01), "s(z) intercept": (15.9, 0.9),
    "M_v": (0.87, 0.08), "B": (27, 7), "M_f": (0.63, 0.09), "D": (0.5, 0.3),
    "M_v/M_f": (1.38, None), "entropy variation over pressures": (0.03, None),
    "Fig. 4 slope (log alpha^-1 vs log chi)": (2.94, 1.21),
    "Eq. 5 A/d^3 (the paper's references)": (0.04481, None),
}
PENDING = ("entropy variation over pressures", "Fig. 4 slope (log alpha^-1 vs log chi)",
           "Eq. 5 A/d^3 (the paper's references)")


def ours(vol, frc, lnk):
    v = vol["by_vmin"]["fixed"]
    g, ln = frc["global"], frc["k_f_of_z"]
    bs = lnk["bootstrap"]["sd"]
    return {
        "global k_v": (v["global"]["k_v"], v["global"]["k_err"]),
        "global chi/d^3": (v["global"]["chi_over_d3"], v["global"]["chi_err"]),
        "per-s chi/d^3": (v["chi_per_class_over_d3"], v["chi_per_class_err"]),
        "k_v(s) slope": (v["k_v_of_s"]["slope"], v["k_v_of_s"]["slope_err"]),
        "k_v(s) intercept": (v["k_v_of_s"]["intercept"], v["k_v_of_s"]["intercept_err"]),
        "global k (pressure)": (g["k"], g["k_err"]), "global alpha^-1 (N)": (g["alpha_inv"], g["alpha_inv_err"]),
        "per-z alpha^-1 (N)": (frc["alpha_inv_per_class"], frc["alpha_inv_per_class_err"]),
        "k_f(z) slope": (ln["slope"], ln["slope_err"]), "k_f(z) intercept": (ln["intercept"], ln["intercept_err"]),
        "s(z) slope": (lnk["s_of_z"]["slope"], lnk["s_of_z"]["slope_err"]),
        "s(z) intercept": (lnk["s_of_z"]["intercept"], lnk["s_of_z"]["intercept_err"]),
        "M_v": (lnk["M_v"], bs["M_v"]), "B": (lnk["B"], bs["B"]), "M_f": (lnk["M_f"], bs["M_f"]),
        "D": (lnk["D"], bs["D"]), "M_v/M_f": (lnk["M_v_over_M_f"], lnk["bootstrap"]["M_v_over_M_f_sd"]),
    }


def agree(p, pe, o, oe):
    """Within 2 combined sigma (a missing paper error counts as 0)."""
    return abs(o - p) <= 2.0 * math.hypot(pe or 0.0, oe or 0.0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="granular-ensembles reproduce", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results")
    ap.add_argument("--n-boot", type=int, default=200)
    args = ap.parse_args(argv)
    sub = {name: os.path.join(args.out, name) for name in ("volumes", "forces", "link", "entropy")}
    volumes.main(["--out", sub["volumes"]])
    forces.main(["--out", sub["forces"]])
    link.main(["--out", sub["link"], "--n-boot", str(args.n_boot)])
    entropy.main(["--out", sub["entropy"]] + [a for name in ("volumes", "forces", "link")
                                              for a in (f"--{name}", os.path.join(sub[name], f"{name}.json"))])
    ent = json.load(open(os.path.join(sub["entropy"], "entropy.json")))
    load = lambda name: json.load(open(os.path.join(sub[name], f"{name}.json")))["packings"]  # noqa: E731
    per_p = {r["P_wall"]: r for r in load("volumes")}
    frc = {r["P_wall"]: r for r in load("forces")}
    lnk = {r["P_wall"]: r for r in load("link")}
    at = 55.5 if 55.5 in per_p else sorted(per_p)[0]
    mine = ours(per_p[at], frc[at], lnk[at])
    if ent["variation"] is not None:
        mine["entropy variation over pressures"] = (ent["variation"], ent.get("variation_err"))
    eos = json.load(open(os.path.join(sub["volumes"], "volumes.json")))["eos"]
    if "A_over_d3" in eos:
        mine["Eq. 5 A/d^3 (the paper's references)"] = (eos["A_over_d3"], eos["A_err"])
    if ent["fig4_slope"]:
        mine["Fig. 4 slope (log alpha^-1 vs log chi)"] = (ent["fig4_slope"]["slope"], ent["fig4_slope"]["slope_err"])
    rows = []
    for key, (pv, pe) in PAPER.items():
        if key in mine:
            ov, oe = mine[key]
            across = key in PENDING
            rows.append({"quantity": key, "paper": pv, "paper_err": pe, "ours": ov, "ours_err": oe,
                         "P_wall": "all" if across else at,
                         "agree_2sigma": None if oe is None and pe is None else agree(pv, pe, ov, oe),
                         "note": f"across {ent['pressures']} Pa" if across else ""})
        else:
            rows.append({"quantity": key, "paper": pv, "paper_err": pe, "ours": None, "ours_err": None,
                         "P_wall": None, "agree_2sigma": None,
                         "note": f"pending: needs all five pressures (shipped: {dem_reference.available()})"})
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "paper_table.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["quantity", "paper", "paper_err", "ours", "ours_err",
                                           "P_wall", "agree_2sigma", "note"])
        w.writeheader()
        w.writerows(rows)
    md = ["| quantity | paper | ours | agree (2 sigma) |", "|---|---|---|---|"]
    for r in rows:
        paper = f"{r['paper']:.4g}" + (f" +- {r['paper_err']:.2g}" if r["paper_err"] else "")
        mine_s = ("pending" if r["ours"] is None else f"{r['ours']:.4g}"
                  + (f" +- {r['ours_err']:.2g}" if r["ours_err"] is not None else ""))
        md.append(f"| {r['quantity']} | {paper} | {mine_s} | {'' if r['agree_2sigma'] is None else ('yes' if r['agree_2sigma'] else 'no')} |")
    with open(os.path.join(args.out, "paper_table.md"), "w") as fh:
        fh.write(f"Shipped packings at P_wall = {dem_reference.available()} Pa; table at {at} Pa.\n\n")
        fh.write("\n".join(md) + "\n")
    write_json_atomic(os.path.join(args.out, "reproduce.json"),
                      {"rows": rows, "provenance": provenance(**vars(args))})
    print("\n".join(md))
    print(f"wrote {args.out}/paper_table.{{csv,md}}, reproduce.json and the figures under {args.out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
