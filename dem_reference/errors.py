"""Typed errors of the toolkit's first stage, and the root of its one error hierarchy.

:class:`EnsembleError` is the base of every error raised by ``dem_reference`` and ``ensembles``:
it lives here, at the bottom of the pipeline (dem_reference -> ensembles -> studies), so that
``dem_reference`` needs nothing from the later stages; ``ensembles.errors`` re-exports it and
:class:`InvalidInputError` (the same classes, not copies), so ``except ensembles.errors.EnsembleError``
catches a bad dump as well as a bad sampler argument. The input-validation errors also derive
from :class:`ValueError`.
"""


class EnsembleError(Exception):
    """Base class of all errors raised by ``ensembles`` and ``dem_reference``."""


class InvalidInputError(EnsembleError, ValueError):
    """An argument has the wrong shape, type or value (NaN, inf, out of range)."""


class DumpFormatError(EnsembleError, ValueError):
    """A LIGGGHTS dump or run directory cannot be read: truncated, missing columns, duplicate ids,
    grains outside the walls, ... The message says which file, what is wrong and what to do."""


class LiggghtsNotFoundError(EnsembleError):
    """The ``liggghts`` executable (or ``mpirun`` for several ranks) is not on PATH."""


class LiggghtsRunError(EnsembleError):
    """LIGGGHTS stopped with an error; the message quotes the ERROR line of its log."""
