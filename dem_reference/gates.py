"""Quality gates of a DEM reference packing, measured on its contacts, not on its walls.

Six frictionless servo walls see only their own normal stresses: a run can meet the deck's
criterion (wall pressures within 1% of P, wall q/p < 1e-2) while its interior holds 0.72 P, is
softer at the centre or is sheared (issue #18). The gates read the Love-Weber contact stress
(``dem_reference.stress.stress``, midpoint convention) of the interior:

* **interior_stress**: p of the grain-grain contacts whose branch midpoint lies at least
  ``INTERIOR_DIAMETERS`` mean diameters from every wall, over the run's target pressure P_target
  (``packing.meta["pressure"]``, the deck's P = P_wall); passes if within ``STRESS_TOL`` of 1.
* **quarters**: that interior cut into four equal slabs along each axis; each slab's p over the
  mean of its axis' four; passes if all twelve lie within ``QUARTERS_TOL`` of 1. Beside it,
  the slabs' chance scatter (``dem_reference.stress.slab_noise``: a lower bound from cells of
  >= 4 d) and the largest deviation in its units: on the homogeneous N = 10000 references that
  scatter is ~0.02, so a 5% limit at that size is ~2.5 sd, and a homogeneous packing of 10000
  grains can miss it by chance (at N = 80000 it is ~7 sd).
* **q_over_p**: q/p of the interior stress tensor from its eigenvalues (shear included, the
  paper's definition); passes if <= :func:`q_over_p_limit` (N).

Along a periodic axis there is no wall: the interior spans the whole period there. In a triply
periodic box (``python -m dem_reference run --boundary periodic``) the gates read every contact
(minimum-image branch vectors, midpoints wrapped into the box): interior_stress is the box's
contact p over P_target, the quarters are quarters of the period along each axis.
A run whose gates fail is not "converged": :func:`gated_status` names the failed gates.
"""
from __future__ import annotations

import math

import numpy as np

from .analysis import AnalysisInputError
from .stress import slab_noise, stress, stress_profile
from .errors import InvalidInputError

# ---------------------------------------------------------------------------- targets
#: interior = contact midpoints at least this many mean diameters from every wall (paper,
#: shared/seed/paper.txt: "all particles at least three diameters away from the walls")
INTERIOR_DIAMETERS = 3.0
#: |p_interior / P_target - 1| <= STRESS_TOL (issue #18 item 3)
STRESS_TOL = 0.05
#: |p_quarter / mean of the axis' quarters - 1| <= QUARTERS_TOL for all 12 (issue #18 item 3)
QUARTERS_TOL = 0.05
QUARTERS = 4
#: q/p <= Q_OVER_P_LARGE at N >= N_LARGE: the paper's limit-state criterion q/p < 1e-2 at its
#: N = 80000 (paper.txt); q/p <= Q_OVER_P_SMALL at N <= N_SMALL (issue #18 item 3)
Q_OVER_P_LARGE, N_LARGE = 1e-2, 80000
Q_OVER_P_SMALL, N_SMALL = 2e-2, 10000
Q_OVER_P_RULE = ("q/p limit: 2e-2 at N <= 10000, 1e-2 at N >= 80000, between them "
                 "2e-2 (N/10000)^(-1/3) (straight in log-log through both: proportional to "
                 "1/L, the box side in grains)")
SOURCE = ("dem_reference.gates: issue #18 item 3 (stress and quarters within 5%, q/p 1e-2 at "
          "N >= 80000 and 2e-2 at 10000); interior margin 3 d and q/p < 1e-2 from the paper")
NAMES = ("interior_stress", "quarters", "q_over_p")


def q_over_p_limit(n_grains) -> float:
    """The q/p gate at ``n_grains`` grains (see ``Q_OVER_P_RULE``)."""
    if isinstance(n_grains, bool) or not isinstance(n_grains, (int, np.integer)) or n_grains < 1:
        raise InvalidInputError(f"n_grains must be an int >= 1, got {n_grains!r}")
    if n_grains <= N_SMALL:
        return Q_OVER_P_SMALL
    if n_grains >= N_LARGE:
        return Q_OVER_P_LARGE
    slope = math.log(Q_OVER_P_LARGE / Q_OVER_P_SMALL) / math.log(N_LARGE / N_SMALL)
    return Q_OVER_P_SMALL * (n_grains / N_SMALL) ** slope


def interior_region(packing, interior_diameters: float = INTERIOR_DIAMETERS) -> np.ndarray:
    """The (3, 2) box ``interior_diameters`` mean diameters inside the walls (the whole period
    along periodic axes)."""
    box = np.asarray(packing.box, float)
    d = 2.0 * float(np.mean(packing.radii))
    margin = np.where(np.asarray(packing.periodic, bool), 0.0, interior_diameters * d)
    return np.column_stack([box[:, 0] + margin, box[:, 1] - margin])


def _target(packing, target):
    if target is None:  # the run's own P; a foreign run may record none, or NaN: unchecked
        meta = packing.meta.get("pressure")
        ok = isinstance(meta, (int, float, np.floating)) and not isinstance(meta, bool) \
            and math.isfinite(meta) and meta > 0
        return float(meta) if ok else None
    try:
        target = float(target)
    except (TypeError, ValueError):
        raise InvalidInputError(f"the target pressure must be a number, got {target!r}") from None
    if not (math.isfinite(target) and target > 0):
        raise InvalidInputError(f"the target pressure must be finite and > 0 Pa, got {target!r}")
    return target


def measure(packing, target=None) -> dict:
    """The gated quantities of ``packing`` (no judgement): interior p, its ratio to ``target``
    (default ``packing.meta["pressure"]``; None if neither), the quarters over their axis' mean,
    interior q/p and the largest shear over p. A packing too small for the margin gives None.
    An invalid ``target`` raises InvalidInputError; an invalid or NaN ``meta["pressure"]`` counts
    as no target."""
    target = _target(packing, target)
    region = interior_region(packing)
    periodic = np.asarray(packing.periodic, bool)
    out = {"n_grains": packing.n_grains, "target_Pa": target, "interior_diameters": INTERIOR_DIAMETERS,
           "periodic": periodic.tolist(), "interior_box": region.tolist(), "p_interior_Pa": None, "n_interior_contacts": 0,
           "interior_stress_over_target": None, "quarters": None, "q_over_p": None,
           "max_shear_over_p": None}
    if np.any(region[:, 1] <= region[:, 0]):
        out["reason"] = "the packing is too small for a 3 d wall margin: no interior"
        return out
    st = stress(packing, region=region, convention="midpoint")
    out["n_interior_contacts"] = st["n_contacts"]
    if st["n_contacts"] == 0 or not st["p"] > 0:
        out["reason"] = "no compressive interior contact stress (no contact midpoint inside?)"
        return out
    out.update(p_interior_Pa=st["p"], q_over_p=st["q_over_p"],
               max_shear_over_p=st["max_shear_over_p"],
               interior_stress_over_target=st["p"] / target if target else None)
    prof = stress_profile(packing, bins=QUARTERS, region=region)
    means = {k: float(np.mean(v)) for k, v in prof.items()}
    if all(m > 0 for m in means.values()):
        out["quarters"] = {k: [float(v) / means[k] for v in prof[k]] for k in "xyz"}
        out["quarters_noise"] = slab_noise(packing, region, slabs=QUARTERS)
    return out


def _gate(value, deviation, limit, why=None) -> dict:
    if value is None:
        return {"value": None, "limit": limit, "pass": False, "reason": why or "not measurable"}
    return {"value": value, "deviation": deviation, "limit": limit, "pass": bool(deviation <= limit)}


def _noise_ratio(deviation, noise) -> dict:
    """The quarters' largest deviation in units of a slab's chance scatter
    (``dem_reference.stress.slab_noise``): context for the verdict, which stays the issue's 5%."""
    sd = (noise or {}).get("relative_sd")
    if deviation is None or not sd:
        return {}
    return {"noise_sd": sd, "deviation_over_noise": deviation / sd}


def judge(measured: dict) -> dict:
    """Pass/fail of each gate for the output of :func:`measure`: {"gates": {name: {value,
    deviation, limit, pass[, reason]}}, "failed": [...], "passed": bool, ...}. Without a target
    pressure the interior_stress gate has pass None ("unchecked")."""
    m = measured
    why = m.get("reason")
    ratio = m["interior_stress_over_target"]
    if m["target_Pa"] is None:
        stress_gate = {"value": None, "limit": STRESS_TOL, "pass": None,
                       "reason": "no target pressure (packing.meta['pressure']; pass target=)"}
    else:
        stress_gate = _gate(ratio, abs(ratio - 1.0) if ratio is not None else None, STRESS_TOL, why)
    q = m["quarters"]
    qdev = max(abs(v - 1.0) for k in "xyz" for v in q[k]) if q else None
    qp = m["q_over_p"]
    gates = {"interior_stress": stress_gate,
             "quarters": dict(_gate(q, qdev, QUARTERS_TOL, why), rule=f"{QUARTERS} slabs per axis",
                              **_noise_ratio(qdev, m.get("quarters_noise"))),
             "q_over_p": dict(_gate(qp, qp, q_over_p_limit(m["n_grains"]), why),
                              rule=Q_OVER_P_RULE)}
    failed = [k for k in NAMES if gates[k]["pass"] is False]
    unchecked = [k for k in NAMES if gates[k]["pass"] is None]
    return {"gates": gates, "failed": failed, "unchecked": unchecked,
            "passed": not failed and not unchecked, "measured": m, "source": SOURCE}


def evaluate(packing, target=None) -> dict:
    """:func:`judge` of :func:`measure`: the JSON-ready gate block of ``packing``."""
    try:
        return judge(measure(packing, target))
    except AnalysisInputError as err:
        raise InvalidInputError(f"the quality gates cannot be computed: {err}") from err


def gated_status(deck_status: str, block: dict | None, error: str | None = None) -> str:
    """A run's status from the deck's own result and the gate block: "converged" only if the deck
    converged and every gate passed; else "converged_gates_failed: interior_stress, quarters"
    (or "..._gates_unchecked: ..." when a gate could not be computed). The deck's other results
    (max_time, stopped, ...) are returned unchanged: they are not converged anyway."""
    if deck_status != "converged":
        return deck_status
    if block is None:
        return f"converged_gates_unchecked: {error or 'no gate block'}"
    if block["failed"]:
        return "converged_gates_failed: " + ", ".join(block["failed"])
    if block["unchecked"]:
        return "converged_gates_unchecked: " + ", ".join(block["unchecked"])
    return "converged"


def deck_converged(record: dict) -> bool:
    """True if the run in ``record`` (run.json) converged by the deck's criterion, gates or not."""
    status = str(record.get("status") or "")
    return status == "converged" or (status.startswith("converged_gates_")
                                     and record.get("deck_status") == "converged")


def format_gates(block: dict | None) -> str:
    """Lines of text: one per gate with its value, limit and PASS / FAIL."""
    if block is None:
        return "quality gates: not computed"
    m, g = block["measured"], block["gates"]
    word = {True: "PASS", False: "FAIL", None: "n/a "}
    per = m.get("periodic") or [False] * 3
    where = ("all contacts of the periodic box" if all(per) else
             f"contacts with midpoint >= {m['interior_diameters']:g} d from the walls"
             + (f", the whole period along {''.join(a for a, v in zip('xyz', per) if v)}"
                if any(per) else ""))
    lines = [f"quality gates ({where}; {m['n_interior_contacts']} contacts; targets: "
             "dem_reference.gates):"]
    s = g["interior_stress"]
    lines.append(f"  {word[s['pass']]} interior_stress  p_int/P_target = "
                 + (f"{s['value']:.4f} (p_int {m['p_interior_Pa']:.4g} Pa, target "
                    f"{m['target_Pa']:g} Pa)" if s["value"] is not None else s.get("reason", "-"))
                 + f"  limit |.-1| <= {s['limit']:g}")
    q = g["quarters"]
    quarters = m["quarters"]
    lines.append(f"  {word[q['pass']]} quarters         " + (
        f"max |p_q/mean-1| = {q['deviation']:.4f}  limit {q['limit']:g}"
        + (f" (slab noise sd >= {q['noise_sd']:.4f}: {q['deviation_over_noise']:.1f} sd)"
           if "noise_sd" in q else "") + ";  " + " / ".join(
            f"{k} " + " ".join(f"{v:.3f}" for v in quarters[k]) for k in "xyz")
        if q["value"] is not None else f"{q.get('reason', '-')}  limit {q['limit']:g}"))
    r = g["q_over_p"]
    lines.append(f"  {word[r['pass']]} q_over_p         " + (
        f"{r['value']:.4g}" if r["value"] is not None else r.get("reason", "-"))
        + f"  limit {r['limit']:.3g} at N = {m['n_grains']}")
    verdict = [f"failed: {', '.join(block['failed'])}"] if block["failed"] else []
    verdict += [f"unchecked: {', '.join(block['unchecked'])}"] if block["unchecked"] else []
    lines.append("  gates: " + ("all passed" if block["passed"] else "; ".join(verdict)))
    return "\n".join(lines)
