"""Fits of the k-gamma law: moments (paper Eq. 4, 9), maximum likelihood, histogram least squares.

All fits share :func:`_check_sample` for their input checks and return a :class:`KGammaFit`.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy import optimize, stats
from scipy.special import digamma, gammaln, polygamma

from ensembles.errors import FitError, InvalidInputError

from .kgamma import KGammaFit, SmallSampleWarning, _finite_scalar, make_rng

__all__ = ["fit_moments", "fit_mle", "fit_lsq", "fit_kgamma"]

_ERRORS = ("asymptotic", "bootstrap")
#: the range of max |x - loc| the fits accept (variances ~ x^2 stay representable)
MAGNITUDE = (1e-140, 1e140)


# --------------------------------------------------------------------------- checks
def _check_sample(x, loc, *, free_loc_ok=True):
    """Validated float sample and location (None = fitted) shared by every fit."""
    try:
        x = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"x must be an array of numbers ({exc})") from None
    if x.ndim != 1:
        raise InvalidInputError(f"x must be 1-D, got shape {x.shape}; pass x.ravel() to pool values")
    if not np.isfinite(x).all():
        raise InvalidInputError("x contains NaN or inf; drop the non-finite values before fitting")
    if x.size < 3:
        raise FitError(f"a k-gamma fit needs at least 3 values, got {x.size}; collect more data")
    if np.ptp(x) == 0:
        raise FitError("all values are equal (zero variance): k and theta are undefined")
    if loc is None:
        if not free_loc_ok:
            raise InvalidInputError("this fit needs a known loc; use fit_mle(x, loc=None) to fit loc")
    else:
        loc = _finite_scalar(loc, "loc")
        if loc >= x.min():
            raise FitError(f"loc={loc!r} must be below min(x)={float(x.min())!r}; lower loc or fit it (loc=None)")
    top = np.abs(x if loc is None else x - loc).max()
    if not MAGNITUDE[0] < top < MAGNITUDE[1]:
        raise InvalidInputError(f"the data's magnitude (max |x - loc| = {top:.1e}) lies outside "
                                f"({MAGNITUDE[0]:.0e}, {MAGNITUDE[1]:.0e}), where the fits' "
                                "variances (x^2) cannot be represented; fit x / c (and loc / c) "
                                "for a c of the data's order and multiply theta, loc and their "
                                "errors by c")
    if x.size < 50:
        warnings.warn(f"only {x.size} values (< 50): k-gamma error bars unreliable",
                      SmallSampleWarning, stacklevel=3)
    return x, loc


def _check_errors(errors, n_boot):
    if errors not in _ERRORS:
        raise InvalidInputError(f"errors must be 'asymptotic' or 'bootstrap', got {errors!r}")
    if isinstance(n_boot, bool) or not isinstance(n_boot, (int, np.integer)) or n_boot < 10:
        raise InvalidInputError(f"n_boot must be an int >= 10 (use >= 200 for intervals), got {n_boot!r}")


# --------------------------------------------------------------------------- shared numerics
def _moments(y):
    """Eq. 4 / 9 along the last axis of y = x - loc: (k, theta), unbiased variance."""
    m, v = y.mean(-1), y.var(-1, ddof=1)
    return m * m / v, v / m


def _moments3(x):
    """(k, theta, loc) from mean, variance and skewness (starting point of the free-loc fits)."""
    m, v = x.mean(), x.var(ddof=1)
    skew = stats.skew(x)
    if skew > 1e-3:
        k = 4.0 / skew**2
        theta = np.sqrt(v / k)
        loc = m - k * theta
        if loc < x.min():
            return k, theta, loc
    loc = x.min() - np.sqrt(v)                      # skewness unusable: start one sd below min
    k, theta = _moments(x - loc)
    return k, theta, loc


def _solve_shape(s):
    """k solving log(k) - digamma(k) = s > 0 (vectorised; Newton in log k from Minka's start)."""
    s = np.asarray(s, dtype=float)
    u = np.log((3 - s + np.sqrt((s - 3) ** 2 + 24 * s)) / (12 * s))

    def resid(u):                                   # and its tolerance: relative or round-off
        return u - digamma(np.exp(u)) - s, 1e-10 * s + 1e-14 * (1 + np.abs(u))

    for _ in range(50):
        g, tol = resid(u)
        if np.all(np.abs(g) <= tol):
            return np.exp(u)
        k = np.exp(u)
        u = u + np.clip(g / (k * polygamma(1, k) - 1), -1.0, 1.0)
    u = np.array(u, ndmin=1)
    for i in np.flatnonzero(~(np.abs(resid(u)[0]) <= resid(u)[1])):   # safety net: bracketed root
        u[i] = optimize.brentq(lambda t: t - digamma(np.exp(t)) - s.flat[i], -50.0, 50.0, xtol=1e-14)
    return np.exp(u).reshape(s.shape)


def _mle_fixed(y):
    """(k, theta) maximising the likelihood of y = x - loc along the last axis."""
    m = y.mean(-1)
    s = np.atleast_1d(-np.log(y / m[..., None]).mean(-1))
    k = np.full(s.shape, np.nan)                    # s <= 0 (rounding, huge k): NaN, callers check
    k[s > 0] = _solve_shape(s[s > 0])
    return k, m / k


def _fisher_cov(k, theta, n, free_loc):
    """Inverse Fisher information / n of (k, theta[, loc]) (trigamma; loc terms need k > 2)."""
    t = polygamma(1, k)
    if not free_loc:
        c = 1.0 / (n * (k * t - 1.0))
        return c * np.array([[k, -theta], [-theta, theta**2 * t]])
    info = np.array([
        [t, 1 / theta, 1 / (theta * (k - 1))],
        [1 / theta, k / theta**2, 1 / theta**2],
        [1 / (theta * (k - 1)), 1 / theta**2, 1 / (theta**2 * (k - 2))],
    ])
    return np.linalg.inv(info) / n


def _bootstrap(y, estimator, n_boot, rng):
    """Replicates (n_boot', p) of ``estimator`` on resamples of y (rows failing give NaN, dropped)."""
    rng = make_rng(rng)
    n, reps = len(y), []
    chunk = max(1, 2_000_000 // n)
    for start in range(0, n_boot, chunk):
        idx = rng.integers(0, n, size=(min(chunk, n_boot - start), n))
        with np.errstate(divide="ignore", invalid="ignore"):
            reps.append(estimator(y[idx]))
    reps = np.concatenate(reps)
    reps = reps[np.isfinite(reps).all(axis=1)]
    if len(reps) < 0.9 * n_boot:
        raise FitError(f"only {len(reps)} of {n_boot} bootstrap fits succeeded; the fit is unstable")
    return reps


def _result(est, cov, method, errors, n, loc=None, boot=None, note=""):
    """Assemble a KGammaFit; ``loc`` is the given location (None when est holds a fitted one)."""
    est = np.asarray(est, dtype=float)
    cov = np.array(cov, dtype=float)
    if not (np.isfinite(est).all() and np.isfinite(cov).all()) or np.any(np.diag(cov) < 0):
        raise FitError(f"{method} fit gave non-finite parameters or covariance; try another method")
    cov.setflags(write=False)
    err = np.sqrt(np.diag(cov))
    if boot is not None:
        boot.setflags(write=False)
    free = loc is None
    return KGammaFit(k=float(est[0]), theta=float(est[1]), loc=float(est[2] if free else loc),
                     k_err=float(err[0]), theta_err=float(err[1]),
                     loc_err=float(err[2]) if free else None, method=method, errors=errors,
                     n=int(n), cov=cov, boot=boot, note=note)


def _stack(fn):
    """Wrap a (k, theta) estimator of the last axis so it returns columns (rows, 2)."""
    return lambda yy: np.column_stack(fn(yy))


# --------------------------------------------------------------------------- moments
def fit_moments(x, loc=0.0, *, errors="asymptotic", n_boot=1000, rng=None):
    """Paper Eq. 4 / 9 with known loc: k = (mean-loc)^2/var, theta = var/(mean-loc), ddof=1.

    Asymptotic errors (delta method): with m = mean(y), v = var(y), y = x - loc and central
    sample moments mu_j, Cov(m, v) ~ [[mu2, mu3], [mu3, mu4 - mu2^2]] / n and the Jacobian
    d(k, theta)/d(m, v) = [[2m/v, -m^2/v^2], [-v/m^2, 1/m]]; for Gamma data Var(k) -> 2k(k+1)/n.
    errors='bootstrap': standard errors and percentile intervals from ``n_boot`` resamples.
    """
    _check_errors(errors, n_boot)
    x, loc = _check_sample(x, loc, free_loc_ok=False)
    y, n = x - loc, x.size
    k, theta = _moments(y)
    if errors == "bootstrap":
        boot = _bootstrap(y, _stack(_moments), n_boot, rng)
        return _result((k, theta), np.cov(boot.T), "moments", errors, n, loc=loc, boot=boot)
    scale = y.mean()           # the delta method in units of the mean: no overflow of mu4
    u = y / scale
    m, v = u.mean(), u.var(ddof=1)
    d = u - m
    mu2, mu3, mu4 = (d**2).mean(), (d**3).mean(), (d**4).mean()
    sigma = np.array([[mu2, mu3], [mu3, mu4 - mu2**2]]) / n
    jac = np.array([[2 * m / v, -(m**2) / v**2], [-v / m**2, 1 / m]])
    units = np.array([1.0, scale])
    return _result((k, theta), jac @ sigma @ jac.T * np.outer(units, units), "moments", errors,
                   n, loc=loc)


# --------------------------------------------------------------------------- maximum likelihood
def _profile_ll(z, logd):
    """Per-value profile log-likelihood at loc = -exp(logd) of z = x - min(x) >= 0, and (k, theta)."""
    y = z[None, :] + np.exp(np.atleast_1d(logd))[:, None]
    k, theta = _mle_fixed(y)
    ll = (k - 1) * np.log(y).mean(-1) - k - gammaln(k) - k * np.log(theta)
    return ll, k, theta


def _mle_free(x):
    """3-parameter MLE: the interior local maximum of the profile likelihood in log(min(x) - loc)."""
    xmin, sd = x.min(), x.std()
    z = (x - xmin) / sd                              # unit-free: gap d in units of sd
    loc0 = _moments3(x)[2]                           # the moments estimate joins the grid
    grid = np.sort(np.append(np.linspace(np.log(1e-4), np.log(1e3), 57), np.log((xmin - loc0) / sd)))
    chunks = np.array_split(grid, max(1, grid.size * x.size // 500_000))
    ll = np.concatenate([_profile_ll(z, g)[0] for g in chunks])
    inner = np.flatnonzero((ll[1:-1] >= ll[:-2]) & (ll[1:-1] >= ll[2:])) + 1
    if inner.size == 0:
        if np.argmax(ll) == 0:
            raise FitError("likelihood grows as loc -> min(x) (shape k < 1?): the 3-parameter MLE "
                           "does not exist; give loc, or use fit_moments / fit_lsq")
        raise FitError("likelihood keeps growing as loc -> -inf (nearly normal data): loc is not "
                       "identifiable; give loc")
    i = inner[np.argmax(ll[inner])]
    res = optimize.minimize_scalar(lambda g: -_profile_ll(z, g)[0][0], method="bounded",
                                   bounds=(grid[i - 1], grid[i + 1]), options={"xatol": 1e-9})
    g = res.x if -res.fun >= ll[i] else grid[i]
    _, k, theta = _profile_ll(z, g)
    return float(k[0]), float(theta[0]) * sd, xmin - np.exp(g) * sd


def _mle_free_rows(xx):
    """Row-wise 3-parameter MLE for bootstrap resamples (failed rows give NaN)."""
    out = np.full((len(xx), 3), np.nan)
    for r, row in enumerate(xx):
        try:
            out[r] = _mle_free(row)
        except FitError:
            pass
    return out


def fit_mle(x, loc=0.0, *, errors="asymptotic", n_boot=1000, rng=None):
    """Maximum likelihood k-gamma fit; ``loc`` a number (fixed) or None (fitted).

    Fixed loc: solves log(k) - digamma(k) = log(mean(y)) - mean(log(y)), theta = mean(y)/k;
    asymptotic errors from the inverse Fisher information (trigamma).
    Fitted loc: interior local maximum of the 3-parameter likelihood (loc < min(x)), searched
    on the profile likelihood in log(min(x) - loc), the moments estimate included; errors from
    the 3x3 Fisher information for k > 2. The likelihood is irregular for k <= 2: there
    bootstrap errors are used automatically (``errors='bootstrap'``, ``note`` says so).
    """
    _check_errors(errors, n_boot)
    x, loc = _check_sample(x, loc)
    n = x.size
    if loc is not None:
        y = x - loc
        k, theta = (float(v[0]) for v in _mle_fixed(y[None, :]))
        if not np.isfinite(k):
            raise FitError("log(mean) - mean(log) <= 0 in floating point: data too concentrated "
                           "(k > ~1e12) for a shape estimate")
        if errors == "bootstrap":
            boot = _bootstrap(y, _stack(_mle_fixed), n_boot, rng)
            return _result((k, theta), np.cov(boot.T), "mle", errors, n, loc=loc, boot=boot)
        return _result((k, theta), _fisher_cov(k, theta, n, False), "mle", errors, n, loc=loc)
    est = _mle_free(x)
    note = ""
    if errors == "asymptotic":
        if est[0] <= 2:
            note = f"k={est[0]:.3g} <= 2: irregular likelihood, bootstrap errors used"
        else:
            cov = _fisher_cov(est[0], est[1], n, True)
            if np.all(np.linalg.eigvalsh(cov) > 0):
                return _result(est, cov, "mle", errors, n)
            note = "Fisher information not positive definite: bootstrap errors used"
        warnings.warn(note, RuntimeWarning, stacklevel=2)
    boot = _bootstrap(x, _mle_free_rows, n_boot, rng)
    return _result(est, np.cov(boot.T), "mle", "bootstrap", n, boot=boot, note=note)


# --------------------------------------------------------------------------- least squares
def fit_lsq(x, loc=0.0, *, bins="auto"):
    """Least squares of the pdf to the density histogram (paper's dotted lines).

    Unweighted ``curve_fit`` on bin centres with k, theta > 0 (and loc < min(x) when
    loc=None), started from the moments estimate; errors from the curve_fit covariance
    (residual-scaled, approximate since bin variances differ). ``bins`` as numpy.histogram.
    """
    x, loc = _check_sample(x, loc)
    xmin, sd = x.min(), x.std()
    z = (x - xmin) / sd                              # fit in units of sd, origin at min(x)
    try:
        dens, edges = np.histogram(z, bins=bins, density=True)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"bad bins={bins!r} ({exc}); see numpy.histogram") from None
    centres = 0.5 * (edges[1:] + edges[:-1])
    npar = 2 if loc is not None else 3
    if centres.size <= npar + 1:
        raise FitError(f"{centres.size} bins are too few for {npar} parameters; use more bins")
    if loc is not None:
        locz = (loc - xmin) / sd
        p0 = _moments(z - locz)
        model = lambda t, k, th: stats.gamma.pdf(t, k, loc=locz, scale=th)  # noqa: E731
        bounds = ([1e-12, 1e-12], [np.inf, np.inf])
    else:
        k0, th0, loc0 = _moments3(x)
        p0 = (k0, th0 / sd, (loc0 - xmin) / sd)
        model = lambda t, k, th, lc: stats.gamma.pdf(t, k, loc=lc, scale=th)  # noqa: E731
        bounds = ([1e-12, 1e-12, -np.inf], [np.inf, np.inf, 0.0])
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optimize.OptimizeWarning)
            p, pcov = optimize.curve_fit(model, centres, dens, p0=p0, bounds=bounds)
    except (RuntimeError, ValueError) as exc:
        raise FitError(f"least-squares fit failed ({exc}); try fit_mle or other bins") from None
    scale = np.array([1.0, sd, sd][:npar])
    est = p * scale
    if loc is None:
        if p[2] >= -1e-9:
            raise FitError("least squares pushed loc up to min(x); give loc or use fit_mle")
        est[2] = xmin + p[2] * sd
    return _result(est, pcov * np.outer(scale, scale), "lsq", "asymptotic", x.size, loc=loc)


# --------------------------------------------------------------------------- dispatch
_METHODS = {"moments": fit_moments, "mle": fit_mle, "lsq": fit_lsq}


def fit_kgamma(x, method="moments", loc=0.0, **kw):
    """Fit the k-gamma law with ``method`` in 'moments', 'mle', 'lsq' (keywords passed on)."""
    if method not in _METHODS:
        raise InvalidInputError(f"method must be one of {sorted(_METHODS)}, got {method!r}")
    return _METHODS[method](x, loc, **kw)
