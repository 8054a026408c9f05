"""Numba kernels: small pure functions on arrays, shared by the force and volume samplers.

- ``cone``: the Coulomb cone |tau| <= mu f of one contact (its quadratic along a line, the chord
  it cuts, the gradient of its section) — the one home of that geometry for compiled code;
- ``hit_and_run``: chords, exact steps along them, hit-and-run chains (dense and sparse
  directions), the exit time along a ray;
- ``billiard``: the billiard walk's straight flight and specular reflections;
- ``ldl``: sparse LDL^T solves and the selected inverse (Riemannian HMC's metric).

Nothing here imports the rest of the package.

numba keys each cached function on its own file, yet compiles the kernels it calls from other
files into it (numba issue 1833): after an edit of ``cone.py`` alone, ``billiard.py``'s cached
code would still run the old cone. So on import the compiled caches of all these modules are
dropped whenever the digest of their sources differs from the one stored beside the caches
(``drop_stale_caches``): one edit recompiles every kernel once.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

_HERE = Path(__file__).resolve().parent
_STAMP = "ensembles-kernels.sha256"


def sources_digest() -> str:
    """SHA-256 of the kernel modules' sources (names and bytes, in name order)."""
    h = hashlib.sha256()
    for p in sorted(_HERE.glob("*.py")):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def cache_dir() -> Path | None:
    """Where numba keeps these modules' compiled code (None if it keeps none: caching off, or a
    numba whose dispatchers no longer say)."""
    from .cone import exit_time
    try:
        return Path(exit_time._cache._cache_path)
    except AttributeError:
        return None


def drop_stale_caches() -> int:
    """Delete the kernels' numba caches (*.nbi, *.nbc) if the sources changed since they were
    written (module docstring); returns the number of files deleted. A cache folder that cannot
    be written is left alone (numba then compiles in memory)."""
    where = cache_dir()
    if where is None:
        return 0
    digest = sources_digest()
    stamp = where / _STAMP
    try:
        if stamp.read_text() == digest:
            return 0
    except OSError:
        pass
    modules = {p.stem for p in _HERE.glob("*.py")}
    dropped = 0
    try:
        where.mkdir(parents=True, exist_ok=True)
        for f in list(where.glob("*.nb[ic]")):
            if f.name.split(".", 1)[0] in modules:
                try:
                    f.unlink()
                    dropped += 1
                except FileNotFoundError:      # another process dropped it first
                    pass
        tmp = where / f"{_STAMP}.{os.getpid()}"
        tmp.write_text(digest)
        os.replace(tmp, stamp)
    except OSError:
        pass
    return dropped


drop_stale_caches()
