"""Descriptive summary of an analysed packing: stress tensor, packing fraction, coordination,
counts, the rattler-rule sensitivity table, and the ``python -m dem_reference analyse`` CLI.

The k-gamma fits of the table belong to a later stage of the pipeline: ``ensembles.stats.packing``
adds them (``granular-ensembles analyse`` writes the summary with fits). Definitions: see
``dem_reference.analysis`` (also written into every summary).
"""
from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from .analysis import (FACE_AREA_CUT, FORMAT, RATTLER_RULES, _SENSITIVITY, AnalysisInputError,
                       GrainTable, _check, _rows_of, analyse, force_bearing, rattlers)
from . import cell
from .errors import EnsembleError
from .packing import Packing


def _invariants(sig):
    sym = 0.5 * (sig + sig.T)
    ev = np.sort(np.linalg.eigvalsh(sym))[::-1]
    p = float(ev.sum() / 3.0)
    q = float(math.sqrt(((ev[0] - ev[1]) ** 2 + (ev[1] - ev[2]) ** 2 + (ev[0] - ev[2]) ** 2) / 2.0))
    norm = float(np.linalg.norm(sym))
    d = np.diag(sym)
    q_diag = float(math.sqrt(((d[0] - d[1]) ** 2 + (d[1] - d[2]) ** 2 + (d[0] - d[2]) ** 2) / 2.0))
    shear = float(np.max(np.abs(sym[np.triu_indices(3, 1)])))
    return {"tensor": sig.tolist(), "eigenvalues": ev.tolist(), "p": p, "q": q,
            "q_over_p": q / p if p != 0 else None,
            # what six frictionless servo walls see (their normal stresses), and the shear they
            # cannot see: the deck's stop criterion uses the first; q includes the second
            "q_over_p_diagonal": q_diag / p if p != 0 else None,
            "max_shear_over_p": shear / p if p != 0 else None,
            "asymmetry": float(np.linalg.norm(sig - sig.T) / (2 * norm)) if norm > 0 else 0.0}


def _tilted(packing) -> bool:
    tilt = getattr(packing, "tilt", None)
    return tilt is not None and bool(np.any(np.asarray(tilt, float) != 0))


def _box_coords(packing, y):
    """Points in the coordinates regions and slabs are drawn in: the points themselves in an
    orthorhombic box; in a triclinic one lo + s (hi - lo), s their fractional coordinates, so
    that slabs and regions follow the tilted cell's faces."""
    if not _tilted(packing):
        return y
    box = np.asarray(packing.box, float)
    return box[:, 0] + cell.fractional(y, box, packing.tilt) * (box[:, 1] - box[:, 0])


def _branches(packing, pr, pos, box):
    """Branch vectors x_j - x_i per contact (minimum image along periodic axes) and branch
    midpoints (wrapped into the box along periodic axes; in a triclinic box in the coordinates
    of ``_box_coords``)."""
    if not len(pr):
        return np.zeros((0, 3)), np.zeros((0, 3))
    per = np.asarray(packing.periodic, bool)
    if not per.any():
        return pos[pr[:, 1]] - pos[pr[:, 0]], 0.5 * (pos[pr[:, 0]] + pos[pr[:, 1]])
    bvec = np.asarray(packing.branch_vectors, float)
    mid = _box_coords(packing, pos[pr[:, 0]] + 0.5 * bvec)
    lo, length = box[per, 0], box[per, 1] - box[per, 0]
    mid[:, per] = lo + np.mod(mid[:, per] - lo, length)
    return bvec, mid


def stress(packing: Packing, *, region=None, convention="midpoint", walls=True) -> dict:
    """Contact stress tensor sigma_ab = (1/V) sum_c F_a l_b, compression positive.

    Per grain-grain contact c: F = force on grain i (``packing.force``), l = x_i - x_j (branch
    vector from j to i; the minimum image along periodic axes, midpoints wrapped into the box);
    this is the paper's 1/(2V) sum_ij f_ij,a r_ij,b over ordered pairs.
    Per wall contact (``walls``): F = force on the grain, l = -(contact point - x_i) with the
    contact point x_i + r_i u (u the unit vector from the centre towards the wall; the wall dump
    has no contact point).

    ``region`` None: all contacts, V = box volume. ``region`` = (3, 2) box: V = its volume and
    the grain-grain contacts counted by ``convention``: "midpoint" (the branch midpoint lies in the
    region; unbiased) or "both" (both centres in the region; misses the contacts crossing its
    boundary, so biased low by ~3 d / side); wall contacts are then left out.
    Returns the tensor and p = tr/3, q = sqrt(((s1-s2)^2 + (s2-s3)^2 + (s1-s3)^2)/2) from the
    eigenvalues of the symmetric part, q/p, the relative asymmetry and the contact count.
    """
    pr = _rows_of(packing, packing.pairs, "contacts")
    pos = np.asarray(packing.positions, float)
    F = np.asarray(packing.force, float)
    box = np.asarray(packing.box, float)
    bvec, mid = _branches(packing, pr, pos, box)
    if region is None:
        keep = np.ones(len(pr), bool)
        vol = float(np.prod(box[:, 1] - box[:, 0]))
    else:
        region = np.asarray(region, float)
        vol = float(np.prod(np.maximum(region[:, 1] - region[:, 0], 0.0)))
        inside = lambda y: np.all((y >= region[:, 0]) & (y <= region[:, 1]), axis=1)  # noqa: E731
        if convention == "midpoint":
            keep = inside(mid) if len(pr) else np.zeros(0, bool)
        elif convention == "both":
            at = _box_coords(packing, pos)
            keep = inside(at[pr[:, 0]]) & inside(at[pr[:, 1]]) if len(pr) else np.zeros(0, bool)
        else:
            raise AnalysisInputError(f"convention must be 'midpoint' or 'both', got {convention!r}")
        walls = False
    if vol <= 0:
        raise AnalysisInputError("the stress region has no volume (interior margin larger than "
                                 "half the box?): lower interior_diameters")
    sig = np.einsum("ca,cb->ab", F[keep], -bvec[keep])
    nw = 0
    if walls and len(packing.wall_grain):
        wr = _rows_of(packing, packing.wall_grain, "wall contacts")
        wi = np.asarray(packing.wall_index, np.int64)
        u = np.zeros((len(wi), 3))
        u[np.arange(len(wi)), wi // 2] = np.where(wi % 2 == 0, -1.0, 1.0)
        arm = np.asarray(packing.radii, float)[wr][:, None] * u
        sig = sig - np.einsum("ca,cb->ab", np.asarray(packing.wall_force, float), arm)
        nw = len(wi)
    out = _invariants(sig / vol)
    out.update({"volume": vol, "n_contacts": int(keep.sum()), "n_wall_contacts": nw,
                "convention": "all contacts" if region is None else convention})
    return out


def stress_profile(packing: Packing, bins: int = 6, region=None) -> dict:
    """Mean stress p (Pa) of the grain-grain contacts in ``bins`` equal slabs of the box (or of
    the (3, 2) box ``region``, e.g. the interior) along each axis (midpoint convention, walls left
    out): {"x": [...], "y": [...], "z": [...]}. A packing compressed evenly from six walls has a
    symmetric profile; a graded one (the N = 20000 packing: 39 to 71 Pa along x) shows it here.
    The slabs' mean is the contact p of the box (of ``region``) exactly."""
    box = np.asarray(packing.box if region is None else region, float)
    if isinstance(bins, bool) or not isinstance(bins, (int, np.integer)) or bins < 1:
        raise AnalysisInputError(f"bins must be an int >= 1, got {bins!r}")
    out = {}
    for a, name in enumerate("xyz"):
        edges = np.linspace(box[a, 0], box[a, 1], bins + 1)
        row = []
        for lo, hi in zip(edges[:-1], edges[1:]):
            region = box.copy()
            region[a] = (lo, hi)
            row.append(stress(packing, region=region, convention="midpoint")["p"])
        out[name] = row
    return out


def slab_noise(packing: Packing, region, slabs: int = 4, min_cell_d: float = 4.0) -> dict:
    """How much a slab's contact p scatters by chance: the region cut into C^3 equal cells
    (C a multiple of ``slabs``, cells at least ``min_cell_d`` mean diameters wide where the
    region allows), each cell's p from the contacts whose branch midpoint lies in it; the
    cells' spread about an additive profile (the mean of each layer of cells along x, y and z,
    so that graded slabs do not count as scatter) over the square root of the cells per slab,
    relative to the region's p. Force chains correlate cells a few
    d apart, so this is a lower bound of the noise (on the tilted N = 10000 references 0.016-0.017
    with 1 d cells, 0.019-0.026 with the default's 5.2 d cells). Returns {"relative_sd",
    "cells", "cell_diameters", "cells_per_slab"}; relative_sd None when the region's p is not
    positive."""
    if isinstance(slabs, bool) or not isinstance(slabs, (int, np.integer)) or slabs < 1:
        raise AnalysisInputError(f"slabs must be an int >= 1, got {slabs!r}")
    if not (np.isfinite(min_cell_d) and min_cell_d > 0):
        raise AnalysisInputError(f"min_cell_d must be a finite number of diameters > 0, got "
                                 f"{min_cell_d!r}")
    region = np.asarray(region, float)
    pr = _rows_of(packing, packing.pairs, "contacts")
    pos = np.asarray(packing.positions, float)
    bvec, mid = _branches(packing, pr, pos, np.asarray(packing.box, float))
    trace = -np.einsum("ca,ca->c", np.asarray(packing.force, float), bvec) / 3.0
    d = 2.0 * float(np.mean(packing.radii))
    side = region[:, 1] - region[:, 0]
    per_slab = max(1, int(np.min(side) / (slabs * min_cell_d * d)))
    n = slabs * per_slab
    cell = side / n
    idx = np.floor((mid - region[:, 0]) / cell).astype(np.int64)
    ok = np.all((idx >= 0) & (idx < n), axis=1)
    cells = np.zeros((n, n, n))
    np.add.at(cells, tuple(idx[ok].T), trace[ok])
    cells /= float(np.prod(cell))
    mean = float(cells.mean())
    # residuals of an additive profile (the cells' mean per layer along each axis): a gradient
    # along y or z is not counted as scatter of the x slabs
    layers = [cells.mean(axis=tuple(b for b in range(3) if b != a)) for a in range(3)]
    resid = cells - layers[0][:, None, None] - layers[1][None, :, None] \
        - layers[2][None, None, :] + 2.0 * mean
    dof = n ** 3 - 3 * (n - 1) - 1
    count = n ** 3 // slabs
    sd = float(np.sqrt(np.sum(resid ** 2) / dof / count))
    return {"relative_sd": sd / mean if mean > 0 else None, "cells": n,
            "cell_diameters": float(np.min(cell) / d), "cells_per_slab": count}


# --------------------------------------------------------------------------- summary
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
