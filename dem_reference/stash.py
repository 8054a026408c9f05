"""Carry unfinished LIGGGHTS runs between machines through the repository.

    python -m dem_reference.stash save    --runs DIR [--to dem_reference/in_progress]
    python -m dem_reference.stash restore --runs DIR [--from dem_reference/in_progress]
    python -m dem_reference.stash ship    --runs DIR [--to dem_reference/packings]   (larger ones: --to data/packings)

A session ends (and its background runs with it) before a production packing is done. ``save``
copies what a run needs to resume (run.json, its deck, the wall plates, relaxed.restart and the
newest checkpoint, gzip-compressed, plus the tail of the newest log) into the repository;
``restore`` lays them out again as run directories, and ``dem_reference/production.sh`` (or
``python -m dem_reference run`` on the same directory) resumes from the newest checkpoint.
A run that finished (``final/`` written; its packing is shipped in ``dem_reference/packings``)
keeps only run.json, its deck and relaxed.restart: the runner then treats it as done, and the
other pressures start from its relaxed state. ``ship`` copies every converged run that is not
shipped yet into ``dem_reference/packings/P<P>/``: its final dumps gzip -9 (the atom and contact
dumps with only the columns the analysis reads, :mod:`dem_reference.slim`), run.json, the deck
and a log excerpt (head of the first log, tail of the last; a stash keeps that head in
``log_head.txt``, so a run resumed on another machine ships it too).
"""
from __future__ import annotations

import argparse
import gzip
import shutil
from pathlib import Path

from .gates import deck_converged
from .runfolder import layouts_for, read_decks, scan_decks
from .run_params import DECK_NAMES
from .runner import checkpoints
from .slim import SHIPPED_COLUMNS, slim_dump

#: what a run keeps wherever it goes: its record and its deck (whichever boundary's is present)
KEEP = ("run.json", *dict.fromkeys(DECK_NAMES.values()))


def _gz(src: Path, dst: Path) -> None:
    """gzip with no name or time in its header: the same file gives the same bytes, so a state
    stashed again unchanged (the relaxed state) is no new blob in git."""
    with open(src, "rb") as fi, open(dst, "wb") as raw, \
            gzip.GzipFile(filename="", mode="wb", fileobj=raw, compresslevel=6, mtime=0) as fo:
        shutil.copyfileobj(fi, fo)


def _gunzip(src: Path, dst: Path) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    with gzip.open(src, "rb") as fi, open(dst, "wb") as fo:
        shutil.copyfileobj(fi, fo)


#: lines of the first invocation's log kept as the head of a shipped run's log excerpt
HEAD_LINES = 30
#: where a stash (and a restored run) keeps that head: a restored run has only its later logs
LOG_HEAD = "log_head.txt"


def _log_head(run: Path) -> list[str]:
    """The first lines of the run's first log: the kept head of a restored run, else its first
    log's (by name: log.001 is the first invocation's)."""
    if (run / LOG_HEAD).exists():
        return (run / LOG_HEAD).read_text(errors="replace").splitlines()
    logs = sorted((run / "logs").glob("log.*"))
    return logs[0].read_text(errors="replace").splitlines()[:HEAD_LINES] if logs else []


def save(runs: Path, to: Path) -> list[str]:
    saved = []
    for run in sorted(p for p in runs.glob("P*") if (p / "run.json").exists()):
        finished = (run / "final" / "atoms.dump").exists() or (run / "final" / "atoms.dump.gz").exists()
        dst = to / run.name
        if dst.exists():
            shutil.rmtree(dst)
        (dst / "restart").mkdir(parents=True)
        for name in KEEP:
            if (run / name).exists():
                shutil.copy2(run / name, dst / name)
        if (run / "stl").is_dir():
            shutil.copytree(run / "stl", dst / "stl")
        if (run / "relaxed.restart").exists():
            _gz(run / "relaxed.restart", dst / "relaxed.restart.gz")
        ckpts = [] if finished else checkpoints(run)
        if ckpts:
            _gz(ckpts[-1][1], dst / "restart" / (ckpts[-1][1].name + ".gz"))
        logs = sorted((run / "logs").glob("log.*"), key=lambda p: p.stat().st_mtime)
        if logs and not finished:
            tail = logs[-1].read_text(errors="replace").splitlines()[-200:]
            (dst / "log_tail.txt").write_text("\n".join(tail) + "\n")
        head = _log_head(run)
        if head:
            (dst / LOG_HEAD).write_text("\n".join(head) + "\n")
        saved.append(run.name)
    return saved


def restore(runs: Path, src: Path) -> list[str]:
    done = []
    for run in sorted(p for p in src.glob("P*") if (p / "run.json").exists()):
        dst = runs / run.name
        if dst.exists() and (checkpoints(dst) or (dst / "final").exists() and any((dst / "final").iterdir())):
            continue          # a local run is further along (or as far): keep it
        dst.mkdir(parents=True, exist_ok=True)
        for name in (*KEEP, LOG_HEAD):
            if (run / name).exists():
                shutil.copy2(run / name, dst / name)
        if (run / "stl").is_dir():
            shutil.copytree(run / "stl", dst / "stl", dirs_exist_ok=True)
        for sub in ("restart", "final", "logs"):
            (dst / sub).mkdir(exist_ok=True)
        if (run / "relaxed.restart.gz").exists():
            _gunzip(run / "relaxed.restart.gz", dst / "relaxed.restart")
        for gz in (run / "restart").glob("*.restart.gz"):
            _gunzip(gz, dst / "restart" / gz.name[:-3])
        done.append(run.name)
    return done


#: final-state files shipped (those present: walls.* for walled runs, box.txt for periodic ones)
FINAL = ("atoms.dump", "pairs.dump", "walls.dump", "walls.txt", "box.txt")


def ship(runs: Path, to: Path) -> list[str]:
    import json
    shipped = []
    for run in sorted(p for p in runs.glob("P*") if (p / "run.json").exists()):
        meta = json.loads((run / "run.json").read_text())
        dst = to / run.name
        # the deck's criterion met, gates or not (run.json records the gates and the status
        # names the failed ones: a reference that fails them is still a finite-size data point)
        if not deck_converged(meta) or not (run / "final" / "atoms.dump").exists() or dst.exists():
            continue
        dst.mkdir(parents=True)
        layouts = layouts_for(read_decks(scan_decks(run)))
        for name in FINAL:
            src = run / "final" / name
            if not src.exists():
                continue
            if name in SHIPPED_COLUMNS:   # only the columns the analysis reads (dem_reference.slim)
                slim_dump(src, dst / f"{name}.gz", name, layouts)
            else:
                with open(src, "rb") as fi, gzip.open(dst / f"{name}.gz", "wb", 9) as fo:
                    shutil.copyfileobj(fi, fo)
        for name in KEEP:
            if (run / name).exists():
                shutil.copy2(run / name, dst / name)
        logs = sorted((run / "logs").glob("log.*"))
        tail = logs[-1].read_text(errors="replace").splitlines()[-60:]
        (dst / "log_excerpt.txt").write_text("\n".join(_log_head(run) + ["..."] + tail) + "\n")
        shipped.append(run.name)
    return shipped


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m dem_reference.stash", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("action", choices=("save", "restore", "ship"))
    ap.add_argument("--runs", required=True, type=Path,
                    help="the folder holding the run directories P<pressure>/")
    ap.add_argument("--to", "--from", dest="repo", default=Path(__file__).parent / "in_progress", type=Path)
    args = ap.parse_args(argv)
    if args.action == "ship":
        repo = args.repo if args.repo != Path(__file__).parent / "in_progress" else Path(__file__).parent / "packings"
        names = ship(args.runs, repo)
    else:
        names = save(args.runs, args.repo) if args.action == "save" else restore(args.runs, args.repo)
    print(f"{args.action}: {', '.join(names) if names else 'nothing to do'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
