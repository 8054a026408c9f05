"""Aste and Di Matteo's elementary cells (paper section 2, Eqs. 1-2): exact samplers and thermodynamics.

C statistically independent elementary cells of volume v_i > v_min; excess volumes v'_i = v_i - v_min.

- Canonical at compactivity chi: the v'_i are iid exponential with mean chi (Eq. 1 with the sign
  of the exponent corrected: p(v) = exp(-(v - v_min)/chi) / chi).
- Microcanonical at fixed total volume V_T: uniform on the simplex sum v'_i = E = V_T - C v_min,
  drawn exactly as E times a flat Dirichlet (iid exponentials divided by their sum). Its marginals
  are Beta laws: v'_i / E ~ Beta(1, C - 1), a sum of k cells over E ~ Beta(k, C - k); they tend to
  the canonical ones at chi = E / C as C grows (the sup distance of the CDFs is ~0.23 / C).

Every sampler can return the excess volumes (``excess=True``) rather than v = v_min + v': when
chi << v_min the addition rounds v' to a relative precision eps v_min / chi.
"""
from __future__ import annotations

import warnings

import numpy as np

from ..errors import InvalidInputError
from . import _checks as ck

__all__ = ["sample_canonical", "sample_microcanonical", "compactivity", "entropy"]

#: compactivity() warns when its relative round-off error eps * (V_T / C) / chi exceeds this.
PRECISION_LIMIT = 1e-6


def sample_canonical(C, chi, v_min, n, rng=None, *, excess=False):
    """``n`` canonical configurations of ``C`` elementary cells at compactivity ``chi``: shape (n, C).

    v_i = v_min + v'_i with v'_i iid exponential of mean chi. ``rng``: None, an int seed or a
    numpy Generator. ``excess=True`` returns v'_i instead of v_i.
    """
    C = ck.count(C, "C (number of elementary cells)")
    chi = ck.positive(chi, "chi (compactivity)", "; chi is the mean free volume per cell")
    v_min = ck.v_min_ok(v_min)
    n = ck.count(n, "n (number of samples)")
    x = ck.make_rng(rng).standard_exponential((n, C))
    x *= chi
    return x if excess else x + v_min


def sample_microcanonical(C, V_T, v_min, n, rng=None, *, excess=False):
    """``n`` microcanonical configurations of ``C`` cells at total volume ``V_T``: shape (n, C).

    Exact and iid: (v'_1..v'_C) = E * (e_1..e_C) / sum(e), e_i iid exponential, E = V_T - C v_min,
    i.e. uniform on the simplex sum v'_i = E. Every row sums to V_T (to round-off).
    """
    C = ck.count(C, "C (number of elementary cells)")
    V_T = ck.real(V_T, "V_T (total volume)")
    v_min = ck.v_min_ok(v_min)
    n = ck.count(n, "n (number of samples)")
    E = ck.free_volume(C, V_T, v_min)
    x = flat_dirichlet(ck.make_rng(rng), n, C)
    x *= E
    return x if excess else x + v_min


def flat_dirichlet(rng, n, C):
    """(n, C) rows uniform on the unit simplex (normalised exponentials)."""
    e = rng.standard_exponential((n, C))
    e /= e.sum(axis=1, keepdims=True)
    return e


def compactivity(V_T, C, v_min):
    """chi = V_T / C - v_min: the free volume per elementary cell, 1/chi = dS_C/dV_T (Eq. 2).

    Scalars or arrays (broadcast). V_T <= C v_min (no free volume) raises InvalidInputError; a
    chi so small that its round-off error eps V_T / (C chi) exceeds 1e-6 warns (PrecisionWarning).
    """
    V_T = ck.finite_array(V_T, "V_T (total volume)")
    C = ck.finite_array(C, "C (number of elementary cells)")
    v_min = ck.finite_array(v_min, "v_min")
    V_T, C, v_min = ck.broadcast(V_T=V_T, C=C, v_min=v_min)
    if np.any(C <= 0):
        raise InvalidInputError(f"C (number of elementary cells) must be > 0, got {C.min()}")
    if np.any(v_min < 0):
        raise InvalidInputError(f"v_min (the minimum elementary-cell volume) must be >= 0, got {v_min.min()}")
    mean = V_T / C
    chi = mean - v_min
    if np.any(chi <= 0):
        i = np.unravel_index(np.argmin(chi), chi.shape)
        raise InvalidInputError(
            f"V_T / C = {np.broadcast_to(mean, chi.shape)[i]:g} <= v_min = "
            f"{np.broadcast_to(v_min, chi.shape)[i]:g}: no free volume (chi <= 0); give V_T > C v_min")
    err = np.finfo(float).eps * np.abs(mean) / chi
    if np.any(err > PRECISION_LIMIT):
        warnings.warn(f"chi = V_T/C - v_min is tiny against V_T/C: relative round-off error up to "
                      f"{err.max():.1e}; compute chi from the excess volumes directly if you have them",
                      ck.PrecisionWarning, stacklevel=2)
    return float(chi) if chi.ndim == 0 else chi


def entropy(C, mean_volume, v_min, Lambda):
    """Entropy of C independent elementary cells, Eq. 2: S_C = C [1 + ln((<v> - v_min) / Lambda^3)].

    ``mean_volume`` = <v> = V_T / C; ``Lambda`` is the reference length (paper: Lambda ~ 0.301 d).
    C may be real (entropy per grain with C/N = k_v). Scalars or arrays (broadcast); needs C > 0,
    Lambda > 0, v_min >= 0 and mean_volume > v_min.
    """
    C = ck.finite_array(C, "C (number of elementary cells)")
    mean_volume = ck.finite_array(mean_volume, "mean_volume")
    v_min = ck.finite_array(v_min, "v_min")
    Lambda = ck.finite_array(Lambda, "Lambda (reference length)")
    C, mean_volume, v_min, Lambda = ck.broadcast(C=C, mean_volume=mean_volume, v_min=v_min,
                                                 Lambda=Lambda)
    if np.any(C <= 0):
        raise InvalidInputError(f"C (number of elementary cells) must be > 0, got {C.min()}")
    if np.any(Lambda <= 0):
        raise InvalidInputError(f"Lambda (reference length) must be > 0, got {Lambda.min()}")
    if np.any(v_min < 0):
        raise InvalidInputError(f"v_min (the minimum elementary-cell volume) must be >= 0, got {v_min.min()}")
    chi = mean_volume - v_min
    if np.any(chi <= 0):
        raise InvalidInputError("mean_volume must exceed v_min (chi = <v> - v_min > 0); the log in "
                                f"Eq. 2 is undefined at chi = {chi.min():g}")
    s = C * (1.0 + np.log(chi / Lambda**3))
    return float(s) if s.ndim == 0 else s
