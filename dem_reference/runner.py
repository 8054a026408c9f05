"""Run decks/compress.in (or decks/compress_periodic.in) with LIGGGHTS: checkpoints, resumption,
progress and provenance.

Boundaries (``boundary``): ``"walls"`` (default, the paper's protocol): decks/compress.in, six
frictionless servo walls; ``"periodic"``: decks/compress_periodic.in, a triply periodic box whose
strain rate is servo-controlled on the measured contact pressure (same material, insertion,
growth, relaxation, inertial number and static criteria, q/p from the full contact stress; no
STL plates, no mu_wall); ``"periodic_tilt"``: decks/compress_periodic_tilt_lammps.in run by
LAMMPS (``lmp``; ``engine`` in run.json), the periodic box with its tilts also servoed on the
contact shear stresses, from a random start (``start.data``, ``dem_reference.random_start``, seed
``seed1``) instead of LIGGGHTS' insertion. run.json records ``boundary``; the final block of a
periodic run reads ``final/box.txt`` (box, the deck's contact stress) instead of ``walls.txt``.

A run directory holds ``run.json`` (parameters and provenance, written atomically), ``stl/`` (the six
wall plates), ``restart/ckpt.<step>.restart`` (checkpoints every ``restart_every`` steps and at the end
of stages 1-3), ``relaxed.restart`` (end of stage 3), ``logs/log.<k>.lammps`` (one per invocation),
``final/`` (atoms.dump, pairs.dump, walls.dump, walls.txt) and ``final.restart``.

Resumption: :func:`run` on a directory that already holds a run restarts LIGGGHTS from the newest
checkpoint (the deck derives the stage from the time step), so a killed run loses at most one
checkpoint interval. Physical parameters must be the same; run-control ones (``RUN_CONTROL``) may
change, e.g. a larger ``t_max``. A checkpoint that LIGGGHTS cannot read (killed while writing) is
renamed ``*.bad`` and the previous one is used.

Insertion check (issue 18): after stage 1 the runner reads ``DEMINSERTED atoms= ke= kin=`` from
the log and stops the run with :class:`LiggghtsRunError` unless all N grains are in and at rest
(kinetic energy per grain <= ``ke_insert_tol`` P d^3, default 1e-9; a clean insertion gives exactly
0, a clean relaxed state ~2e-5). run.json records it (``insertion``) and the state at the end of
stage 3 (``relaxed_state``). ``insert_ranks``: stages 1-3 on that many ranks and the compression on
``ranks``; ``"auto"`` (default) uses ``ranks`` and, if the check fails on several ranks, redoes
stages 1-3 on one rank (the failed insertion's restart files are renamed ``*.rejected``).

Quality gates (issue 18): at the end, ``final.gates`` holds ``dem_reference.gates`` measured on
the final dumps (interior contact stress / P, its quarters along each axis, interior q/p with
shear). A run the deck calls converged that misses a gate gets the status
``converged_gates_failed: <gates>`` (``converged_gates_unchecked: ...`` if they cannot be computed);
``deck_status`` keeps the deck's own result, and such a run is not resumed again.

Paths in run.json are relative to the run directory (LIGGGHTS runs in it): the deck
(``compress.in``), logs, restart files and a source run (``../P55.5``); executables by name.

Several pressures from one relaxed state (as in the paper: independent compressions):
``run(..., pressure=P2, source=DIR1)`` starts stage 4 at P2 from ``DIR1/relaxed.restart`` with the
material and protocol of DIR1. ``sequential=True`` instead continues from ``DIR1/final.restart``
(compress to P1, then to P2 from that state; the compression clock restarts there).

The pieces: :mod:`~dem_reference.run_params` (decks, parameters, seeds, boundary, choices),
:mod:`~dem_reference.run_bookkeeping` (run.json, checkpoints, lock),
:mod:`~dem_reference.liggghts_invoke` (one LIGGGHTS invocation, followed) and
:mod:`~dem_reference.run_summary` (the final block and its gates); their public names are
importable from here too.
"""
from __future__ import annotations

import json
import math
import platform
import shutil
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

from .errors import LiggghtsRunError
from .liggghts_invoke import check_insertion, find_lammps, find_liggghts, invoke
from .run_bookkeeping import (checkpoints, package_versions, reject_restarts, relative, sha256,
                              take_lock, write_json_atomic)
from .run_params import (BOUNDARY_HELP, DECK, DECK_NAMES, DECK_PERIODIC, DECK_TILT, ENGINES,
                         PHYSICS_FROM_SOURCE_EXCLUDED, RUN_CONTROL, box_side, check_boundary,
                         deck_defaults, next_prime, pick_boundary, protocol_choices, ranks_arg,
                         resolve_parameters, seed_primes, stage_steps)
from .run_summary import final_state_exists, finish, read_box_file
from .stl import write_plates

_finish = finish  # (the name the tests of the gated status use)

__all__ = ["BOUNDARY_HELP", "DECK", "DECK_NAMES", "DECK_PERIODIC", "DECK_TILT", "PHYSICS_FROM_SOURCE_EXCLUDED",
           "RUN_CONTROL", "box_side", "check_boundary", "check_insertion", "checkpoints",
           "deck_defaults", "deck_of", "final_state_exists", "find_liggghts", "next_prime",
           "read_box_file", "run", "seed_primes", "stage_steps", "write_json_atomic"]


def deck_of(boundary: str) -> Path:
    """The packaged deck of a boundary (this module's globals read at call time)."""
    return {"walls": DECK, "periodic": DECK_PERIODIC, "periodic_tilt": DECK_TILT}[boundary]


def engine_command(boundary: str, ranks: int) -> list[str]:
    """The command prefix of the boundary's DEM engine on ``ranks`` (this module's
    ``find_liggghts`` / ``find_lammps`` read at call time)."""
    return (find_lammps if ENGINES[boundary] == "lammps" else find_liggghts)(ranks)


def _write_start(out: Path, params: dict) -> None:
    """The random start of a LAMMPS run (``start.data``; written once, before stage 1)."""
    from .random_start import random_spheres, write_data
    n, side = int(params["N"]), box_side(params)
    r0 = (float(params["phi_insert"]) * side ** 3 / (n * 4.0 / 3.0 * math.pi)) ** (1.0 / 3.0)
    centres = random_spheres(n, side, r0, int(params["seed1"]))
    write_data(out / "start.data", centres, side, r0, float(params["rho"]),
               note=f"N={n} seed={params['seed1']}")


@dataclass
class _Plan:
    """What the invocations of one :func:`run` share."""
    out: Path
    deck: Path
    params: dict
    grains: int
    ranks: int
    ins_ranks: int
    auto: bool
    source: Path | None
    src_file: Path | None
    progress: object
    nice: int
    max_attempts: int
    boundary: str = "walls"

    @property
    def steps(self) -> dict:
        return stage_steps(self.params)


def run(grains: int, pressure: float, out, ranks: int = 1, seed: int = 1, overrides=None,
        source=None, sequential: bool = False, progress="bar", nice: int = 0,
        max_attempts: int = 3, insert_ranks="auto", boundary: str | None = None) -> dict:
    """Run (or resume) the compression in ``out``; return the run record (also ``out/run.json``).

    ``insert_ranks``: MPI ranks for stages 1-3 (insert, grow, relax); the compression runs on
    ``ranks``. ``"auto"``: ``ranks``, and if the insertion check fails on several ranks, stages
    1-3 are redone on one rank. A number: that many, and a failed check raises LiggghtsRunError.
    ``boundary``: "walls" (decks/compress.in) or "periodic" (decks/compress_periodic.in); None:
    the resumed run's (or the ``source`` run's), else "walls". Another value raises
    InvalidInputError, as does a boundary other than the one of the run being resumed.
    """
    from .gates import deck_converged

    boundary = check_boundary(boundary)
    ranks = ranks_arg(ranks, "ranks")
    auto = insert_ranks in (None, "auto")
    ins_ranks = ranks if auto else ranks_arg(insert_ranks, "insert_ranks")
    out = Path(out).resolve()
    record = json.loads((out / "run.json").read_text()) if (out / "run.json").exists() else None
    source = None if source is None else Path(source).resolve()
    src_rec = None if source is None else json.loads((source / "run.json").read_text())
    boundary = pick_boundary(boundary, record, src_rec, out, source)
    engine_command(boundary, max(ranks, ins_ranks))
    deck_src = deck_of(boundary)
    for sub in ("restart", "final", "logs") + (("stl",) if boundary == "walls" else ()):
        (out / sub).mkdir(parents=True, exist_ok=True)
    if record and deck_converged(record) and not overrides:
        return record  # (converged by the deck: its gates, passed or not, are in record["final"])
    src_file = _source_restart(source, sequential)
    params = resolve_parameters(grains, pressure, seed, overrides, record, src_rec, sequential,
                                deck_src)
    if record is None:
        record = _new_record(out, seed, source, src_rec, src_file, sequential)
    deck, origin = _copy_deck(out, boundary, source, deck_src)
    # LIGGGHTS runs in the run directory: every path it gets is relative to it
    params["out"] = "."
    if boundary == "walls":
        params["stl"] = "stl"
    if ENGINES[boundary] == "lammps":
        params["start"] = "start.data"
        if source is None and not (out / "start.data").exists() and not checkpoints(out):
            _write_start(out, params)
    plan = _Plan(out, deck, params, int(grains), ranks, ins_ranks, auto, source, src_file,
                 progress, nice, max_attempts, boundary)
    _describe(record, plan, pressure, boundary, origin)
    if boundary == "walls":
        write_plates(out / "stl", box_side(params))
    _invocations(plan, record)
    finish(out, record)
    write_json_atomic(out / "run.json", record)
    return record


def _source_restart(source, sequential) -> Path | None:
    """The restart file a run from ``source`` starts from; LiggghtsRunError if it is not there."""
    if source is None:
        return None
    src_file = source / ("final.restart" if sequential else "relaxed.restart")
    if not src_file.exists():
        raise LiggghtsRunError(f"{src_file} does not exist: the source run has not reached "
                               f"{'its final state' if sequential else 'the end of stage 3'}.")
    return src_file


def _new_record(out, seed, source, src_rec, src_file, sequential) -> dict:
    """The record of a new run (its seed, or the source run it starts from)."""
    return {"format": "dem_reference.run/1", "created": time.strftime("%Y-%m-%dT%H:%M:%S"),
            "invocations": [], "seed": seed if source is None else src_rec.get("seed"),
            "source": None if source is None else {
                "run": relative(source, out), "restart": relative(src_file, out),
                "sequential": sequential, "pressure": src_rec["parameters"]["P"],
                "insertion": src_rec.get("insertion"),
                "relaxed_state": src_rec.get("relaxed_state")}}


def _copy_deck(out, boundary, source, deck_src) -> tuple[Path, str]:
    """The run's own copy of its deck (later deck edits do not reach it), made once from the
    source run's copy or the packaged deck, and where it came from (None: the copy was there)."""
    name = DECK_NAMES[boundary]
    deck = out / name
    packaged = f"dem_reference/decks/{name}"
    if deck.exists():                  # a resumed run: its record says where the copy came from
        return deck, None
    origin = source / name if source is not None else deck_src
    origin = origin if origin.exists() else deck_src
    shutil.copyfile(origin, deck)
    return deck, packaged if origin == deck_src else relative(origin, out)


def _describe(record, plan: _Plan, pressure, boundary, origin) -> None:
    """The run's parameters, deck, stage steps, protocol choices and versions in its record."""
    params = plan.params
    record.update({"grains": plan.grains, "pressure": float(pressure), "ranks": plan.ranks,
                   "insert_ranks": "auto" if plan.auto else plan.ins_ranks, "boundary": boundary,
                   "engine": ENGINES[boundary],
                   "parameters": {k: v for k, v in params.items() if k not in ("resume",
                                                                              "resume_file")},
                   "deck": {"path": plan.deck.name, "sha256": sha256(plan.deck),
                            "origin": origin or (record.get("deck") or {}).get(
                                "origin", f"dem_reference/decks/{plan.deck.name}")},
                   "stage_steps": plan.steps, "box_side_initial_m": box_side(params),
                   "choices": protocol_choices(params, boundary),
                   "packages": package_versions(), "host": platform.node()})
    if max(plan.ranks, plan.ins_ranks) > 1:
        first = subprocess.run([engine_command(plan.boundary, 2)[0], "--version"], capture_output=True,
                               text=True).stdout
        record["packages"]["mpirun"] = (first.splitlines() or [""])[0]


def _invocations(plan: _Plan, record) -> None:
    """Invoke LIGGGHTS until the run ends: from the newest checkpoint, past unreadable ones,
    stages 1-3 on their own ranks, and again on one rank after a failed insertion ("auto")."""
    from .progress import LogFollower  # local import keeps tqdm optional for readers
    rec_path = plan.out / "run.json"
    lock = take_lock(plan.out)
    bad = 0
    try:
        while True:
            now, resume_file, extra = _next_invocation(plan, record)
            status = invoke(engine_command(plan.boundary, now), now, plan.deck, plan.out,
                            dict(plan.params, **extra), resume_file, record, plan.progress,
                            plan.nice, LogFollower)
            write_json_atomic(rec_path, record)
            if status == "bad_restart":
                bad += 1
                _set_aside(plan, record, resume_file, bad)
                continue
            if status == "insert_failed":
                _insertion_failed(plan, record, now)
                continue
            if status == "stopped" and "stop_step" in extra and checkpoints(plan.out) and \
                    checkpoints(plan.out)[-1][0] >= plan.steps["s3"]:
                continue  # stages 1-3 done on insert_ranks: compress on `ranks`
            break
    finally:
        lock.unlink(missing_ok=True)
        write_json_atomic(rec_path, record)


def _next_invocation(plan: _Plan, record):
    """The ranks, restart file and extra deck variables of the next invocation."""
    steps = plan.steps
    ckpts = checkpoints(plan.out)
    resume_file = ckpts[-1][1] if ckpts else plan.src_file
    pre = plan.source is None and (not ckpts or ckpts[-1][0] < steps["s3"])  # stages 1-3
    now = plan.ranks
    extra = {}
    if pre:
        now = record.get("insert_ranks_used") or plan.ins_ranks
        if now != plan.ranks and not 0 <= int(plan.params["stop_step"]) <= steps["s3"]:
            extra["stop_step"] = str(steps["s3"])  # then the compression on `ranks`
    return now, resume_file, extra


def _set_aside(plan: _Plan, record, resume_file: Path, bad: int) -> None:
    """Rename the ``bad``-th unreadable checkpoint ``*.bad`` (the next invocation takes the one
    before); LiggghtsRunError for an unreadable source restart or after ``max_attempts``."""
    if resume_file.parent != plan.out / "restart":
        engine = {"lammps": "LAMMPS"}.get(ENGINES[plan.boundary], "LIGGGHTS")
        raise LiggghtsRunError(f"{engine} cannot read {resume_file}: "
                               f"{record['invocations'][-1].get('error')}")
    resume_file.rename(resume_file.with_name(resume_file.name + ".bad"))
    if bad >= plan.max_attempts:
        raise LiggghtsRunError(f"{plan.max_attempts} checkpoints in {plan.out / 'restart'} "
                               "could not be read (renamed *.bad); see the logs")


def _insertion_failed(plan: _Plan, record, now: int) -> None:
    """After a failed insertion on ``now`` ranks: its restart files renamed ``*.rejected``, then
    stages 1-3 again on one rank ("auto" on several ranks) or LiggghtsRunError."""
    inv = record["invocations"][-1]
    inv["rejected"] = reject_restarts(plan.out)
    try:
        check_insertion(record.get("insertion"), plan.grains, now,
                        float(plan.params["ke_insert_tol"]))
        msg = "the deck reported a failed insertion (see the log)"
    except LiggghtsRunError as err:
        msg = str(err)
    inv["error"] = msg
    if plan.auto and now > 1:
        record["insert_ranks_used"] = 1
        record.setdefault("notes", []).append(
            f"insertion on {now} ranks failed ({msg.split(': ')[0]}); stages 1-3 "
            "redone on 1 rank, the compression on "
            f"{plan.ranks} rank(s)")
        write_json_atomic(plan.out / "run.json", record)
        return
    record["status"], record["error"] = "failed", msg
    write_json_atomic(plan.out / "run.json", record)
    raise LiggghtsRunError(f"{msg} (run {plan.out}; its restart files were renamed "
                           "*.rejected, so the next run starts afresh)")
