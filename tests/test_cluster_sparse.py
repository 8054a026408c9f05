"""Clusters without a dense null-space basis (basis='sparse'): the sparse projector, its rank, and
the sparse local sampler against the dense samplers; pinned contacts removed automatically."""
import numpy as np
import pytest

from ensembles.errors import InvalidInputError, SamplerError
from ensembles.forces.samplers.local import LocalOptions
from ensembles.forces import Cluster
from ensembles.forces import cluster as cluster_module
from ensembles.forces import null_projector
from ensembles.forces.null_projector import DEPENDENT_PIVOT, NullProjector
from stat_checks import assert_cluster_law
from test_cluster import _with_dem_forces, check_prescribed, fcc_ball, prescribed, two_grains  # noqa: F401


def _centre_grain(p):
    return p.ids[np.argmin(np.linalg.norm(p.positions - p.positions.mean(axis=0), axis=1))]


@pytest.mark.parametrize("mu", [0.0, 0.5])
@pytest.mark.parametrize("make", ["fcc", "two"])
def test_sparse_dof_equals_dense(make, mu):
    pk, grains = (fcc_ball(), list(range(1, 14))) if make == "fcc" else (two_grains(5), [1, 2])
    dense = Cluster.from_packing(pk, grains=grains, mu=mu, basis="dense")
    sp = Cluster.from_packing(pk, grains=grains, mu=mu, basis="sparse")
    assert sp.cone.sparse and not dense.cone.sparse
    assert sp.dof == dense.dof


@pytest.mark.parametrize("boundary", ["free", "stress"])
def test_sparse_rank_on_a_packing_cluster(p55, boundary):
    """37 grains of the 55.5 Pa packing: three balance rows are combinations of the others (with
    fixed stress too: its six symmetric moment rows are independent); their pivots sit orders of magnitude below
    the independent rows', and the dimension equals the dense SVD's."""
    kw = dict(seed_grain=_centre_grain(p55), shells=3, boundary=boundary)
    dense = Cluster.from_packing(p55, basis="dense", **kw)
    sp = Cluster.from_packing(p55, basis="sparse", **kw)
    assert sp.dof == dense.dof
    piv = sp.projector.pivots
    dependent, independent = piv[piv < DEPENDENT_PIVOT], piv[piv >= DEPENDENT_PIVOT]
    assert dependent.size == sp.projector._a.shape[0] - sp.projector.rank
    assert dependent.max(initial=0) < 1e-2 * DEPENDENT_PIVOT and independent.min() > 1e2 * DEPENDENT_PIVOT


def test_projector_directions_stay_in_the_null_space_and_restore(p55):
    cl = Cluster.from_packing(p55, seed_grain=_centre_grain(p55), shells=3, basis="sparse")
    pr, a, c = cl.projector, cl.cone.A, cl.cone.c
    rng = np.random.default_rng(3)
    for _ in range(5):
        u = pr.direction(rng.standard_normal(cl.cone.m))
        assert np.linalg.norm(a @ u) <= 1e-12 * np.linalg.norm(abs(a) @ np.abs(u))
        assert abs(c @ u) <= 1e-12 * (np.abs(c) @ np.abs(u))
    x = cl.interior.x + 1e-3 * rng.standard_normal(cl.cone.m)
    assert pr.residual(x) > 1e-6
    pr.restore(x)
    assert pr.residual(x) < 1e-13
    with pytest.raises(SamplerError, match="scale must be finite and positive"):
        NullProjector(a, np.zeros(cl.cone.m))
    from scipy import sparse
    with pytest.raises(SamplerError, match="metric must be a finite"):
        NullProjector(a, sparse.identity(cl.cone.m + 1))


def test_dependent_row_above_the_pivot_threshold_is_found(p55, monkeypatch):
    """A dependent row whose pivot passes DEPENDENT_PIVOT (as on a whole interior with fixed stress,
    pivot 1.5e-8) makes the independent rows' factor singular: the projector takes the smallest
    kept pivots as dependent until its projection satisfies every row, and gets the same rank."""
    kw = dict(seed_grain=_centre_grain(p55), shells=3, boundary="stress", basis="sparse")
    a = Cluster.from_packing(p55, **kw).cone.A
    ref = NullProjector(a, np.ones(a.shape[1]))
    piv = ref.pivots
    top = np.sort(piv[piv < DEPENDENT_PIVOT])[-2:]       # the two largest dependent pivots
    monkeypatch.setattr(null_projector, "DEPENDENT_PIVOT", np.sqrt(top[0] * top[1]))
    pr = NullProjector(a, np.ones(ref.m))
    assert np.sum(piv >= null_projector.DEPENDENT_PIVOT) == ref.rank + 1     # one passes
    assert pr.rank == ref.rank and np.array_equal(pr.independent, ref.independent)
    u = pr.direction(np.random.default_rng(1).standard_normal(ref.m))
    assert np.linalg.norm(a @ u) <= 1e-12 * np.linalg.norm(abs(a) @ np.abs(u))
    monkeypatch.setattr(null_projector, "MAX_DEMOTED", 0)       # no second try: refused
    with pytest.raises(SamplerError, match="left out as dependent"):
        NullProjector(a, np.ones(ref.m))


def test_projector_solves_blocks_of_columns_as_single_ones_and_refuses_indefinite(p55):
    from scipy import sparse
    from ensembles.forces.null_projector import SparseCholesky
    cl = Cluster.from_packing(p55, seed_grain=_centre_grain(p55), shells=2, basis="sparse")
    pr = cl.projector
    g = np.random.default_rng(4).standard_normal((cl.cone.m, 7))
    block = pr.project(g)           # one call for 7 columns (the billiard's fills)
    single = np.column_stack([pr.project(g[:, k].copy()) for k in range(7)])
    assert np.abs(block - single).max() <= 1e-12 * np.abs(single).max()
    u = pr.direction(g)              # force space: balanced
    assert np.abs(cl.cone.A @ u).max() <= 1e-12 * np.abs(cl.cone.A).max() * np.abs(u).max()
    with pytest.raises(SamplerError, match="not positive definite"):
        SparseCholesky(sparse.csc_matrix(np.array([[1.0, 2.0], [2.0, 1.0]])))


@pytest.mark.parametrize("mu", [0.0, 0.5])
def test_sparse_local_same_law_as_dense_factorised(mu):
    """4 fcc grains, free boundaries (the dense local test's cluster): sparse local moves plus
    projected Gaussian moves against the dense factorised chain, per-grain shares p_i / P and
    slice ratios (P ~ Gamma(dof) is drawn apart: not tested)."""
    kw = dict(grains=[1, 2, 3, 4], mu=mu)
    sp = Cluster.from_packing(fcc_ball(), basis="sparse", **kw)
    sp.local_radius = 0
    dense = Cluster.from_packing(fcc_ball(), basis="dense", **kw)
    # the slice ratio f_0 / p mixes slowly here (ESS 20-70 per 20000 sweeps, by seed and
    # round-off): 80000 sweeps keep the ESS-based tolerance meaningful
    a = sp.sample(1.0, 80000, seed=5, chains=2, method="local")
    b = dense.sample(1.0, 20000, seed=6, chains=2, method="factorised")
    assert a.method == "local" and sp.dof == dense.dof
    assert_cluster_law(a, b, grains=(0, 2), contacts=(0, 7))


def test_sparse_global_moves_alone_same_law():
    """Two grains (no local regions smaller than the cluster): only the projected moves act."""
    sp = Cluster.from_packing(two_grains(5), grains=[1, 2], mu=0.5, basis="sparse")
    assert sp.local_moves().n == 0
    dense = Cluster.from_packing(two_grains(5), grains=[1, 2], mu=0.5, basis="dense")
    a = sp.sample(1.0, 20000, seed=1, chains=2, method="local",
                  options=LocalOptions(global_moves=4))
    b = dense.sample(1.0, 20000, seed=2, chains=2, method="factorised")
    assert_cluster_law(a, b, grains=(0,), contacts=(0, 4))


def test_sparse_local_prescribed_boundary_law_against_rejection(prescribed):
    """Stress and fixed boundaries: the sparse local sampler (projected Gaussian moves on the
    affine set) against exact rejection draws of exp(-alpha P): every p_i and f_c."""
    (pk, grains, mu, boundary, alpha), ref, x = prescribed
    cl = Cluster.from_packing(pk, grains=grains, mu=mu, boundary=boundary, basis="sparse")
    s = cl.sample(alpha, 8000, seed=2, chains=4, method="local")
    check_prescribed(cl, s, pk, ref, x, 4, f"sparse local {boundary}")


@pytest.mark.parametrize("boundary", ["stress", "fixed"])
def test_sparse_prescribed_boundaries_keep_balance(boundary):
    pk0 = fcc_ball()
    grains = list(range(1, 14))
    free = Cluster.from_packing(pk0, grains=grains, mu=0.5)
    s = free.sample(1.0, 100, seed=1, method="rounded")
    pk = _with_dem_forces(pk0, free, (s.normal[-1], s.tangential[-1]))
    cl = Cluster.from_packing(pk, grains=grains, mu=0.5, boundary=boundary, basis="sparse")
    dense = Cluster.from_packing(pk, grains=grains, mu=0.5, boundary=boundary, basis="dense")
    assert cl.dof == dense.dof > 0
    out = cl.sample(1.0, 1000, seed=2, chains=2, method="local")
    a, b = cl.cone.A, cl.cone.A @ cl.cone.anchor
    x = np.concatenate([out.normal, np.einsum("cak,nca->nck", cl.cone.tangents, out.tangential)
                        .reshape(len(out.normal), -1)], axis=1)
    rel = np.abs(a @ x.T - b[:, None]) / np.maximum(abs(a) @ np.abs(x.T), 1e-300)
    assert rel.max() < 1e-9
    assert np.all(np.linalg.norm(out.tangential, axis=2) <= 0.5 * out.normal * (1 + 1e-9) + 1e-12)
    assert np.std(out.pressure) > 0


def test_sparse_same_seed_same_samples():
    sp = Cluster.from_packing(fcc_ball(), grains=list(range(1, 14)), mu=0.5, basis="sparse")
    a = sp.sample(1.0, 200, seed=9, method="local")
    b = sp.sample(1.0, 200, seed=9, method="local")
    assert np.array_equal(a.normal, b.normal) and np.array_equal(a.tangential, b.tangential)


def test_sparse_cluster_refuses_other_samplers_and_bad_arguments():
    pk, grains = fcc_ball(), list(range(1, 14))
    sp = Cluster.from_packing(pk, grains=grains, mu=0.5, basis="sparse")
    for method in ("factorised", "rounded", "plain"):
        with pytest.raises(InvalidInputError, match="only the local, rhmc and billiard samplers"):
            sp.sample(1.0, 10, method=method)
    with pytest.raises(InvalidInputError, match="global_moves must be an integer >= 1"):
        sp.sample(1.0, 10, method="local", options=LocalOptions(global_moves=0))
    with pytest.raises(InvalidInputError, match="the rhmc sampler takes a RHMCOptions"):
        sp.sample(1.0, 10, method="rhmc", options=LocalOptions(global_moves=4))
    dense = Cluster.from_packing(pk, grains=grains, mu=0.5, basis="dense")
    with pytest.raises(InvalidInputError, match="global_moves is for sparse clusters"):
        dense.sample(1.0, 10, method="local", options=LocalOptions(global_moves=4))
    with pytest.raises(InvalidInputError, match="basis must be"):
        Cluster.from_packing(pk, grains=grains, basis="qr")


def test_dense_basis_refused_above_its_limit(monkeypatch):
    monkeypatch.setattr(cluster_module, "MAX_DENSE_VARIABLES", 10)
    with pytest.raises(SamplerError, match="dense null-space limit"):
        Cluster.from_packing(fcc_ball(), grains=list(range(1, 14)), basis="dense")
    auto = Cluster.from_packing(fcc_ball(), grains=list(range(1, 14)))
    assert auto.cone.sparse


def test_pinned_contacts_pick_the_weaker_end():
    """A contact pinned at zero force in every balanced network (margin ~1e-17 at the interior
    point optimum, against >= 1e-6 elsewhere) drops its end grain with fewer contacts."""
    cl = Cluster.from_packing(fcc_ball(), grains=list(range(1, 20)), mu=0.5)   # 6 outer grains
    a, b = cl.contact_ends
    count = np.bincount(np.concatenate([a, b[b >= 0]]))
    inner = np.flatnonzero((b >= 0) & (count[a] != count[np.maximum(b, 0)]))
    for k, expect in ((inner[0], min((a[inner[0]], b[inner[0]]), key=lambda g: count[g])),
                      (np.flatnonzero(b < 0)[0], a[np.flatnonzero(b < 0)[0]])):
        x = cl.interior.x.copy()
        x[k] = 1e-17
        x[cl.cone.z + 2 * k: cl.cone.z + 2 * k + 2] = 0.0
        assert cluster_module._pinned_grains(cl, x).tolist() == [expect]
    assert cluster_module._pinned_grains(cl, cl.interior.x) is None


@pytest.mark.slow
def test_large_cluster_with_pinned_contacts_is_repaired(p55):
    """11 contact shells (2230 grains) of the 55.5 Pa packing: a two-contact grain pins two
    contact forces to zero (t* 2e-14); it is dropped, and the rest has an interior (t* z 0.024)."""
    cl = Cluster.from_packing(p55, seed_grain=_centre_grain(p55), shells=11, basis="sparse")
    assert 5358 in cl.dropped.tolist() and 5358 not in cl.grain_ids.tolist()
    assert cl.t_star * cl.cone.z > 1e-3


def test_mixing_values_are_shares_with_free_boundaries():
    """Free boundaries: p_i / P per sample (rows sum to 1, P drawn apart); prescribed: p_i."""
    pk0 = fcc_ball()
    free = Cluster.from_packing(pk0, grains=list(range(1, 14)), mu=0.5, basis="sparse")
    s = free.sample(1.0, 200, seed=3, method="local")
    share = free.mixing_values(s)
    np.testing.assert_allclose(share.sum(axis=1), 1.0, rtol=1e-12)
    assert np.std(s.pressure) > 0 and np.allclose(share * s.pressure[:, None], s.grain_pressure)
    pk = _with_dem_forces(pk0, free, (s.normal[-1], s.tangential[-1]))
    stress = Cluster.from_packing(pk, grains=list(range(1, 14)), mu=0.5, boundary="stress")
    t = stress.sample(1.0, 100, seed=4)
    assert stress.mixing_values(t) is t.grain_pressure


@pytest.mark.parametrize("boundary", ["free", "stress"])
def test_chain_starts_balance_and_lie_inside_on_a_dense_basis_packing_cluster(p55, boundary):
    """The analytic centre that rhmc and the billiard start from (``constraint_rows``) on a
    dense-basis cluster of the packing (dependent balance rows): on its constraint set to 1e-9
    and strictly inside the cones (its Newton steps once drifted 11% off the set, and every
    billiard path from there was refused)."""
    from ensembles.forces.barrier import barrier
    from ensembles.forces.barrier_metric import constraint_rows
    cl = Cluster.from_packing(p55, seed_grain=_centre_grain(p55), shells=4, boundary=boundary,
                              basis="dense")
    a = cl.cone.A
    rhs = 0.0 if cl.cone.anchor is None else a @ cl.cone.anchor
    for x in constraint_rows(cl)[3]:
        assert np.linalg.norm(a @ x - rhs) <= 1e-9 * np.linalg.norm(abs(a) @ np.abs(x))
        assert barrier(cl.cone, x)[2] is not None
    if boundary == "free":
        out = cl.sample(1.0, 20, seed=1, chains=2, method="billiard", burn=10)
        assert all(c["rejected"] == 0 for c in out.ess["billiard_chains"])


def test_chain_start_outside_the_cones_is_refused(monkeypatch):
    """A centre the restore cannot bring inside the cones is refused with a typed error, not
    sampled from."""
    from ensembles.forces import barrier_metric
    cl = Cluster.from_packing(fcc_ball(), grains=[1, 2, 3, 4], mu=0.5, basis="dense")
    def outside(cone, x0, *args, **kw):
        x = x0.copy()
        x[0] = -10.0 * x[0]             # one normal force tensile
        return x, None, 0
    monkeypatch.setattr(barrier_metric, "analytic_centre", outside)
    with pytest.raises(SamplerError, match="analytic centre is off its constraint set"):
        barrier_metric.constraint_rows(cl)


@pytest.mark.slow
@pytest.mark.parametrize("boundary", ["fixed"])
def test_prescribed_samplers_agree_on_a_mid_size_cluster(boundary):
    """13 jittered fcc grains, mu = 0.5, fixed boundary (dof 36): too many dimensions for
    rejection, so the dense rounded chain and the sparse local sampler are checked against each
    other on every grain's p_i and on contacts' f_c quantiles, 4 independent chains each: the
    tolerance takes the larger of the ESS-based and the between-chain errors. Not with a stress
    boundary: there the set has dof 276 and in 20000 samples per sampler the ESS of a grain's
    p_i was 9 (rounded), 3 (local), 15 (conditioned on the moment): the chains disagree by 15%
    without having mixed, which tests nothing; the stress law is tested against rejection on
    small clusters (test_cluster.py) and as a moment constraint (test_conditioned.py)."""
    from test_cluster import balanced, make_packing
    pk = fcc_ball()
    pos = pk.positions + 0.03 * np.random.default_rng(2).standard_normal(pk.positions.shape)
    grains = list(range(1, 14))
    pk = balanced(make_packing(pos, pk.pairs), grains, 0.5)
    kw = dict(grains=grains, mu=0.5, boundary=boundary)
    dense = Cluster.from_packing(pk, basis="dense", **kw)
    sp = Cluster.from_packing(pk, basis="sparse", **kw)
    a = dense.sample(300.0, 40000, seed=1, chains=4, method="rounded")
    b = sp.sample(300.0, 40000, seed=2, chains=4, method="local")
    assert_cluster_law(a, b, grains=range(13), contacts=(0, 5, 11, 20, 30), chains=4,
                       reference_chains=4, shares=False)
