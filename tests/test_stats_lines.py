"""Weighted lines and means (ensembles.stats.lines): chi^2/dof reported, errors Birge-scaled when
the points scatter beyond their errors, effective variance with errors in x, bad input."""
import numpy as np
import pytest

from ensembles.errors import FitError, InvalidInputError
from ensembles.stats import birge_ratio, linear_fit, weighted_mean


def test_weighted_mean_by_hand_and_its_birge_scaling():
    m = weighted_mean([0.0, 2.0], [0.1, 0.1])
    # chi^2 = 2 (1 / 0.1)^2 = 200 for 1 dof: the weights' error 0.1/sqrt(2) times sqrt(200) = 1
    assert (m.value, m.chi2, m.dof) == (pytest.approx(1.0), pytest.approx(200.0), 1)
    assert m.birge == pytest.approx(np.sqrt(200.0)) and m.err == pytest.approx(1.0)
    value, err = m                                         # unpacks as (value, error)
    assert (value, err) == (m.value, m.err)
    calm = weighted_mean([1.0, 1.1, 0.9], [1.0, 1.0, 2.0])  # chi^2/dof < 1: the weights' error
    w = np.array([1.0, 1.0, 0.25])
    assert calm.birge == 1.0 and calm.err == pytest.approx(1.0 / np.sqrt(w.sum()))
    assert calm.value == pytest.approx(np.sum(w * [1.0, 1.1, 0.9]) / w.sum())


def test_birge_ratio_edges():
    assert birge_ratio(8.0, 2) == pytest.approx(2.0) and birge_ratio(1.0, 4) == 1.0
    assert birge_ratio(3.0, 0) == 1.0 and birge_ratio(None, 3) == 1.0


def test_understated_errors_are_scaled_to_the_scatter():
    """Points scattered by 1 with claimed errors 0.1: unscaled pulls would spread ~10x; the
    Birge-scaled errors give pulls of unit spread, and equal the unweighted fit's errors."""
    rng = np.random.default_rng(4)
    x = np.linspace(0.0, 9.0, 10)
    pulls, means = [], []
    for _ in range(400):
        y = 0.5 * x + 2.0 + rng.normal(0.0, 1.0, x.size)
        f = linear_fit(x, y, np.full(x.size, 0.1))
        pulls.append((f.slope - 0.5) / f.slope_err)
        v = rng.normal(3.0, 1.0, 6)
        m = weighted_mean(v, np.full(6, 0.1))
        means.append((m.value - 3.0) / m.err)
    assert 0.85 < np.std(pulls) < 1.35 and 0.85 < np.std(means) < 1.5   # t-distributed: a bit > 1
    y = 0.5 * x + 2.0 + rng.normal(0.0, 1.0, x.size)
    f, ols = linear_fit(x, y, np.full(x.size, 0.1)), linear_fit(x, y)
    assert f.dof == 8 and f.birge > 1 and f.chi2 == pytest.approx(100 * np.sum((y - ols(x)) ** 2))
    assert np.allclose(f.cov, ols.cov) and f.as_dict()["chi2"] == f.chi2


def test_honest_errors_are_left_alone():
    x = np.arange(6.0)
    y = 2.0 * x + np.array([0.01, -0.01, 0.0, 0.01, -0.01, 0.0])
    f = linear_fit(x, y, np.full(6, 1.0))
    assert f.birge == 1.0 and f.chi2 < 1e-3
    a = np.stack([x, np.ones(6)], axis=1)
    assert np.allclose(f.cov, np.linalg.inv(a.T @ a))       # the weights' covariance, unscaled


def test_effective_variance_with_errors_in_x():
    rng = np.random.default_rng(7)
    xt = np.linspace(-3.0, 3.0, 12)           # spread of x >> its errors: no attenuation to speak of
    sx, sy = np.full(12, 0.05), np.full(12, 0.05)
    pulls = []
    for _ in range(300):
        x, y = xt + rng.normal(0, 0.05, 12), 3.0 * xt + 1.0 + rng.normal(0, 0.05, 12)
        f = linear_fit(x, y, sy, xerr=sx)
        pulls.append((f.slope - 3.0) / f.slope_err)
    assert abs(np.mean(pulls)) < 0.2 and 0.8 < np.std(pulls) < 1.3
    # errors in x weigh 9x (slope^2) those in y: without xerr the chi^2 would be ~10x too large
    x, y = xt + rng.normal(0, 0.05, 12), 3.0 * xt + 1.0 + rng.normal(0, 0.05, 12)
    assert linear_fit(x, y, sy, xerr=sx).chi2 < 0.3 * linear_fit(x, y, sy).chi2


def test_bad_input_is_a_clear_error():
    with pytest.raises(InvalidInputError, match="yerr must be finite and > 0"):
        linear_fit([0.0, 1.0, 2.0], [0.0, 1.0, 2.0], [1.0, 0.0, 1.0])
    with pytest.raises(InvalidInputError, match="xerr needs yerr"):
        linear_fit([0.0, 1.0, 2.0], [0.0, 1.0, 2.0], xerr=[0.1, 0.1, 0.1])
    with pytest.raises(InvalidInputError, match="y must be a 1D array of shape"):
        linear_fit([0.0, 1.0, 2.0], [0.0, 1.0])
    with pytest.raises(InvalidInputError, match="x must be finite"):
        linear_fit([0.0, np.nan, 2.0], [0.0, 1.0, 2.0])
    with pytest.raises(FitError, match="2 distinct x"):
        linear_fit([1.0, 1.0, 1.0], [0.0, 1.0, 2.0], [1.0, 1.0, 1.0])
    with pytest.raises(InvalidInputError, match="errors must be finite and > 0"):
        weighted_mean([1.0, 2.0], [1.0, -1.0])
    with pytest.raises(FitError, match="at least one value"):
        weighted_mean([], [])
