"""Packings for the studies: the folders to analyse, each loaded and analysed once per process,
or a packing already loaded and analysed (:class:`Loaded`: a run given as files, or analysed
with other options), handed to the studies' per-packing functions in place of a folder."""
from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache

import dem_reference


def folders(given):
    """The folders given, or every shipped reference packing."""
    return given or [dem_reference.reference(p) for p in dem_reference.available()]


@dataclass(frozen=True, eq=False)
class Loaded:
    """A packing with its analysis, given to ``analyse_volumes`` / ``analyse_forces`` /
    ``analyse_link`` (and :func:`analysed`, :func:`label`) where they take a folder; ``name`` is
    how results name it (no machine paths: see :func:`label`)."""

    packing: object
    table: object
    name: str


@lru_cache(maxsize=8)
def _analysed(folder: str):
    pk = dem_reference.load(folder)
    return pk, dem_reference.analyse(pk)


def analysed(folder):
    """(Packing, GrainTable) of a folder, loaded and analysed once (``reproduce`` runs three
    studies on one analysis), or of a :class:`Loaded` as it was given."""
    if isinstance(folder, Loaded):
        return folder.packing, folder.table
    return _analysed(str(folder))


def label(folder) -> str:
    """How a packing folder is named in results: ``dem_reference/packings/NAME`` for a shipped
    one, ``data/packings/NAME`` for one in the repository's data folder, else its path relative to the working directory when it lies below it, else as given
    (results then carry no path of the machine they were made on); a :class:`Loaded` by its
    name."""
    if isinstance(folder, Loaded):
        return folder.name
    folder = os.path.abspath(str(folder))
    shipped = os.path.dirname(os.path.abspath(dem_reference.reference(dem_reference.available()[0])))
    if os.path.dirname(folder) == shipped:
        return "dem_reference/packings/" + os.path.basename(folder)
    from dem_reference.reference import REPOSITORY_DATA
    inside = os.path.relpath(folder, os.path.abspath(REPOSITORY_DATA))
    if not inside.startswith(".."):
        return "data/packings/" + inside.replace(os.sep, "/")
    rel = os.path.relpath(folder)
    return rel if not rel.startswith("..") else folder
