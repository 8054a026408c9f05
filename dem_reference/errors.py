"""Typed errors of the LIGGGHTS reference tools (all derive from ensembles.errors.EnsembleError)."""
from ensembles.errors import EnsembleError


class DumpFormatError(EnsembleError, ValueError):
    """A LIGGGHTS dump or run directory cannot be read: truncated, missing columns, duplicate ids,
    grains outside the walls, ... The message says which file, what is wrong and what to do."""


class LiggghtsNotFoundError(EnsembleError):
    """The ``liggghts`` executable (or ``mpirun`` for several ranks) is not on PATH."""


class LiggghtsRunError(EnsembleError):
    """LIGGGHTS stopped with an error; the message quotes the ERROR line of its log."""
