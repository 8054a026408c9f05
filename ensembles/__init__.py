"""granular-ensembles: force network and volume ensembles of static granular packings.

Subpackages and names load on first use (PEP 562): ``import ensembles`` and ``import
ensembles.errors`` cost no numba, scipy or sampler import; ``ensembles.SingleGrain`` loads the
force samplers when first touched.
"""
from __future__ import annotations

import importlib

__version__ = "0.1.0"

#: public name -> module (relative to this package) that defines it
_LAZY = {"SingleGrain": ".forces", "ForceSamples": ".forces", "random_grain": ".forces"}
_SUBPACKAGES = ("errors", "stats", "forces", "volumes", "joint", "provenance", "cli")

__all__ = ["SingleGrain", "ForceSamples", "random_grain", "stats", "errors", "__version__"]


def __getattr__(name):
    if name in _SUBPACKAGES:
        return importlib.import_module("." + name, __name__)
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'ensembles' has no attribute {name!r}")
    value = getattr(importlib.import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__) | set(_SUBPACKAGES))
