"""Run decks/compress.in (or decks/compress_periodic.in) with LIGGGHTS: checkpoints, resumption,
progress and provenance.

Boundaries (``boundary``): ``"walls"`` (default, the paper's protocol): decks/compress.in, six
frictionless servo walls; ``"periodic"``: decks/compress_periodic.in, a triply periodic box whose
strain rate is servo-controlled on the measured contact pressure (same material, insertion,
growth, relaxation, inertial number and static criteria, q/p from the full contact stress; no
STL plates, no mu_wall). run.json records ``boundary``; the final block of a periodic run reads
``final/box.txt`` (box, the deck's contact stress) instead of ``walls.txt``.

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
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import platform
import re
import shutil
import signal
import subprocess
import time
from pathlib import Path

import numpy as np

from .errors import InvalidInputError, LiggghtsNotFoundError, LiggghtsRunError
from .stl import write_plates

DECK = Path(__file__).with_name("decks") / "compress.in"
DECK_PERIODIC = DECK.with_name("compress_periodic.in")
#: boundary -> the name of the deck (in decks/ and in the run directory's copy); "walls" is the
#: default (the paper's protocol)
DECK_NAMES = {"walls": "compress.in", "periodic": "compress_periodic.in"}
BOUNDARY_HELP = ("'walls' (decks/compress.in: six frictionless servo walls, the paper's protocol; "
                 "the default) or 'periodic' (decks/compress_periodic.in: a triply periodic box "
                 "compressed by a strain rate servo-controlled on the contact pressure)")
RUN_CONTROL = {"t_max", "stop_step", "restart_every", "thermo_every", "out", "stl", "resume",
               "resume_file", "compress_start", "ke_insert_tol"}
PHYSICS_FROM_SOURCE_EXCLUDED = {"P", "t_max", "stop_step"}
_VAR = re.compile(r"^variable\s+(\w+)\s+index\s+(\S+)", re.M)
_KEEP_CKPTS = 3


def deck_defaults(deck=DECK) -> dict:
    """``{name: default}`` of every ``variable NAME index DEFAULT`` of the deck (strings)."""
    return dict(_VAR.findall(Path(deck).read_text()))


def check_boundary(boundary) -> str | None:
    """``boundary`` if it is "walls" or "periodic" (None: not given); InvalidInputError otherwise."""
    if boundary is None or (isinstance(boundary, str) and boundary in DECK_NAMES):
        return boundary
    raise InvalidInputError(f"boundary must be {BOUNDARY_HELP}, got {boundary!r}; e.g. "
                            "`python -m dem_reference run ... --boundary periodic`")


def deck_of(boundary: str) -> Path:
    """The packaged deck of a boundary (module globals read at call time)."""
    return DECK if boundary == "walls" else DECK_PERIODIC


def _boundary_of(record) -> str:
    """The boundary of a recorded run (runs recorded before the periodic deck: walls)."""
    return (record or {}).get("boundary") or "walls"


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


def check_insertion(insertion: dict | None, grains: int, ranks: int, ke_tol: float) -> None:
    """Raise :class:`LiggghtsRunError` unless stage 1 put all ``grains`` in at rest.

    ``insertion``: the stage-1 values read from the log by :class:`progress.LogFollower`
    (``atoms`` from ``DEMINSERTED``, ``ke`` in J and ``kin`` = ke per grain / (P d^3) at the end of
    stage 1). A clean insertion has zero kinetic energy (grains at rest, no gravity, no overlaps);
    overlapping grains explode at step 1 (2 ranks with ``check_dist_from_subdomain_border no``:
    0.07 J at N = 2000, ``kin`` ~3, where 1 rank gives 0).
    """
    ins = insertion or {}
    atoms, kin, ke = ins.get("atoms"), ins.get("kin"), ins.get("ke")
    fix = ("Run stages 1-3 on one rank and the compression on several: `python -m dem_reference "
           f"run ... --ranks {ranks} --insert-ranks 1`." if ranks > 1 else
           "On one rank this is the deck itself: lower phi_insert (--set phi_insert=0.15) or check "
           "the insertion region and maxattempt of fix insert/pack.")
    if atoms is None:
        raise LiggghtsRunError("stage 1 ended without a `DEMINSERTED atoms=` line in the log: the "
                               "deck is not decks/compress.in of this version, or LIGGGHTS stopped "
                               "during insertion (see the log).")
    if int(atoms) != int(grains):
        raise LiggghtsRunError(
            f"stage 1 inserted {atoms} of {grains} grains on {ranks} rank(s): fix insert/pack "
            "found no room for the others (with check_dist_from_subdomain_border yes it keeps "
            "grains away from the processor planes). " + fix)
    if kin is None or not float(kin) <= float(ke_tol):
        ke_txt = f"{float(ke):.3g} J, " if ke is not None else ""
        kin_txt = f"{float(kin):.3g}" if kin is not None else "not in the log"
        raise LiggghtsRunError(
            f"the kinetic energy at the end of stage 1 (step {ins.get('step')}) is {ke_txt}"
            f"{kin_txt} P d^3 per grain on {ranks} rank(s), above the limit {float(ke_tol):g} "
            "(a clean insertion gives 0): inserted grains overlap and the packing explodes. On "
            "several ranks this is grains inserted by neighbouring ranks overlapping across the "
            "processor plane: keep `check_dist_from_subdomain_border yes` in the deck. " + fix)


def find_liggghts(ranks: int = 1) -> list[str]:
    """Command prefix that starts LIGGGHTS on ``ranks`` MPI ranks; LiggghtsNotFoundError if absent."""
    exe = os.environ.get("DEM_LIGGGHTS") or shutil.which("liggghts")
    if not exe or not os.access(exe, os.X_OK):
        raise LiggghtsNotFoundError(
            "LIGGGHTS is not installed: no `liggghts` on PATH. Install it with "
            "`apt-get install -y liggghts` (Debian package, LIGGGHTS-PUBLIC 3.8.0) or set "
            "DEM_LIGGGHTS=/path/to/liggghts.")
    if ranks <= 1:
        return [exe]
    mpirun = shutil.which("mpirun")
    if not mpirun:
        raise LiggghtsNotFoundError(f"--ranks {ranks} needs `mpirun` (Open MPI) on PATH; install "
                                    "openmpi-bin or run with --ranks 1.")
    root = ["--allow-run-as-root"] if hasattr(os, "geteuid") and os.geteuid() == 0 else []
    return [mpirun, *root, "-np", str(ranks), exe]


def write_json_atomic(path: Path, data: dict) -> None:
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    tmp.write_text(json.dumps(data, indent=1, sort_keys=True, default=str) + "\n")
    os.replace(tmp, path)


def _rel(path, out: Path) -> str:
    """``path`` relative to the run directory ``out`` (run.json holds no machine paths)."""
    return os.path.relpath(Path(path).resolve(), out)


def checkpoints(out: Path) -> list[tuple[int, Path]]:
    """(step, path) of the checkpoints in out/restart, oldest first."""
    found = []
    for p in (out / "restart").glob("ckpt.*.restart"):
        m = re.fullmatch(r"ckpt\.(\d+)\.restart", p.name)
        if m:
            found.append((int(m.group(1)), p))
    return sorted(found)


def _prune(out: Path, keep: int = _KEEP_CKPTS) -> None:
    for _, p in checkpoints(out)[:-keep]:
        p.unlink(missing_ok=True)


def _versions() -> dict:
    v = {"python": platform.python_version()}
    for mod in ("numpy", "scipy", "tqdm"):
        try:
            v[mod] = __import__(mod).__version__
        except Exception:  # noqa: BLE001 - absent optional package
            v[mod] = None
    try:
        from importlib.metadata import version
        v["granular-ensembles"] = version("granular-ensembles")
    except Exception:  # noqa: BLE001
        v["granular-ensembles"] = None
    return v


def _sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _raise_exit(signum, frame):
    raise SystemExit(128 + signum)


def _main_thread() -> bool:
    import threading
    return threading.current_thread() is threading.main_thread()


def _lock(out: Path):
    """``out/.lock`` holds the runner's and LIGGGHTS' process ids; refuse while one is alive."""
    lock = out / ".lock"
    if lock.exists():
        for word in lock.read_text().split():
            try:
                pid = int(word)
                os.kill(pid, 0)
            except (ValueError, ProcessLookupError, PermissionError):
                continue  # stale entry
            raise LiggghtsRunError(f"{out} is in use by process {pid} (file {lock}); wait for it "
                                   "or end that process before resuming.")
    lock.write_text(f"{os.getpid()}\n")
    return lock


def _resolve_parameters(grains, pressure, seed, overrides, record, source_record, sequential,
                        deck=DECK):
    defaults = deck_defaults(deck)
    params = dict(defaults)
    if source_record:  # inherit material and protocol of the relaxed run
        if int(source_record["parameters"]["N"]) != int(grains):
            raise ValueError(f"--from run has {source_record['parameters']['N']} grains, not "
                             f"{grains}")
        params.update({k: v for k, v in source_record["parameters"].items()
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
        old = record["parameters"]
        diff = {k: (old.get(k), v) for k, v in params.items()
                if k not in RUN_CONTROL and old.get(k) != v}
        if diff:
            raise ValueError(f"the run directory holds a run with other parameters {diff}; "
                             "use the same ones to resume, or another --out")
        if "compress_start" not in (overrides or {}):
            params["compress_start"] = old.get("compress_start", params["compress_start"])
    return params


def _ranks_arg(value, name):
    try:
        n = int(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a whole number of MPI ranks >= 1, got {value!r}") from None
    if n < 1 or n != float(value):
        raise ValueError(f"{name} must be a whole number of MPI ranks >= 1, got {value!r}")
    return n


def _reject(out: Path) -> list[str]:
    """Rename the restart files of a failed insertion ``*.rejected``: the next run starts afresh."""
    moved = []
    for p in [q for _, q in checkpoints(out)] + [out / "relaxed.restart"]:
        if p.exists():
            p.rename(p.with_name(p.name + ".rejected"))
            moved.append(_rel(p.with_name(p.name + ".rejected"), out))
    return moved


def _pick_boundary(boundary, record, src_rec, out, source) -> str:
    """The run's boundary: the one asked for, else the resumed run's, else the source run's, else
    walls; a run directory or source run of the other boundary is an InvalidInputError."""
    for rec, what in ((record, f"the run directory {out} holds"),
                      (src_rec, f"the --from run {source} is")):
        if rec is None:
            continue
        have = _boundary_of(rec)
        if boundary is not None and boundary != have:
            raise InvalidInputError(
                f"{what} a run with boundary {have!r}, not {boundary!r}: resume it with "
                f"--boundary {have} (or leave --boundary out), or use another --out")
        boundary = have
    return boundary or "walls"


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
    from .progress import LogFollower  # local import keeps tqdm optional for readers

    boundary = check_boundary(boundary)
    ranks = _ranks_arg(ranks, "ranks")
    auto = insert_ranks in (None, "auto")
    ins_ranks = ranks if auto else _ranks_arg(insert_ranks, "insert_ranks")
    find_liggghts(max(ranks, ins_ranks))
    out = Path(out).resolve()
    rec_path = out / "run.json"
    record = json.loads(rec_path.read_text()) if rec_path.exists() else None
    src_rec, src_file = None, None
    if source is not None:
        source = Path(source).resolve()
        src_rec = json.loads((source / "run.json").read_text())
    boundary = _pick_boundary(boundary, record, src_rec, out, source)
    walls = boundary == "walls"
    deck_src = deck_of(boundary)
    for sub in ("restart", "final", "logs") + (("stl",) if walls else ()):
        (out / sub).mkdir(parents=True, exist_ok=True)
    if record and deck_converged(record) and not overrides:
        return record  # (converged by the deck: its gates, passed or not, are in record["final"])
    if source is not None:
        src_file = source / ("final.restart" if sequential else "relaxed.restart")
        if not src_file.exists():
            raise LiggghtsRunError(f"{src_file} does not exist: the source run has not reached "
                                   f"{'its final state' if sequential else 'the end of stage 3'}.")
    params = _resolve_parameters(grains, pressure, seed, overrides, record, src_rec, sequential,
                                 deck_src)
    if record is None:
        record = {"format": "dem_reference.run/1", "created": time.strftime("%Y-%m-%dT%H:%M:%S"),
                  "invocations": [], "seed": seed if source is None else src_rec.get("seed"),
                  "source": None if source is None else {
                      "run": _rel(source, out), "restart": _rel(src_file, out),
                      "sequential": sequential, "pressure": src_rec["parameters"]["P"],
                      "insertion": src_rec.get("insertion"),
                      "relaxed_state": src_rec.get("relaxed_state")}}
    name = DECK_NAMES[boundary]
    deck = out / name  # the run keeps its own copy: later deck edits do not reach it
    packaged = f"dem_reference/decks/{name}"
    if not deck.exists():
        origin = source / name if source is not None else deck_src
        origin = origin if origin.exists() else deck_src
        shutil.copyfile(origin, deck)
        record["deck_origin"] = packaged if origin == deck_src else _rel(origin, out)
    # LIGGGHTS runs in the run directory: every path it gets is relative to it
    params["out"] = "."
    if walls:
        params["stl"] = "stl"
    user_stop = int(params["stop_step"])
    steps = stage_steps(params)
    record.update({"grains": int(grains), "pressure": float(pressure), "ranks": ranks,
                   "insert_ranks": "auto" if auto else ins_ranks, "boundary": boundary,
                   "parameters": {k: v for k, v in params.items() if k not in ("resume",
                                                                              "resume_file")},
                   "deck": {"path": deck.name, "sha256": _sha256(deck),
                            "origin": record.get("deck_origin", packaged)},
                   "stage_steps": steps, "box_side_initial_m": box_side(params),
                   "choices": _choices(params, boundary),
                   "packages": _versions(), "host": platform.node()})
    record.pop("deck_origin", None)
    if max(ranks, ins_ranks) > 1:
        first = subprocess.run([find_liggghts(2)[0], "--version"], capture_output=True,
                               text=True).stdout
        record["packages"]["mpirun"] = (first.splitlines() or [""])[0]
    if walls:
        write_plates(out / "stl", box_side(params))
    lock = _lock(out)
    bad = 0
    try:
        while True:
            ckpts = checkpoints(out)
            resume_file = ckpts[-1][1] if ckpts else src_file
            pre = source is None and (not ckpts or ckpts[-1][0] < steps["s3"])  # stages 1-3
            now = ranks
            extra = {}
            if pre:
                now = record.get("insert_ranks_used") or ins_ranks
                if now != ranks and not 0 <= user_stop <= steps["s3"]:
                    extra["stop_step"] = str(steps["s3"])  # then the compression on `ranks`
            status = _invoke(find_liggghts(now), now, deck, out, dict(params, **extra),
                             resume_file, record, progress, nice, LogFollower)
            write_json_atomic(rec_path, record)
            if status == "bad_restart":
                if resume_file.parent != out / "restart":
                    raise LiggghtsRunError(f"LIGGGHTS cannot read {resume_file}: "
                                           f"{record['invocations'][-1].get('error')}")
                resume_file.rename(resume_file.with_name(resume_file.name + ".bad"))
                bad += 1
                if bad >= max_attempts:
                    raise LiggghtsRunError(f"{max_attempts} checkpoints in {out / 'restart'} "
                                           "could not be read (renamed *.bad); see the logs")
                continue
            if status == "insert_failed":
                inv = record["invocations"][-1]
                inv["rejected"] = _reject(out)
                try:
                    check_insertion(record.get("insertion"), grains, now,
                                    float(params["ke_insert_tol"]))
                    msg = "the deck reported a failed insertion (see the log)"
                except LiggghtsRunError as err:
                    msg = str(err)
                inv["error"] = msg
                if auto and now > 1:
                    record["insert_ranks_used"] = 1
                    record.setdefault("notes", []).append(
                        f"insertion on {now} ranks failed ({msg.split(': ')[0]}); stages 1-3 "
                        "redone on 1 rank, the compression on "
                        f"{ranks} rank(s)")
                    write_json_atomic(rec_path, record)
                    continue
                record["status"], record["error"] = "failed", msg
                write_json_atomic(rec_path, record)
                raise LiggghtsRunError(f"{msg} (run {out}; its restart files were renamed "
                                       "*.rejected, so the next run starts afresh)")
            if status == "stopped" and "stop_step" in extra and checkpoints(out) and \
                    checkpoints(out)[-1][0] >= steps["s3"]:
                continue  # stages 1-3 done on insert_ranks: compress on `ranks`
            break
    finally:
        lock.unlink(missing_ok=True)
        write_json_atomic(rec_path, record)
    _finish(out, record)
    write_json_atomic(rec_path, record)
    return record


def _choices(params, boundary) -> dict:
    """The protocol choices recorded in run.json (``choices``)."""
    common = {"boundary": boundary,
              "ke_criterion": f"translational kinetic energy per grain < {params['ke_tol']} * P d^3",
              "insertion_check": "after stage 1: N grains and kinetic energy per grain <= "
                                 f"{params['ke_insert_tol']} P d^3"}
    if boundary == "walls":
        return dict(common, wall_friction=float(params["mu_wall"]),
                    note="frictionless walls by default: with wall friction the walls carry "
                         "shear and the grains' mean stress falls below P_wall "
                         "(shared/notes/liggghts.md)")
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


def _finish(out: Path, record) -> None:
    """The final block of a run that ended by the deck's criterion or its t_max, with the quality
    gates; a deck-converged run that misses a gate gets the status naming it (``gated_status``),
    the deck's own result stays in ``deck_status``."""
    from .gates import gated_status
    record.pop("final", None)
    record.pop("deck_status", None)
    if record["status"] in ("converged", "max_time"):
        record["final"] = _final_summary(out, record)
        record["deck_status"] = record["status"]
        record["status"] = gated_status(record["status"], record["final"].get("gates"),
                                        record["final"].get("gates_error"))


def _invoke(cmd0, ranks, deck, out, params, resume_file, record, progress, nice,
            follower_cls) -> str:
    k = len(record["invocations"]) + 1
    log = out / "logs" / f"log.{k:03d}.lammps"
    variables = dict(params, resume="1" if resume_file else "0",
                     resume_file=_rel(resume_file, out) if resume_file else "none")
    # (not -screen none: LIGGGHTS 3.8 then crashes reading the STL meshes, it prints to screen)
    cmd = [*cmd0, "-in", deck.name, "-log", _rel(log, out), "-echo", "none", "-nocite"]
    for name, value in variables.items():
        cmd += ["-var", name, value]
    if nice:
        cmd = ["nice", "-n", str(int(nice)), *cmd]
    named = [Path(c).name if c in cmd0[:1] or (len(cmd0) > 1 and c == cmd0[-1]) else c
             for c in cmd]  # executables by name: no machine paths in run.json
    inv = {"k": k, "log": _rel(log, out), "resume_file": variables["resume_file"]
           if resume_file else None, "ranks": ranks, "start": time.strftime("%Y-%m-%dT%H:%M:%S"),
           "command": " ".join(named)}
    record["invocations"].append(inv)
    record["status"] = "running"
    write_json_atomic(out / "run.json", record)
    t0 = time.time()
    screen = open(out / "logs" / f"screen.{k:03d}.txt", "w")
    proc = subprocess.Popen(cmd, cwd=out, stdout=screen, stderr=subprocess.STDOUT)
    (out / ".lock").write_text(f"{os.getpid()} {proc.pid}\n")
    follower = follower_cls(log, params, enabled=progress)
    old_term = signal.signal(signal.SIGTERM, _raise_exit) if _main_thread() else None
    insert_failed = False
    noted = set()
    try:
        while proc.poll() is None:
            time.sleep(1.0)
            follower.update()
            _prune(out)
            if follower.insertion.get("atoms") is not None and "insertion" not in noted:
                noted.add("insertion")
                try:  # (the deck stops itself too; this also guards older deck copies)
                    check_insertion(follower.insertion, int(params["N"]), ranks,
                                    float(params["ke_insert_tol"]))
                except LiggghtsRunError:
                    insert_failed = True
                    proc.terminate()
                    proc.wait(timeout=60)
                else:  # in run.json at once: a run killed later keeps it
                    _note_stages(record, follower, params, ranks, ok=True)
                    write_json_atomic(out / "run.json", record)
            if follower.relaxed.get("step") == stage_steps(params)["s3"] and \
                    "relaxed" not in noted:
                noted.add("relaxed")
                _note_stages(record, follower, params, ranks)
                write_json_atomic(out / "run.json", record)
    except (KeyboardInterrupt, SystemExit):
        proc.terminate()  # the newest checkpoint is kept; the next run resumes from it
        proc.wait(timeout=60)
        inv["status"] = record["status"] = "interrupted"
        raise
    finally:
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
        follower.update()
        follower.close()
        screen.close()
        inv.update({"end": time.strftime("%Y-%m-%dT%H:%M:%S"), "wall_s": time.time() - t0,
                    "returncode": proc.returncode, **follower.summary()})
        record["liggghts_version"] = follower.version or record.get("liggghts_version")
        record["timings"] = _timings(record)
        _note_stages(record, follower, params, ranks)
        _prune(out)
    state = follower.state
    if state.get("status") == "insert_failed" or (insert_failed and state.get("status") is None):
        inv["status"] = record["status"] = "insert_failed"
        record.setdefault("insertion", {})["ok"] = False
        inv["insertion"] = dict(record["insertion"])
        return "insert_failed"
    if "insertion" in record and 1 in follower.stages_seen:
        record["insertion"]["ok"] = True
    if state.get("status") in ("converged", "max_time", "stopped"):
        inv["status"] = record["status"] = state["status"]
        record.pop("error", None)
        return state["status"]
    error = follower.error or f"LIGGGHTS exited with code {proc.returncode} (see {log})"
    unreadable = "restart" in error.lower() or follower.error is None  # read_restart or crash
    if resume_file and not follower.stages_seen and unreadable:
        inv["status"], inv["error"] = "bad_restart", error
        return "bad_restart"
    inv["status"] = record["status"] = "failed"
    record["error"] = error
    write_json_atomic(out / "run.json", record)
    raise LiggghtsRunError(f"LIGGGHTS failed in {out}: {error} (log {log})")


def _note_stages(record, follower, params, ranks, ok=None) -> None:
    """Copy the end of stage 1 (``insertion``) and of stage 3 (``relaxed_state``) into the record."""
    if follower.insertion:
        prev = record.get("insertion") or {}
        record["insertion"] = dict(follower.insertion, N=int(params["N"]), ranks=ranks,
                                   ke_insert_tol=float(params["ke_insert_tol"]))
        if ok is not None or "ok" in prev:
            record["insertion"]["ok"] = ok if ok is not None else prev["ok"]
    if follower.relaxed.get("step") == stage_steps(params)["s3"]:
        record["relaxed_state"] = dict(follower.relaxed, ranks=ranks)


def _timings(record) -> dict:
    invs = record["invocations"]
    steps = sum(i.get("particle_steps", 0) for i in invs)
    loop = sum(i.get("loop_s", 0.0) for i in invs)
    return {"wall_s": sum(i.get("wall_s", 0.0) for i in invs), "loop_s": loop,
            "particle_steps": steps, "particle_steps_per_s": steps / loop if loop else None}


def read_box_file(path) -> dict:
    """The periodic deck's final/box.txt: box (3, 2), the deck's contact stress (xx yy zz xy xz
    yz, Pa), step, pressure, status; DumpFormatError if incomplete."""
    from .errors import DumpFormatError
    from .readers import read_lines
    lines = read_lines(Path(path))
    head = lines[0] if lines else ""
    m = re.search(r"step (\d+) P (\S+) status (\S+)", head)
    rows = {ln.split()[0]: ln.split()[1:] for ln in lines[1:] if ln.strip() and ln[0] != "#"}
    need = {"x": 2, "y": 2, "z": 2, "stress": 6}
    if not m or any(len(rows.get(k, ())) != n for k, n in need.items()):
        raise DumpFormatError(f"{path}: not a complete box file of compress_periodic.in (header "
                              "with step/P/status, rows x y z of lo hi and a stress row of 6 "
                              "values); truncated? Resume the run to write it again.")
    return {"box": np.array([[float(v) for v in rows[a]] for a in "xyz"]),
            "stress": np.array([float(v) for v in rows["stress"]]), "step": int(m.group(1)),
            "pressure": float(m.group(2)), "status": m.group(3)}


def _final_summary_periodic(out: Path, record) -> dict:
    """The final block of a periodic run: box, phi, the deck's contact stress, and from the dumps
    the full stress and the quality gates."""
    bf = read_box_file(out / "final" / "box.txt")
    box = bf["box"]
    vol = float((box[:, 1] - box[:, 0]).prod())
    p = record["parameters"]
    r = float(p["r"])
    xx, yy, zz, xy, xz, yz = bf["stress"]
    sig = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    ev = np.linalg.eigvalsh(sig)
    pc = float(ev.sum() / 3)
    q = math.sqrt(((ev[0] - ev[1]) ** 2 + (ev[1] - ev[2]) ** 2 + (ev[0] - ev[2]) ** 2) / 2)
    last = record["invocations"][-1].get("last_check", {})
    box0 = box_side(p)
    out_ = {"step": bf["step"], "status": bf["status"], "box": box.tolist(),
            "box_strain": float(1.0 - (box[0, 1] - box[0, 0]) / box0),
            "phi": int(p["N"]) * 4.0 / 3.0 * math.pi * r ** 3 / vol,
            "contact_stress_deck_Pa": bf["stress"].tolist(), "p_contacts_deck_Pa": pc,
            "p_over_P_deck": pc / float(record["pressure"]), "q_over_p": q / pc if pc else None,
            "kin_over_Pd3": last.get("kin"), "compression_time_s": last.get("tc"),
            "q_over_p_full_deck": last.get("qpf")}
    try:
        from .analysis_summary import stress
        from .readers import load
        packing = load(out)
        full = stress(packing)
        out_["p_contacts_Pa"] = full["p"]
        out_["q_over_p_full"] = full["q_over_p"]
        out_["max_shear_over_p"] = full["max_shear_over_p"]
    except Exception as err:       # noqa: BLE001 - a summary must not lose the run record
        out_["q_over_p_full"] = out_["gates"] = None
        out_["q_over_p_full_error"] = out_["gates_error"] = f"{type(err).__name__}: {err}"
        return out_
    try:
        from .gates import evaluate
        out_["gates"] = evaluate(packing, target=float(record["pressure"]))
    except Exception as err:       # noqa: BLE001 - as in _final_summary
        out_["gates"], out_["gates_error"] = None, f"{type(err).__name__}: {err}"
    return out_


def final_state_exists(folder: Path) -> bool:
    """True if the run folder holds a final state (walls.txt of the walled deck, box.txt of the
    periodic one; in final/ or in the folder itself)."""
    folder = Path(folder)
    return any((d / name).exists() for d in (folder / "final", folder)
               for name in ("walls.txt", "walls.txt.gz", "box.txt", "box.txt.gz"))


def _final_summary(out: Path, record) -> dict:
    if _boundary_of(record) == "periodic":
        return _final_summary_periodic(out, record)
    from .readers import read_wall_file
    walls = read_wall_file(out / "final" / "walls.txt")
    box = walls["box"]
    vol = float((box[:, 1] - box[:, 0]).prod())
    p = record["parameters"]
    r = float(p["r"])
    phi = int(p["N"]) * 4.0 / 3.0 * math.pi * r ** 3 / vol
    s = walls["stress"]
    sig = [0.5 * (s[0] + s[1]), 0.5 * (s[2] + s[3]), 0.5 * (s[4] + s[5])]
    pw = sum(sig) / 3
    q = math.sqrt(((sig[0] - sig[1]) ** 2 + (sig[1] - sig[2]) ** 2 + (sig[0] - sig[2]) ** 2) / 2)
    last = record["invocations"][-1].get("last_check", {})
    out_ = {"step": walls["step"], "status": walls["status"], "box": box.tolist(),
            "phi_walls": phi, "wall_stress_Pa": s.tolist(), "p_walls_Pa": pw, "q_over_p": q / pw,
            "kin_over_Pd3": last.get("kin"), "compression_time_s": last.get("tc"),
            "q_over_p_full_deck": last.get("qpf")}
    # the walls' q/p above sees normal stresses only; the full tensor (grain-grain and wall
    # contacts, shear included: the paper's q/p) comes from the final dumps
    try:
        from .analysis_summary import stress
        from .readers import load
        packing = load(out)
        full = stress(packing)
        out_["q_over_p_full"] = full["q_over_p"]
        out_["max_shear_over_p"] = full["max_shear_over_p"]
    except Exception as err:       # noqa: BLE001 - a summary must not lose the run record
        out_["q_over_p_full"] = out_["gates"] = None
        out_["q_over_p_full_error"] = out_["gates_error"] = f"{type(err).__name__}: {err}"
        return out_
    # the quality gates from the interior contacts (dem_reference.gates): stress / P_target,
    # quarters along each axis, q/p with shear
    try:
        from .gates import evaluate
        out_["gates"] = evaluate(packing, target=float(record["pressure"]))
    except Exception as err:       # noqa: BLE001 - as above: the record is kept, the status says so
        out_["gates"], out_["gates_error"] = None, f"{type(err).__name__}: {err}"
    return out_
