"""Provenance of results (package versions, platform) and atomic JSON writes.

The one home of these helpers: ``dem_reference`` writes its analysis summaries with them, and
``ensembles.provenance`` re-exports them for the samplers and the studies."""
from __future__ import annotations

import json
import os
import platform
import tempfile
from datetime import datetime, timezone
from importlib import metadata

import numpy as np

PACKAGES = ("granular-ensembles", "numpy", "scipy", "numba", "clarabel", "cvxpy", "pyvoro2", "qdldl", "cholespy", "tqdm")


def versions() -> dict:
    """Installed versions of the packages results depend on (None where absent)."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def provenance(**parameters) -> dict:
    """A provenance record: UTC time, host platform, package versions and the given parameters."""
    return {"created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "platform": platform.platform(), "versions": versions(), "parameters": parameters}


def _default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"cannot write {type(obj).__name__} to JSON")


def write_json_atomic(path, obj, *, indent: int = 2, sort_keys: bool = False) -> None:
    """Write JSON to ``path`` atomically (temporary file in the same folder, then rename), so a
    reader or a killed writer never leaves half a file; numpy values and paths are converted."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-", suffix=".json")
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(obj, fh, indent=indent, sort_keys=sort_keys, default=_default)
            fh.write("\n")
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)      # mkstemp's file is 0600; a plain file's mode instead
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
