"""Names of a package that load on first use (PEP 562), for every package init of the project.

The lowest stage of the pipeline holds it (it imports only the standard library), so
dem_reference and ensembles share one copy::

    __getattr__, __dir__ = lazy_names(__name__, {"Name": ".module"}, __all__)
"""
from __future__ import annotations

import importlib
import sys


def lazy_names(package: str, names: dict, public, subpackages=()):
    """(``__getattr__``, ``__dir__``) for ``package``: ``names`` maps a public name to the
    relative module that defines it (imported and cached in the package on first access);
    ``subpackages`` are imported on first access as attributes."""
    def __getattr__(name):
        if name in subpackages:
            return importlib.import_module("." + name, package)
        module = names.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module, package), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__():
        return sorted(set(vars(sys.modules[package])) | set(public) | set(subpackages))
    return __getattr__, __dir__
