"""Packings for the studies: the folders to analyse, each loaded and analysed once per process."""
from __future__ import annotations

from functools import lru_cache

import dem_reference


def folders(given):
    """The folders given, or every shipped reference packing."""
    return given or [dem_reference.reference(p) for p in dem_reference.available()]


@lru_cache(maxsize=8)
def _analysed(folder: str):
    pk = dem_reference.load(folder)
    return pk, dem_reference.analyse(pk)


def analysed(folder):
    """(Packing, GrainTable) of a folder; ``reproduce`` runs three studies on one analysis."""
    return _analysed(str(folder))
