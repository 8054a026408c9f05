"""Joint entropy of the volume and force ensembles and the equation of state (paper Eqs. 11-14).

With k_v = -M_v z + B elementary cells per Voronoi cell and k_f = M_f z - D force degrees of
freedom per grain, the entropy per grain is (Eq. 12)

    S/N = (-M_v z + B) [1 + ln(chi / Lambda^3)] + (M_f z - D) [1 + ln(alpha^-1 / p0)],

its z-derivative is Eq. 13 and setting it to zero gives the equation of state (Eq. 14)

    alpha^-1 / p0 = e^(M_v/M_f - 1) (chi / Lambda^3)^(M_v/M_f).

Reference scales (the paper's footnotes): Lambda^3 = e chi_RCP (Lambda ~ 0.301 d) and
p0 = e alpha_iso^-1, both from setting the single-variable entropies to zero.
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import InvalidInputError

#: Lambda / d from random close packing (paper footnote 1).
LAMBDA_OVER_D = 0.301


def _positive(name, value):
    v = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise InvalidInputError(f"{name} must be finite and > 0, got {value!r}")
    return v


def _finite(name, value, nonzero=False):
    """A finite real number (an EOS coefficient), or InvalidInputError."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be one finite number, got {value!r}") from None
    if not math.isfinite(v) or (nonzero and v == 0):
        raise InvalidInputError(f"{name} must be a finite{' non-zero' if nonzero else ''} number, "
                                f"got {value!r}")
    return v


def reference_length(chi_rcp):
    """Lambda = (e chi_RCP)^(1/3): the length that makes one elementary cell's entropy zero at RCP."""
    return (math.e * _positive("chi_rcp", chi_rcp)) ** (1.0 / 3.0)


def reference_pressure(alpha_iso_inv):
    """p0 = e alpha_iso^-1: the force scale that makes the FNE entropy zero in an isostatic state."""
    return math.e * _positive("alpha_iso_inv", alpha_iso_inv)


def volume_entropy_per_cell(chi, Lambda):
    """1 + ln(chi / Lambda^3): entropy of one elementary cell (Eq. 2 divided by C)."""
    return 1.0 + np.log(_positive("chi", chi) / _positive("Lambda", Lambda) ** 3)


def force_entropy_per_dof(alpha_inv, p0):
    """1 + ln(alpha^-1 / p0): entropy of one exponential force variable (Eq. 10 divided by k_f)."""
    return 1.0 + np.log(_positive("alpha_inv", alpha_inv) / _positive("p0", p0))


def entropy_per_grain(z, chi, alpha_inv, M_v, B, M_f, D, Lambda, p0):
    """S_total / N as a function of the contact number z (Eq. 12)."""
    z = np.asarray(z, dtype=float)
    if not np.all(np.isfinite(z)):
        raise InvalidInputError(f"z must be finite contact numbers, got {z!r}")
    M_v, B, M_f, D = (_finite(k, v) for k, v in (("M_v", M_v), ("B", B), ("M_f", M_f), ("D", D)))
    return ((-M_v * z + B) * volume_entropy_per_cell(chi, Lambda)
            + (M_f * z - D) * force_entropy_per_dof(alpha_inv, p0))


def entropy_slope(chi, alpha_inv, M_v, M_f, Lambda, p0):
    """d(S_total/N)/dz (Eq. 13); zero on the equation of state."""
    M_v, M_f = _finite("M_v", M_v), _finite("M_f", M_f)
    return M_f * force_entropy_per_dof(alpha_inv, p0) - M_v * volume_entropy_per_cell(chi, Lambda)


def eos_exponent(M_v, M_f):
    """M_v / M_f: the slope of log alpha^-1 against log chi on the equation of state."""
    return _finite("M_v", M_v) / _finite("M_f", M_f, nonzero=True)


def eos_alpha_inv(chi, M_v, M_f, Lambda, p0):
    """alpha^-1 on the equation of state for compactivity chi (Eq. 14)."""
    a = eos_exponent(M_v, M_f)
    ratio = _positive("chi", chi) / _positive("Lambda", Lambda) ** 3
    with np.errstate(over="ignore", invalid="ignore"):
        out = _positive("p0", p0) * np.exp(a - 1.0) * ratio ** a
    if not np.all(np.isfinite(out)):
        raise InvalidInputError(f"alpha^-1 on the equation of state overflows (exponent M_v / M_f "
                                f"= {a:.4g}, chi / Lambda^3 up to {np.max(ratio):.4g}): check the "
                                "units of chi and Lambda and the lines' slopes")
    return out
