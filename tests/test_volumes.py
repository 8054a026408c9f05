"""Tests of ensembles.volumes: Aste and Di Matteo's elementary cells (paper section 2, Eqs. 1-3).

Exact theory checked here: canonical excess volumes are iid exponential (mean chi) and a Voronoi
cell of k_v cells is k-gamma with location k_v v_min; microcanonical marginals are Beta laws
(v'_i / E ~ Beta(1, C - 1), k cells ~ Beta(k, C - k)) that converge to the canonical ones as C
grows (sup CDF distance -> 0.2306 / C); two classes of fixed total volume are independent flat
Dirichlets. Tolerances: 5 standard errors (MCSE from the multi-chain ESS for hit-and-run) and
KS p-values against the two-sided 5 sigma level. Seeds are fixed.
"""
import dataclasses
import math
import warnings

import numpy as np
import pytest
from scipy import stats

from ensembles.errors import InvalidInputError
from ensembles.stats import KGamma
from ensembles.volumes import (CellSamples, ConstrainedSimplex, InfeasibleConstraintsError,
                               PrecisionWarning, VoronoiCellModel, compactivity, entropy,
                               sample_canonical, sample_microcanonical)
from stat_checks import assert_mean, assert_same_law, chain_mean_se

P5 = 2 * stats.norm.sf(5.0)           # two-sided 5 sigma: 5.7e-7
LEVELS = (0.1, 0.25, 0.5, 0.75, 0.9)
CHI, V_MIN = 0.0146, 0.05             # paper scale (d = 1): chi/d^3 = 0.0146, k_v v_min ~ 0.7


def assert_law(values, dist, chains=1, what="law"):
    """Mean and P(X <= q_level) at the law's quantiles, within 5 MCSE (ESS-based)."""
    values = np.asarray(values, float)
    assert_mean(values, dist.mean(), chains=chains, what=f"{what} mean")
    for lev in LEVELS:
        assert_mean((values <= dist.ppf(lev)).astype(float), lev, chains=chains,
                    what=f"{what} P(<= q{lev})")


def assert_ks(values, cdf, what="law"):
    p = stats.kstest(values, cdf).pvalue
    assert p > P5, f"{what}: KS p = {p:.2e} < {P5:.1e} (5 sigma)"


def assert_var(values, var, mu4, what="variance"):
    """Sample variance of iid values against its exact value; se from the 4th central moment."""
    n = len(values)
    se = math.sqrt((mu4 - var ** 2) / n)
    got = np.var(values, ddof=1)
    assert abs(got - var) <= 5 * se, f"{what}: {got:.6g} vs {var:.6g} (5 se = {5 * se:.3g})"


# --------------------------------------------------------------------------- canonical
def test_canonical_excess_volumes_are_exponential():
    x = sample_canonical(50, CHI, V_MIN, 4000, rng=1)
    assert x.shape == (4000, 50) and x.min() > V_MIN
    t = ((x - V_MIN) / CHI).ravel()
    assert_mean(t, 1.0, what="v'/chi")
    assert_var(t, 1.0, 9.0, what="var v'/chi")            # Exp(1): mu4 = 9
    assert_ks(t, stats.expon.cdf, "v'/chi vs Exp(1)")
    e = sample_canonical(50, CHI, V_MIN, 4000, rng=1, excess=True)
    assert np.allclose(e + V_MIN, x, rtol=0, atol=1e-15)
    assert np.std(e.sum(axis=1)) > 0                       # canonical: the total fluctuates


@pytest.mark.parametrize("k, method", [(1, "auto"), (12, "cells"), (12, "gamma"), (0.5, "auto"),
                                       (14.3, "auto"), (40, "auto")])
def test_voronoi_canonical_volumes_are_kgamma(k, method):
    model = VoronoiCellModel({9: k}, CHI, V_MIN)
    dist = model.distribution(9)
    assert (dist.k, dist.theta, dist.loc) == (k, CHI, pytest.approx(k * V_MIN))
    n = 20000
    v = model.sample(np.full(n, 9), rng=7, method=method)
    assert v.shape == (n,) and v.min() > k * V_MIN
    se_mean = dist.std / math.sqrt(n)
    assert abs(v.mean() - dist.mean) <= 5 * se_mean
    assert_var(v, k * CHI ** 2, 3 * k * (k + 2) * CHI ** 4, what=f"var V (k={k})")
    assert_ks(v, KGamma(k, CHI, k * V_MIN).cdf, f"V vs KGamma(k={k})")


def test_voronoi_face_classes_and_dict_equals_callable():
    law = lambda s: 2.9 * s - 19.0                      # paper: k_v = 2.9 s - 19
    s = np.random.default_rng(3).integers(8, 17, size=(200, 100))
    fun = VoronoiCellModel(law, CHI, V_MIN)
    table = VoronoiCellModel({int(c): law(c) for c in range(8, 17)}, CHI, V_MIN)
    v = fun.sample(s, rng=5)
    assert v.shape == s.shape
    assert np.array_equal(v, table.sample(s, rng=5))
    assert np.allclose(fun.k_v(s), law(s))
    for c in (8, 12, 16):
        assert_ks(v[s == c], fun.distribution(c).cdf, f"class s={c}")
    assert fun.sample([], rng=1).shape == (0,)
    one = fun.sample(12, rng=1)                          # a class with one cell
    assert isinstance(one, float) and one > fun.k_v(12) * V_MIN
    assert fun.sample([12], rng=1, n=3).shape == (3, 1)


def test_voronoi_tiny_chi_keeps_precision():
    chi, k = 1e-8 * V_MIN, 40
    model = VoronoiCellModel({12: k}, chi, V_MIN)
    e = model.sample(np.full(20000, 12), rng=2, excess=True)
    assert_ks(e / chi, stats.gamma(k).cdf, "excess/chi vs Gamma(40)")
    v = model.sample(np.full(20000, 12), rng=2)
    assert v.min() > k * V_MIN
    assert np.allclose(v - k * V_MIN, e, rtol=0, atol=8 * np.spacing(k * V_MIN))
    x = sample_canonical(10, chi, V_MIN, 2000, rng=4, excess=True)
    assert_mean(x.ravel() / chi, 1.0, what="tiny chi: v'/chi")


@pytest.mark.parametrize("method, ks", [("cells", {8: 3, 9: 5, 10: 8}), ("gamma", {8: 2.5, 9: 5.5, 10: 7.25})])
def test_voronoi_microcanonical_is_dirichlet(method, ks):
    s = np.array([8, 9, 10, 10, 9, 8, 10])
    model = VoronoiCellModel(ks, CHI, V_MIN)
    v = model.sample(s, rng=11, n=20000, ensemble="microcanonical", method=method)
    k = np.array([ks[c] for c in s], float)
    K = k.sum()
    assert v.shape == (20000, 7)
    assert np.allclose(v.sum(axis=1), K * (V_MIN + CHI), rtol=1e-13)
    excess = model.sample(s, rng=11, n=20000, ensemble="microcanonical", method=method, excess=True)
    for i in (0, 1, 2):
        assert_ks(excess[:, i] / (K * CHI), stats.beta(k[i], K - k[i]).cdf, f"cell {i} / total")


# --------------------------------------------------------------------------- microcanonical, exact
@pytest.mark.parametrize("C, k", [(3, 2), (40, 10)])
def test_microcanonical_exact_marginals_are_beta(C, k):
    V_T = C * (V_MIN + CHI)
    v = sample_microcanonical(C, V_T, V_MIN, 20000, rng=C)
    assert np.allclose(v.sum(axis=1), V_T, rtol=1e-13) and v.min() > V_MIN
    E = V_T - C * V_MIN
    y = sample_microcanonical(C, V_T, V_MIN, 20000, rng=C, excess=True)
    assert_ks(y[:, 0] / E, stats.beta(1, C - 1).cdf, f"C={C}: one cell")
    assert_ks(y[:, :k].sum(axis=1) / E, stats.beta(k, C - k).cdf, f"C={C}: {k} cells")


def test_microcanonical_differs_from_canonical_at_small_C():
    C, n = 3, 40000
    t = sample_microcanonical(C, C * (V_MIN + CHI), V_MIN, n, rng=1, excess=True)[:, 0] / CHI
    assert stats.kstest(t, stats.expon.cdf).pvalue < P5           # not exponential
    _, var_b, _, kurt_b = stats.beta(1, C - 1).stats(moments="mvsk")
    var_micro = C ** 2 * var_b                                    # = (C - 1) / (C + 1)
    mu4 = (kurt_b + 3.0) * var_micro ** 2                         # central 4th moment of C B
    assert var_micro == pytest.approx((C - 1) / (C + 1))
    se = math.sqrt((mu4 - var_micro ** 2) / n)
    assert abs(np.var(t, ddof=1) - 1.0) > 5 * se                  # canonical Var = 1 excluded


def test_microcanonical_agrees_with_canonical_at_large_C():
    C, n = 400, 20000
    t = sample_microcanonical(C, C * (V_MIN + CHI), V_MIN, n, rng=2, excess=True)[:, 0] / CHI
    assert_ks(t, stats.expon.cdf, "C=400 vs Exp(1)")
    assert_var(t, 1.0, 9.0, what="C=400 var vs canonical")


def test_beta_marginal_converges_to_exponential_as_one_over_C():
    t = np.linspace(0.0, 20.0, 200001)
    dist = {}
    for C in (3, 30, 300, 3000):
        dist[C] = np.max(np.abs(stats.beta(1, C - 1).cdf(t / C) - stats.expon.cdf(t)))
    assert dist[3] > dist[30] > dist[300] > dist[3000]
    limit = math.exp(-(2 - math.sqrt(2))) * (math.sqrt(2) - 1)    # sup e^-t (t - t^2/2) = 0.2306
    assert 3000 * dist[3000] == pytest.approx(limit, rel=2e-3)


# --------------------------------------------------------------------------- hit-and-run
@pytest.mark.parametrize("C, k", [(3, 2), (200, 50)])
def test_hit_and_run_simplex_marginals_are_beta(C, k):
    cs = ConstrainedSimplex(C, C * (V_MIN + CHI), V_MIN)
    s = cs.sample(8000, seed=C, method="hit-and-run")
    assert isinstance(s, CellSamples) and s.method == "hit-and-run/exchange" and s.chains == 4
    assert np.allclose(s.volumes.sum(axis=1), cs.V_T, rtol=1e-12)
    f = s.excess / cs.E
    assert_law(f[:, 0], stats.beta(1, C - 1), s.chains, f"C={C} one cell")
    assert_law(f[:, -1], stats.beta(1, C - 1), s.chains, f"C={C} last cell")
    assert_law(f[:, :k].sum(axis=1), stats.beta(k, C - k), s.chains, f"C={C} {k} cells")
    t2 = (s.excess[:, 0] / (cs.E / C)) ** 2                      # E[t^2]: 2C/(C+1) vs canonical 2
    assert_mean(t2, 2 * C / (C + 1), chains=s.chains, what="E[t^2] microcanonical")
    _, se = chain_mean_se(t2, s.chains)
    if C == 3:
        assert abs(t2.mean() - 2.0) > 5 * se                     # differs from canonical
    else:
        assert_mean(t2, 2.0, chains=s.chains, what="E[t^2] canonical at large C")
        assert_law(s.excess[:, 0] / (cs.E / C), stats.expon(), s.chains, "C=200 v'/chi vs Exp(1)")


TWO_CLASSES = dict(C=17, labels=np.r_[np.zeros(5), np.ones(12)], excess={0: 100.0, 1: 1e-6})
WITH_FREE = dict(C=14, labels=np.r_[np.zeros(6), np.ones(8)], excess={0: 2.0}, free=1.0)
ONE_CELL = dict(C=9, labels=np.r_[0, np.ones(8)], excess={0: 0.3, 1: 1.7})


@pytest.mark.parametrize("case, moves", [(TWO_CLASSES, "exchange"), (TWO_CLASSES, "rounded"),
                                         (WITH_FREE, "exchange"), (ONE_CELL, "exchange")])
def test_hit_and_run_fixed_class_volumes_against_exact(case, moves):
    C, labels = case["C"], case["labels"]
    counts = {c: int((labels == c).sum()) for c in case["excess"]}
    volumes = {c: e + counts[c] * V_MIN for c, e in case["excess"].items()}
    V_T = C * V_MIN + sum(case["excess"].values()) + case.get("free", 0.0)
    cs = ConstrainedSimplex(C, V_T, V_MIN, classes=labels, class_volumes=volumes)
    assert cs.exact_available
    ref = cs.sample(40000, seed=1)                       # exact: independent flat Dirichlets
    s = cs.sample(8000, seed=2, method="hit-and-run", moves=moves)
    assert ref.method == "exact"
    for c, vol in volumes.items():
        assert np.allclose(s.volumes[:, labels == c].sum(axis=1), vol, rtol=1e-12)
        assert np.allclose(ref.volumes[:, labels == c].sum(axis=1), vol, rtol=1e-12)
    blocks = {**case["excess"], **({1: case["free"]} if "free" in case else {})}
    for c, e in blocks.items():
        idx = np.flatnonzero(labels == c)
        if len(idx) == 1:                                # a class of one cell: its volume is fixed
            assert np.allclose(s.excess[:, idx[0]], e, rtol=1e-12)
            continue
        assert_law(s.excess[:, idx[0]] / e, stats.beta(1, len(idx) - 1), s.chains, f"class {c} cell")
        assert_law(s.excess[:, idx[-1]] / e, stats.beta(1, len(idx) - 1), s.chains, f"class {c} last")
        assert_same_law(s.excess[:, idx[:2]].sum(axis=1), ref.excess[:, idx[:2]].sum(axis=1),
                        chains=s.chains, what=f"class {c} two cells")
    a, b = [np.flatnonzero(labels == c)[-1] for c in (0, 1)]
    ua = s.excess[:, a] - ref.excess[:, a].mean()
    ub = s.excess[:, b] - ref.excess[:, b].mean()
    assert_mean(ua * ub / (np.std(ua) * np.std(ub) + 1e-300), 0.0, chains=s.chains,
                what="classes independent (correlation)")


def test_hit_and_run_upper_bounds_against_rejection():
    C, v_max = 6, V_MIN + np.array([0.3, np.inf, 0.5, np.inf, np.inf, 0.2])
    V_T = C * V_MIN + 1.0
    cs = ConstrainedSimplex(C, V_T, V_MIN, v_max=v_max)
    assert not cs.exact_available
    s = cs.sample(12000, seed=3)
    assert s.method == "hit-and-run/exchange"
    assert np.all(s.volumes <= v_max + 1e-12) and np.allclose(s.volumes.sum(axis=1), V_T, rtol=1e-12)
    draws = sample_microcanonical(C, V_T, V_MIN, 100000, rng=4)  # exact + rejection: the reference
    ref = draws[np.all(draws <= v_max, axis=1)]
    assert len(ref) > 20000
    for i in range(C):
        assert_same_law(s.volumes[:, i], ref[:, i], chains=s.chains, what=f"cell {i}")


@pytest.mark.parametrize("chi_rel", [0.3, 1e-8])
def test_hit_and_run_linear_equality_against_exact(chi_rel):
    C = 10                                   # v_0 = v_1: (2 v'_0, v'_2..) uniform on a C-1 simplex
    chi = chi_rel * V_MIN
    A = np.zeros((1, C))
    A[0, :2] = 1.0, -1.0
    cs = ConstrainedSimplex(C, C * (V_MIN + chi), V_MIN, A_eq=A, b_eq=[0.0])
    s = cs.sample(8000, seed=5)
    assert np.allclose(s.excess[:, 0], s.excess[:, 1], rtol=1e-9)
    assert_law(2 * s.excess[:, 0] / cs.E, stats.beta(1, C - 2), s.chains, "2 v'_0 / E")
    assert_law(s.excess[:, 5] / cs.E, stats.beta(1, C - 2), s.chains, "v'_5 / E")


@pytest.mark.parametrize("moves", ["exchange", "rounded"])
def test_hit_and_run_equality_with_caps_against_rejection(moves):
    C, E = 7, 1.0                            # v_0 = v_1 and caps: exact via the merged cell + rejection
    v_max = V_MIN + np.array([0.25, 0.25, np.inf, 0.4, np.inf, 0.3, np.inf])
    cs = ConstrainedSimplex(C, C * V_MIN + E, V_MIN, v_max=v_max, A_eq=[[1.0, -1.0, 0, 0, 0, 0, 0]],
                            b_eq=[0.0])
    s = cs.sample(12000, seed=6, moves=moves)
    assert np.all(s.volumes <= v_max + 1e-12) and np.allclose(s.excess[:, 0], s.excess[:, 1], rtol=1e-9)
    merged = E * np.random.default_rng(8).dirichlet(np.ones(C - 1), 150000)   # (2 v'_0, v'_2, ...)
    ref = np.column_stack([merged[:, 0] / 2, merged[:, 0] / 2, merged[:, 1:]])
    ref = ref[np.all(ref <= v_max - V_MIN, axis=1)]
    assert len(ref) > 20000
    for i in (0, 2, 3, 5):
        assert_same_law(s.excess[:, i], ref[:, i], chains=s.chains, what=f"{moves}: cell {i}")


def test_samplers_are_reproducible():
    cs = ConstrainedSimplex(8, 8 * V_MIN + 1.0, V_MIN, v_max=V_MIN + 0.4)
    a, b, c = (cs.sample(400, seed=sd) for sd in (9, 9, 10))
    assert np.array_equal(a.excess, b.excess) and not np.array_equal(a.excess, c.excess)
    assert np.array_equal(sample_microcanonical(5, 1.0, 0.1, 10, rng=3),
                          sample_microcanonical(5, 1.0, 0.1, 10, rng=3))
    g = cs.sample(400, seed=9, direction="gaussian", chains=2)
    assert g.per_chain(g.excess).shape == (2, 200, 8) and np.all(g.volumes <= V_MIN + 0.4 + 1e-12)


def test_single_point_constraint_set():
    cs = ConstrainedSimplex(3, 3.0, 0.5, classes=[0, 1, 2], class_volumes={0: 0.7, 1: 1.1, 2: 1.2})
    assert cs.dim == 0
    s = cs.sample(8, seed=1, method="hit-and-run", chains=2)
    assert np.allclose(s.volumes, [0.7, 1.1, 1.2], rtol=1e-12)
    assert s.steps == 0 and s.ess["min_cell"] == s.n        # determined: n exact draws


def test_stuck_chain_reports_zero_ess_and_fixed_cells_n():
    """ESS of cells (``summarise_ess``): a chain that never moved reports 0, not n; a cell fixed
    by the constraints (a class of one cell) while the others move reports n."""
    from ensembles.volumes.samples import summarise_ess
    labels = np.r_[0, np.ones(8)]
    cs = ConstrainedSimplex(9, 9 * V_MIN + 2.0, V_MIN, classes=labels,
                            class_volumes={0: V_MIN + 0.3, 1: 8 * V_MIN + 1.7})
    s = cs.sample(400, seed=2, method="hit-and-run", chains=2)
    # cell 0 is constant, yet the smallest ESS is the moving cells': it counted as n draws
    assert np.ptp(s.excess[:, 0]) == 0 and 20 < s.ess["min_cell"] < s.n
    stuck = dataclasses.replace(s, excess=np.broadcast_to(s.excess[0], s.excess.shape).copy())
    assert summarise_ess(stuck) == {"min_cell": 0.0}
    half = s.excess.copy()
    half[200:] = half[200]                                           # chain 1 stuck
    assert summarise_ess(dataclasses.replace(s, excess=half)) == {"min_cell": 0.0}


# --------------------------------------------------------------------------- thermodynamics
def test_entropy_and_compactivity():
    C, V_T, v_min, lam = 1000, 1000 * 0.6, 0.55, 0.301
    chi = compactivity(V_T, C, v_min)
    assert chi == pytest.approx(0.05, rel=1e-12)
    s = entropy(C, V_T / C, v_min, lam)
    assert s == pytest.approx(C * (1 + math.log(0.05 / lam ** 3)), rel=1e-12)
    assert entropy(2 * C, V_T / C, v_min, lam) == pytest.approx(2 * s)           # extensive
    h = 1e-4 * V_T                                                               # 1/chi = dS/dV_T
    dS = (entropy(C, (V_T + h) / C, v_min, lam) - entropy(C, (V_T - h) / C, v_min, lam)) / (2 * h)
    assert dS == pytest.approx(1 / chi, rel=1e-6)
    assert np.allclose(entropy([12.5, 14.0], 0.6, v_min, lam), np.array([12.5, 14.0]) * s / C)
    assert np.allclose(compactivity([600.0, 700.0], C, v_min), [0.05, 0.15])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert compactivity(C * v_min * (1 + 1e-8), C, v_min) == pytest.approx(1e-8 * v_min, rel=1e-6)
    with pytest.warns(PrecisionWarning, match="round-off"):
        compactivity(C * v_min * (1 + 1e-12), C, v_min)


# --------------------------------------------------------------------------- bad input
LAW = lambda s: 2.9 * s - 19.0
M_DICT = VoronoiCellModel({10: 10.0, 12: 15.8}, CHI, V_MIN)
M_FUN = VoronoiCellModel(LAW, CHI, V_MIN)
NAN = float("nan")
LAB = [0, 0, 1, 1, 1]
EQ = np.array([[1.0, -1.0, 0, 0, 0]])

BAD = [
    (lambda: sample_canonical(10, 0.0, 1.0, 5), InvalidInputError, r"chi .*must be > 0"),
    (lambda: sample_canonical(10, -1.0, 1.0, 5), InvalidInputError, r"chi .*must be > 0"),
    (lambda: sample_canonical(10, NAN, 1.0, 5), InvalidInputError, r"chi .*finite"),
    (lambda: sample_canonical(10, 1.0, -0.1, 5), InvalidInputError, r"v_min .*>= 0"),
    (lambda: sample_canonical(0, 1.0, 1.0, 5), InvalidInputError, r"C .*integer >= 1"),
    (lambda: sample_canonical(2.5, 1.0, 1.0, 5), InvalidInputError, r"C .*integer"),
    (lambda: sample_canonical(10, 1.0, 1.0, 0), InvalidInputError, r"n .*integer >= 1"),
    (lambda: sample_microcanonical(10, 10.0, 1.0, 5), InvalidInputError, r"no free volume"),
    (lambda: sample_microcanonical(10, 9.0, 1.0, 5), InvalidInputError, r"V_T = 9 <= C v_min"),
    (lambda: sample_microcanonical(10, NAN, 1.0, 5), InvalidInputError, r"V_T .*finite"),
    (lambda: sample_microcanonical(10, 20.0, -1.0, 5), InvalidInputError, r"v_min .*>= 0"),
    (lambda: compactivity(10.0, 10, 1.0), InvalidInputError, r"no free volume"),
    (lambda: compactivity([10.0, NAN], 10, 0.5), InvalidInputError, r"V_T .*NaN"),
    (lambda: compactivity(10.0, 0, 0.5), InvalidInputError, r"C .*> 0"),
    (lambda: entropy(10, 1.0, 1.0, 0.3), InvalidInputError, r"mean_volume must exceed v_min"),
    (lambda: entropy(10, 2.0, 1.0, 0.0), InvalidInputError, r"Lambda .*> 0"),
    (lambda: entropy(-1, 2.0, 1.0, 0.3), InvalidInputError, r"C .*> 0"),
    (lambda: entropy([1, NAN], 2.0, 1.0, 0.3), InvalidInputError, r"C .*NaN"),
    (lambda: entropy(10, 2.0, -1.0, 0.3), InvalidInputError, r"v_min .*>= 0"),
    (lambda: VoronoiCellModel(LAW, 0.0, V_MIN), InvalidInputError, r"chi .*> 0"),
    (lambda: VoronoiCellModel(LAW, NAN, V_MIN), InvalidInputError, r"chi .*finite"),
    (lambda: VoronoiCellModel(LAW, CHI, -0.1), InvalidInputError, r"v_min .*>= 0"),
    (lambda: VoronoiCellModel("2.9 s", CHI, V_MIN), InvalidInputError, r"callable .*or a dict"),
    (lambda: VoronoiCellModel({10: -1.0}, CHI, V_MIN), InvalidInputError, r"k_v\(10\) = -1"),
    (lambda: VoronoiCellModel({10.5: 3.0}, CHI, V_MIN), InvalidInputError, r"integers"),
    (lambda: M_DICT.sample([10, 11]), InvalidInputError, r"s = 11 has no k_v"),
    (lambda: M_FUN.sample([5, 10]), InvalidInputError, r"k_v\(5\) = -4.5"),
    (lambda: VoronoiCellModel(lambda s: NAN, CHI, V_MIN).sample([10]), InvalidInputError, r"k_v\(10\) = nan"),
    (lambda: M_FUN.sample([10.5]), InvalidInputError, r"s \(face counts\) must hold integers"),
    (lambda: M_FUN.sample([10, NAN]), InvalidInputError, r"NaN"),
    (lambda: M_FUN.distribution([10, 11]), InvalidInputError, r"one face count"),
    (lambda: M_FUN.sample([11], method="cells"), InvalidInputError, r"integer k_v"),
    (lambda: M_FUN.sample([10], ensemble="grand"), InvalidInputError, r"ensemble must be"),
    (lambda: M_FUN.sample([10], n=0), InvalidInputError, r"n .*integer >= 1"),
    (lambda: ConstrainedSimplex(5, 5.0, 1.0), InvalidInputError, r"no free volume"),
    (lambda: ConstrainedSimplex(5, NAN, 1.0), InvalidInputError, r"V_T .*finite"),
    (lambda: ConstrainedSimplex(5, 6.0, 1.0, classes=[0, 1]), InvalidInputError, r"one label per cell"),
    (lambda: ConstrainedSimplex(5, 6.0, 1.0, classes=LAB), InvalidInputError, r"class_volumes must be"),
    (lambda: ConstrainedSimplex(5, 6.0, 1.0, class_volumes={0: 2.5}), InvalidInputError, r"needs classes"),
    (lambda: ConstrainedSimplex(5, 6.0, 1.0, classes=LAB, class_volumes={7: 2.5}), InvalidInputError,
     r"label 7, which no cell has"),
    (lambda: ConstrainedSimplex(5, 6.0, 1.0, classes=LAB, class_volumes={0: 2.0}), InfeasibleConstraintsError,
     r"class 0: volume 2 <= 2 cells"),
    (lambda: ConstrainedSimplex(5, 6.0, 1.0, classes=LAB, class_volumes={0: 2.5, 1: 3.4}),
     InfeasibleConstraintsError, r"sum to 5.9 != V_T = 6"),
    (lambda: ConstrainedSimplex(5, 6.0, 1.0, classes=LAB, class_volumes={0: 3.0}), InfeasibleConstraintsError,
     r"no free volume"),
    (lambda: ConstrainedSimplex(5, 6.0, 1.0, v_max=1.0), InfeasibleConstraintsError, r"v_max = 1 <= v_min"),
    (lambda: ConstrainedSimplex(5, 6.0, 1.0, v_max=[2.0, 2.0, 2.0]), InvalidInputError, r"one per cell"),
    (lambda: ConstrainedSimplex(5, 6.0, 1.0, v_max=[2.0, NAN, 2, 2, 2]), InvalidInputError, r"v_max contains NaN"),
    (lambda: ConstrainedSimplex(5, 6.0, 1.0, v_max=1.15), InfeasibleConstraintsError, r"no cell volumes satisfy"),
    (lambda: ConstrainedSimplex(5, 6.0, 1.0, A_eq=np.vstack([EQ, EQ]), b_eq=[0.1, 0.2]),
     InfeasibleConstraintsError, r"inconsistent"),
    (lambda: ConstrainedSimplex(5, 6.0, 1.0, A_eq=[[1.0, 1.0, 0, 0, 0]], b_eq=[2.0]),
     InfeasibleConstraintsError, r"no interior"),
    (lambda: ConstrainedSimplex(5, 6.0, 1.0, A_eq=[[1.0, -1.0]], b_eq=[0.0]), InvalidInputError, r"5 columns"),
    (lambda: ConstrainedSimplex(5, 6.0, 1.0, A_eq=EQ, b_eq=[0.0, 1.0]), InvalidInputError, r"b_eq must have shape"),
    (lambda: ConstrainedSimplex(5, 6.0, 1.0, A_eq=EQ), InvalidInputError, r"give both A_eq and b_eq"),
    (lambda: ConstrainedSimplex(5, 6.0, 1.0, A_eq=EQ * NAN, b_eq=[0.0]), InvalidInputError, r"A_eq contains NaN"),
    (lambda: ConstrainedSimplex(5, 6.0, 1.0, v_max=1.5).sample(10, method="exact"), InvalidInputError,
     r"method='exact' needs class constraints only"),
    (lambda: ConstrainedSimplex(5, 6.0, 1.0).sample(10, method="hit-and-run", chains=3), InvalidInputError,
     r"chains = 3 must divide n = 10"),
    (lambda: ConstrainedSimplex(5, 6.0, 1.0).sample(10, moves="gibbs"), InvalidInputError, r"moves must be"),
]


@pytest.mark.parametrize("call, error, match", BAD, ids=[f"bad{i}" for i in range(len(BAD))])
def test_bad_input_raises_typed_error(call, error, match):
    with pytest.raises(error, match=match):
        call()


def test_infeasible_is_an_input_error():
    assert issubclass(InfeasibleConstraintsError, InvalidInputError)


def test_cells_method_is_bounded_and_auto_draws_the_law_beyond():
    """'auto' summed k_v elementary cells for any integer k_v: 1e13 of them was a MemoryError."""
    from ensembles.volumes.voronoi import MAX_CELLS, VoronoiCellModel
    model = VoronoiCellModel(lambda s: 1e13, 0.1, 1.0)
    v = model.sample(np.full(3, 5), rng=1)
    assert np.all(np.isfinite(v)) and np.all(v > 1e13 * 0.1)
    with pytest.raises(InvalidInputError, match="elementary cells"):
        model.sample(5, method="cells")
    small = VoronoiCellModel(lambda s: 3.0, 0.1, 1.0)      # well within MAX_CELLS: cells as before
    assert 3 * 1000 <= MAX_CELLS and small.sample(5, rng=2, n=1000).shape == (1000,)


def test_shapes_that_do_not_broadcast_are_named():
    """compactivity / entropy of arrays of lengths 3 and 2 raised numpy's broadcast ValueError."""
    from ensembles.volumes import compactivity, entropy
    with pytest.raises(InvalidInputError, match=r"V_T \(3,\), C \(2,\)"):
        compactivity([10.0, 20.0, 30.0], [1.0, 2.0], 0.0)
    with pytest.raises(InvalidInputError, match="do not broadcast"):
        entropy([1.0, 2.0], [3.0, 4.0, 5.0], 0.0, 1.0)
    assert compactivity([10.0, 20.0], 2.0, 1.0).tolist() == [4.0, 9.0]
