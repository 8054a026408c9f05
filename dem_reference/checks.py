"""Checks of scalar arguments shared by ``dem_reference`` and ``ensembles`` (one home: a finite
real number, a whole count), raising the shared InvalidInputError."""
from __future__ import annotations

import math
from numbers import Integral, Real

import numpy as np

from .errors import InvalidInputError


def real(value, name):
    """``value`` as a finite float, or InvalidInputError."""
    if isinstance(value, bool) or not isinstance(value, (Real, np.floating, np.integer)):
        raise InvalidInputError(f"{name} must be a finite real number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise InvalidInputError(f"{name} must be finite (not NaN or inf), got {value}")
    return value


def count(value, name, minimum=1):
    """An integer >= ``minimum`` (integral floats such as 3.0 are accepted)."""
    if isinstance(value, bool):
        raise InvalidInputError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if isinstance(value, (Integral, np.integer)):
        out = int(value)
    elif isinstance(value, (Real, np.floating)) and math.isfinite(value) and float(value).is_integer():
        out = int(value)
    else:
        raise InvalidInputError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if out < minimum:
        raise InvalidInputError(f"{name} must be an integer >= {minimum}, got {out}")
    return out
