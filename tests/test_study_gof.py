"""KS against laws fitted to the same data (studies.gof): the refitting parametric bootstrap gives
calibrated p-values where the plain KS p-value is far too high, and rejects a wrong law."""
import numpy as np
import pytest
from scipy import stats

from ensembles.errors import InvalidInputError
from studies import gof


def test_refitted_p_values_are_calibrated_and_the_plain_ones_are_not():
    rng = np.random.default_rng(11)
    refit, plain = [], []
    for i in range(150):
        x = rng.gamma(3.0, 2.0, 400) + 1.0
        refit.append(gof.kgamma_ks(x, 1.0, n_boot=60, seed=i)["p"])
        k, theta = (x - 1.0).mean() ** 2 / x.var(ddof=1), x.var(ddof=1) / (x - 1.0).mean()
        plain.append(stats.kstest(x, stats.gamma(k, loc=1.0, scale=theta).cdf).pvalue)
    refit, plain = np.array(refit), np.array(plain)
    # under the null P(p < 0.2) = 0.2 (binomial sd 0.033 for 150 sets); plain KS: ~0.01
    assert 0.1 < np.mean(refit < 0.2) < 0.3 and np.mean(plain < 0.2) < 0.05


def test_a_wrong_law_is_rejected():
    x = np.random.default_rng(2).lognormal(0.0, 0.6, 2000)
    r = gof.kgamma_ks(x, 0.0, seed=1)
    assert r["p"] == pytest.approx(1 / 201) and r["n_boot"] == 200     # none of 200 as far
    again = gof.kgamma_ks(x, 0.0, seed=1)
    assert again == r                                                   # fixed seed


def test_mixture_calibrated_and_a_wrong_mixture_rejected():
    rng = np.random.default_rng(5)
    lab = np.repeat([1, 2, 3], [300, 400, 200])
    ps = []
    for i in range(40):
        x = np.concatenate([rng.gamma(k, 1.0, n) for k, n in ((2, 300), (3, 400), (5, 200))]) + 0.5
        ps.append(gof.kgamma_mixture_ks(x, lab, 0.5, n_boot=40, seed=i)["p"])
    assert 0.05 < np.mean(np.array(ps) < 0.3) < 0.6
    # each class a two-component mixture of its own: the class fits cannot describe it
    x = np.concatenate([np.r_[rng.gamma(1.0, 0.3, n // 2), rng.gamma(30.0, 0.3, n - n // 2)]
                        for n in (300, 400, 200)]) + 0.5
    assert gof.kgamma_mixture_ks(x, lab, 0.5, seed=0)["p"] < 0.01


def test_distance_by_hand_and_bad_input():
    x = np.array([0.5])
    assert gof.ks_distance(x, np.array([0.3])) == pytest.approx(0.7)
    with pytest.raises(InvalidInputError, match="n_boot must be an int >= 20"):
        gof.kgamma_ks(np.arange(1.0, 50.0), 0.0, n_boot=5)
    with pytest.raises(InvalidInputError, match="above the location"):
        gof.kgamma_ks(np.arange(1.0, 50.0), 2.0)
