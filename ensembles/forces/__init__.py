"""Force network ensemble (FNE) samplers: one grain now, clusters of a packing later.

Names load on first use (PEP 562): ``import ensembles.forces`` compiles nothing; touching
``ensembles.forces.SingleGrain`` imports its module (and numba) then.
"""
from __future__ import annotations

from dem_reference.lazy import lazy_names

#: public name -> module (relative to this package) that defines it
_LAZY = {
    "SingleGrain": ".single_grain", "ForceSamples": ".samples", "Cluster": ".cluster",
    "random_grain": ".geometry", "near_degenerate_grain": ".geometry",
    "validate_normals": ".geometry", "NormalsWarning": ".geometry",
    "interior_point": ".feasibility", "InteriorPoint": ".feasibility",
}

__all__ = ["SingleGrain", "Cluster", "ForceSamples", "random_grain", "near_degenerate_grain",
           "validate_normals", "interior_point", "InteriorPoint", "NormalsWarning"]

__getattr__, __dir__ = lazy_names(__name__, _LAZY, __all__)
