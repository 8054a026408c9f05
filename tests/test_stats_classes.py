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
