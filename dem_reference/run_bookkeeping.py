"""A run directory's own bookkeeping: run.json written atomically, paths relative to the run
directory, the checkpoints in restart/ (listed, pruned, rejected), the lock, the deck's hash and the
package versions. (Reading a finished run's files: :mod:`dem_reference.runfolder`.)
"""
from __future__ import annotations

import hashlib
import os
import platform
import re
from pathlib import Path

from .errors import LiggghtsRunError
from .provenance import write_json_atomic as _write_json_atomic

KEEP_CKPTS = 3


def write_json_atomic(path: Path, data: dict) -> None:
    """run.json as it has always been written (indent 1, keys sorted), atomically."""
    _write_json_atomic(path, data, indent=1, sort_keys=True)


def relative(path, out: Path) -> str:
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


def prune(out: Path, keep: int = KEEP_CKPTS) -> None:
    for _, p in checkpoints(out)[:-keep]:
        p.unlink(missing_ok=True)


def package_versions() -> dict:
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


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def take_lock(out: Path):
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


def reject_restarts(out: Path) -> list[str]:
    """Rename the restart files of a failed insertion ``*.rejected``: the next run starts afresh."""
    moved = []
    for p in [q for _, q in checkpoints(out)] + [out / "relaxed.restart"]:
        if p.exists():
            p.rename(p.with_name(p.name + ".rejected"))
            moved.append(relative(p.with_name(p.name + ".rejected"), out))
    return moved
