"""Typed exceptions of the toolkit.

Every bad input raises one of these with a message that says what is wrong and what to do.
All derive from :class:`EnsembleError`; the input-validation ones also derive from
:class:`ValueError`, so ``except ValueError`` keeps working for callers that expect it.
``EnsembleError`` and ``InvalidInputError`` are defined in :mod:`dem_reference.errors` (the first
stage of the pipeline, which imports nothing from ``ensembles``) and re-exported here unchanged:
one hierarchy, one root, whichever module a caller imports it from.
"""
from dem_reference.errors import EnsembleError, InvalidInputError

__all__ = ["EnsembleError", "InvalidInputError", "ContactGeometryError", "InfeasibleContactsError",
           "FitError", "SamplerError"]


class ContactGeometryError(InvalidInputError):
    """Contact normals that do not define a valid grain (zero, duplicate, too few)."""


class InfeasibleContactsError(EnsembleError):
    """The contact set admits no strictly compressive force balance.

    ``t_star`` is the optimum of the interior-point problem (max t with f_j >= t, sum f = 1,
    force and torque balance); t_star <= tolerance means no interior.
    """

    def __init__(self, message, t_star=None, point=None):
        super().__init__(message)
        self.t_star = t_star
        self.point = point     # the solver's best point (None when it has none)


class FitError(EnsembleError, ValueError):
    """A distribution fit cannot be made from the data given (too few values, location above data)."""


class SamplerError(EnsembleError):
    """The sampler could not proceed (numerical breakdown); the message says why."""
