"""Per-class k-gamma fits and the linear law k(s) on synthetic Voronoi-like data."""
import numpy as np
import pytest

from ensembles.errors import InvalidInputError
from ensembles.stats import KGamma, fit_by_class


def synthetic(rng, slope=2.9, intercept=-19.0, chi=0.0085, v_min=0.1, sizes=None):
    sizes = sizes or {12: 600, 13: 1500, 14: 2500, 15: 2000, 16: 900, 17: 20}
    s, v = [], []
    for face, n in sizes.items():
        k = slope * face + intercept
        v.append(KGamma(k, chi, k * v_min).rvs(n, rng))
        s.append(np.full(n, face))
    return np.concatenate(v), np.concatenate(s)


def test_line_and_chi_recovered_with_self_consistent_location():
    v, s = synthetic(np.random.default_rng(1))
    fits = fit_by_class(v, s, methods=("moments", "mle"), min_count=50, loc_per_unit_k=0.1)
    assert 17 not in fits.fits["moments"] and fits.counts[17] == 20     # reported, not fitted
    line = fits.line("moments")
    assert abs(line.slope - 2.9) < 5 * line.slope_err
    assert abs(line.intercept + 19.0) < 5 * line.intercept_err
    chi, chi_err = fits.weighted_theta("moments")
    assert abs(chi - 0.0085) < 5 * chi_err
    rows = fits.as_rows()
    assert {r["class"] for r in rows} == {12, 13, 14, 15, 16, 17}


def test_fixed_location_and_bad_input():
    rng = np.random.default_rng(2)
    p = np.concatenate([KGamma(0.63 * z - 0.5, 0.0036).rvs(3000, rng) for z in (4, 5, 6, 7)])
    z = np.repeat([4, 5, 6, 7], 3000)
    fits = fit_by_class(p, z, methods=("moments",), min_count=100)
    line = fits.line()
    assert abs(line.slope - 0.63) < 5 * line.slope_err
    with pytest.raises(InvalidInputError, match="NaN"):
        fit_by_class(np.r_[p[:-1], np.nan], z)
    with pytest.raises(InvalidInputError, match="one length"):
        fit_by_class(p, z[:-1])


def test_class_labels_must_be_integers_never_merged():
    """Labels 4.2 and 4.7 would both become class 4 (one class of 100 where there are two):
    refused, as are strings, NaN and bools; whole floats are classes; a bare method name and a
    non-integer min_count are refused."""
    rng = np.random.default_rng(0)
    v = np.r_[rng.gamma(5, 1, 100), rng.gamma(20, 1, 100)]
    for labels in (np.r_[np.full(100, 4.2), np.full(100, 4.7)], np.array(["a"] * 200),
                   np.r_[np.full(100, np.nan), np.full(100, 4.0)], np.ones(200, bool)):
        with pytest.raises(InvalidInputError, match="integer labels"):
            fit_by_class(v, labels, methods=("moments",))
    whole = fit_by_class(v, np.r_[np.full(100, 4.0), np.full(100, 5.0)], methods=("moments",))
    assert whole.counts == {4: 100, 5: 100}
    ints = np.r_[np.full(100, 4), np.full(100, 5)]
    with pytest.raises(InvalidInputError, match="sequence of method names"):
        fit_by_class(v, ints, methods="mle")
    for bad in ("50", 2, 50.5, True):
        with pytest.raises(InvalidInputError, match="min_count"):
            fit_by_class(v, ints, min_count=bad)


def test_asking_for_a_method_that_was_not_fitted():
    rng = np.random.default_rng(1)
    cf = fit_by_class(rng.gamma(5, 1, 200), np.r_[np.full(100, 4), np.full(100, 5)],
                      methods=("moments",))
    for call in (lambda: cf.line("mle"), lambda: cf.weighted_theta("foo")):
        with pytest.raises(InvalidInputError, match="refit with methods"):
            call()


def test_line_between_takes_only_those_classes():
    """``line(between=(lo, hi))`` is the weighted line through the fitted classes lo..hi, and a
    law that bends outside them does not move it; bad ranges are typed errors."""
    from ensembles.errors import FitError
    from ensembles.stats.lines import linear_fit
    rng = np.random.default_rng(3)
    v, s = synthetic(rng, sizes={11: 3000, 12: 3000, 13: 3000, 14: 3000, 15: 3000, 16: 3000})
    bent = v.copy()                                   # class 11 off the line: k 40, not 12.9
    bent[s == 11] = KGamma(40.0, 0.0085, 40.0 * 0.1).rvs(int((s == 11).sum()), rng)
    fits = fit_by_class(bent, s, methods=("moments",), min_count=50, loc_per_unit_k=0.1)
    x, k, e = fits.column("moments", "k")
    keep = (x >= 12) & (x <= 15)
    ref = linear_fit(x[keep], k[keep], e[keep])
    mid = fits.line("moments", between=(12, 15))
    assert (mid.slope, mid.slope_err, mid.chi2) == (ref.slope, ref.slope_err, ref.chi2)
    assert abs(mid.slope - 2.9) < 5 * mid.slope_err                 # the bent class 11 left out
    full = fits.line("moments")                       # through class 11 too: off, and it says so
    assert full.chi2 / full.dof > 50 and abs(full.slope - mid.slope) > 1
    with pytest.raises(FitError, match="only 1 fitted class"):
        fits.line("moments", between=(16, 20))
    with pytest.raises(InvalidInputError, match="lo must not exceed hi"):
        fits.line("moments", between=(15, 12))
    with pytest.raises(InvalidInputError, match="pair"):
        fits.line("moments", between=12)
