"""The run's protocol before LIGGGHTS starts: the decks and their parameters, seeds, stage steps,
the boundary (walls or periodic) and the protocol choices recorded in run.json.

Used by :mod:`dem_reference.runner` (which re-exports the public names).
"""
from __future__ import annotations

import math
import re
from pathlib import Path

from .errors import InvalidInputError

DECK = Path(__file__).with_name("decks") / "compress.in"
DECK_PERIODIC = DECK.with_name("compress_periodic.in")
DECK_TILT = DECK.with_name("compress_periodic_tilt_lammps.in")
#: boundary -> the name of the deck (in decks/ and in the run directory's copy); "walls" is the
#: default (the paper's protocol)
DECK_NAMES = {"walls": "compress.in", "periodic": "compress_periodic.in",
              "periodic_tilt": "compress_periodic_tilt_lammps.in"}
#: boundary -> the DEM engine that runs its deck
ENGINES = {"walls": "liggghts", "periodic": "liggghts", "periodic_tilt": "lammps"}
BOUNDARY_HELP = ("'walls' (decks/compress.in: six frictionless servo walls, the paper's protocol; "
                 "the default), 'periodic' (decks/compress_periodic.in: a triply periodic box "
                 "compressed by a strain rate servo-controlled on the contact pressure) or "
                 "'periodic_tilt' (decks/compress_periodic_tilt_lammps.in, LAMMPS: the periodic "
                 "box whose tilts are also servoed on the shear stresses, so none freezes in)")
RUN_CONTROL = {"t_max", "stop_step", "restart_every", "thermo_every", "out", "stl", "resume",
               "resume_file", "compress_start", "ke_insert_tol"}
PHYSICS_FROM_SOURCE_EXCLUDED = {"P", "t_max", "stop_step"}
#: Deck variables added after runs were recorded, with the value that reproduces those runs (a
#: resumed or --from run recorded without one takes it: its restart files need it)
LEGACY = {"wall_history": "1"}
_VAR = re.compile(r"^variable\s+(\w+)\s+index\s+(\S+)", re.M)


def deck_defaults(deck=DECK) -> dict:
    """``{name: default}`` of every ``variable NAME index DEFAULT`` of the deck (strings)."""
    return dict(_VAR.findall(Path(deck).read_text()))


def check_boundary(boundary) -> str | None:
    """``boundary`` if it is "walls" or "periodic" (None: not given); InvalidInputError otherwise."""
    if boundary is None or (isinstance(boundary, str) and boundary in DECK_NAMES):
        return boundary
    raise InvalidInputError(f"boundary must be {BOUNDARY_HELP}, got {boundary!r}; e.g. "
                            "`python -m dem_reference run ... --boundary periodic`")



def boundary_of(record) -> str:
    """The boundary of a recorded run (runs recorded before the periodic deck: walls)."""
    return (record or {}).get("boundary") or "walls"


def is_periodic(boundary: str) -> bool:
    """A boundary without walls (``periodic``, ``periodic_tilt``)."""
    return boundary in ("periodic", "periodic_tilt")


def next_prime(n: int) -> int:
    def is_prime(k):
        return k > 1 and all(k % d for d in range(2, int(math.isqrt(k)) + 1))
    while not is_prime(n):
        n += 1
    return n


def seed_primes(seed: int) -> dict:
    """The deck's three seeds (primes > 10000, as LIGGGHTS requires) derived from one integer."""
    return {f"seed{k + 1}": str(next_prime(1_000_003 + 7919 * (3 * int(seed) + k))) for k in range(3)}


def box_side(params: dict) -> float:
    return float(params["L_ref"]) * (float(params["N"]) / float(params["N_ref"])) ** (1.0 / 3.0)


def stage_steps(params: dict) -> dict:
    dt = float(params["dt"])
    s1 = round(float(params["t_insert"]) / dt)
    s2 = s1 + round(float(params["t_grow"]) / dt)
    s3 = s2 + round(float(params["t_relax"]) / dt)
    return {"s1": s1, "s2": s2, "s3": s3}



def _legacy(defaults) -> dict:
    return {k: v for k, v in LEGACY.items() if k in defaults}


def resolve_parameters(grains, pressure, seed, overrides, record, source_record, sequential,
                        deck=DECK):
    defaults = deck_defaults(deck)
    params = dict(defaults)
    if source_record:  # inherit material and protocol of the relaxed run
        if int(source_record["parameters"]["N"]) != int(grains):
            raise ValueError(f"--from run has {source_record['parameters']['N']} grains, not "
                             f"{grains}")
        inherited = {**_legacy(defaults), **source_record["parameters"]}
        params.update({k: v for k, v in inherited.items()
                       if k not in PHYSICS_FROM_SOURCE_EXCLUDED | RUN_CONTROL})
        if sequential:
            params["compress_start"] = str(source_record["final"]["step"])
    else:
        params.update(seed_primes(seed))
    params["N"], params["P"] = str(int(grains)), repr(float(pressure))
    for k, v in (overrides or {}).items():
        if k not in defaults:
            raise ValueError(f"unknown deck parameter {k!r} of {Path(deck).name}; known: "
                             f"{', '.join(sorted(defaults))}")
        params[k] = str(v)
    if record:
        old = {**_legacy(defaults), **record["parameters"]}
        params.update({k: v for k, v in _legacy(defaults).items()     # recorded before them
                       if k not in record["parameters"] and k not in (overrides or {})})
        diff = {k: (old.get(k), v) for k, v in params.items()
                if k not in RUN_CONTROL and old.get(k) != v}
        if diff:
            raise ValueError(f"the run directory holds a run with other parameters {diff}; "
                             "use the same ones to resume, or another --out")
        if "compress_start" not in (overrides or {}):
            params["compress_start"] = old.get("compress_start", params["compress_start"])
    return params


def ranks_arg(value, name):
    try:
        n = int(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a whole number of MPI ranks >= 1, got {value!r}") from None
    if n < 1 or n != float(value):
        raise ValueError(f"{name} must be a whole number of MPI ranks >= 1, got {value!r}")
    return n



def pick_boundary(boundary, record, src_rec, out, source) -> str:
    """The run's boundary: the one asked for, else the resumed run's, else the source run's, else
    walls; a run directory or source run of the other boundary is an InvalidInputError."""
    for rec, what in ((record, f"the run directory {out} holds"),
                      (src_rec, f"the --from run {source} is")):
        if rec is None:
            continue
        have = boundary_of(rec)
        if boundary is not None and boundary != have:
            raise InvalidInputError(
                f"{what} a run with boundary {have!r}, not {boundary!r}: resume it with "
                f"--boundary {have} (or leave --boundary out), or use another --out")
        boundary = have
    return boundary or "walls"


def protocol_choices(params, boundary) -> dict:
    """The protocol choices recorded in run.json (``choices``)."""
    common = {"boundary": boundary,
              "ke_criterion": f"translational kinetic energy per grain < {params['ke_tol']} * P d^3",
              "insertion_check": "after stage 1: N grains and kinetic energy per grain <= "
                                 f"{params['ke_insert_tol']} P d^3"}
    if boundary == "walls":
        history = int(float(params.get("wall_history", "1")))
        history = history if history >= 0 else int(float(params["mu_wall"]) > 0)
        return dict(common, wall_friction=float(params["mu_wall"]),
                    wall_tangential="history" if history else "no_history",
                    note="frictionless walls by default: with wall friction the walls carry "
                         "shear and the grains' mean stress falls below P_wall "
                         "(shared/notes/liggghts.md)")
    if boundary == "periodic_tilt":
        return dict(common,
                    engine="LAMMPS (pair_style granular; the contact model matched to LIGGGHTS' "
                           "hertz/history, decks/compress_periodic_tilt_lammps.in)",
                    start="dem_reference.random_start: random sequential addition at phi_insert "
                          f"(seed {params.get('seed1')})",
                    servo="fix deform (variable style, every step, remap x): true strain rate "
                          "-eps_dot * clamp(kp (P - P_aa)/P, -1, 1) of each axis, shear rate "
                          "eps_dot * clamp(kt P_ab/P, -1, 1) of each tilt; P_ab = grain-grain "
                          "pressure tensor (compute pressure NULL pair), eps_dot = I/(d sqrt(rho/P))",
                    qp_criterion="q/p of the full grain-grain contact stress (shear included) < "
                                 f"{params['qp_tol']}",
                    pressure_criterion=f"|p_c/P - 1| < {params['p_tol']}",
                    note="triply periodic triclinic box: no walls, every grain interior")
    return dict(common,
                servo="fix deform (variable style, every step, remap x): true strain rate "
                      "-eps_dot * clamp(kp (P - p_c)/P, -1, 1) on "
                      + ("each axis from its own normal stress sigma_aa" if
                         float(params["servo_axes"]) else "all three axes from p_c")
                      + "; p_c = grain-grain contact pressure (compute pressure ... pair), "
                        "eps_dot = I/(d sqrt(rho/P))",
                qp_criterion=("q/p of the full grain-grain contact stress (shear included) < "
                              if float(params["qp_full"]) else
                              "q/p of the normal grain-grain contact stresses (the servo's; the "
                              "full q/p, shear included, is gated) < ") + f"{params['qp_tol']}",
                pressure_criterion=f"|p_c/P - 1| < {params['p_tol']}",
                note="triply periodic box (boundary p p p): no walls, every grain interior")
