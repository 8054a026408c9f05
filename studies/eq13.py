"""How Eq. 13's dS/dz depends on the reference scales Lambda and p0 (the entropy study's table).

    dS/dz = M_f [1 + ln(alpha^-1 / p0)] - M_v [1 + ln(chi / Lambda^3)]

so d(dS/dz)/d ln Lambda = 3 M_v and d(dS/dz)/d ln p0 = -M_f: the reference scales move dS/dz by
amounts that dwarf its statistical error. With p0 = e alpha_iso^-1 and Lambda^3 = e chi_RCP the
force and volume terms are M_f ln(alpha^-1 / alpha_iso^-1) and -M_v ln(chi / chi_RCP), both small
where chi ~ chi_RCP and alpha^-1 ~ alpha_iso^-1: a dS/dz near zero then follows from the choice,
not from the equation of state. The table reports dS/dz for Lambda/d in ``LAMBDAS`` and p0 from
the isostatic class (z = 4) or from the global k-gamma fit of every grain's p.
"""
from __future__ import annotations

from ensembles.joint.entropy import LAMBDA_OVER_D, entropy_slope, reference_pressure

__all__ = ["LAMBDAS", "P0_FROM", "SIGMAS", "choice_labels", "ds_dz_choices", "summary", "table_lines"]

#: Lambda / d of the table (the paper's footnote value in the middle)
LAMBDAS = (0.2, LAMBDA_OVER_D, 0.4)
#: where p0 = e alpha^-1 takes its alpha^-1: the isostatic class's fit, or the global fit of p
P0_FROM = ("iso_class", "global")
#: "near the maximum": |dS/dz| within this many bootstrap sigma of zero (the claim tested)
SIGMAS = 2.5


def choice_labels():
    """[(Lambda/d, p0 source)] in the order of ``ds_dz_choices``."""
    return [(lam, src) for lam in LAMBDAS for src in P0_FROM]


def ds_dz_choices(chi, alpha_inv, M_v, M_f, alpha_iso_inv, alpha_global_inv):
    """dS/dz (Eq. 13) for every (Lambda, p0) of ``choice_labels`` (chi in d^3, alpha^-1 in N)."""
    source = {"iso_class": alpha_iso_inv, "global": alpha_global_inv}
    return [float(entropy_slope(chi, alpha_inv, M_v, M_f, lam, reference_pressure(source[src])))
            for lam, src in choice_labels()]


def per_packing(chi, alpha_inv, M_v, M_f, alpha_iso_inv, alpha_global_inv, errors=None):
    """One packing's rows: {Lambda_over_d, p0_from, p0, dS_dz, dS_dz_err} per choice; ``errors``
    the link study's bootstrap sd per choice (None where the record has none)."""
    values = ds_dz_choices(chi, alpha_inv, M_v, M_f, alpha_iso_inv, alpha_global_inv)
    errors = errors if errors and len(errors) == len(values) else [None] * len(values)
    source = {"iso_class": alpha_iso_inv, "global": alpha_global_inv}
    return [{"Lambda_over_d": lam, "p0_from": src, "p0": float(reference_pressure(source[src])),
             "dS_dz": v, "dS_dz_err": e} for (lam, src), v, e in zip(choice_labels(), values, errors)]


def summary(rows):
    """Per choice over the packings (``rows``: the entropy study's per-packing rows): dS/dz per
    packing and how many lie within SIGMAS bootstrap sigma of zero (None without errors)."""
    out = []
    for i, (lam, src) in enumerate(choice_labels()):
        cells = [r["dS_dz_choices"][i] for r in rows]
        errs = [c["dS_dz_err"] for c in cells]
        near = (None if any(e is None or not e > 0 for e in errs) else
                sum(abs(c["dS_dz"]) <= SIGMAS * c["dS_dz_err"] for c in cells))
        out.append({"Lambda_over_d": lam, "p0_from": src, "dS_dz": [c["dS_dz"] for c in cells],
                    "dS_dz_err": errs, f"within_{SIGMAS}_sigma": near, "packings": len(cells)})
    return out


def table_lines(res):
    """Markdown: dS/dz per packing (columns) for each reference choice (rows)."""
    ps = res["pressures"]
    lines = ["", "Eq. 13 under other reference scales (dS/dz per packing, +- bootstrap sd over grains; "
             "the default row is Lambda = 0.301 d, p0 from z = 4):", "",
             "| Lambda/d | p0 = e alpha^-1 of | " + " | ".join(f"{p} Pa" for p in ps)
             + f" | within {SIGMAS} sigma of 0 |", "|" + "---|" * (len(ps) + 3)]
    for s in res["eq13_sensitivity"]:
        cells = [f"{v:+.2f}" + ("" if e is None else f" +- {e:.2f}") for v, e in zip(s["dS_dz"], s["dS_dz_err"])]
        near = s[f"within_{SIGMAS}_sigma"]
        near = "-" if near is None else f"{near} of {s['packings']}"
        src = "the z = 4 class" if s["p0_from"] == "iso_class" else "the global fit"
        lines.append(f"| {s['Lambda_over_d']:g} | {src} | " + " | ".join(cells) + f" | {near} |")
    lines.append("d(dS/dz)/d ln Lambda = 3 M_v and d(dS/dz)/d ln p0 = -M_f: which packings sit 'at the "
                 "maximum' is set by the reference scales, so a dS/dz near 0 under the default choice "
                 "is not evidence for the equation of state.")
    return lines
