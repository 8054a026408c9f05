"""Command line: ``python -m dem_reference run ...``, ``status DIR`` and ``analyse DIR``.

  python -m dem_reference analyse DIR --csv OUT --json SUMMARY   (per-grain table and summary)

  python -m dem_reference run --grains N --pressure P --out DIR [--ranks R] [--seed S]
                              [--boundary walls|periodic|periodic_tilt] [--insert-ranks auto|K]
                              [--set NAME=VALUE ...] [--from RELAXED_DIR [--sequential]]
                              [--nice K] [--progress bar|plain|none]

``run`` starts LIGGGHTS on decks/compress.in, or resumes the run in DIR from its newest checkpoint.
``--boundary periodic`` runs decks/compress_periodic.in instead: a triply periodic box (no walls,
every grain interior) compressed by a strain rate servo-controlled on the contact pressure, at the
same inertial number and to the same static criteria (q/p of the full contact stress).
``--boundary periodic_tilt`` runs decks/compress_periodic_tilt_lammps.in with LAMMPS (``lmp``):
the periodic box whose tilts are also servoed on the contact shear stresses (LIGGGHTS 3.8 cannot
run a triclinic box), from a random start written by ``dem_reference.random_start``.
``--from`` compresses the relaxed state (end of stage 3) of another run at a new pressure;
``--sequential`` continues from that run's final state instead. ``--set`` overrides any deck
variable (e.g. ``--set t_max=30 --set mu_wall=0.5``). After stage 1 the runner checks that all N
grains were inserted at rest (kinetic energy 0); if not it stops with a message, or with
``--insert-ranks auto`` on several ranks redoes stages 1-3 on one rank. ``--insert-ranks 1`` runs
stages 1-3 on one rank and the compression on R.

A run that converges by the deck's criterion is checked against the quality gates of
``dem_reference.gates`` (interior contact stress / P, its quarters along each axis, interior q/p);
one that misses a gate ends as "converged_gates_failed: <gates>" (exit status 1; ``deck_status``
keeps "converged"). ``status`` and ``analyse`` print the gates with PASS / FAIL.
"""
from __future__ import annotations

import argparse
import json
import sys

from .errors import LiggghtsNotFoundError, LiggghtsRunError


def _kv(text: str):
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"--set expects NAME=VALUE, got {text!r}")
    k, v = text.split("=", 1)
    return k.strip(), v.strip()


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] == "analyse":
        from .analysis_summary import main_analyse
        return main_analyse(argv[1:])
    ap = _parser()
    args = ap.parse_args(argv)
    if args.command == "status":
        return _status(args.dir)
    if args.sequential and not args.source:
        ap.error("--sequential needs --from")
    return _run(args)


def _parser():
    ap = argparse.ArgumentParser(prog="python -m dem_reference", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("run", help="run or resume a LIGGGHTS compression")
    r.add_argument("--grains", type=int, required=True)
    r.add_argument("--pressure", type=float, required=True, help="P_wall in Pa")
    r.add_argument("--out", required=True, help="run directory (resumed if it holds a run)")
    r.add_argument("--ranks", type=int, default=1, help="MPI ranks of the compression (default 1)")
    r.add_argument("--insert-ranks", default="auto", metavar="auto|K",
                   help="MPI ranks of stages 1-3 (insert, grow, relax). Default 'auto': --ranks, "
                        "and if the insertion check (N grains, kinetic energy 0 after stage 1) "
                        "fails on several ranks, stages 1-3 again on 1 rank. A number K: K ranks; "
                        "a failed check then stops the run")
    r.add_argument("--seed", type=int, default=1)
    r.add_argument("--boundary", default=None, metavar="walls|periodic|periodic_tilt",
                   help="walls: decks/compress.in, six frictionless servo walls (the paper's "
                        "protocol). periodic: decks/compress_periodic.in, a triply periodic box "
                        "compressed by a strain rate servo-controlled on the contact pressure. "
                        "periodic_tilt: decks/compress_periodic_tilt_lammps.in (LAMMPS), the "
                        "periodic box with its tilts servoed on the shear stresses. "
                        "Default: the resumed run's (or the --from run's), else walls")
    r.add_argument("--set", type=_kv, action="append", default=[], metavar="NAME=VALUE")
    r.add_argument("--from", dest="source", help="run directory whose relaxed state is compressed")
    r.add_argument("--sequential", action="store_true",
                   help="with --from: start from its final state (P1 -> P2) instead")
    r.add_argument("--nice", type=int, default=0, help="run LIGGGHTS under nice -n K")
    r.add_argument("--progress", choices=("bar", "plain", "none"), default="bar",
                   help="tqdm bar, a text line per minute (for log files), or nothing")
    s = sub.add_parser("status", help="print the state of a run directory")
    s.add_argument("dir")
    return ap


def _status(folder):
    """``status DIR``: the run's record, where its log stands, its newest checkpoint, its gates."""
    from pathlib import Path
    from .runner import checkpoints
    from .progress import STAGES, LogFollower
    folder = Path(folder)
    rec = json.loads((folder / "run.json").read_text())
    ck = checkpoints(folder)
    now = {}
    if rec.get("invocations"):
        # (logs are recorded relative to the run directory; older records hold absolute paths)
        follow = LogFollower(folder / rec["invocations"][-1]["log"], rec["parameters"],
                             enabled=False)
        follow.update()
        now = dict(follow.last_check, stage=STAGES.get(follow.state.get("stage")),
                   particle_steps_per_s=follow.summary()["particle_steps_per_s"])
    gates, origin = _gates_of(folder, rec)
    print(json.dumps({"status": rec.get("status"), "deck_status": rec.get("deck_status"),
                      "boundary": rec.get("boundary") or "walls",
                      "pressure": rec.get("pressure"),
                      "grains": rec.get("grains"), "latest": now, "final": rec.get("final"),
                      "insertion": rec.get("insertion"),
                      "relaxed_state": rec.get("relaxed_state"),
                      "newest_checkpoint_step": ck[-1][0] if ck else None,
                      "timings": rec.get("timings")}, indent=1))
    print(_format(gates, origin))
    return 0


def _run(args):
    """``run``: run or resume a compression; exit status 0 converged, stopped or at the deck's
    time limit, 1 otherwise (a gate, the insertion check), 2 a missing binary, a failed
    LIGGGHTS run or a bad value, 130 interrupted."""
    from .runner import run
    try:
        rec = run(args.grains, args.pressure, args.out, ranks=args.ranks, seed=args.seed,
                  overrides=dict(args.set), source=args.source, sequential=args.sequential,
                  progress=args.progress, nice=args.nice, insert_ranks=args.insert_ranks,
                  boundary=args.boundary)
    except (LiggghtsNotFoundError, LiggghtsRunError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: the run resumes from its newest checkpoint when started again",
              file=sys.stderr)
        return 130
    print(json.dumps({"status": rec["status"], "deck_status": rec.get("deck_status"),
                      "boundary": rec.get("boundary"), "final": rec.get("final"),
                      "timings": rec.get("timings")}, indent=1))
    if rec.get("final"):
        print(_format(rec["final"].get("gates"), "recorded in run.json",
                      rec["final"].get("gates_error")))
    if str(rec["status"]).startswith("converged_gates_"):
        print(f"the run converged by the deck's criterion but is not a reference state: "
              f"{rec['status']} (targets: dem_reference.gates; the final state is kept)",
              file=sys.stderr)
    return 0 if rec["status"] in ("converged", "max_time", "stopped") else 1


def _gates_of(folder, rec):
    """The quality gates of a run: from run.json's final block, else computed now from its final
    dumps (runs recorded before the gates existed); (None, why) if there is no final state."""
    final = rec.get("final") or {}
    if final.get("gates") is not None or final.get("gates_error"):
        return final.get("gates"), ("recorded in run.json" if final.get("gates")
                                    else f"not computed: {final['gates_error']}")
    from .runner import final_state_exists
    if not final_state_exists(folder):
        return None, "no final state yet"
    from .errors import EnsembleError
    from .gates import evaluate
    from .readers import load
    try:
        return evaluate(load(folder), target=rec.get("pressure")), \
            "computed now from the final dumps (not in run.json)"
    except EnsembleError as err:
        return None, f"cannot be computed: {err}"


def _format(gates, origin, error=None) -> str:
    from .gates import format_gates
    if gates is None:
        return f"quality gates: {'not computed: ' + error if error else origin}"
    return format_gates(gates) + f"\n  ({origin})"


if __name__ == "__main__":
    sys.exit(main())
