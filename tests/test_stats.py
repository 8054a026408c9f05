"""Tests of ensembles.stats: the k-gamma law, its fits and the MCMC diagnostics.

Statistical tolerances come from standard errors (5 sigma) or binomial counts; seeds are fixed.
"""

import dataclasses
import json
import math
import warnings

import numpy as np
import pytest
from scipy import integrate
from scipy.signal import lfilter

from ensembles.errors import FitError, InvalidInputError
from ensembles.stats import (KGamma, KGammaFit, SmallSampleWarning, autocorr_time, ess,
                             fit_kgamma, fit_lsq, fit_mle, fit_moments, mcse, split_rhat,
                             thin_by_tau)

METHODS = ["moments", "mle", "lsq"]


def ar1(phi, n, chains=1, seed=0, burn=1000):
    """Stationary AR(1) chains x_t = phi x_{t-1} + e_t, e_t ~ N(0, 1)."""
    e = np.random.default_rng(seed).standard_normal((chains, n + burn))
    return lfilter([1.0], [1.0, -phi], e, axis=1)[:, burn:]


# --------------------------------------------------------------------------- KGamma
@pytest.mark.parametrize("k, theta, loc", [(0.5, 1.0, 0.0), (1.78, 4.78e-3, 0.0), (14.0, 0.0146, 0.6)])
def test_pdf_integrates_to_one(k, theta, loc):
    d = KGamma(k, theta, loc)
    total, err = integrate.quad(d.pdf, loc, np.inf, limit=200)
    assert total == pytest.approx(1.0, abs=1e-7)
    assert d.pdf(loc - 1.0) == 0.0
    assert np.allclose(np.exp(d.logpdf([loc + theta, loc + 3 * theta])), d.pdf([loc + theta, loc + 3 * theta]))


def test_cdf_ppf_round_trip_and_sf():
    d = KGamma(2.5, 0.3, 1.0)
    q = np.linspace(0.001, 0.999, 41)
    assert np.allclose(d.cdf(d.ppf(q)), q, atol=1e-12)
    x = d.ppf(q)
    assert np.allclose(d.sf(x), 1 - q, atol=1e-12)
    assert isinstance(d.cdf(1.5), float)


def test_rvs_mean_var_match_theory():
    k, theta, loc, n = 3.0, 2.0, 1.0, 200_000
    d = KGamma(k, theta, loc)
    x = d.rvs(n, rng=1)
    se_mean = d.std / math.sqrt(n)
    mu4 = 3 * k * (k + 2) * theta**4                     # central 4th moment of Gamma
    se_var = math.sqrt((mu4 - d.var**2) / n)
    assert abs(x.mean() - d.mean) < 5 * se_mean
    assert abs(x.var(ddof=1) - d.var) < 5 * se_var
    assert d.mean == loc + k * theta and d.var == k * theta**2


def test_rvs_rng_forms():
    d = KGamma(2.0, 1.0)
    assert np.array_equal(d.rvs(5, rng=7), d.rvs(5, rng=np.random.default_rng(7)))
    assert np.shape(d.rvs((2, 3))) == (2, 3)
    with pytest.raises(InvalidInputError, match="rng must be"):
        d.rvs(3, rng="seed")
    assert np.shape(d.rvs([2, 3])) == (2, 3) and d.rvs(0).size == 0 and np.ndim(d.rvs()) == 0
    for bad in (-1, 2.5, (2, -1), True, "3", [2, None]):
        with pytest.raises(InvalidInputError, match="size must be an integer >= 0"):
            d.rvs(bad, rng=1)


@pytest.mark.parametrize("method", ["pdf", "logpdf", "cdf", "sf", "ppf"])
def test_non_numeric_input_is_refused(method):
    with pytest.raises(InvalidInputError, match="must be a number or an array of numbers"):
        getattr(KGamma(2.0, 1.0), method)("a")


def test_repr():
    assert repr(KGamma(2, 0.5, 1)) == "KGamma(k=2.0, theta=0.5, loc=1.0)"


@pytest.mark.parametrize("args, match", [((0, 1), "shape k must be > 0"), ((1, -1), "scale theta must be > 0"),
                                         ((1, 1, np.nan), "loc must be finite"), ((np.inf, 1), "k must be finite"),
                                         (("2", 1), "k must be a finite real")])
def test_kgamma_bad_parameters(args, match):
    with pytest.raises(InvalidInputError, match=match):
        KGamma(*args)


def test_kgamma_rejects_nan_and_bad_probabilities():
    d = KGamma(2.0, 1.0)
    with pytest.raises(InvalidInputError, match="contains NaN"):
        d.pdf([1.0, np.nan])
    with pytest.raises(InvalidInputError, match=r"q in \[0, 1\]"):
        d.ppf(1.5)


# --------------------------------------------------------------------------- fits: recovery
@pytest.mark.parametrize("method", METHODS)
def test_fit_recovers_parameters_fixed_loc(method):
    k, theta, loc = 5.0, 2.0, 3.0
    x = KGamma(k, theta, loc).rvs(5000, rng=11)
    f = fit_kgamma(x, method, loc=loc)
    assert f.method == method and f.errors == "asymptotic" and f.n == 5000
    assert f.loc == loc and f.loc_err is None and f.cov.shape == (2, 2)
    assert abs(f.k - k) < 5 * f.k_err
    assert abs(f.theta - theta) < 5 * f.theta_err


@pytest.mark.parametrize("k", [0.05, 1e4])
def test_mle_extreme_shapes(k):
    theta = 1.0 / k
    x = KGamma(k, theta).rvs(2000, rng=12)
    f = fit_mle(x)
    assert abs(f.k - k) < 5 * f.k_err
    assert abs(f.theta - theta) < 5 * f.theta_err


def test_shape_solver_k_from_0p01_to_1e4():
    from scipy.special import digamma

    from ensembles.stats.kgamma_fit import _solve_shape
    k = np.logspace(-2, 4, 25)
    assert np.allclose(_solve_shape(np.log(k) - digamma(k)), k, rtol=1e-8)


def test_mle_fitted_loc_k5():
    k, theta, loc = 5.0, 2.0, 3.0
    x = KGamma(k, theta, loc).rvs(4000, rng=13)
    f = fit_mle(x, loc=None)
    assert f.errors == "asymptotic" and f.cov.shape == (3, 3) and f.loc < x.min()
    for name, true in [("k", k), ("theta", theta), ("loc", loc)]:
        assert abs(getattr(f, name) - true) < 5 * getattr(f, name + "_err")
    lo, hi = f.interval("loc")
    assert lo < f.loc < hi


def test_lsq_fitted_loc():
    k, theta, loc = 5.0, 2.0, 3.0
    x = KGamma(k, theta, loc).rvs(20_000, rng=14)
    f = fit_lsq(x, loc=None)
    for name, true in [("k", k), ("theta", theta), ("loc", loc)]:
        assert abs(getattr(f, name) - true) < 5 * getattr(f, name + "_err")


def test_mle_fitted_loc_small_k_switches_to_bootstrap():
    x = KGamma(1.5, 2.0, 3.0).rvs(400, rng=15)
    with pytest.warns(RuntimeWarning, match="irregular likelihood"):
        f = fit_mle(x, loc=None, n_boot=60, rng=0)
    assert f.errors == "bootstrap" and "bootstrap errors used" in f.note
    assert f.boot.shape[1] == 3 and f.loc_err > 0


def test_bootstrap_errors_agree_with_asymptotic():
    x = KGamma(3.0, 1.0).rvs(2000, rng=16)
    a = fit_moments(x)
    b = fit_moments(x, errors="bootstrap", n_boot=1000, rng=3)
    assert b.errors == "bootstrap" and b.boot.shape == (1000, 2)
    # relative sd of a bootstrap sd from 1000 replicates ~ 1/sqrt(2*1000) ~ 2.2%; allow 5 sigma
    assert b.k_err == pytest.approx(a.k_err, rel=0.11)
    lo, hi = b.interval("k")
    assert lo < b.k < hi


# --------------------------------------------------------------------------- fits: coverage
def _coverage(trials, fit, k=2.0, theta=1.5, n=500, seed=2024):
    """Fraction of trials whose 95% interval of k covers the truth."""
    seeds = np.random.SeedSequence(seed).spawn(trials)
    hits = 0
    for s in seeds:
        x = KGamma(k, theta).rvs(n, rng=np.random.default_rng(s))
        lo, hi = fit(x).interval("k", 0.95)
        hits += lo <= k <= hi
    return hits / trials


# 200 trials at p = 0.95: binomial sd 0.0154; the band 0.90..0.985 is -3.2 / +2.3 sd.
@pytest.mark.parametrize("fit", [fit_moments, fit_mle], ids=["moments", "mle"])
def test_coverage_asymptotic(fit):
    assert 0.90 <= _coverage(200, fit) <= 0.985


def test_coverage_bootstrap_mle():
    rng = np.random.default_rng(99)
    assert 0.90 <= _coverage(200, lambda x: fit_mle(x, errors="bootstrap", n_boot=200, rng=rng)) <= 0.985


# --------------------------------------------------------------------------- KGammaFit
def test_fit_result_container():
    x = KGamma(2.0, 0.5).rvs(1000, rng=17)
    f = fit_moments(x)
    assert isinstance(f, KGammaFit) and f.alpha_inv == f.theta
    assert isinstance(f.dist, KGamma) and f.dist.k == f.k
    d = json.loads(json.dumps(f.as_dict()))
    assert d["method"] == "moments" and d["loc_err"] is None and len(d["cov"]) == 2
    lo, hi = f.interval("alpha_inv", 0.68)
    assert hi - lo == pytest.approx(2 * 0.994458 * f.theta_err, rel=1e-5)
    with pytest.raises(dataclasses.FrozenInstanceError):
        f.k = 1.0


def test_interval_bad_arguments():
    f = fit_moments(KGamma(2.0, 0.5).rvs(100, rng=18))
    with pytest.raises(InvalidInputError, match="loc was given, not fitted"):
        f.interval("loc")
    with pytest.raises(InvalidInputError, match="param must be one of"):
        f.interval("chi")
    with pytest.raises(InvalidInputError, match="level must lie strictly between 0 and 1"):
        f.interval("k", 1.5)


# --------------------------------------------------------------------------- fits: guards
GOOD = KGamma(2.0, 1.0).rvs(200, rng=19)


@pytest.mark.parametrize("method", METHODS)
def test_guard_not_1d(method):
    with pytest.raises(InvalidInputError, match="x must be 1-D"):
        fit_kgamma(GOOD.reshape(20, 10), method)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_guard_non_finite(method, bad):
    x = GOOD.copy()
    x[3] = bad
    with pytest.raises(InvalidInputError, match="NaN or inf"):
        fit_kgamma(x, method)


@pytest.mark.parametrize("method", METHODS)
def test_guard_too_few_values(method):
    with pytest.raises(FitError, match="at least 3 values"):
        fit_kgamma([1.0, 2.0], method)


@pytest.mark.parametrize("method", METHODS)
def test_guard_zero_variance(method):
    with pytest.raises(FitError, match="zero variance"):
        fit_kgamma(np.full(100, 2.0), method)


@pytest.mark.parametrize("method", METHODS)
def test_guard_loc_not_below_min(method):
    with pytest.raises(FitError, match=r"loc=.* must be below min\(x\)="):
        fit_kgamma(GOOD, method, loc=GOOD.min())


@pytest.mark.parametrize("method", METHODS)
def test_guard_small_sample_warns(method):
    with pytest.warns(SmallSampleWarning, match="error bars unreliable"):
        fit_kgamma(GOOD[:30], method)


def test_guard_non_numeric():
    with pytest.raises(InvalidInputError, match="array of numbers"):
        fit_moments(["a", "b", "c"])


def test_guard_bad_method():
    with pytest.raises(InvalidInputError, match="method must be one of"):
        fit_kgamma(GOOD, "bayes")


def test_guard_moments_needs_loc():
    with pytest.raises(InvalidInputError, match="needs a known loc"):
        fit_moments(GOOD, loc=None)


def test_guard_bad_errors_and_n_boot():
    with pytest.raises(InvalidInputError, match="errors must be 'asymptotic' or 'bootstrap'"):
        fit_mle(GOOD, errors="jackknife")
    with pytest.raises(InvalidInputError, match="n_boot must be an int >= 10"):
        fit_moments(GOOD, errors="bootstrap", n_boot=3)


def test_guard_bad_loc_type():
    with pytest.raises(InvalidInputError, match="loc must be a finite real"):
        fit_mle(GOOD, loc="zero")


def test_guard_lsq_bins():
    with pytest.raises(InvalidInputError, match="bad bins"):
        fit_lsq(GOOD, bins="many")
    with pytest.raises(FitError, match="too few for 3 parameters"):
        fit_lsq(GOOD, loc=None, bins=4)


def test_guard_mle_free_loc_k_below_one():
    x = KGamma(0.5, 1.0).rvs(1000, rng=20)
    with pytest.raises(FitError, match="3-parameter MLE does not exist"):
        fit_mle(x, loc=None)


def test_guard_mle_free_loc_not_identifiable():
    x = -KGamma(5.0, 1.0).rvs(1000, rng=21)              # left-skewed: no finite loc
    with pytest.raises(FitError, match="loc is not identifiable"):
        fit_mle(x, loc=None)


# --------------------------------------------------------------------------- MCMC
def test_ess_iid_close_to_n():
    n = 20_000
    x = np.random.default_rng(30).standard_normal(n)
    assert ess(x) == pytest.approx(n, rel=0.10)
    assert autocorr_time(x) == pytest.approx(1.0, rel=0.10)


def test_autocorr_time_ar1():
    phi = 0.9
    x = ar1(phi, 200_000, seed=31)[0]
    assert autocorr_time(x) == pytest.approx((1 + phi) / (1 - phi), rel=0.10)


def _tau_full_fft(x):
    """The integrated autocorrelation time from every lag at once (the textbook route): the
    reference the staged computation in ``stats.mcmc`` must equal."""
    x = np.atleast_2d(x)
    m, n = x.shape
    d = x - x.mean(axis=1, keepdims=True)
    nfft = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(d, n=nfft, axis=1)
    acov = np.fft.irfft(f.real**2 + f.imag**2, n=nfft, axis=1)[:, :n] / n
    if m == 1:
        rho = acov[0] / acov[0, 0]
    else:
        w = x.var(axis=1, ddof=1).mean()
        rho = 1.0 - (w - acov.mean(axis=0)) / ((n - 1) / n * w + x.mean(axis=1).var(ddof=1))
    pairs = rho[: 2 * (n // 2)].reshape(-1, 2).sum(axis=1)
    stop = np.flatnonzero(pairs <= 0)
    pairs = np.minimum.accumulate(pairs[: stop[0] if stop.size else pairs.size])
    return max(-1.0 + 2.0 * pairs.sum(), 1.0 / math.log10(m * n))


@pytest.mark.parametrize("phi, chains, n", [(0.0, 1, 5000), (0.0, 3, 3000), (0.7, 2, 4000),
                                            (0.995, 1, 20000), (0.999, 2, 3000), (0.9, 1, 5)])
def test_staged_lags_give_the_full_fft_tau(phi, chains, n):
    """Few lags by direct products, then all by FFT when Geyer's sequence runs on: the same tau
    as from every lag at once, for short (iid), medium and long correlations (beyond the 128
    direct lags) and a chain shorter than the first stage."""
    rng = np.random.default_rng(3)
    x = lfilter([1.0], [1.0, -phi], rng.standard_normal((chains, n)), axis=1)
    assert autocorr_time(x) == pytest.approx(_tau_full_fft(x), rel=1e-12)


def test_ess_multichain_iid():
    chains, n = 4, 5000
    x = np.random.default_rng(32).standard_normal((chains, n))
    assert ess(x) == pytest.approx(chains * n, rel=0.10)


def test_split_rhat():
    rng = np.random.default_rng(33)
    iid = rng.standard_normal((4, 2000))
    assert abs(split_rhat(iid) - 1.0) < 0.01
    assert split_rhat(iid[0]) < 1.01
    shifted = iid + np.arange(4)[:, None]                 # chain means 0, 1, 2, 3 (sd 1)
    assert split_rhat(shifted) > 1.1


def test_mcse_mean_ar1_matches_spread_of_means():
    reps, n = 200, 5000
    chains = ar1(0.9, n, chains=reps, seed=34)
    emp = chains.mean(axis=1).std(ddof=1)                 # relative sd ~ 1/sqrt(2*199) = 5%
    est = np.mean([mcse(c) for c in chains])
    assert est == pytest.approx(emp, rel=0.20)


def test_mcse_var_iid_normal():
    n = 20_000
    x = np.random.default_rng(35).standard_normal(n)
    assert mcse(x, "var") == pytest.approx(math.sqrt(2.0 / n), rel=0.10)   # sd of s^2 for N(0,1)


def test_thin_by_tau():
    x = ar1(0.9, 20_000, seed=36)[0]
    step = math.ceil(autocorr_time(x))
    t = thin_by_tau(x)
    assert t.shape == (math.ceil(x.size / step),) and t[1] == x[step]
    assert thin_by_tau(np.stack([x, x[::-1]])).shape[0] == 2


@pytest.mark.parametrize("fn", [autocorr_time, ess, mcse, split_rhat, thin_by_tau])
def test_mcmc_guards(fn):
    with pytest.raises(InvalidInputError, match=r"shape \(n,\) or \(chains >= 1, n\)"):
        fn(np.zeros((2, 2, 5)))
    with pytest.raises(InvalidInputError, match="NaN or inf"):
        fn([1.0, 2.0, np.nan, 4.0, 5.0])
    with pytest.raises(InvalidInputError, match="at least 4 draws"):
        fn([1.0, 2.0, 3.0])
    with pytest.raises(InvalidInputError, match="chain has zero variance; ESS undefined"):
        fn(np.ones(100))
    with pytest.raises(InvalidInputError, match="chain has zero variance; ESS undefined"):
        fn(np.stack([np.arange(10.0), np.ones(10)]))


def test_mcse_bad_stat():
    with pytest.raises(InvalidInputError, match="stat must be 'mean' or 'var'"):
        mcse(np.arange(10.0), "median")


def test_no_warnings_on_clean_fit():
    x = KGamma(2.0, 1.0).rvs(500, rng=37)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for m in METHODS:
            fit = fit_kgamma(x, m)        # any warning raises here
            assert np.isfinite(fit.k) and np.isfinite(fit.k_err)


def test_weighted_line_with_a_zero_variance_point_is_a_fit_error():
    """A class whose values are all equal (variance ~0) makes the normal equations singular to
    machine precision: a FitError, not numpy's LinAlgError or a line through that point only."""
    from ensembles.errors import FitError
    from ensembles.stats import linear_fit
    x = np.array([4.0, 5.0, 6.0, 7.0])
    y = np.array([1.0, 2.1, 2.9, 4.2])
    with pytest.raises(FitError, match="singular"):
        linear_fit(x, y, np.array([1e-12, 0.1, 0.1, 0.1]))
    # unequal errors: the weighted least-squares line by its closed form (weights 1/e^2), which
    # an unweighted fit (slope 1.04) or weights on the wrong point (0.997, 1.045) would miss
    e = np.array([0.1, 0.1, 0.2, 0.1])
    w = 1.0 / e ** 2
    xm, ym = np.sum(w * x) / w.sum(), np.sum(w * y) / w.sum()
    slope = np.sum(w * (x - xm) * (y - ym)) / np.sum(w * (x - xm) ** 2)
    line = linear_fit(x, y, e)
    assert line.slope == pytest.approx(slope, rel=1e-9)
    assert line.intercept == pytest.approx(ym - slope * xm, rel=1e-9)


def test_chain_diagnostics_refuse_zero_chains():
    """(0, n) arrays gave an UnboundLocalError (ess) or NaN with warnings (split_rhat)."""
    for f in (ess, split_rhat, autocorr_time):
        with pytest.raises(InvalidInputError, match="chains >= 1"):
            f(np.empty((0, 100)))


def test_between_chain_batches_must_be_an_integer():
    from ensembles.stats.mcmc import mcse_between_chains
    x = np.random.default_rng(0).standard_normal((2, 100))
    for batches in ("a", None, float("nan"), 1.5, True, 0):
        with pytest.raises(InvalidInputError, match="batches must be an integer"):
            mcse_between_chains(x, batches=batches)


def test_law_checks_cannot_be_passed_by_a_stuck_chain():
    """tests/stat_checks gave an infinite error when one chain was constant beside a moving one,
    so any expected value passed; now a stuck chain of a continuous quantity fails outright and a
    constant indicator gets a finite error."""
    from stat_checks import assert_mean, assert_same_law, chain_mean_se
    rng = np.random.default_rng(0)
    moving = rng.random(500)
    with pytest.raises(AssertionError):
        assert_mean(np.r_[np.zeros(500), moving], 42.0, chains=2)
    tail = np.r_[np.zeros(500), (rng.random(500) < 0.5).astype(float)]   # one chain never in it
    assert np.isfinite(chain_mean_se(tail, 2)[1])
    with pytest.raises(AssertionError, match="chain 0 never moved"):
        assert_same_law(np.r_[np.full(500, 0.5), moving], rng.random(5000), chains=2)
    assert_same_law(rng.random(1000), rng.random(5000), chains=2)       # a right sampler passes


def test_variance_mcse_names_constant_squared_deviations():
    """A chain of +-1 is not constant, but its squared deviations are: the error said 'chain 0
    is constant'."""
    with pytest.raises(InvalidInputError, match="squared deviations from the mean are constant"):
        mcse(np.tile([1.0, -1.0], 50), "var")


@pytest.mark.parametrize("fit, rel", [(fit_moments, 1e-9), (fit_mle, 1e-9), (fit_lsq, 1e-6)])
def test_fits_are_scale_equivariant_and_refuse_unrepresentable_scales(fit, rel):
    """k is the same and theta, its error, scale with the data from 1e-120 to 1e120 (the
    moments fit's errors used x^4 and overflowed from ~1e77); beyond 1e140 a typed refusal.
    Least squares stops at curve_fit's tolerance (1e-8 on the step), and its histogram's edges
    move by round-off with the scale, so it agrees to 1e-6 (1.5e-9 seen on k)."""
    x = np.random.default_rng(5).gamma(2.0, 1.0, 400)
    ref = fit(x, 0.0)
    for c in (1e-120, 1e120):
        got = fit(x * c, 0.0)
        assert got.k == pytest.approx(ref.k, rel=rel)
        assert got.theta / c == pytest.approx(ref.theta, rel=rel)
        assert got.theta_err / c == pytest.approx(ref.theta_err, rel=rel)
        assert got.k_err == pytest.approx(ref.k_err, rel=rel)
    for c in (1e-300, 1e200):
        with pytest.raises(InvalidInputError, match="magnitude"):
            fit(x * c, 0.0)
    with pytest.raises(InvalidInputError, match="magnitude"):      # x fine, x - loc too large
        fit(x * 1e130, -1e160)
