"""The report of ``studies.cluster_fne``: its markdown table per contact class, the clusters
not fitted or not sampled and why, the mixing and the free boundary's reach by depth."""
from __future__ import annotations

import numpy as np

from . import plots
from .cluster_fne import MIN_FIT_GRAINS


def too_few(res, minimum=MIN_FIT_GRAINS, need="a fit"):
    """Why contact classes of a cluster result have no fit (or no histogram, ``need``): None when
    every class has at least ``minimum`` inner grains, else a sentence naming the classes, their
    counts and the minimum."""
    per_z = res["inner_grains_per_z"]
    if not per_z:
        return ("no inner grain (every grain of the cluster has a contact leaving it): "
                "nothing to fit; take more --shells")
    few = {c: n for c, n in sorted(per_z.items()) if n < minimum}
    if not few:
        return None
    which = ("every contact class has" if len(few) == len(per_z)
             else f"{len(few)} of {len(per_z)} contact classes have")
    counts = ", ".join(f"z = {c}: {n}" for c, n in few.items())
    return (f"{which} fewer than the {minimum} inner grains {need} needs (inner grains: {counts}); "
            "take more --shells")


def table_lines(results):
    lines = ["| P_wall | boundary | grains (inner) | dof | z | grains in class | k sampled | k DEM (same grains) | "
             "k DEM (interior) | alpha^-1 sampled (N) | alpha^-1 DEM (interior) (N) | ESS of k |",
             "|" + "---|" * 12]
    for r in results:
        head = f"| {r['P_wall']} | {r['boundary']} | {r['grains']} ({r['inner_grains']}) | {r['dof']} | "
        for c in sorted(r["sampled"]):
            s = r["sampled"][c]
            d1, d2 = r["dem_same_grains"].get(c), r["dem_interior"].get(c)
            f1 = f"{d1['k']:.2f}({d1['k_err']:.2f})" if d1 else "-"
            f2 = f"{d2['k']:.2f}({d2['k_err']:.2f})" if d2 else "-"
            a2 = f"{d2['alpha_inv']:.2e}({d2['alpha_inv_err']:.0e})" if d2 else "-"
            lines.append(head + f"{c} | {s['grains']} | {s['k']:.2f}({s['k_err']:.2f}) | {f1} | "
                         f"{f2} | {s['alpha_inv']:.2e}({s['alpha_inv_err']:.0e}) | {a2} | "
                         f"{s.get('k_ess', float('nan')):.0f} |")
        for c, n in sorted(r["inner_grains_per_z"].items()):
            if c not in r["sampled"]:
                lines.append(head + f"{c} | {n} | not fitted (< {MIN_FIT_GRAINS} inner grains) |" + " - |" * 5)
        if not r["inner_grains_per_z"]:
            lines.append(head + "- | 0 | not fitted (no inner grain) |" + " - |" * 5)
    for r in results:
        why = too_few(r)
        if why:
            lines.append(f"\nP_wall {r['P_wall']}, {r['boundary']} boundary: not fitted: {why}.")
    return lines


def depth_lines(depths):
    """Sampled k over the DEM's by depth below the free boundary (``by_depth``), one line per bin."""
    if not depths:
        return []
    out = ["sampled k / DEM k by depth below the free boundary (contact steps; inverse-variance "
           "mean over the classes, Birge-scaled [chi^2/dof]):"]
    for d, row in depths.items():
        m = row.get("mean_k_over_dem")
        text = (f"{m['value']:.3f}({m['error']:.3f}) [{m['chi2']:.1f}/{m['dof']}]" if m else
                "no class with enough grains")
        out.append(f"- depth {d}: {row['grains']} inner grains, classes "
                   f"{sorted(int(c) for c in row['k_over_dem'])}: {text}")
    return out


def report_lines(everything, failed):
    """The markdown of a run: the per-class table, the clusters not sampled, the mixing, the caption."""
    lines = table_lines(everything)
    for f in failed:
        lines.append(f"\n{f['folder']}, {f['boundary']} boundary: not sampled: {f['error']}")
    for r in everything:
        lines.append(f"\nP_wall {r['P_wall']}, {r['boundary']}: corr(DEM p_i, sampled <p_i>) = "
                     f"{r['corr_dem_p_vs_sampled_mean']:.3f}; <p> DEM / sampled = "
                     f"{r['mean_p_ratio_dem_over_sampled']:.3f}; ESS of {r['ess_of']} worst "
                     f"{r['ess_worst']:.0f}, median "
                     f"{r['ess_median']:.0f}, split R-hat median / max {r['rhat_median']:.3f} / "
                     f"{r['rhat_max']:.3f} ({r['method']}); set-up {r['setup_s']:.1f} s, sampling "
                     f"{r['sample_s']:.1f} s")
        s, d = r.get("k_f_of_z_sampled_dem_classes"), r.get("k_f_of_z_dem")
        if s and d:
            gap = abs(s["slope"] - d["slope"]) / np.hypot(s["slope_err"], d["slope_err"])
            lines.append(f"k_f(z) slope over the DEM's classes: sampled {s['slope']:.2f}"
                         f"({s['slope_err']:.2f}) [chi^2/dof {s['chi2']:.0f}/{s['dof']}], DEM "
                         f"{d['slope']:.2f}({d['slope_err']:.2f}) [{d['chi2']:.0f}/{d['dof']}]: "
                         f"{gap:.1f} combined sigma apart (errors Birge-scaled; paper 0.63)")
        lines += depth_lines(r.get("by_depth"))
    from .cluster_fne_figure import CAPTION
    return lines + plots.caption_lines("fig2_sampler_P*", CAPTION)
