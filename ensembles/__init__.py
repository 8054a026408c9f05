"""granular-ensembles: force network and volume ensembles of static granular packings.

Subpackages and names load on first use (PEP 562): ``import ensembles`` and ``import
ensembles.errors`` cost no numba, scipy or sampler import; ``ensembles.SingleGrain`` loads the
force samplers when first touched.
"""
from __future__ import annotations

from dem_reference.lazy import lazy_names

__version__ = "0.1.0"

#: public name -> module (relative to this package) that defines it
_LAZY = {"SingleGrain": ".forces", "ForceSamples": ".forces", "random_grain": ".forces"}
_SUBPACKAGES = ("errors", "stats", "forces", "volumes", "joint", "provenance", "cli")

__all__ = ["SingleGrain", "ForceSamples", "random_grain", "stats", "errors", "__version__"]

__getattr__, __dir__ = lazy_names(__name__, _LAZY, __all__, _SUBPACKAGES)
