"""The reference packings: one folder per wall pressure, ``P<P>`` (N = 10000, in the package) and
larger or other ones beside them, ``P<P>_N<grains>[_periodic|_tilt]`` (``_tilt``: the periodic
box with its tilts servoed too, ``--boundary periodic_tilt``).

Where they are looked for, in this order:

- ``dem_reference/packings`` (installed with the package: the five N = 10000 packings, ~17 MB);
- ``data/packings`` of the repository (a checkout or an editable install; not in the wheel, so
  the installed package stays small while the 20000-80000-grain packings, 7-30 MB each, ship
  with the repository);
- the folder named by the environment variable ``GRANULAR_ENSEMBLES_DATA`` (copy
  ``data/packings`` anywhere and point it there, for a wheel install).
"""
from __future__ import annotations

import os
from pathlib import Path

from .checks import count
from .errors import InvalidInputError

PACKINGS = Path(__file__).parent / "packings"
#: the repository's data folder (exists in a checkout, not in an installed wheel)
REPOSITORY_DATA = Path(__file__).resolve().parent.parent / "data" / "packings"
DATA_ENV = "GRANULAR_ENSEMBLES_DATA"
#: folder-name suffix of each boundary (the runner's ``--boundary``)
SUFFIX = {"walls": "", "periodic": "_periodic", "periodic_tilt": "_tilt"}


def search_path() -> list[Path]:
    """The folders searched for packings, in order (those that exist)."""
    folders = [PACKINGS, REPOSITORY_DATA]
    if os.environ.get(DATA_ENV):
        folders.append(Path(os.environ[DATA_ENV]))
    return [f for f in folders if f.is_dir()]


def packings(prefix: str = "P") -> list[Path]:
    """Every packing folder (one holding run.json) on the search path whose name starts with
    ``prefix``; the first of each name wins."""
    seen = {}
    for base in search_path():
        for f in sorted(base.glob(f"{prefix}*")):
            if (f / "run.json").exists():
                seen.setdefault(f.name, f)
    return list(seen.values())


def _pressure(name: str) -> float | None:
    try:
        return float(name[1:]) if name.startswith("P") else None
    except ValueError:
        return None


def available() -> list[float]:
    """Wall pressures (Pa) of the N = 10000 reference packings (``P<P>`` folders; the larger
    packings beside them are reached with ``reference(P, grains=...)``)."""
    return sorted(p for p in (_pressure(f.name) for f in packings()) if p is not None)


def reference(pressure: float, grains: int | None = None, boundary: str = "walls") -> Path:
    """Folder of the reference packing at wall pressure ``pressure`` (Pa): final dumps, deck,
    run.json, log excerpt. Load it with ``dem_reference.load(reference(55.5))``. ``grains``: one
    of the larger packings instead (``reference(55.5, grains=20000)``; read its README first);
    ``boundary="periodic"`` / ``"periodic_tilt"``: a periodic-box packing of that size (the
    orthorhombic box / the box with its tilts servoed)."""
    if not isinstance(boundary, str) or boundary not in SUFFIX:
        raise InvalidInputError(f"boundary must be one of {sorted(SUFFIX)}, got {boundary!r}")
    if grains is not None:
        grains = count(grains, "grains (None or a whole number of grains)")
    try:
        pressure = float(pressure)
    except (TypeError, ValueError):
        raise InvalidInputError(f"pressure must be a wall pressure in Pa, got {pressure!r}") from None
    have = available()
    for p in have:
        if abs(p - float(pressure)) <= 1e-6 * max(1.0, p):
            if grains in (None, 10000) and boundary == "walls":
                return next(f for f in packings() if f.name == f"P{p:g}")
            name = f"P{p:g}_N{int(grains or 10000)}" + SUFFIX[boundary]
            for folder in packings(name):
                if folder.name == name:
                    return folder
            larger = [f.name for f in packings(f"P{p:g}_N")]
            raise InvalidInputError(
                f"no packing {name} (of {grains} grains, {boundary}) at P_wall = {p:g} Pa on the "
                f"search path {[str(s) for s in search_path()]}; found: {larger or 'none'} (the "
                f"large packings live in the repository's data/packings: set {DATA_ENV} to a copy "
                "of it with a wheel install)")
    raise InvalidInputError(f"no shipped reference packing at P_wall = {pressure} Pa; shipped: {have} Pa "
                            "(the others are produced by dem_reference/production.sh)")
