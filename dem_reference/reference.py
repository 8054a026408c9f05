"""The shipped reference packings: one folder per wall pressure under ``dem_reference/packings``."""
from __future__ import annotations

from pathlib import Path

from ensembles.errors import InvalidInputError

PACKINGS = Path(__file__).parent / "packings"


def available() -> list[float]:
    """Wall pressures (Pa) of the shipped packings."""
    return sorted(float(p.name[1:]) for p in PACKINGS.glob("P*") if (p / "run.json").exists())


def reference(pressure: float) -> Path:
    """Folder of the shipped packing at wall pressure ``pressure`` (Pa): final dumps, deck, run.json,
    log excerpt. Load it with ``dem_reference.load(reference(55.5))``."""
    have = available()
    for p in have:
        if abs(p - float(pressure)) <= 1e-6 * max(1.0, p):
            return PACKINGS / f"P{p:g}"
    raise InvalidInputError(f"no shipped reference packing at P_wall = {pressure} Pa; shipped: {have} Pa "
                            "(the others are produced by dem_reference/production.sh)")
