"""Joint entropy and equation of state against hand-computed values (the paper's M_v, B, M_f, D)."""
import math

import numpy as np
import pytest

from ensembles.errors import FitError, InvalidInputError
from ensembles.joint import (LineFit, bootstrap, class_means, compose_kv_of_z, entropy_per_grain,
                             entropy_slope, eos_alpha_inv, eos_exponent, joint_counts, linear_fit,
                             reference_length, reference_pressure)

M_V, B, M_F, D = 0.87, 27.0, 0.63, 0.5


def test_paper_eos_prefactor_and_exponent():
    # by hand: M_v/M_f = 0.87/0.63 = 1.380952..., e^0.380952 = 1.463678...
    assert eos_exponent(M_V, M_F) == pytest.approx(1.3809524, rel=1e-7)
    lam, p0 = 0.301, 1.0
    assert eos_alpha_inv(lam ** 3, M_V, M_F, lam, p0) == pytest.approx(1.463678, rel=1e-6)
    # chi doubled: alpha^-1 grows by 2^1.380952 = 2.604402
    r = eos_alpha_inv(2 * lam ** 3, M_V, M_F, lam, p0) / eos_alpha_inv(lam ** 3, M_V, M_F, lam, p0)
    assert r == pytest.approx(2.604402, rel=1e-6)


def test_entropy_eq12_by_hand_and_slope_is_eq13():
    chi, ainv, lam, p0 = 0.0085, 0.0036, 0.301, 0.002
    z = 4.5
    sv = 1 + math.log(chi / lam ** 3)
    sf = 1 + math.log(ainv / p0)
    expected = (-M_V * z + B) * sv + (M_F * z - D) * sf
    assert entropy_per_grain(z, chi, ainv, M_V, B, M_F, D, lam, p0) == pytest.approx(expected, rel=1e-12)
    h = 1e-4
    num = (entropy_per_grain(z + h, chi, ainv, M_V, B, M_F, D, lam, p0)
           - entropy_per_grain(z - h, chi, ainv, M_V, B, M_F, D, lam, p0)) / (2 * h)
    assert entropy_slope(chi, ainv, M_V, M_F, lam, p0) == pytest.approx(num, rel=1e-8)


def test_eos_is_the_entropy_maximum_condition():
    lam, p0 = 0.301, 3e-3
    for chi in (1e-3, 8.5e-3, 3e-2):
        ainv = eos_alpha_inv(chi, M_V, M_F, lam, p0)
        assert entropy_slope(chi, ainv, M_V, M_F, lam, p0) == pytest.approx(0, abs=1e-12)


def test_reference_scales():
    assert reference_length(1.0) == pytest.approx(math.e ** (1 / 3))
    assert reference_pressure(2.0) == pytest.approx(2 * math.e)
    with pytest.raises(InvalidInputError, match="chi_rcp"):
        reference_length(-1)
    with pytest.raises(InvalidInputError, match="chi must be finite and > 0"):
        entropy_per_grain(4, 0.0, 1.0, M_V, B, M_F, D, 0.3, 1.0)


def test_composition_reproduces_paper_mv_and_b():
    kv = LineFit(2.9, -19.0, np.diag([0.1 ** 2, 2.0 ** 2]), 10, True)
    sz = LineFit(-0.30, 15.9, np.diag([0.01 ** 2, 0.9 ** 2]), 8, True)
    m_v, b, cov = compose_kv_of_z(kv, sz)
    assert m_v == pytest.approx(0.87)
    assert b == pytest.approx(2.9 * 15.9 - 19.0)
    # by hand: var(M_v) = a_s^2 var(a_v) + a_v^2 var(a_s) = 0.09*0.01 + 8.41*1e-4
    assert cov[0, 0] == pytest.approx(0.09 * 0.01 + 8.41 * 1e-4)


def test_linear_fit_recovers_line_and_errors():
    rng = np.random.default_rng(1)
    x = np.linspace(0, 10, 50)
    slopes = []
    for _ in range(200):
        y = 2.0 * x - 3.0 + rng.normal(0, 0.5, x.size)
        f = linear_fit(x, y, np.full(x.size, 0.5))
        slopes.append((f.slope - 2.0) / f.slope_err)
    slopes = np.array(slopes)
    assert abs(slopes.mean()) < 5 / np.sqrt(200) and 0.8 < slopes.std() < 1.2
    with pytest.raises(FitError, match="2 distinct"):
        linear_fit([1.0, 1.0], [1.0, 2.0], [1.0, 1.0])


def test_linear_fit_lives_in_stats_and_stays_importable_from_joint():
    """stats may not import joint (the pipeline), so the line fit's home is ensembles.stats.lines."""
    from ensembles import stats
    from ensembles.joint import link
    assert linear_fit is stats.linear_fit is link.linear_fit and LineFit is stats.LineFit


def test_class_means_and_joint_counts():
    keys, means, sem, counts = class_means([1.0, 3.0, 5.0, 7.0, 9.0], [4, 4, 5, 5, 6], min_count=2)
    assert keys.tolist() == [4, 5] and means.tolist() == [2.0, 6.0] and counts.tolist() == [2, 2]
    assert sem[0] == pytest.approx(np.std([1.0, 3.0], ddof=1) / np.sqrt(2))
    sv, zv, table = joint_counts([14, 14, 15], [4, 5, 5])
    assert table.tolist() == [[1, 1], [0, 1]]


def test_bootstrap_is_reproducible_with_a_seed():
    x = np.arange(100.0)
    a = bootstrap(np.mean, [x], 50, seed=3)
    b = bootstrap(np.mean, [x], 50, seed=3)
    assert np.array_equal(a, b) and not np.array_equal(a, bootstrap(np.mean, [x], 50, seed=4))
    assert abs(a.std() - x.std() / 10) < 0.5 * x.std() / 10


@pytest.mark.parametrize("bad", [0, -3, 2.5, True])
def test_bootstrap_rejects_a_bad_number_of_replicates(bad):
    with pytest.raises(InvalidInputError, match="n_boot must be an int >= 1"):
        bootstrap(np.mean, [np.arange(10.0)], bad)


def test_eos_and_entropy_refuse_what_gave_nan_or_inf():
    """Lambda <= 0 gave NaN or inf, a NaN slope or z NaN, a steep exponent a math OverflowError, an
    array or None slope a raw ValueError / TypeError."""
    cases = [(lambda: eos_alpha_inv(0.1, 1.0, 2.0, -1.0, 1.0), "Lambda must be finite and > 0"),
             (lambda: eos_alpha_inv(0.1, 1.0, 2.0, 0.0, 1.0), "Lambda must be finite and > 0"),
             (lambda: eos_exponent(1.0, float("nan")), "M_f must be a finite non-zero"),
             (lambda: eos_exponent(1.0, 0), "M_f must be a finite non-zero"),
             (lambda: eos_exponent(1.0, np.array([1.0, 2.0])), "M_f must be one finite number"),
             (lambda: eos_alpha_inv(0.1, 1000.0, 1.0, 1.0, 1.0), "overflows"),
             (lambda: entropy_per_grain(float("nan"), 0.1, 0.1, 1, 2, 1, 2, 1, 1), "z must be finite"),
             (lambda: entropy_slope(0.1, 0.1, 1, None, 1, 1), "M_f must be one finite number")]
    for call, match in cases:
        with pytest.raises(InvalidInputError, match=match):
            call()
    chi = np.array([0.05, 0.1])
    np.testing.assert_allclose(eos_alpha_inv(chi, 1.0, 2.0, 1.0, 1.0),
                               [eos_alpha_inv(c, 1.0, 2.0, 1.0, 1.0) for c in chi])


def test_link_helpers_refuse_bad_input_and_one_member_classes_have_no_error():
    """A one-member class's standard error was 0 (infinite weight in a line fit): now NaN;
    mismatched lengths, a NaN value, a tuple for a LineFit and empty bootstrap input failed raw
    or gave NaN replicates."""
    keys, means, sem, counts = class_means([1.0, 2.0, 3.0], [4, 4, 5])
    assert counts.tolist() == [2, 1] and np.isfinite(sem[0]) and np.isnan(sem[1])
    line = linear_fit([1.0, 2.0, 3.0], [1.0, 2.1, 2.9], [0.1, 0.1, 0.1])
    for call, match in ((lambda: class_means([1.0, np.nan, 3.0], [1, 1, 2]), "NaN"),
                        (lambda: class_means([[1.0, 2.0]], [[1, 2]]), "1D of one length"),
                        (lambda: joint_counts([1, 2, 3], [1, 2]), "1D of one length"),
                        (lambda: compose_kv_of_z((1, 2), line), "kv_of_s must be a LineFit"),
                        (lambda: compose_kv_of_z(line, (3, 4)), "s_of_z must be a LineFit"),
                        (lambda: bootstrap(np.mean, [], 10), "non-empty arrays"),
                        (lambda: bootstrap(np.mean, [np.array([])], 10), "non-empty arrays")):
        with pytest.raises(InvalidInputError, match=match):
            call()
