"""MCMC diagnostics (numpy and scipy.fft): autocorrelation time, ESS, MCSE, split R-hat, thinning.

Chains are given as ``(n,)`` or ``(chains, n)``. Autocovariances come from direct products for
the first lags and a zero-padded FFT beyond;
the multi-chain autocorrelation is the combined estimator of Stan / BDA3,
rho_t = 1 - (W - mean_chain_autocov_t) / var_plus, truncated by Geyer's initial monotone
sequence: Gamma_j = rho_2j + rho_2j+1 summed while positive and made non-increasing,
tau = -1 + 2 sum_j Gamma_j (tau = 1 for iid draws).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.fft

from dem_reference.checks import count
from ensembles.errors import InvalidInputError

__all__ = ["autocorr_time", "ess", "mcse", "mcse_between_chains", "split_rhat", "thin_by_tau"]


def _as_chains(x):
    """Validated float array of shape (chains, n) with n >= 4 and no constant chain."""
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"x must be an array of numbers ({exc})") from None
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[0] == 0:
        raise InvalidInputError(f"x must have shape (n,) or (chains >= 1, n), got {np.shape(x)}")
    if not np.isfinite(arr).all():
        raise InvalidInputError("x contains NaN or inf; drop the non-finite draws")
    if arr.shape[1] < 4:
        raise InvalidInputError(f"each chain needs at least 4 draws, got {arr.shape[1]}")
    flat = np.flatnonzero(np.ptp(arr, axis=1) == 0)
    if flat.size:
        raise InvalidInputError(f"chain has zero variance; ESS undefined (chain {flat[0]} is constant)")
    return arr


#: Lags computed by direct products before the FFT (cheaper while the autocorrelation is short).
_DIRECT_LAGS = (16, 128)


def _autocov(d, lags):
    """Biased (1/n) autocovariances of the centred rows d (m, n) for lags 0..lags-1: direct
    products for few lags, else a zero-padded FFT (length >= n + lags: no wrap-around)."""
    m, n = d.shape
    lags = min(lags, n)
    if lags <= _DIRECT_LAGS[-1]:
        out = np.empty((m, lags))
        for i in range(m):
            for t in range(lags):
                out[i, t] = d[i, : n - t] @ d[i, t:]
        return out / n
    nfft = scipy.fft.next_fast_len(n + lags, real=True)
    f = scipy.fft.rfft(d, n=nfft, axis=1)
    return scipy.fft.irfft(f.real**2 + f.imag**2, n=nfft, axis=1)[:, :lags] / n


def _tau(chains):
    """Integrated autocorrelation time of validated chains (combined over chains).

    Geyer's truncation only reads the autocorrelations up to the first non-positive pair, so
    they are computed for a few lags first (direct products) and for all lags only if the
    sequence has not stopped by then: the same tau, without an FFT of every long iid chain."""
    m, n = chains.shape
    d = chains - chains.mean(axis=1, keepdims=True)
    if m > 1:
        w = chains.var(axis=1, ddof=1).mean()
        var_plus = (n - 1) / n * w + chains.mean(axis=1).var(ddof=1)
    for lags in _DIRECT_LAGS + (n,):
        acov = _autocov(d, lags)
        if m == 1:
            rho = acov[0] / acov[0, 0]
        else:
            rho = 1.0 - (w - acov.mean(axis=0)) / var_plus
        pairs = rho[: 2 * (rho.size // 2)].reshape(-1, 2).sum(axis=1)
        stop = np.flatnonzero(pairs <= 0)
        if stop.size or rho.size >= 2 * (n // 2):
            break
    pairs = np.minimum.accumulate(pairs[: stop[0] if stop.size else pairs.size])
    tau = -1.0 + 2.0 * pairs.sum()
    return max(tau, 1.0 / math.log10(m * n))          # Stan's floor for antithetic chains


def autocorr_time(x):
    """Integrated autocorrelation time tau of a chain (n,) or chains (chains, n) combined."""
    return float(_tau(_as_chains(x)))


def ess(x):
    """Effective sample size chains * n / tau (multi-chain: Stan/BDA3 combined estimator)."""
    chains = _as_chains(x)
    return float(chains.size / _tau(chains))


def mcse(x, stat="mean"):
    """Monte Carlo standard error of the mean (sd / sqrt(ess)) or of the variance ('var')."""
    chains = _as_chains(x)
    if stat == "mean":
        return float(chains.std(ddof=1) / math.sqrt(chains.size / _tau(chains)))
    if stat == "var":
        sq = (chains - chains.mean()) ** 2
        if np.any(np.ptp(sq, axis=1) == 0):
            raise InvalidInputError("the draws' squared deviations from the mean are constant in "
                                    f"chain {int(np.flatnonzero(np.ptp(sq, axis=1) == 0)[0])} (e.g. "
                                    "a chain flipping between two values symmetric about the mean): "
                                    "the variance's MCSE is undefined")
        return float(math.sqrt(sq.var(ddof=1) / ess(sq)))
    raise InvalidInputError(f"stat must be 'mean' or 'var', got {stat!r}")


def mcse_between_chains(x, batches=1):
    """Standard error of the mean from the spread of independent chains' means (batch means
    over chains): sd(batch means) / sqrt(chains * batches), each chain cut into ``batches``
    contiguous batches (default: one batch per chain).

    It sees what a single chain's autocorrelation cannot: a slow mode that every chain samples
    only in part (on prescribed-boundary clusters the ESS-based error was ~3x smaller than the
    spread between independent runs). With few chains it is itself noisy (chains * batches - 1
    degrees of freedom): use the larger of it and ``mcse``. Needs at least 2 batches in all.
    Constant chains are accepted here (a stuck run gives spread 0 only if all chains are stuck
    at the same value; ``mcse`` refuses them).
    """
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"x must be an array of numbers ({exc})") from None
    if arr.ndim != 2:
        raise InvalidInputError(f"x must have shape (chains, n), got {np.shape(x)}")
    if not np.isfinite(arr).all():
        raise InvalidInputError("x contains NaN or inf; drop the non-finite draws")
    batches = count(batches, "batches")
    m, n = arr.shape
    if m * batches < 2:
        raise InvalidInputError("the between-chain error needs at least 2 chains (or batches); "
                                f"got {m} chain(s) and batches={batches}")
    if n < batches:
        raise InvalidInputError(f"each chain needs at least {batches} draws for {batches} batches, got {n}")
    size = n // batches
    means = arr[:, : size * batches].reshape(m * batches, size).mean(axis=1)
    return float(means.std(ddof=1) / math.sqrt(means.size))


def split_rhat(x):
    """Split R-hat (BDA3): each chain cut in halves, sqrt(var_plus / W) over the 2*chains halves."""
    chains = _as_chains(x)
    half = chains.shape[1] // 2
    parts = np.concatenate([chains[:, :half], chains[:, -half:]])
    w = parts.var(axis=1, ddof=1).mean()
    if w == 0:
        raise InvalidInputError("every half-chain is constant: R-hat undefined")
    var_plus = (half - 1) / half * w + parts.mean(axis=1).var(ddof=1)
    return float(math.sqrt(var_plus / w))


def thin_by_tau(x):
    """Keep every ceil(tau)-th draw (along the last axis), e.g. before a KS test."""
    chains = _as_chains(x)
    step = max(1, math.ceil(_tau(chains)))
    return np.asarray(x, dtype=float)[..., ::step].copy()
