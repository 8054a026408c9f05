"""DEM reference packings made with LIGGGHTS: protocol, runner, readers and packing analysis.

The first stage of the pipeline (dem_reference -> ensembles -> joint -> studies): it imports
nothing from the later ones. The names in ``_LAZY`` load on first use (PEP 562), so ``import
dem_reference`` or ``import dem_reference.errors`` costs no numpy, scipy, numba or tqdm.
"""
from __future__ import annotations

from .lazy import lazy_names

# eager (pathlib only): the function ``reference`` shares its name with its module, and a lazy
# import of the module would leave the module, not the function, as ``dem_reference.reference``
from .reference import available, packings, reference

#: public name -> module (relative to this package) that defines it
_LAZY = {
    "Packing": ".packing", "load": ".readers", "GrainTable": ".analysis", "analyse": ".analysis",
    "summary": ".analysis_summary", "export_ovito": ".export",
}

__all__ = ["Packing", "load", "GrainTable", "analyse", "summary", "reference", "available", "packings",
           "export_ovito"]

__getattr__, __dir__ = lazy_names(__name__, _LAZY, __all__)
