"""Packings for the studies: the folders to analyse, each loaded and analysed once per process."""
from __future__ import annotations

import os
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


def label(folder) -> str:
    """How a packing folder is named in results: ``dem_reference/packings/NAME`` for a shipped
    one, else its path relative to the working directory when it lies below it, else as given
    (results then carry no path of the machine they were made on)."""
    folder = os.path.abspath(str(folder))
    shipped = os.path.dirname(os.path.abspath(dem_reference.reference(dem_reference.available()[0])))
    if os.path.dirname(folder) == shipped:
        return "dem_reference/packings/" + os.path.basename(folder)
    rel = os.path.relpath(folder)
    return rel if not rel.startswith("..") else folder
