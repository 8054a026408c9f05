"""Goodness of fit of k-gamma laws fitted to the same data: KS with a parametric bootstrap.

A one-sample KS p-value against a law whose parameters were fitted to the sample is too high (the
fit pulls the law towards the data). Here the KS distance D of the data from its moments fit
(Eqs. 4 / 9, location held at the study's) is compared with the distances of ``n_boot`` samples
drawn from that fit, each refitted the same way (Lilliefors / Stute et al. 1993): p = (1 +
#{D_b >= D}) / (1 + n_boot), resolution 1 / (1 + n_boot). Fixed seed: reproducible p-values.
"""
from __future__ import annotations

import numpy as np
from scipy.special import gammainc

from ensembles.errors import InvalidInputError
from ensembles.stats.kgamma_fit import _moments as moments    # Eq. 4 / 9, along the last axis

__all__ = ["KS_BOOT", "MIN_KS_BOOT", "ks_distance", "kgamma_ks", "kgamma_mixture_ks"]

#: resamples per test in the studies (p resolution 1/201; ~1 s per packing)
KS_BOOT = 200
#: fewest resamples accepted (a p-value below 1/21 cannot be told from one below 1/1000 with fewer)
MIN_KS_BOOT = 20


def ks_distance(x_sorted, cdf_sorted):
    """sup |F_n - F| of sorted samples (along the last axis) given the model CDF at their points."""
    n = x_sorted.shape[-1]
    i = np.arange(1, n + 1)
    return np.maximum(np.max(i / n - cdf_sorted, axis=-1), np.max(cdf_sorted - (i - 1) / n, axis=-1))


def _cdf(y, k, theta):
    """k-gamma CDF at excesses y = x - loc >= 0; k and theta broadcast against y's rows."""
    return gammainc(k, np.maximum(y, 0.0) / theta)


def _check(n_boot):
    if isinstance(n_boot, bool) or not isinstance(n_boot, (int, np.integer)) or n_boot < MIN_KS_BOOT:
        raise InvalidInputError(f"n_boot must be an int >= {MIN_KS_BOOT}, got {n_boot!r}")


def _excess(x, loc):
    y = np.asarray(x, dtype=float) - loc
    if y.ndim != 1 or y.size < 3 or not np.all(np.isfinite(y)) or np.any(y <= 0):
        raise InvalidInputError("a KS test needs >= 3 finite values, all above the location")
    return y


def _result(d, boot):
    return {"D": float(d), "p": float((1 + np.sum(boot >= d)) / (1 + boot.size)), "n_boot": int(boot.size)}


def kgamma_ks(x, loc=0.0, n_boot=KS_BOOT, seed=0) -> dict:
    """{'D', 'p', 'n_boot'}: KS of ``x`` against its moments k-gamma fit at location ``loc``, the
    p-value from refitted parametric resamples."""
    _check(n_boot)
    y = np.sort(_excess(x, loc))
    k, theta = moments(y)
    boot = np.sort(np.random.default_rng(seed).gamma(k, theta, (n_boot, y.size)), axis=1)
    kb, tb = moments(boot)
    return _result(ks_distance(y, _cdf(y, k, theta)), ks_distance(boot, _cdf(boot, kb[:, None], tb[:, None])))


def _mixture_distance(y, parts, grid=256):
    """KS distance of each row of ``y`` (pooled excesses, any order) from the mixture whose
    classes are ``parts`` [(weight, k row, theta row)]; the mixture CDF is interpolated from a
    ``grid``-point table per row (error ~2e-5, far below the KS resolution ~1/sqrt(n))."""
    y = np.sort(np.atleast_2d(y), axis=1)
    out = np.empty(len(y))
    for b, row in enumerate(y):
        t = np.linspace(row[0], row[-1], grid)
        table = sum(w * _cdf(t, k[b], th[b]) for w, k, th in parts)
        out[b] = ks_distance(row, np.interp(row, t, table))
    return out


def kgamma_mixture_ks(x, labels, loc=0.0, n_boot=KS_BOOT, seed=0) -> dict:
    """{'D', 'p', 'n_boot'}: KS of the pooled ``x`` against the mixture of per-class moments fits
    (weights: the class counts); each resample draws every class from its fit (same counts) and
    refits every class."""
    _check(n_boot)
    y, labels = _excess(x, loc), np.asarray(labels)
    rng = np.random.default_rng(seed)
    observed, resampled, draws = [], [], []
    for c in np.unique(labels):
        yc = y[labels == c]
        k, theta = moments(yc)
        boot = rng.gamma(k, theta, (n_boot, yc.size))
        kb, tb = moments(boot)
        w = yc.size / y.size
        observed.append((w, np.array([k]), np.array([theta])))
        resampled.append((w, kb, tb))
        draws.append(boot)
    return _result(_mixture_distance(y, observed)[0], _mixture_distance(np.hstack(draws), resampled))
