"""The k-gamma law (paper Eq. 3 and 8) and the container of its fitted parameters.

pdf(x) = (x - loc)^(k-1) exp(-(x - loc)/theta) / (Gamma(k) theta^k) for x > loc,
a Gamma distribution with shape k, scale theta (compactivity chi or angoricity 1/alpha)
and location loc (V_min; 0 for pressures). The fits live in :mod:`.kgamma_fit`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from dem_reference.checks import count, real
from ensembles.errors import InvalidInputError

__all__ = ["KGamma", "KGammaFit", "SmallSampleWarning"]


_finite_scalar = real      # a finite real number (dem_reference.checks: one home)


class SmallSampleWarning(RuntimeWarning):
    """A fit was made from few values (n < 50): its error bars are unreliable."""


def _no_nan(x, name):
    """Return ``x`` as a float array; NaN or a value that is not a number raises
    InvalidInputError (no silent NaN output)."""
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a number or an array of numbers ({exc})") from None
    if np.isnan(arr).any():
        raise InvalidInputError(f"{name} contains NaN; remove or replace the NaN values")
    return arr


def _out(arr):
    """Return a Python float for 0-d results, the array otherwise."""
    return float(arr) if np.ndim(arr) == 0 else arr


class KGamma:
    """Frozen k-gamma distribution: ``KGamma(k, theta, loc=0.0)``.

    The numerics are those of ``scipy.stats.gamma(k, loc=loc, scale=theta)``.
    """

    def __init__(self, k, theta, loc=0.0):
        self.k = _finite_scalar(k, "k")
        self.theta = _finite_scalar(theta, "theta")
        self.loc = _finite_scalar(loc, "loc")
        if self.k <= 0:
            raise InvalidInputError(f"shape k must be > 0, got {self.k}")
        if self.theta <= 0:
            raise InvalidInputError(f"scale theta must be > 0, got {self.theta}")
        self._frozen = stats.gamma(self.k, loc=self.loc, scale=self.theta)

    def __repr__(self):
        return f"KGamma(k={self.k!r}, theta={self.theta!r}, loc={self.loc!r})"

    def pdf(self, x):
        return _out(self._frozen.pdf(_no_nan(x, "x")))

    def logpdf(self, x):
        return _out(self._frozen.logpdf(_no_nan(x, "x")))

    def cdf(self, x):
        return _out(self._frozen.cdf(_no_nan(x, "x")))

    def sf(self, x):
        return _out(self._frozen.sf(_no_nan(x, "x")))

    def ppf(self, q):
        q = _no_nan(q, "q")
        if np.any((q < 0) | (q > 1)):
            raise InvalidInputError("ppf needs probabilities q in [0, 1]")
        return _out(self._frozen.ppf(q))

    def rvs(self, size=None, rng=None):
        """Random variates: one (``size`` None) or an array of shape ``size`` (an int >= 0 or a
        tuple of them); ``rng`` is None, an int seed or a numpy Generator."""
        return self._frozen.rvs(size=_shape(size), random_state=make_rng(rng))

    @property
    def mean(self):
        return self.loc + self.k * self.theta

    @property
    def var(self):
        return self.k * self.theta**2

    @property
    def std(self):
        return math.sqrt(self.var)


def _shape(size):
    """``size`` checked: None, an int >= 0 or a tuple of them (``dem_reference.checks.count``)."""
    if size is None:
        return None
    if isinstance(size, (tuple, list)):
        return tuple(count(d, "size", minimum=0) for d in size)
    return count(size, "size", minimum=0)


def make_rng(rng):
    """``np.random.Generator`` from None, an int seed or a Generator."""
    if rng is None or isinstance(rng, np.random.Generator):
        return np.random.default_rng(rng)
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool) and rng >= 0:
        return np.random.default_rng(int(rng))
    raise InvalidInputError(f"rng must be None, a non-negative int seed or a numpy Generator, got {rng!r}")


_PARAMS = ("k", "theta", "loc")


@dataclass(frozen=True)
class KGammaFit:
    """Result of a k-gamma fit.

    ``cov`` is the covariance of (k, theta[, loc]); it is 2x2 when loc was given (then
    ``loc_err`` is None). ``errors`` is 'asymptotic' (delta method, Fisher information or
    curve_fit covariance) or 'bootstrap' (then ``boot`` holds the replicates, one row per
    resample, columns as in ``cov``). ``note`` explains automatic choices.
    """

    k: float
    theta: float
    loc: float
    k_err: float
    theta_err: float
    loc_err: float | None
    method: str
    errors: str
    n: int
    cov: np.ndarray = field(repr=False, compare=False)
    boot: np.ndarray | None = field(default=None, repr=False, compare=False)
    note: str = ""

    @property
    def dist(self):
        """The fitted law as a :class:`KGamma`."""
        return KGamma(self.k, self.theta, self.loc)

    @property
    def alpha_inv(self):
        """Angoricity alpha^-1 (or compactivity chi): the scale theta (paper Eq. 4, 9)."""
        return self.theta

    def interval(self, param, level=0.95):
        """Confidence interval ``(lo, hi)`` of 'k', 'theta' (alias 'alpha_inv') or 'loc'.

        Normal approximation est +- z err for asymptotic errors, percentile interval of the
        replicates for bootstrap errors.
        """
        param = "theta" if param == "alpha_inv" else param
        if param not in _PARAMS:
            raise InvalidInputError(f"param must be one of 'k', 'theta', 'alpha_inv', 'loc', got {param!r}")
        if param == "loc" and self.loc_err is None:
            raise InvalidInputError("loc was given, not fitted: it has no interval; fit with loc=None")
        level = _finite_scalar(level, "level")
        if not 0.0 < level < 1.0:
            raise InvalidInputError(f"level must lie strictly between 0 and 1, got {level}")
        i = _PARAMS.index(param)
        if self.errors == "bootstrap":
            lo, hi = np.quantile(self.boot[:, i], [(1 - level) / 2, (1 + level) / 2])
            return float(lo), float(hi)
        est, err = getattr(self, param), getattr(self, param + "_err")
        z = stats.norm.ppf((1 + level) / 2)
        return est - z * err, est + z * err

    def as_dict(self):
        """JSON-ready dict of the fit (bootstrap replicates are summarised by their count)."""
        return {
            "k": self.k, "theta": self.theta, "loc": self.loc,
            "k_err": self.k_err, "theta_err": self.theta_err, "loc_err": self.loc_err,
            "method": self.method, "errors": self.errors, "n": self.n,
            "cov": np.asarray(self.cov).tolist(),
            "n_boot": None if self.boot is None else int(len(self.boot)),
            "note": self.note,
        }
