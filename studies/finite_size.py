"""Finite size and boundaries side by side: one row per packing (issue #18 item 5).

    granular-ensembles finite-size --out results/finite_size [--packing DIR ...] [--cells 4]

Per packing (walls or periodic, any N; default: every shipped packing at 55.5 Pa, N = 10000 and
the larger ones): the quality gates measured on the contacts (``dem_reference.gates``: interior
stress over P_target, the largest quarter deviation, interior q/p with shear), the interior
packing fraction and mean contact number z of the interior non-rattler grains, and the headline
numbers of the paper each with the fit method beside it, because the method moves them more than
their error bars do (issue #18: the global k of 55.5 Pa is 2.26 by moments, 1.81 by MLE):

- global k and alpha^-1 of p by moments (Eq. 9), maximum likelihood and least squares on the
  histogram;
- k_f(z) slope: moments per class with the weighted line (the paper's), least squares per class,
  and moments on p divided by the local mean pressure (the grains of each of ``cells``^3 cells of
  the interior box, times the global mean): how much of k_f(z) is the unevenness of the field;
- s(z) slope, k_v(s) slope (V_min = 1.325 v_grain) and chi per s class (inverse-variance mean, in
  d^3);
- the k_f(z) and k_v(s) slopes again over the same classes for every packing (z = 3..6, s =
  13..17, ``COMMON_Z`` / ``COMMON_S``): a larger packing fits more classes, and both laws bend at
  the ends of their range, so the all-class slopes of different N are not like for like.

Every weighted line and mean carries its chi^2/dof, and its error is Birge-scaled where that
exceeds 1 (``ensembles.stats.lines``). Writes finite_size.json (with provenance) and
finite_size.md.
"""
from __future__ import annotations

import argparse
import itertools
import os
import warnings

import numpy as np
from dem_reference import gates
from dem_reference.analysis import VMIN_OVER_VGRAIN
from ensembles.errors import FitError
from ensembles.provenance import provenance, write_json_atomic
from ensembles.stats import fit_by_class, fit_lsq, fit_mle, fit_moments

from . import data
from .args import at_least, packing_folder
from .link import laws

MIN_COUNT = 100
METHODS = ("moments", "mle", "lsq")
#: classes every reference here fits (>= MIN_COUNT grains from N = 5000 up): the k_f(z) and k_v(s)
#: slopes over them compare packings of different N like for like (a larger packing fits more
#: classes, and the laws bend at the ends: records/dem/finite_size_tilt_N80000_2026-12-25)
COMMON_Z = (3, 6)
COMMON_S = (13, 17)


def _value(value, err=None, fit=None):
    out = {"value": float(value), "err": None if err is None else float(err)}
    if fit is not None and getattr(fit, "chi2", None) is not None:
        out.update(chi2=float(fit.chi2), dof=int(fit.dof), birge=float(fit.birge))
    return out


def local_mean_normalised(values, positions, box, cells):
    """``values`` divided by the mean value of the grains in their cell of a ``cells``^3 grid over
    ``box`` ((3, 2): lower and upper corner per axis), times the global mean: the field's
    large-scale unevenness taken out, its scale kept. Cells without grains cannot occur for a
    grain (its own cell holds it)."""
    lo, hi = box[:, 0], box[:, 1]
    ijk = np.clip(((positions - lo) / (hi - lo) * cells).astype(np.int64), 0, cells - 1)
    cell = np.ravel_multi_index(ijk.T, (cells,) * 3)
    sums = np.bincount(cell, weights=values, minlength=cells ** 3)
    counts = np.bincount(cell, minlength=cells ** 3)
    return values / (sums[cell] / counts[cell]) * values.mean()


def boundary_of(packing) -> str:
    """walls, periodic, periodic_tilt (a periodic box with non-zero tilts: the tilt servo's) or
    mixed (e.g. ``mixed (ppw)``)."""
    periodic = np.asarray(getattr(packing, "periodic", np.zeros(3, bool)), bool)
    if periodic.all():
        return "periodic_tilt" if np.any(np.asarray(getattr(packing, "tilt", np.zeros(3))) != 0) \
            else "periodic"
    return "walls" if not periodic.any() else \
        "mixed (" + "".join("p" if p else "w" for p in periodic) + ")"


def _global_fits(p):
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name, fit in (("moments", fit_moments), ("mle", fit_mle), ("lsq", fit_lsq)):
            g = fit(p, 0.0)
            out[name] = {"k": _value(g.k, g.k_err), "alpha_inv_N": _value(g.theta, g.theta_err)}
    return out


def _common(fits, between):
    """The moments line over the classes ``between`` (None where fewer than two are fitted)."""
    try:
        line = fits.line("moments", between=between)
    except FitError:
        return None
    return _value(line.slope, line.slope_err, line)


def _kf_lines(p, z, p_local, min_count):
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        raw = fit_by_class(p, z, methods=("moments", "lsq"), min_count=min_count)
        loc = fit_by_class(p_local, z, methods=("moments",), min_count=min_count)
    for name, fits, method in (("moments", raw, "moments"), ("lsq", raw, "lsq"),
                               ("moments_local_mean", loc, "moments")):
        line = fits.line(method)
        out[name] = _value(line.slope, line.slope_err, line)
    out["moments_common"] = _common(raw, COMMON_Z)
    return out


def row(folder, cells=4, min_count=MIN_COUNT) -> dict:
    """The table's row of one packing (see the module docstring)."""
    pk, table = data.analysed(folder)
    g = table.select(interior=True, rattler=False)
    gate = gates.evaluate(pk)
    m = gate["measured"]
    q = m["quarters"]
    r = float(np.mean(table.radius))
    d3, vgrain = (2 * r) ** 3, 4.0 / 3.0 * np.pi * r ** 3
    v, p, s, z = g.volume, g.pressure, g.faces, g.contacts
    _, _, _, _, s_line, kv, _, _, kv_fits, _ = laws(v, p, s, z, VMIN_OVER_VGRAIN * vgrain, min_count,
                                                    fits=True)
    chi = kv_fits.weighted_theta()
    region = np.asarray(m["interior_box"], float)
    p_local = local_mean_normalised(p, np.column_stack([g.x, g.y, g.z]), region, cells)
    return {
        "packing": data.label(folder), "N": int(pk.n_grains), "boundary": boundary_of(pk),
        "P_target_Pa": m["target_Pa"], "interior_grains": len(g),
        "interior_stress_over_target": m["interior_stress_over_target"],
        "quarters_max_deviation": (max(abs(x - 1.0) for k in "xyz" for x in q[k]) if q else None),
        "q_over_p": m["q_over_p"], "gates_failed": gate["failed"],
        "interior_phi": float(np.sum(4.0 / 3.0 * np.pi * g.radius ** 3) / np.sum(v)),
        "mean_z": float(np.mean(z)),
        "global": _global_fits(p),
        "k_f_of_z_slope": _kf_lines(p, z, p_local, min_count),
        "s_of_z_slope": _value(s_line.slope, s_line.slope_err, s_line),
        "k_v_of_s_slope": _value(kv.slope, kv.slope_err, kv),
        "k_v_of_s_slope_common": _common(kv_fits, COMMON_S),
        "chi_per_s_over_d3": _value(chi.value / d3, chi.err / d3, chi),
        "local_mean_cells": cells,
    }


def _v(d, digits=2):
    if d is None:
        return "-"
    text = f"{d['value']:.{digits}f}" + (f"({d['err']:.{digits}f})" if d.get("err") is not None else "")
    return text + (f" [{d['chi2']:.0f}/{d['dof']}]" if "chi2" in d else "")


def _f(x, fmt):
    return "-" if x is None else format(x, fmt)


def markdown(rows) -> list:
    head = ["packing", "N", "boundary", "p_int/P", "max quarter dev", "q/p", "phi_int", "mean z",
            "k (mom / MLE / LSQ)", "alpha^-1 mN (mom)", "k_f(z) slope (mom / LSQ / local mean)",
            f"k_f(z) slope z = {COMMON_Z[0]}..{COMMON_Z[1]}", "s(z) slope", "k_v(s) slope",
            f"k_v(s) slope s = {COMMON_S[0]}..{COMMON_S[1]}", "chi per s / d^3"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        gl, kf = r["global"], r["k_f_of_z_slope"]
        ainv = dict(gl["moments"]["alpha_inv_N"])
        ainv = {"value": 1e3 * ainv["value"], "err": 1e3 * ainv["err"] if ainv["err"] else None}
        lines.append("| " + " | ".join([
            r["packing"], str(r["N"]), r["boundary"], _f(r["interior_stress_over_target"], ".3f"),
            _f(r["quarters_max_deviation"], ".3f"), _f(r["q_over_p"], ".3f"), f"{r['interior_phi']:.4f}",
            f"{r['mean_z']:.3f}", " / ".join(_v(gl[m]["k"]) for m in METHODS), _v(ainv, 3),
            " / ".join(_v(kf[m]) for m in ("moments", "lsq", "moments_local_mean")),
            _v(kf.get("moments_common")), _v(r["s_of_z_slope"], 3), _v(r["k_v_of_s_slope"]),
            _v(r.get("k_v_of_s_slope_common")), _v(r["chi_per_s_over_d3"], 4)]) + " |")
    lines.append("")
    lines.append("Errors 1 sigma; [chi^2/dof] of each weighted line or mean, whose error is "
                 "Birge-scaled where chi^2/dof > 1. Gates: " + gates.SOURCE + ".")
    return lines


def default_folders():
    """Every reference packing at 55.5 Pa: N = 10000 and the others on the search path
    (P55.5_N<grains>[_periodic|_tilt], ``dem_reference.reference``), by size."""
    import dem_reference
    base = dem_reference.reference(55.5)
    def grains(folder):          # P55.5_N20000, P55.5_N5000_periodic -> (20000, ''), (5000, '_periodic')
        digits = folder.name.split("_N", 1)[1]
        n = "".join(itertools.takewhile(str.isdigit, digits))
        return (int(n) if n else 0, digits[len(n):])
    return [base] + sorted(dem_reference.packings("P55.5_N"), key=grains)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="granular-ensembles finite-size", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/finite_size", help="output folder (default: %(default)s)")
    ap.add_argument("--packing", nargs="*", default=None, type=packing_folder,
                    help="packing folders, walls or periodic (default: the shipped 55.5 Pa packings)")
    ap.add_argument("--cells", type=at_least(1, "cells per axis of the local-mean grid"), default=4,
                    help="cells per axis for the local mean pressure (default: %(default)s)")
    ap.add_argument("--min-count", type=at_least(3, "a class fit needs 3 grains"), default=MIN_COUNT,
                    help="fewest grains for a class to be fitted (default: %(default)s)")
    args = ap.parse_args(argv)
    folders = args.packing or default_folders()
    os.makedirs(args.out, exist_ok=True)
    rows = [row(f, args.cells, args.min_count) for f in folders]
    lines = markdown(rows)
    with open(os.path.join(args.out, "finite_size.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    write_json_atomic(os.path.join(args.out, "finite_size.json"),
                      {"rows": rows, "provenance": provenance(**vars(args))})
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
