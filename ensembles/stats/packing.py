"""k-gamma fits of an analysed packing: the fitting stage after ``dem_reference``'s descriptive
summary.

:func:`fit_packing` fits the interior non-rattler grains of a :class:`dem_reference.GrainTable`
(volumes with location V_min = VMIN_OVER_VGRAIN v_grain, pressures with location 0), by moments
(paper Eq. 4, 9) and maximum likelihood, and the same per rattler rule of the sensitivity table.
:func:`summary_with_fits` joins them to :func:`dem_reference.summary`: the JSON that
``granular-ensembles analyse`` writes.
"""
from __future__ import annotations

import warnings

import numpy as np

from dem_reference.analysis import VMIN_OVER_VGRAIN
from dem_reference.analysis_summary import sensitivity_masks, summary

from ..errors import FitError, InvalidInputError
from .kgamma_fit import fit_mle, fit_moments

__all__ = ["fit_packing", "summary_with_fits", "FITS_DEFINITION"]

FITS_DEFINITION = ("k-gamma fits over interior non-rattler grains: volumes with loc V_min = 1.325 "
                   "v_grain (theta = chi), pressures with loc 0 (theta = alpha^-1, units of force); "
                   "moments (paper Eq. 4, 9) and maximum likelihood")


def _fit_one(x, loc, method, zeros):
    if method == "moments":
        # zeros (p = 0 grains kept): moments are fine with the location just below 0
        return fit_moments(x, -np.finfo(float).tiny if zeros else loc)
    if zeros:
        raise FitError("p = 0 values present: the likelihood is undefined at loc 0")
    return fit_mle(x, loc)


def _fit(x, loc, methods=("moments", "mle"), scale=1.0, scale_name=None) -> dict:
    """JSON-ready fits of x with location loc; errors are recorded, not raised."""
    out = {"n": int(len(x)), "loc": float(loc)}
    if len(x):
        out["mean"] = float(np.mean(x))
    zeros = len(x) and loc == 0.0 and np.min(x) <= 0
    for m in methods:
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                fit = _fit_one(x, loc, m, zeros)
            d = {"k": fit.k, "k_err": fit.k_err, "theta": fit.theta, "theta_err": fit.theta_err}
            if scale_name:
                d[scale_name] = fit.theta / scale
                d[scale_name + "_err"] = fit.theta_err / scale
            if caught:
                d["warnings"] = sorted({str(w.message) for w in caught})
            out[m] = d
        except (FitError, InvalidInputError) as exc:
            out[m] = {"error": str(exc)}
    return out


def fit_packing(packing, table) -> dict:
    """k-gamma fits of an analysed packing (``table = dem_reference.analyse(packing)``).

    Returns {"volume": fits, "pressure": fits, "rattler_sensitivity": [{"rule", "pressure",
    "volume"}, ...]}: each ``fits`` holds n, loc, mean and the "moments" and "mle" fits (k, theta
    and their errors, theta / d^3 as ``chi_over_d3`` for volumes and theta as ``alpha_inv`` for
    pressures); a fit that cannot be made holds {"error": why}. The sensitivity rows (moments only
    for volumes) follow ``dem_reference.analysis_summary.sensitivity_masks``.
    """
    rows = sensitivity_masks(packing, table)   # checks that the table is of this packing
    d = table.meta.get("diameter", 2.0 * float(np.mean(packing.radii)))
    vmin = VMIN_OVER_VGRAIN * 4.0 / 3.0 * np.pi * (d / 2.0) ** 3
    kept = table.select(interior=True, rattler=False)
    sens = [{"rule": name,
             "pressure": _fit(table.pressure[sel], 0.0, scale=1.0, scale_name="alpha_inv"),
             "volume": _fit(table.volume[sel], vmin, ("moments",), scale=d**3,
                            scale_name="chi_over_d3")}
            for name, _, sel in rows]
    return {"volume": _fit(kept.volume, vmin, scale=d**3, scale_name="chi_over_d3"),
            "pressure": _fit(kept.pressure, 0.0, scale=1.0, scale_name="alpha_inv"),
            "rattler_sensitivity": sens}


def summary_with_fits(packing, table) -> dict:
    """:func:`dem_reference.summary` with the fits of :func:`fit_packing`: ``"fits"`` (volume,
    pressure) before ``"rattler_sensitivity"``, whose rows gain their "pressure" and "volume" fits."""
    desc = summary(packing, table)
    fits = fit_packing(packing, table)
    out = {k: v for k, v in desc.items() if k != "rattler_sensitivity"}
    out["definitions"]["fits"] = FITS_DEFINITION
    out["fits"] = {"volume": fits["volume"], "pressure": fits["pressure"]}
    out["rattler_sensitivity"] = [
        {**row, "pressure": f["pressure"], "volume": f["volume"]}
        for row, f in zip(desc["rattler_sensitivity"], fits["rattler_sensitivity"])]
    return out
