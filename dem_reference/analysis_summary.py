"""Descriptive summary of an analysed packing: stress tensor (``dem_reference.stress``), packing
fraction, coordination, counts, the rattler-rule sensitivity table, and the ``python -m
dem_reference analyse`` CLI.

The k-gamma fits of the table belong to a later stage of the pipeline: ``ensembles.stats.packing``
adds them (``granular-ensembles analyse`` writes the summary with fits). Definitions: see
``dem_reference.analysis`` (also written into every summary).
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from .analysis import (FACE_AREA_CUT, FORMAT, RATTLER_RULES, _SENSITIVITY, AnalysisInputError,
                       GrainTable, _check, _rows_of, analyse, force_bearing, rattlers)
from .errors import EnsembleError
from .packing import Packing
from .stress import stress, stress_profile


DEFINITIONS = {
    "d": "mean grain diameter 2<r>",
    "contacts": "force-bearing grain-grain contacts: |F_normal| > max(force_threshold, 1e-9) x "
                "<|F_normal|> over all listed contacts",
    "pressure": "p_i = sum of |F_normal| over the grain-grain contacts of grain i (wall contacts "
                "not included; interior grains have none)",
    "faces": "faces of the Voronoi cell of the centre, clipped by the walls (wall faces included); "
             "along periodic axes the cells of the periodic box (no wall faces: they tile it)",
    "faces_cut": "faces with area > face_area_cut x d^2",
    "interior": "centre at least interior_diameters x d from every wall; a periodic axis has no "
                "wall (a triply periodic packing: every grain interior)",
    "rattler": "see rattler_rule: 'load' = fewer than 2 force-bearing contacts (grain-grain + wall), "
               "iterated (contacts with rattlers stop counting); 'dplus1' = fewer than 4, one pass; "
               "'none'",
    "stress": "sigma_ab = (1/V) sum_c F_a l_b, compression positive: F force on grain i, l = x_i - "
              "x_j (grain-grain; the paper's 1/(2V) sum_ij; the minimum image along periodic "
              "axes); wall contacts: l = -r_i u, u = unit vector from the centre to the wall; p = "
              "tr/3, q = sqrt(((s1-s2)^2 + (s2-s3)^2 + (s1-s3)^2)/2) from the eigenvalues of the "
              "symmetric part",
    "stress_all": "all grain-grain and wall contacts (a periodic box has none of the latter), "
                  "V = box volume",
    "stress_interior_midpoint": "grain-grain contacts whose branch midpoint (wrapped into the box "
                                "along periodic axes) is in the interior region, V = interior "
                                "region volume (recommended interior estimate)",
    "stress_interior_both": "grain-grain contacts with both grains interior, V = interior region "
                            "volume (misses contacts crossing the region boundary: biased low by "
                            "~3 d / interior side; along a periodic axis the region is the whole "
                            "period, with no such loss)",
    "phi_interior_voronoi": "sum of grain volumes / sum of Voronoi volumes, interior grains "
                            "(rattlers included)",
    "phi_interior_box": "sum of the volumes of the grains whose centre is interior / interior "
                        "region volume",
    "gates": "dem_reference.gates: contacts with branch midpoint >= 3 d from the walls (the "
             "whole period along periodic axes; fixed, whatever interior_diameters): p / "
             "P_target, p in quarters along each axis over their mean, q/p with shear; targets "
             "and sources in that module",
}


def _check_pair(packing, table):
    _check(packing)
    if not isinstance(table, GrainTable):
        raise AnalysisInputError(f"expected a GrainTable (from analyse), got {type(table).__name__}")
    if len(table) != packing.n_grains or not np.array_equal(table.id, packing.ids):
        raise AnalysisInputError("the table is not of this packing (ids differ); run analyse(packing)")


def sensitivity_masks(packing: Packing, table: GrainTable) -> list:
    """(rule, description, mask) per row of the rattler-sensitivity table: the mask keeps the
    interior grains that are not rattlers under that rule (the table's own force threshold)."""
    _check_pair(packing, table)
    pr = _rows_of(packing, packing.pairs, "contacts")
    wr = _rows_of(packing, packing.wall_grain, "wall contacts")
    bearing, wall_bearing, _, _ = force_bearing(packing, table.meta.get("force_threshold_rel", 0.0))
    out = []
    for name, kmin, it, text in _SENSITIVITY:
        r = rattlers(packing.n_grains, pr, bearing, wr, wall_bearing, kmin, it)
        out.append((name, text, table.interior & ~r))
    return out


def _mean(a):
    return float(np.mean(a)) if len(a) else None


def _sensitivity(packing, table) -> list:
    rows = []
    for name, text, sel in sensitivity_masks(packing, table):
        rows.append({"rule": name, "description": text, "n": int(sel.sum()),
                     "mean_contacts": _mean(table.contacts[sel]),
                     "mean_pressure": _mean(table.pressure[sel])})
    return rows


def _stress_block(packing, ibox, v_int) -> dict:
    return {"all": stress(packing),
            "interior_midpoint": stress(packing, region=ibox, convention="midpoint") if v_int > 0 else None,
            "interior_both": stress(packing, region=ibox, convention="both") if v_int > 0 else None,
            "profile_sixths_Pa": stress_profile(packing)}


def _network_contacts(packing, table):
    """Force-bearing contacts per grain counting only contacts between non-rattlers."""
    pr = _rows_of(packing, packing.pairs, "contacts")
    bearing = force_bearing(packing, table.meta.get("force_threshold_rel", 0.0))[0]
    alive = bearing & ~table.rattler[pr[:, 0]] & ~table.rattler[pr[:, 1]] if len(pr) else bearing
    return np.bincount(pr[alive].ravel(), minlength=packing.n_grains)


def _grains(packing, table, v_int) -> dict:
    """Counts, packing fractions, mean contacts and faces of the interior (non-rattler) grains."""
    interior = table.interior
    good = table.mask(interior=True, rattler=False)
    kept = table.select(interior=True, rattler=False)
    box = np.asarray(packing.box, float)
    v_grain = 4.0 / 3.0 * np.pi * np.asarray(packing.radii, float) ** 3
    v_box = float(np.prod(box[:, 1] - box[:, 0]))
    return {
        "counts": {"interior": int(interior.sum()), "rattlers": int(table.rattler.sum()),
                   "interior_rattlers": int(table.mask(interior=True, rattler=True).sum()),
                   "interior_nonrattlers": len(kept)},
        "packing_fraction": {
            "interior_voronoi": float(v_grain[interior].sum() / table.volume[interior].sum())
            if interior.any() else None,
            "interior_box": float(v_grain[interior].sum() / v_int) if v_int > 0 else None,
            "global": float(v_grain.sum() / v_box)},
        "contacts": {"mean_interior_all": _mean(table.contacts[interior]),
                     "mean_interior_nonrattlers": _mean(kept.contacts),
                     "mean_interior_nonrattlers_network": _mean(_network_contacts(packing, table)[good]),
                     "mean_interior_listed": _mean(table.contacts_all[interior])},
        "faces": {"mean_interior_nonrattlers": _mean(kept.faces),
                  "mean_interior_nonrattlers_cut": _mean(kept.faces_cut),
                  "face_area_cut_d2": table.meta.get("face_area_cut_d2")},
    }


def summary(packing: Packing, table: GrainTable) -> dict:
    """JSON-ready descriptive summary of an analysed packing (see ``DEFINITIONS``): counts,
    stress, packing fraction, contacts, faces, rattler sensitivity. No fits: see
    ``ensembles.stats.packing.summary_with_fits``."""
    _check_pair(packing, table)
    m = table.meta
    d = m.get("diameter", 2.0 * float(np.mean(packing.radii)))
    box = np.asarray(packing.box, float)
    ibox = np.asarray(m.get("interior_box"), float)
    v_int = float(np.prod(np.maximum(ibox[:, 1] - ibox[:, 0], 0.0)))
    p_wall = packing.meta.get("pressure")
    st = _stress_block(packing, ibox, v_int)
    from .gates import evaluate  # (gates reads this module's stress functions)
    grains = _grains(packing, table, v_int)
    return {
        "format": FORMAT,
        "definitions": dict(DEFINITIONS),
        "parameters": {k: m.get(k) for k in ("rattler_rule", "rattler_min_contacts", "rattler_iterated",
                                              "force_threshold_rel", "force_threshold_abs",
                                              "face_area_cut_d2", "interior_diameters",
                                              "voronoi_backend")},
        "packing": {"n_grains": packing.n_grains, "n_contacts": packing.n_contacts,
                    "n_wall_contacts": int(len(packing.wall_grain)), "diameter": d,
                    "box": box.tolist(), "interior_box": ibox.tolist(),
                    "P_wall": p_wall, "source": packing.meta.get("folder") or packing.meta.get("source"),
                    "status": packing.meta.get("status"),
                    "mean_normal_force": m.get("mean_normal_force")},
        "counts": grains["counts"],
        "checks": {"voronoi_volume_sum_over_box": m.get("voronoi_volume_sum", float(table.volume.sum()))
                   / float(np.prod(box[:, 1] - box[:, 0]))},
        "stress": st,
        "p_over_P_wall": ({"all": st["all"]["p"] / p_wall,
                           "interior_midpoint": st["interior_midpoint"]["p"] / p_wall
                           if st["interior_midpoint"] else None} if p_wall else None),
        "wall_stress": packing.meta.get("wall_stress"),
        "gates": evaluate(packing),
        "packing_fraction": grains["packing_fraction"],
        "contacts": grains["contacts"],
        "faces": grains["faces"],
        "rattler_sensitivity": _sensitivity(packing, table),
    }


def format_summary(s: dict, sensitivity: bool = True) -> str:
    """A few lines of text for the terminal; ``sensitivity``: end with the rattler-rule table."""
    st = s["stress"]["all"]
    lines = [f"grains {s['packing']['n_grains']}, interior {s['counts']['interior']}, "
             f"interior non-rattlers {s['counts']['interior_nonrattlers']} "
             f"(rule {s['parameters']['rattler_rule']})",
             f"stress (all contacts): p={st['p']:.5g} q/p={st['q_over_p']:.3g} (normal stresses "
             f"alone {st['q_over_p_diagonal']:.3g}, largest shear/p {st['max_shear_over_p']:.3g})"
             + (f"  p/P_wall={s['p_over_P_wall']['all']:.4g}" if s["p_over_P_wall"] else "")]
    prof = s["stress"].get("profile_sixths_Pa")
    if prof:
        lines.append("contact p in sixths of the box (Pa): " + "; ".join(
            f"{k} " + " ".join(f"{v:.3g}" for v in prof[k]) for k in "xyz"))
    mid = s["stress"]["interior_midpoint"]
    if mid and mid.get("n_contacts"):
        lines.append(f"stress (interior, midpoint): p={mid['p']:.5g} q/p={mid['q_over_p']:.3g}")
    elif mid is not None:
        lines.append("stress (interior, midpoint): no contact midpoint lies in the interior (the "
                     "packing is too small for its wall margin)")
    if "gates" in s:
        from .gates import format_gates
        lines.append(format_gates(s["gates"]))
    pf = s["packing_fraction"]
    if pf["interior_voronoi"] is not None:
        lines.append(f"interior phi: Voronoi {pf['interior_voronoi']:.4f}, box {pf['interior_box']:.4f}")
    c = s["contacts"]
    if c["mean_interior_all"] is not None:
        lines.append(f"mean contacts (interior): all {c['mean_interior_all']:.3f}, non-rattlers "
                     f"{c['mean_interior_nonrattlers'] or float('nan'):.3f}")
    if sensitivity:
        lines.append("rattler rule sensitivity (interior grains kept, mean contacts, mean pressure):")
        for row in s["rattler_sensitivity"]:
            z, p = row["mean_contacts"], row["mean_pressure"]
            lines.append(f"  {row['rule']:15s} n={row['n']:6d} " + (
                f"z={z:.3f} p={p:.4g}" if row["n"] else "(no grain kept)"))
    return "\n".join(lines)


# --------------------------------------------------------------------------- CLI
def add_analysis_options(ap: argparse.ArgumentParser) -> None:
    """The options of :func:`dem_reference.analyse` as command-line flags (shared by
    ``python -m dem_reference analyse`` and ``granular-ensembles analyse``)."""
    ap.add_argument("--rattler-rule", choices=sorted(RATTLER_RULES), default="load",
                    help="rattler rule (default load: < 2 force-bearing contacts, iterated)")
    ap.add_argument("--force-threshold", type=float, default=0.0,
                    help="fraction of the mean normal force a contact must exceed (default 0)")
    ap.add_argument("--face-area-cut", type=float, default=FACE_AREA_CUT,
                    help=f"face-area cut for faces_cut, in d^2 (default {FACE_AREA_CUT})")
    ap.add_argument("--interior-diameters", type=float, default=3.0,
                    help="interior = centre at least this many mean diameters from every wall "
                         "(default 3)")
    ap.add_argument("--voronoi-backend", choices=("pyvoro2", "numba"), default="pyvoro2",
                    help="Voronoi tessellation backend (default pyvoro2)")


def analysis_options(args) -> dict:
    """The keyword arguments of :func:`analyse` from parsed :func:`add_analysis_options` flags."""
    return {"rattler_rule": args.rattler_rule, "force_threshold": args.force_threshold,
            "face_area_cut": args.face_area_cut, "interior_diameters": args.interior_diameters,
            "voronoi_backend": args.voronoi_backend}


def main_analyse(argv=None) -> int:
    """``python -m dem_reference analyse DIR --csv OUT --json SUMMARY [options]``."""
    ap = argparse.ArgumentParser(prog="python -m dem_reference analyse",
                                 description="Analyse a finished run: per-grain CSV and the "
                                             "descriptive JSON summary (the k-gamma fits: "
                                             "granular-ensembles analyse).")
    ap.add_argument("dir", help="run directory (or its final/ folder), read with dem_reference.load")
    ap.add_argument("--csv", help="write the per-grain table here (default: not written)")
    ap.add_argument("--json", help="write the summary (with provenance) here (default: not written)")
    add_analysis_options(ap)
    args = ap.parse_args(argv)
    try:
        from .provenance import provenance, write_json_atomic
        from .readers import load
        packing = load(args.dir)
        options = analysis_options(args)
        table = analyse(packing, **options)
        s = summary(packing, table)
        if args.csv:
            table.to_csv(args.csv)
        if args.json:
            s["provenance"] = provenance(dir=str(args.dir), **options)
            write_json_atomic(args.json, s)
    except EnsembleError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(format_summary(s))
    return 0


if __name__ == "__main__":
    sys.exit(main_analyse())
