"""Riemannian HMC in the barrier metric (method='rhmc'): the sparse LDL^T kernels, the barrier's
third derivative, the Hamiltonian's gradients, reversibility of the integrator, and the law
against the dense factorised sampler; prescribed boundaries stay balanced."""
import numpy as np
import pytest
import qdldl
from scipy import sparse

from ensembles.errors import InvalidInputError
from ensembles.forces import Cluster, SingleGrain, random_grain
from ensembles.forces import barrier_metric
from ensembles.forces.samplers import chains, rhmc
from ensembles.forces.samplers.hit_and_run import HitAndRunOptions
from ensembles.forces.barrier import barrier, barrier_contraction, block_indices, inverse_hessian
from ensembles.kernels.ldl import ldl_solve, selected_inverse, supernodes
from stat_checks import assert_cluster_law
from test_cluster import _with_dem_forces, check_prescribed, fcc_ball, prescribed, two_grains  # noqa: F401


def _spd(n, seed, dense_row=True):
    a = sparse.random(n, n, density=3.0 / n, random_state=seed)
    k = (a @ a.T + sparse.identity(n)).tolil()
    if dense_row:                       # like the slice row c: couples to every row
        k[n - 1, :] = 0.05
        k[:, n - 1] = 0.05
        k[n - 1, n - 1] = 10.0 * n
    return sparse.csc_matrix(k)


def _factor(k):
    lmat, d, p = qdldl.Solver(k).factors()
    lmat = lmat.tocsc()
    lmat.sort_indices()
    return lmat.indptr.astype(np.int64), lmat.indices.astype(np.int64), lmat.data, d, \
        np.asarray(p, dtype=np.int64)


@pytest.mark.parametrize("seed", [0, 1])
def test_selected_inverse_and_solve_match_dense_algebra(seed):
    k = _spd(400, seed)
    lp, li, lx, d, p = _factor(k)
    sn = supernodes(lp, li)
    assert sn[0] == 0 and sn[-1] == 400 and np.diff(sn).max() > 1     # some wider than a column
    zx, zd = selected_inverse(lp, li, lx, d)
    inv = np.linalg.inv(k.toarray())[np.ix_(p, p)]
    cols = np.repeat(np.arange(400), np.diff(lp))
    np.testing.assert_allclose(zd, np.diag(inv), rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(zx, inv[li, cols], rtol=1e-9, atol=1e-13)
    b = np.random.default_rng(seed).standard_normal(400)
    np.testing.assert_allclose(k @ ldl_solve(lp, li, lx, d, p, b), b, rtol=1e-10, atol=1e-10)


def test_selected_inverse_refuses_a_pattern_that_is_not_closed():
    # column 0 has rows 1 and 2 below the diagonal, column 1 lacks row 2: not a Cholesky pattern
    lp = np.array([0, 2, 2, 2], dtype=np.int64)
    li = np.array([1, 2], dtype=np.int64)
    with pytest.raises(ValueError, match="not closed"):
        selected_inverse(lp, li, np.array([0.1, 0.1]), np.ones(3))


@pytest.mark.parametrize("d,mu", [(3, 0.5), (2, 0.3), (3, 0.0)])
def test_barrier_contraction_is_the_derivative_of_the_hessian(d, mu):
    """tr(M dH/dx_k) against central differences of the barrier's Hessian blocks; the closed-form
    inverse blocks invert them."""
    rng = np.random.default_rng(7)
    cone = SingleGrain(random_grain(6 if d == 3 else 5, d=d, rng=np.random.default_rng(3)), mu=mu).cone
    x = SingleGrain(random_grain(6 if d == 3 else 5, d=d, rng=np.random.default_rng(3)), mu=mu).interior.x
    idx = block_indices(cone)
    mats = rng.standard_normal((cone.z, idx.shape[1], idx.shape[1]))
    mats = mats + mats.transpose(0, 2, 1)
    got = barrier_contraction(cone, x, mats)
    hb = barrier(cone, x)[2]
    np.testing.assert_allclose(np.einsum("bij,bjk->bik", hb, inverse_hessian(cone, x)),
                               np.broadcast_to(np.eye(idx.shape[1]), hb.shape), atol=1e-9)
    eps = 1e-6 * np.abs(x).max()
    for k in range(cone.m):
        e = np.zeros(cone.m)
        e[k] = eps
        dh = (barrier(cone, x + e)[2] - barrier(cone, x - e)[2]) / (2 * eps)
        assert got[k] == pytest.approx(np.sum(mats * dh), rel=1e-5, abs=1e-8 * np.abs(got).max())


@pytest.fixture(scope="module")
def fcc_geometry():
    cl = Cluster.from_packing(fcc_ball(), grains=list(range(1, 14)), mu=0.5, basis="sparse")
    rows, e, q, starts = barrier_metric.constraint_rows(cl)
    return cl, barrier_metric.BarrierGeometry(cl.cone, rows, e, q), starts


def test_hamiltonian_gradients_match_finite_differences(fcc_geometry):
    """The potential's gradient (log det of the metric on the slice, from the selected inverse)
    and the kinetic force, along directions inside the constraint set."""
    cl, geo, starts = fcc_geometry
    rng = np.random.default_rng(1)
    pt = geo.point(starts[0])
    assert geo.factorise(pt)
    w = geo.momentum(pt, rng)
    u = geo.velocity(pt, w)
    assert np.linalg.norm(geo.E @ u) < 1e-10 * np.linalg.norm(abs(geo.E) @ np.abs(u))
    for _ in range(3):
        d = geo.velocity(pt, rng.standard_normal(cl.cone.m))
        d *= 1e-6 / np.linalg.norm(d)
        ends = []
        for s in (1, -1):
            p2 = geo.point(pt.x + s * d)
            geo.factorise(p2)
            ends.append((geo.potential(p2), 0.5 * w @ geo.velocity(p2, w)))
        dv = (ends[0][0] - ends[1][0]) / 2
        dk = (ends[0][1] - ends[1][1]) / 2
        assert geo.potential_gradient(pt) @ d == pytest.approx(dv, rel=1e-5, abs=1e-12)
        assert -geo.kinetic_force(pt, u) @ d == pytest.approx(dk, rel=1e-5, abs=1e-12)


def test_trajectory_is_reversible_and_conserves_energy(fcc_geometry):
    cl, geo, starts = fcc_geometry
    rng = np.random.default_rng(2)
    pt = geo.point(starts[0])
    geo.factorise(pt)
    w = geo.momentum(pt, rng)
    end, w_end, dh, iters = rhmc.trajectory(geo, pt, w, 0.05, 20)
    assert end is not None and iters > 0
    assert abs(dh) < 0.5                    # a small step conserves H (exact flow: dH = 0)
    back, w_back, dh_back, _ = rhmc.trajectory(geo, end, -w_end, 0.05, 20)
    assert np.linalg.norm(back.x - pt.x) < 1e-6 * np.linalg.norm(end.x - pt.x)
    assert dh_back == pytest.approx(-dh, abs=1e-6)


@pytest.fixture()
def short_trajectories():
    return rhmc.RHMCOptions(trajectory_time=1.5)


@pytest.mark.parametrize("mu,n", [(0.5, 1600), pytest.param(0.0, 3000, marks=pytest.mark.slow)])
def test_rhmc_same_law_as_dense_factorised(mu, n, short_trajectories):
    """4 fcc grains, free boundaries: per-grain shares p_i / P and slice ratios f_j / P against
    the dense factorised chain (P ~ Gamma(dof) is drawn apart: not tested)."""
    kw = dict(grains=[1, 2, 3, 4], mu=mu)
    cl = Cluster.from_packing(fcc_ball(), basis="sparse", **kw)
    dense = Cluster.from_packing(fcc_ball(), basis="dense", **kw)
    a = cl.sample(1.0, n, seed=5, chains=2, method="rhmc", options=short_trajectories)
    b = dense.sample(1.0, 20000, seed=6, chains=2, method="factorised")
    assert a.method == "rhmc" and cl.dof == dense.dof
    assert all(0.5 < c["acceptance"] <= 1.0 for c in a.ess["rhmc_chains"])
    assert_cluster_law(a, b, grains=(0, 2), contacts=(0, 5))


@pytest.mark.slow
def test_rhmc_two_grains_dense_basis(short_trajectories):
    """The sampler needs only the balance rows: a dense-basis cluster runs it too."""
    cl = Cluster.from_packing(two_grains(5), grains=[1, 2], mu=0.5, basis="dense")
    a = cl.sample(1.0, 3000, seed=1, chains=2, method="rhmc", options=short_trajectories)
    b = cl.sample(1.0, 20000, seed=2, chains=2, method="factorised")
    assert_cluster_law(a, b, contacts=(0, 4))


@pytest.mark.slow
def test_rhmc_prescribed_boundary_law_against_rejection(prescribed, short_trajectories):
    """Stress and fixed boundaries (dof 3): RHMC against exact rejection draws of exp(-alpha P)
    on the affine set, every p_i and f_c (slow: ~0.06 s per trajectory here)."""
    (pk, grains, mu, boundary, alpha), ref, x = prescribed
    cl = Cluster.from_packing(pk, grains=grains, mu=mu, boundary=boundary, basis="sparse")
    s = cl.sample(alpha, 2000, seed=2, chains=4, method="rhmc", options=short_trajectories)
    check_prescribed(cl, s, pk, ref, x, 4, f"rhmc {boundary}")


@pytest.mark.parametrize("boundary", ["stress", "fixed"])
def test_rhmc_prescribed_boundaries_keep_balance(boundary, short_trajectories):
    pk0 = fcc_ball()
    grains = list(range(1, 14))
    free = Cluster.from_packing(pk0, grains=grains, mu=0.5)
    s = free.sample(1.0, 100, seed=1, method="rounded")
    pk = _with_dem_forces(pk0, free, (s.normal[-1], s.tangential[-1]))
    cl = Cluster.from_packing(pk, grains=grains, mu=0.5, boundary=boundary, basis="sparse")
    out = cl.sample(1.0, 100, seed=2, chains=2, method="rhmc", options=short_trajectories, burn=10)
    a, b = cl.cone.A, cl.cone.A @ cl.cone.anchor
    x = np.concatenate([out.normal, np.einsum("cak,nca->nck", cl.cone.tangents, out.tangential)
                        .reshape(len(out.normal), -1)], axis=1)
    rel = np.abs(a @ x.T - b[:, None]) / np.maximum(abs(a) @ np.abs(x.T), 1e-300)
    assert rel.max() < 1e-9
    assert np.all(np.linalg.norm(out.tangential, axis=2) <= 0.5 * out.normal * (1 + 1e-9) + 1e-12)
    assert np.std(out.pressure) > 0


def test_rhmc_same_seed_same_samples(short_trajectories):
    cl = Cluster.from_packing(fcc_ball(), grains=list(range(1, 14)), mu=0.5, basis="sparse")
    a = cl.sample(1.0, 20, seed=9, method="rhmc", options=short_trajectories, burn=5)
    b = cl.sample(1.0, 20, seed=9, method="rhmc", options=short_trajectories, burn=5)
    assert np.array_equal(a.normal, b.normal) and np.array_equal(a.tangential, b.tangential)


def test_rhmc_refuses_single_grains_and_directions():
    g = SingleGrain(random_grain(6, rng=np.random.default_rng(1)), mu=0.5)
    with pytest.raises(InvalidInputError, match="rhmc sampler is for clusters"):
        g.sample(1.0, 10, method="rhmc")
    cl = Cluster.from_packing(fcc_ball(), grains=[1, 2, 3, 4], mu=0.5)
    with pytest.raises(InvalidInputError, match="the rhmc sampler takes a RHMCOptions"):
        cl.sample(1.0, 10, method="rhmc", options=HitAndRunOptions(direction="gaussian"))


def test_rhmc_checkpoint_resumes_to_the_same_samples(tmp_path, monkeypatch, short_trajectories):
    """A run killed mid-chain resumes from its checkpoint and ends with the samples of an
    uninterrupted run; a checkpoint of another run is refused."""
    cl = Cluster.from_packing(fcc_ball(), grains=[1, 2, 3, 4], mu=0.5, basis="sparse")
    full = cl.sample(1.0, 40, seed=3, chains=2, method="rhmc", options=short_trajectories, burn=5)
    path = tmp_path / "run.npz"
    monkeypatch.setattr(chains, "CHECKPOINT_SECONDS", 0.0)      # save after every trajectory
    calls = {"n": 0}
    step = rhmc.RHMCChain.step

    def dying_step(self, rng, adapt=False):
        calls["n"] += 1
        if calls["n"] == 37:      # the second chain, 7 samples after its 5 burn-in trajectories
            raise KeyboardInterrupt
        return step(self, rng, adapt)
    monkeypatch.setattr(rhmc.RHMCChain, "step", dying_step)
    with pytest.raises(KeyboardInterrupt):
        cl.sample(1.0, 40, seed=3, chains=2, method="rhmc", options=short_trajectories, burn=5, checkpoint=path)
    monkeypatch.setattr(rhmc.RHMCChain, "step", step)
    resumed = cl.sample(1.0, 40, seed=3, chains=2, method="rhmc", options=short_trajectories, burn=5, checkpoint=path)
    assert np.array_equal(resumed.normal, full.normal)
    assert resumed.ess["rhmc_chains"] == full.ess["rhmc_chains"]
    with pytest.raises(InvalidInputError, match="belongs to another run"):
        cl.sample(1.0, 40, seed=4, chains=2, method="rhmc", options=short_trajectories, burn=5, checkpoint=path)
    with pytest.raises(InvalidInputError, match="checkpoint's folder does not exist"):
        cl.sample(1.0, 40, seed=3, chains=2, method="rhmc", options=short_trajectories, burn=5,
                  checkpoint=tmp_path / "missing" / "run.npz")
    with pytest.raises(InvalidInputError, match="checkpoint is for method='rhmc'"):
        cl.sample(1.0, 40, seed=4, method="local", checkpoint=path)


def test_rhmc_checkpoint_knows_its_target(tmp_path, short_trajectories):
    """Same grains and arguments but other prescribed boundary forces: another target, refused."""
    pk0 = fcc_ball()
    grains = list(range(1, 14))
    free = Cluster.from_packing(pk0, grains=grains, mu=0.5)
    s = free.sample(1.0, 100, seed=1, method="rounded")
    path = tmp_path / "run.npz"
    kw = dict(seed=2, method="rhmc", options=short_trajectories, burn=2, checkpoint=path)
    one = Cluster.from_packing(_with_dem_forces(pk0, free, (s.normal[-1], s.tangential[-1])),
                               grains=grains, mu=0.5, boundary="fixed", basis="sparse")
    out = one.sample(1.0, 4, **kw)
    assert 0.0 <= out.ess["stuck_fraction"] <= 1.0
    other = Cluster.from_packing(_with_dem_forces(pk0, free, (s.normal[-2], s.tangential[-2])),
                                 grains=grains, mu=0.5, boundary="fixed", basis="sparse")
    with pytest.raises(InvalidInputError, match="belongs to another run"):
        other.sample(1.0, 4, **kw)
