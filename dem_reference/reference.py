"""The shipped reference packings: one folder per wall pressure under ``dem_reference/packings``."""
from __future__ import annotations

from pathlib import Path

from .errors import InvalidInputError

PACKINGS = Path(__file__).parent / "packings"


def _pressure(name: str) -> float | None:
    try:
        return float(name[1:]) if name.startswith("P") else None
    except ValueError:
        return None


def available() -> list[float]:
    """Wall pressures (Pa) of the shipped reference packings (one per pressure, N = 10000; larger
    packings sit beside them as P<P>_N<grains>, see ``reference``)."""
    return sorted(_pressure(p.name) for p in PACKINGS.glob("P*")
                  if _pressure(p.name) is not None and (p / "run.json").exists())


def reference(pressure: float, grains: int | None = None) -> Path:
    """Folder of the shipped packing at wall pressure ``pressure`` (Pa): final dumps, deck, run.json,
    log excerpt. Load it with ``dem_reference.load(reference(55.5))``. ``grains``: one of the
    larger packings instead (``reference(55.5, grains=20000)``; read packings/README.md first)."""
    have = available()
    for p in have:
        if abs(p - float(pressure)) <= 1e-6 * max(1.0, p):
            if grains is None:
                return PACKINGS / f"P{p:g}"
            folder = PACKINGS / f"P{p:g}_N{int(grains)}"
            if (folder / "run.json").exists():
                return folder
            larger = sorted(f.name for f in PACKINGS.glob(f"P{p:g}_N*"))
            raise InvalidInputError(f"no shipped packing of {grains} grains at P_wall = {p:g} Pa; "
                                    f"larger packings shipped: {larger or 'none'}")
    raise InvalidInputError(f"no shipped reference packing at P_wall = {pressure} Pa; shipped: {have} Pa "
                            "(the others are produced by dem_reference/production.sh)")
