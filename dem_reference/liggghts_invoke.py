"""Invoking LIGGGHTS on a run directory and following it: the command line, the stage-1 check of
the insertion, the ends of stages 1 and 3 noted in run.json as they come, the invocation's record
(status, timings) and its outcome.

Used by :mod:`dem_reference.runner` (which re-exports the public names).
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

from .errors import LiggghtsNotFoundError, LiggghtsRunError
from .run_bookkeeping import prune, relative, write_json_atomic
from .run_params import boundary_of, stage_steps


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


def _find(env: str, name: str, ranks: int, missing: str) -> list[str]:
    """Command prefix of the executable ``$env`` or ``name`` on PATH on ``ranks`` MPI ranks;
    LiggghtsNotFoundError (the engine-not-found error) saying ``missing`` if absent."""
    exe = os.environ.get(env) or shutil.which(name)
    if not exe or not os.access(exe, os.X_OK):
        raise LiggghtsNotFoundError(missing)
    return _on_ranks(exe, ranks)


def find_liggghts(ranks: int = 1) -> list[str]:
    """Command prefix that starts LIGGGHTS on ``ranks`` MPI ranks; LiggghtsNotFoundError if absent."""
    return _find("DEM_LIGGGHTS", "liggghts", ranks,
                 "LIGGGHTS is not installed: no `liggghts` on PATH. Install it with "
                 "`apt-get install -y liggghts` (Debian package, LIGGGHTS-PUBLIC 3.8.0) or set "
                 "DEM_LIGGGHTS=/path/to/liggghts.")


def find_lammps(ranks: int = 1) -> list[str]:
    """Command prefix that starts LAMMPS (``lmp``, with the GRANULAR package) on ``ranks`` MPI
    ranks; LiggghtsNotFoundError if absent."""
    return _find("DEM_LAMMPS", "lmp", ranks,
                 "LAMMPS is not installed: no `lmp` on PATH (the periodic_tilt boundary runs LAMMPS). "
                 "Install it with `apt-get install -y lammps` (Debian package, 29 Sep 2021, GRANULAR "
                 "included) or set DEM_LAMMPS=/path/to/lmp.")


def find_engine(engine: str, ranks: int = 1) -> list[str]:
    """:func:`find_liggghts` or :func:`find_lammps` by name ("liggghts", "lammps")."""
    return find_lammps(ranks) if engine == "lammps" else find_liggghts(ranks)


def _on_ranks(exe: str, ranks: int) -> list[str]:
    if ranks <= 1:
        return [exe]
    mpirun = shutil.which("mpirun")
    if not mpirun:
        raise LiggghtsNotFoundError(f"--ranks {ranks} needs `mpirun` (Open MPI) on PATH; install "
                                    "openmpi-bin or run with --ranks 1.")
    root = ["--allow-run-as-root"] if hasattr(os, "geteuid") and os.geteuid() == 0 else []
    return [mpirun, *root, "-np", str(ranks), exe]


def _raise_exit(signum, frame):
    raise SystemExit(128 + signum)


def _main_thread() -> bool:
    import threading
    return threading.current_thread() is threading.main_thread()



def invoke(cmd0, ranks, deck, out, params, resume_file, record, progress, nice,
           follower_cls) -> str:
    """Run LIGGGHTS once (``cmd0``: :func:`find_liggghts` on ``ranks``) on the deck copy ``deck``
    in ``out``, following its log with ``follower_cls``; the invocation goes into
    ``record["invocations"]``. Returns the deck's status ("converged", "max_time", "stopped"),
    "insert_failed" or "bad_restart" (``resume_file`` unreadable); LiggghtsRunError otherwise."""
    inv, log, cmd = _start(cmd0, ranks, deck, out, params, resume_file, record, nice)
    t0 = time.time()
    screen = open(out / "logs" / f"screen.{inv['k']:03d}.txt", "w")
    proc = subprocess.Popen(cmd, cwd=out, stdout=screen, stderr=subprocess.STDOUT)
    (out / ".lock").write_text(f"{os.getpid()} {proc.pid}\n")
    follower = follower_cls(log, params, enabled=progress, boundary=boundary_of(record))
    old_term = signal.signal(signal.SIGTERM, _raise_exit) if _main_thread() else None
    try:
        insert_failed = _follow(proc, follower, out, params, ranks, record)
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
        _close(inv, record, follower, proc.returncode, time.time() - t0, params, ranks)
        prune(out)
    return _outcome(inv, record, follower, proc.returncode, insert_failed, resume_file, out, log)


def _start(cmd0, ranks, deck, out, params, resume_file, record, nice):
    """The invocation's record (appended to ``record``, run.json written), its log and command."""
    k = len(record["invocations"]) + 1
    log = out / "logs" / f"log.{k:03d}.lammps"
    variables = dict(params, resume="1" if resume_file else "0",
                     resume_file=relative(resume_file, out) if resume_file else "none")
    # (not -screen none: LIGGGHTS 3.8 then crashes reading the STL meshes, it prints to screen)
    cmd = [*cmd0, "-in", deck.name, "-log", relative(log, out), "-echo", "none", "-nocite"]
    for name, value in variables.items():
        cmd += ["-var", name, value]
    if nice:
        cmd = ["nice", "-n", str(int(nice)), *cmd]
    named = [Path(c).name if c in cmd0[:1] or (len(cmd0) > 1 and c == cmd0[-1]) else c
             for c in cmd]  # executables by name: no machine paths in run.json
    inv = {"k": k, "log": relative(log, out), "resume_file": variables["resume_file"]
           if resume_file else None, "ranks": ranks, "start": time.strftime("%Y-%m-%dT%H:%M:%S"),
           "command": " ".join(named)}
    record["invocations"].append(inv)
    record["status"] = "running"
    write_json_atomic(out / "run.json", record)
    return inv, log, cmd


def _follow(proc, follower, out, params, ranks, record) -> bool:
    """Follow LIGGGHTS until it exits: progress, pruned checkpoints, and the ends of stages 1 and
    3 in run.json as soon as the log has them. True if the insertion check failed (LIGGGHTS is
    then stopped)."""
    insert_failed = False
    noted = set()
    while proc.poll() is None:
        time.sleep(1.0)
        follower.update()
        prune(out)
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
                note_stages(record, follower, params, ranks, ok=True)
                write_json_atomic(out / "run.json", record)
        if follower.relaxed.get("step") == stage_steps(params)["s3"] and "relaxed" not in noted:
            noted.add("relaxed")
            note_stages(record, follower, params, ranks)
            write_json_atomic(out / "run.json", record)
    return insert_failed


def _close(inv, record, follower, returncode, wall_s, params, ranks) -> None:
    """The end of an invocation in its record: time, exit code, the log's summary, timings."""
    inv.update({"end": time.strftime("%Y-%m-%dT%H:%M:%S"), "wall_s": wall_s,
                "returncode": returncode, **follower.summary()})
    record["liggghts_version"] = follower.version or record.get("liggghts_version")
    record["timings"] = timings(record)
    note_stages(record, follower, params, ranks)


def _outcome(inv, record, follower, returncode, insert_failed, resume_file, out, log) -> str:
    """The invocation's status from the log (see :func:`invoke`); a failure raises."""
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
    error = follower.error or f"LIGGGHTS exited with code {returncode} (see {log})"
    unreadable = "restart" in error.lower() or follower.error is None  # read_restart or crash
    if resume_file and not follower.stages_seen and unreadable:
        inv["status"], inv["error"] = "bad_restart", error
        return "bad_restart"
    inv["status"] = record["status"] = "failed"
    record["error"] = error
    write_json_atomic(out / "run.json", record)
    raise LiggghtsRunError(f"LIGGGHTS failed in {out}: {error} (log {log})")


def note_stages(record, follower, params, ranks, ok=None) -> None:
    """Copy the end of stage 1 (``insertion``) and of stage 3 (``relaxed_state``) into the record."""
    if follower.insertion:
        prev = record.get("insertion") or {}
        record["insertion"] = dict(follower.insertion, N=int(params["N"]), ranks=ranks,
                                   ke_insert_tol=float(params["ke_insert_tol"]))
        if ok is not None or "ok" in prev:
            record["insertion"]["ok"] = ok if ok is not None else prev["ok"]
    if follower.relaxed.get("step") == stage_steps(params)["s3"]:
        record["relaxed_state"] = dict(follower.relaxed, ranks=ranks)


def timings(record) -> dict:
    invs = record["invocations"]
    steps = sum(i.get("particle_steps", 0) for i in invs)
    loop = sum(i.get("loop_s", 0.0) for i in invs)
    return {"wall_s": sum(i.get("wall_s", 0.0) for i in invs), "loop_s": loop,
            "particle_steps": steps, "particle_steps_per_s": steps / loop if loop else None}

