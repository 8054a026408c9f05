"""Statistical tests of the single-grain force network ensemble sampler.

Tolerances are 5 Monte Carlo standard errors (ESS-based). The pressure's Gamma law follows from
cone geometry alone, so every sampler is also checked on slice quantities (f_j / p and
|t_j| / (mu f_j)) against independent references: the exact law on a segment (z = d + 2,
frictionless) and rejection sampling from an LP-bounded box (``reference.SliceReference``).
"""
import numpy as np
import pytest
from scipy import integrate

from ensembles.forces.samplers.hit_and_run import HitAndRunOptions
from ensembles.errors import InvalidInputError
from ensembles.forces import SingleGrain, near_degenerate_grain, random_grain
from reference import SliceReference
from stat_checks import assert_mean, assert_same_law

CHAIN_METHODS = ["factorised", "rounded", "plain"]
#: Samplers that move p with the forces (the exact and factorised ones draw p ~ Gamma(dof)
#: apart from the slice: their p tests numpy's Gamma generator, not them).
CONE_CHAINS = ("rounded", "plain")


def grain(z, d, seed, mu=0.0):
    return random_grain(z, d, mu=mu, rng=np.random.default_rng(seed))


def check_gamma_moments(s, k, what=""):
    """E[alpha p] = k and E[(alpha p)^2] = k (k + 1), for a cone chain (``CONE_CHAINS``)."""
    assert s.method in CONE_CHAINS, f"{s.method} draws p from Gamma(dof): test its slice instead"
    ap = s.alpha * s.pressure
    assert_mean(ap, k, chains=s.chains, what=f"{what} E[alpha p]")
    assert_mean(ap ** 2, k * (k + 1), chains=s.chains, what=f"{what} E[(alpha p)^2]")


def check_slice(s, ref: SliceReference, n_ref=40000, seed=0, what=""):
    """Every f_j / p (and |t_j| / (mu f_j) with friction) against exact rejection samples."""
    xr = ref.sample(n_ref, np.random.default_rng(seed))
    fr, tr = ref.ratios(xr)
    u = s.ratios
    for j in range(s.normal.shape[1]):
        assert_same_law(u[:, j], fr[:, j], chains=s.chains, what=f"{what} f_{j}/p")
    if tr is not None:
        tt = np.linalg.norm(s.tangential, axis=2) / (ref.mu * s.normal)
        for j in range(s.normal.shape[1]):
            assert_same_law(tt[:, j], tr[:, j], chains=s.chains, what=f"{what} |t_{j}|/(mu f_{j})")


# --- dof and geometry ---------------------------------------------------------------------------

@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("mu", [0.0, 0.5])
def test_dof_is_cone_dimension(d, mu):
    for z in range(d + 1, {2: 6, 3: 12}[d] + 1):
        g = SingleGrain(grain(z, d, z, mu), mu=mu)
        expected = z - d if mu == 0 else (2 * z - 3 if d == 2 else 3 * z - 6)
        assert g.dof == expected


@pytest.mark.parametrize("d,z", [(2, 4), (2, 6), (3, 5), (3, 8), (3, 12)])
def test_random_grain_is_steric_and_holds(d, z):
    n = random_grain(z, d, rng=np.random.default_rng(z))
    assert n.shape == (z, d)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    cos = n @ n.T
    np.fill_diagonal(cos, -1)
    assert cos.max() <= 0.5 + 1e-9
    assert SingleGrain(n).t_star > 0


# --- p ~ Gamma(dof, 1/alpha) from the cone samplers ----------------------------------------------

@pytest.mark.parametrize("d,mu", [(2, 0.0), (3, 0.0), (2, 0.5), (3, 0.5)])
@pytest.mark.parametrize("alpha", [0.3, 40.0])
def test_pressure_gamma_all_z(d, mu, alpha):
    for z in range(d + 1, {2: 6, 3: 12}[d] + 1):
        g = SingleGrain(grain(z, d, 100 + z, mu), mu=mu)
        s = g.sample(alpha, 8000, seed=z, method="rounded", chains=2)
        check_gamma_moments(s, g.dof, f"z={z}")


# --- slice marginals --------------------------------------------------------------------------

@pytest.mark.parametrize("d", [2, 3])
@pytest.mark.parametrize("method", CHAIN_METHODS + ["exact"])
def test_segment_slice_is_uniform(d, method):
    """z = d + 2 frictionless: the slice is a segment and f_j / p is uniform on [lo_j, hi_j]."""
    n = grain(d + 2, d, 7)
    ref = SliceReference(n)
    s = SingleGrain(n).sample(1.0, 20000, seed=3, method=method)
    for j in range(d + 2):
        lo, hi = ref.interval(j)
        u = (s.ratios[:, j] - lo) / (hi - lo)
        assert u.min() >= -1e-9 and u.max() <= 1 + 1e-9
        assert_mean(u, 0.5, what=f"f_{j}/p mean")
        for q in (0.1, 0.5, 0.9):
            assert_mean((u <= q).astype(float), q, what=f"f_{j}/p P(<={q})")


@pytest.mark.parametrize("method", CHAIN_METHODS + ["exact"])
@pytest.mark.parametrize("d,z", [(3, 6), (3, 7), (2, 5)])
def test_frictionless_slice_vs_rejection(method, d, z):
    n = grain(z, d, 11 + z)
    s = SingleGrain(n).sample(2.0, 40000, seed=5, method=method, chains=2)
    check_slice(s, SliceReference(n), what=f"{method} z={z}")


@pytest.mark.parametrize("method", CHAIN_METHODS)
@pytest.mark.parametrize("d,z", [(2, 3), (2, 4), (3, 4)])
def test_frictional_slice_vs_rejection(method, d, z):
    n = grain(z, d, 21 + z, mu=0.5)
    s = SingleGrain(n, mu=0.5).sample(2.0, 40000, seed=6, method=method, chains=2)
    check_slice(s, SliceReference(n, mu=0.5), what=f"{method} z={z}")


def test_factorised_and_cone_paths_agree_frictional_3d():
    """The factorised path and the rounded cone chain give one law (z = 6, mu = 0.5)."""
    g = SingleGrain(grain(6, 3, 31, mu=0.5), mu=0.5)
    a = g.sample(1.5, 40000, seed=1, method="factorised", chains=2)
    b = g.sample(1.5, 40000, seed=2, method="rounded", chains=2)
    check_gamma_moments(b, g.dof)
    for j in range(6):
        assert_same_law(a.ratios[:, j], b.ratios[:, j], chains=2, reference_iid=False,
                        reference_chains=2, what=f"f_{j}/p")
    ta = np.linalg.norm(a.tangential, axis=2) / (0.5 * a.normal)
    tb = np.linalg.norm(b.tangential, axis=2) / (0.5 * b.normal)
    assert_same_law(ta[:, 0], tb[:, 0], chains=2, reference_iid=False, reference_chains=2)


# --- scale and caps --------------------------------------------------------------------------

@pytest.mark.parametrize("method", ["exact", "factorised", "rounded", "plain"])
def test_alpha_scaling_is_exact(method):
    """alpha -> c alpha gives forces / c: pathwise, since samplers work in units of 1/alpha."""
    g = SingleGrain(grain(6, 3, 41), mu=0.0)
    a = g.sample(1.0, 2000, seed=9, method=method)
    b = g.sample(1e3, 2000, seed=9, method=method)
    np.testing.assert_allclose(b.normal * 1e3, a.normal, rtol=1e-10, atol=0)


def test_alpha_scaling_with_cap():
    n = grain(6, 3, 42)
    a = SingleGrain(n, f_max=2.0).sample(1.0, 2000, seed=9)
    b = SingleGrain(n, f_max=2.0e-3).sample(1e3, 2000, seed=9)
    np.testing.assert_allclose(b.normal * 1e3, a.normal, rtol=1e-10, atol=0)


def _capped_moments(normals, alpha, f_max):
    """E[p], E[p^2] for a 2D cone (z = 5 frictionless in 3D) by quadrature.

    The cone is {a v1 + b v2 : a, b >= 0} with v1, v2 the slice's end points (p = a + b); the cap
    f_j <= f_max cuts a polygon; the density is exp(-alpha (a + b)).
    """
    ref = SliceReference(normals)
    j = 0
    v1 = ref._extreme(np.eye(ref.m)[j])
    v2 = ref._extreme(-np.eye(ref.m)[j])

    def b_max(a):
        with np.errstate(divide="ignore"):
            lim = np.where(v2 > 0, (f_max - a * v1) / v2, np.inf)
        return max(0.0, lim.min())

    a_max = min(f_max / v1[v1 > 0])
    out = []
    for weight in (lambda a, b: 1.0, lambda a, b: a + b, lambda a, b: (a + b) ** 2,
                   lambda a, b: a, lambda a, b: b):
        val, _ = integrate.dblquad(lambda b, a: weight(a, b) * np.exp(-alpha * (a + b)),
                                   0, a_max, 0, b_max, epsabs=1e-13, epsrel=1e-11)
        out.append(val)
    mean_f = (out[3] * v1 + out[4] * v2) / out[0]     # E[f_j] = E[a] v1_j + E[b] v2_j
    return out[1] / out[0], out[2] / out[0], mean_f


@pytest.mark.parametrize("method", ["rounded", "plain"])
def test_cap_matches_quadrature_and_k_tends_to_dof(method):
    n = grain(5, 3, 51)
    khat = []
    for alpha_fmax in (0.5, 2.0, 8.0, 40.0):
        alpha, f_max = 2.0, alpha_fmax / 2.0
        m1, m2, mean_f = _capped_moments(n, alpha, f_max)
        s = SingleGrain(n, f_max=f_max).sample(alpha, 40000, seed=int(alpha_fmax), method=method, chains=2)
        assert s.normal.max() <= f_max * (1 + 1e-12)
        assert_mean(s.pressure, m1, chains=2, what=f"E[p] alpha f_max={alpha_fmax}")
        assert_mean(s.pressure ** 2, m2, chains=2, what=f"E[p^2] alpha f_max={alpha_fmax}")
        for j in range(5):   # the cap couples p and the slice: each contact's mean force too
            assert_mean(s.normal[:, j], mean_f[j], chains=2, what=f"E[f_{j}] alpha f_max={alpha_fmax}")
        khat.append(m1 ** 2 / (m2 - m1 ** 2))
    # (the quadrature itself) a cap truncates the upper tail of p: k-hat > dof, falling to dof
    # as alpha f_max grows
    assert all(k1 > k2 for k1, k2 in zip(khat, khat[1:])) and abs(khat[-1] - 2) < 1e-6


# --- hard cases -------------------------------------------------------------------------------

@pytest.mark.parametrize("method", ["exact", "factorised", "rounded"])
def test_near_degenerate_segment(method):
    """t* z ~ 1e-6 on a segment slice: exact uniform law; the rounded samplers must not stagnate."""
    n = near_degenerate_grain(5, 3, 1e-6, rng=np.random.default_rng(3))
    g = SingleGrain(n)
    assert 0.5e-6 < g.t_star * 5 < 2e-6
    s = g.sample(1.0, 20000, seed=1, method=method, chains=2)
    if method in CONE_CHAINS:
        check_gamma_moments(s, g.dof)
    ref = SliceReference(n)
    for j in range(5):
        lo, hi = ref.interval(j)
        if hi - lo < 1e-9:
            continue
        u = (s.ratios[:, j] - lo) / (hi - lo)
        assert_mean(u, 0.5, chains=2, what=f"f_{j}/p mean")
        assert_mean((u <= 0.2).astype(float), 0.2, chains=2, what=f"f_{j}/p P(<=0.2)")


@pytest.mark.parametrize("method", ["exact", "factorised", "rounded"])
@pytest.mark.parametrize("tz", [1e-3, 1e-6])
def test_near_degenerate_polygon(method, tz):
    n = near_degenerate_grain(6, 3, tz, rng=np.random.default_rng(5))
    g = SingleGrain(n)
    s = g.sample(1.0, 40000, seed=2, method=method, chains=2)
    if method in CONE_CHAINS:
        check_gamma_moments(s, g.dof)
    check_slice(s, SliceReference(n), what=f"t*z={tz}")


def test_plain_stagnates_where_rounded_does_not():
    """Documents why rounding exists: plain hit-and-run mixes orders of magnitude worse."""
    n = near_degenerate_grain(6, 3, 1e-6, rng=np.random.default_rng(5))
    g = SingleGrain(n)
    plain = g.sample(1.0, 20000, seed=2, method="plain")
    rounded = g.sample(1.0, 20000, seed=2, method="rounded")
    assert rounded.ess["pressure"] > 50 * plain.ess["pressure"]


def test_nearly_coplanar_contacts():
    """Six contacts within 1e-4 rad of a plane, plus one above and one below it."""
    ang = np.arange(6) * np.pi / 3 + 0.1
    eps = 1e-4 * np.array([1, -1, 1, -1, 1, -1])
    ring = np.stack([np.cos(ang) * np.cos(eps), np.sin(ang) * np.cos(eps), np.sin(eps)], axis=1)
    n = np.vstack([ring, [[0.05, 0.0, 1.0]], [[0.0, 0.05, -1.0]]])
    n /= np.linalg.norm(n, axis=1)[:, None]
    g = SingleGrain(n)
    for method in ("factorised", "rounded"):
        s = g.sample(1.0, 40000, seed=3, method=method, chains=2)
        if method in CONE_CHAINS:
            check_gamma_moments(s, g.dof, method)
        check_slice(s, SliceReference(n), what=method)


@pytest.mark.parametrize("mu", [1e-4, 10.0])
def test_extreme_friction(mu):
    n = grain(4, 3, 61, mu=mu)
    g = SingleGrain(n, mu=mu)
    for method in ("factorised", "rounded"):
        s = g.sample(1.0, 40000, seed=4, method=method, chains=2)
        if method in CONE_CHAINS:
            check_gamma_moments(s, g.dof, method)
        check_slice(s, SliceReference(n, mu=mu), what=f"{method} mu={mu}")


@pytest.mark.parametrize("alpha", [1e-6, 1e6])
def test_extreme_alpha(alpha):
    g = SingleGrain(grain(6, 3, 71, mu=0.5), mu=0.5)
    s = g.sample(alpha, 20000, seed=5, method="rounded", chains=2)
    check_gamma_moments(s, g.dof)
    # p's Gamma law follows from the cone alone; the slice at these scales is checked too (an
    # absolute tolerance on the cones would pin the tangential forces at alpha = 1e6)
    n4 = grain(4, 3, 72, mu=0.5)
    s4 = SingleGrain(n4, mu=0.5).sample(alpha, 20000, seed=6, method="rounded", chains=2)
    check_slice(s4, SliceReference(n4, mu=0.5), what=f"alpha={alpha:g}")


@pytest.mark.parametrize("scale", [1e-9, 1e6])
def test_force_scales_with_cap(scale):
    """Capped cone at f_max = scale, alpha = 1/scale: the same law in units of the cap."""
    n = grain(5, 3, 51)
    m1, m2, mean_f = _capped_moments(n, 2.0, 1.0)
    s = SingleGrain(n, f_max=scale).sample(2.0 / scale, 20000, seed=6, chains=2)
    assert_mean(s.pressure / scale, m1, chains=2)
    assert_mean((s.pressure / scale) ** 2, m2, chains=2)
    for j in range(5):
        assert_mean(s.normal[:, j] / scale, mean_f[j], chains=2, what=f"E[f_{j}] / f_max")


@pytest.mark.slow
def test_z12_steric_frictionless():
    n = grain(12, 3, 81)
    g = SingleGrain(n)
    s = g.sample(1.0, 60000, seed=7, chains=2)
    check_slice(s, SliceReference(n), n_ref=20000)
    r = g.sample(1.0, 30000, seed=8, method="rounded", chains=2)
    check_gamma_moments(r, g.dof, "rounded")


@pytest.mark.slow
def test_z12_frictional_paths_agree():
    """z = 12, mu = 0.5 (dof 30): rejection is hopeless here, so the factorised coordinate chain
    is checked against the rounded cone chain with Gaussian directions (other moves, same law)."""
    g = SingleGrain(grain(12, 3, 91, mu=0.5), mu=0.5)
    a = g.sample(1.0, 40000, seed=8, chains=2)
    b = g.sample(1.0, 40000, seed=9, method="rounded", chains=2,
                 options=HitAndRunOptions(direction="gaussian"))
    check_gamma_moments(b, g.dof)
    for j in (0, 5, 11):
        assert_same_law(a.ratios[:, j], b.ratios[:, j], chains=2, reference_iid=False,
                        reference_chains=2, what=f"f_{j}/p")


# --- reproducibility and chains ----------------------------------------------------------------

@pytest.mark.parametrize("method", ["exact", "factorised", "rounded", "plain"])
def test_same_seed_same_samples(method):
    n = grain(6, 3, 1)
    a = SingleGrain(n).sample(1.0, 3000, seed=123, method=method, chains=3)
    b = SingleGrain(n).sample(1.0, 3000, seed=123, method=method, chains=3)
    c = SingleGrain(n).sample(1.0, 3000, seed=124, method=method, chains=3)
    assert np.array_equal(a.normal, b.normal)
    assert not np.array_equal(a.normal, c.normal)


def test_chains_agree_split_rhat():
    from ensembles.stats import split_rhat
    g = SingleGrain(grain(8, 3, 2, mu=0.5), mu=0.5)
    s = g.sample(1.0, 40000, seed=1, chains=4)
    assert split_rhat(s.per_chain(s.ratios[:, 0])) < 1.01
    assert s.ess["f1_over_p"] > 1000


# --- ESS of stuck and of determined series -----------------------------------------------------

def test_stuck_series_reports_zero_ess():
    """A chain that never moved has no effective draw: ESS 0 (it used to report n), also when
    only one of the chains is stuck; the pressure drawn apart keeps its own ESS."""
    from ensembles.forces.samples import summary_ess
    s = SingleGrain(grain(6, 3, 1)).sample(1.0, 400, seed=1, method="rounded", chains=2)
    moving = summary_ess(s)
    assert min(moving["pressure"], moving["f1_over_p"], moving["min_f_over_p"]) > 20
    s.normal = np.broadcast_to(s.normal[0], s.normal.shape).copy()          # every chain stuck
    s.pressure = s.normal.sum(axis=1)
    assert summary_ess(s) == {"pressure": 0.0, "f1_over_p": 0.0, "min_f_over_p": 0.0}
    t = SingleGrain(grain(6, 3, 1)).sample(1.0, 400, seed=1, method="factorised", chains=2)
    t.normal[200:] = t.normal[200] / t.pressure[200] * t.pressure[200:, None]  # chain 1 stuck on the slice
    assert np.ptp(t.ratios[200:, 0]) > 0                      # f_j / p moves by round-off only
    one = summary_ess(t)
    assert one["pressure"] > 20 and one["f1_over_p"] == 0.0 and one["min_f_over_p"] == 0.0


def test_ess_summary_is_computed_on_first_access():
    """sample() returns without the ESS summary; the first read of ``ess`` computes it (the
    same as ``summary_ess``), keeps it, and lists the sampler's diagnostics with it."""
    from ensembles.forces.samples import summary_ess
    s = SingleGrain(grain(6, 3, 1)).sample(1.0, 400, seed=1, method="rounded", chains=2)
    assert s._ess is None and "stuck_fraction" in s.diagnostics
    first = s.ess
    assert {k: first[k] for k in ("pressure", "f1_over_p", "min_f_over_p")} == summary_ess(s)
    assert first["stuck_fraction"] == s.diagnostics["stuck_fraction"]
    assert s.ess is first                        # kept, not recomputed


def test_one_point_slice_reports_n_exact_draws():
    """dof 1 (an isostatic grain): the slice is one point, f_j / p is the law itself (constant to
    round-off, not stuck): ESS n; the same series without the model's word is not trusted."""
    from ensembles.forces.samples import series_ess
    g = SingleGrain(grain(4, 3, 11))
    assert g.dof == 1
    s = g.sample(1.0, 2000, seed=1, chains=2)
    assert s.ess["f1_over_p"] == s.ess["min_f_over_p"] == s.n
    assert 0.5 * s.n < s.ess["pressure"] < 2 * s.n            # iid exact draws of p
    exact = np.full((2, 1000), 0.25)
    assert series_ess(exact, determined=True) == 2000.0 and series_ess(exact) == 0.0
    assert series_ess(np.ones((1, 3))) == 0.0                  # too short for an estimate


def test_between_chain_error():
    """The spread of the chain (or batch) means, beside the ESS-based error: its definition,
    agreement with it on iid draws, the larger of the two in the shared assertions, typed
    errors for bad input."""
    from ensembles.errors import InvalidInputError
    from ensembles.stats.mcmc import mcse, mcse_between_chains
    from stat_checks import chain_mean_se
    rng = np.random.default_rng(1)
    x = np.array([-1.0, 1.0, -1.0, 1.0])[:, None] + 0.1 * rng.standard_normal((4, 5000))
    between = mcse_between_chains(x)
    assert between == pytest.approx(np.std(x.mean(axis=1), ddof=1) / 2)
    assert mcse_between_chains(x, batches=2) == pytest.approx(
        np.std(x.reshape(8, 2500).mean(axis=1), ddof=1) / np.sqrt(8))
    assert chain_mean_se(x.ravel(), chains=4)[1] == max(between, mcse(x))
    iid = rng.standard_normal((4, 5000))
    assert 0.3 < mcse_between_chains(iid, batches=10) / mcse(iid) < 3     # iid: the two agree
    for bad, match in (((np.ones(10),), "shape \\(chains, n\\)"), ((np.ones((1, 10)),), "at least 2 chains"),
                       ((np.ones((2, 10)), 0), "batches must be an integer"),
                       ((np.ones((2, 3)), 4), "at least 4 draws"),
                       ((np.full((2, 10), np.nan),), "NaN or inf")):
        with pytest.raises(InvalidInputError, match=match):
            mcse_between_chains(*bad)


# --- exact sampler: pulling triangulation of higher-dimensional slices -------------------------

@pytest.mark.parametrize("z,seed", [(8, 48), (9, 49), (10, 50), (10, 1)])
def test_pulling_triangulation_has_the_slice_volume(z, seed):
    """The pulling triangulation (combinatorial, no qhull) tiles the same polytope as qhull's
    Delaunay triangulation: the same total volume, every simplex inside (its vertices are slice
    vertices) and of positive volume. z = 10, seed 1 has vertices with more than q zeros
    (a non-simple polytope: their faces' dimensions come from ranks)."""
    from math import factorial

    from scipy.spatial import Delaunay

    from ensembles.forces.rounding import slice_vertices
    from ensembles.forces.samplers.exact import _unique_rows, pulling_triangulation
    g = SingleGrain(grain(z, 3, seed))
    q = g.dof - 1
    verts = _unique_rows(slice_vertices(g.cone))
    w = (verts - verts.mean(axis=0)) @ g.cone.slice_null
    assert (seed == 1) == bool(np.any((verts <= 1e-12).sum(axis=1) > q))
    pulled = pulling_triangulation(verts, q, w)
    assert pulled is not None and pulled.shape[1] == q + 1

    def volumes(simplices):
        return np.abs(np.linalg.det(w[simplices[:, 1:]] - w[simplices[:, :1]])) / factorial(q)
    vp = volumes(pulled)
    assert np.all(vp > 0)
    assert np.isclose(vp.sum(), volumes(Delaunay(w).simplices).sum(), rtol=1e-10, atol=0)


def test_pulling_triangulation_of_a_simplex_and_without_coordinates():
    """A simplex is its own triangulation; a vertex with more than q zeros and no coordinates
    to take ranks from: None (the caller uses qhull)."""
    from ensembles.forces.samplers.exact import pulling_triangulation
    assert np.array_equal(pulling_triangulation(np.eye(3), 2), [[0, 1, 2]])
    verts = np.array([[0.5, 0.5, 0.0, 0.0], [0.0, 0.5, 0.5, 0.0], [0.0, 0.0, 0.0, 1.0]])
    assert pulling_triangulation(verts, 2) is None


@pytest.mark.parametrize("z,seed", [(10, 3), (10, 1),
                                    pytest.param(12, 81, marks=pytest.mark.slow)])
def test_exact_pulled_slice_vs_rejection(z, seed):
    """The exact sampler on a pulled triangulation (slice dimension 6 and 8) against rejection
    samples of the slice: every f_j / p; its samples are independent (ESS ~ n)."""
    n = grain(z, 3, seed)
    s = SingleGrain(n).sample(1.0, 40000, seed=4, method="exact", chains=2)
    from ensembles.forces.samplers.exact import triangulation
    assert triangulation(SingleGrain(n)).method == "pulling"
    check_slice(s, SliceReference(n), n_ref=20000, what=f"exact z={z}")
    assert s.ess["min_f_over_p"] > 0.8 * s.n


def test_auto_takes_exact_on_larger_slices_only_for_long_runs():
    from ensembles.forces import samplers
    small = SingleGrain(random_grain(8, 3, mu=0.0, rng=np.random.default_rng(1)), mu=0.0)   # slice dim 4
    big = SingleGrain(random_grain(12, 3, mu=0.0, rng=np.random.default_rng(1)), mu=0.0)    # slice dim 8
    rough = SingleGrain(random_grain(6, 3, mu=0.5, rng=np.random.default_rng(1)), mu=0.5)
    long_run = samplers.EXACT_LARGE_MIN_SAMPLES
    assert small.method_for() == small.method_for(n=10) == "exact"
    assert big.method_for() == big.method_for(n=long_run - 1) == "factorised"
    assert big.method_for(n=long_run) == "exact"
    assert rough.method_for(n=10 ** 7) == "factorised"              # cones: no triangulation
    s = big.sample(1.0, long_run, seed=1)
    assert s.method == "exact" and s.ess["f1_over_p"] > 0.5 * s.n  # iid draws
    with pytest.raises(InvalidInputError):
        big.sample(1.0, "many", seed=1)                             # a bad n is still refused
