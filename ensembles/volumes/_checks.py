"""Input validation shared by the volume-ensemble modules, and their own typed error and warning."""
from __future__ import annotations

import numpy as np

from dem_reference.checks import count, real  # noqa: F401  (one home; used as ck.count, ck.real)

from ..errors import InvalidInputError
from ..stats.kgamma import make_rng

__all__ = ["InfeasibleConstraintsError", "PrecisionWarning", "make_rng"]


class InfeasibleConstraintsError(InvalidInputError):
    """The constraints on the cell volumes admit no volumes, or no interior (cells forced to a bound)."""


class PrecisionWarning(RuntimeWarning):
    """A quantity is computed with a large relative round-off error (e.g. chi << v_min)."""


def positive(value, name, hint=""):
    value = real(value, name)
    if value <= 0:
        raise InvalidInputError(f"{name} must be > 0, got {value}{hint}")
    return value


def v_min_ok(value):
    value = real(value, "v_min")
    if value < 0:
        raise InvalidInputError(f"v_min (the minimum elementary-cell volume) must be >= 0, got {value}")
    return value


def free_volume(C, V_T, v_min):
    """Total excess volume E = V_T - C v_min (> 0), with a message naming the failure."""
    E = V_T - C * v_min
    if not E > 0:
        raise InvalidInputError(
            f"V_T = {V_T:g} <= C v_min = {C} * {v_min:g} = {C * v_min:g}: the cells have no free "
            "volume; give V_T > C v_min (or a smaller v_min / fewer cells)")
    return E


def finite_array(x, name, ndim=None, shape=None):
    """``x`` as a finite float array; NaN/inf or the wrong shape raise InvalidInputError."""
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be an array of numbers ({exc})") from None
    if ndim is not None and arr.ndim != ndim:
        raise InvalidInputError(f"{name} must have {ndim} dimension(s), got shape {arr.shape}")
    if shape is not None and arr.shape != shape:
        raise InvalidInputError(f"{name} must have shape {shape}, got {arr.shape}")
    if np.isnan(arr).any():
        raise InvalidInputError(f"{name} contains NaN; remove or replace the NaN values")
    if not np.isfinite(arr).all():
        raise InvalidInputError(f"{name} contains inf; give finite values")
    return arr


def integer_array(x, name):
    """``x`` as an int64 array of integral values (face counts, labels)."""
    arr = finite_array(x, name)
    if not np.all(arr == np.round(arr)):
        bad = arr[arr != np.round(arr)].ravel()[0]
        raise InvalidInputError(f"{name} must hold integers, got {bad!r}")
    return arr.astype(np.int64)


def broadcast(**arrays):
    """The arrays broadcast to one shape, or InvalidInputError naming the shapes that do not fit."""
    try:
        return np.broadcast_arrays(*arrays.values())
    except ValueError:
        shapes = ", ".join(f"{k} {np.shape(v)}" for k, v in arrays.items())
        raise InvalidInputError(f"the arrays do not broadcast to one shape: {shapes}") from None
