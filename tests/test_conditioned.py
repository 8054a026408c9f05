"""Conditioned force ensembles (cvxpy constraints): laws against independent references, the
special cases (force cap, stress and fixed boundaries) as constraints, and bad constraints."""
from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from scipy.linalg import null_space
from scipy.optimize import linprog

from ensembles.errors import InfeasibleContactsError, InvalidInputError
from ensembles.forces import Cluster, SingleGrain, random_grain
from ensembles.forces.conditioning import UnsupportedConstraintError
from ensembles.forces.contact_network import dem_moment
from stat_checks import assert_cluster_law, assert_same_law
from test_cluster import _with_dem_forces, fcc_ball

GRAIN6 = random_grain(6, 3, rng=np.random.default_rng(1))
GRAIN8 = random_grain(8, 3, rng=np.random.default_rng(2))


def _compare_slice(s, ref, contacts, chains=2):
    """f_j / p of contacts and p itself, chain s against the iid reference ``ref`` (mask applied)."""
    for j in contacts:
        assert_same_law(s.ratios[:, j], ref.ratios[:, j], chains=chains, what=f"f_{j}/p")
    assert_same_law(s.pressure, ref.pressure, chains=chains, what="p")


class _Rows:
    """ForceSamples-like view of the accepted rows of an iid sample (the rejection reference)."""

    def __init__(self, s, keep):
        self.normal, self.pressure = s.normal[keep], s.pressure[keep]
        self.ratios = self.normal / self.pressure[:, None]


def test_pressure_window_matches_rejection_from_exact():
    """2 <= p <= 4 on a frictionless grain: the exact sampler's draws inside the window are the
    conditional law; the slice ratios' laws change with p's (they do not, here: a check that the
    window does not bend them), and p's law is the truncated Gamma(dof)."""
    g = SingleGrain(GRAIN6)
    v = g.force_variables()
    s = g.sample(1.0, 20000, seed=1, chains=2, constraints=[v.pressure >= 2.0, v.pressure <= 4.0])
    assert s.method == "conditioned" and s.pressure.min() >= 2.0 - 1e-9 and s.pressure.max() <= 4.0 + 1e-9
    ref = g.sample(1.0, 300000, seed=2, method="exact")
    _compare_slice(s, _Rows(ref, (ref.pressure >= 2.0) & (ref.pressure <= 4.0)), range(3))


def test_binding_cone_matches_rejection_from_exact():
    """||(f_0, f_1)|| <= c p with c at the unconstrained median (half of the law cut away): the
    slice ratios (which the cone bends) against rejection from the exact sampler."""
    g = SingleGrain(GRAIN8)
    ref = g.sample(1.0, 300000, seed=3, method="exact")
    ratio = np.hypot(ref.normal[:, 0], ref.normal[:, 1]) / ref.pressure
    c = float(np.median(ratio))
    v = g.force_variables()
    s = g.sample(1.0, 20000, seed=4, chains=2, constraints=[cp.norm(v.normal[:2]) <= c * v.pressure])
    assert np.all(np.hypot(s.normal[:, 0], s.normal[:, 1]) <= c * s.pressure * (1 + 1e-9))
    _compare_slice(s, _Rows(ref, ratio <= c), range(4))


def _box_rejection(normals, j, a, p_max, n, rng):
    """Frictionless grain with f_j = a and p <= p_max, density exp(-p): uniform draws in the
    bounding box of the polytope (in an orthonormal basis of its affine hull, bounds by LP),
    accepted where every f >= 0 and p <= p_max with probability exp(-(p - p_min)). Independent
    of the samplers' code."""
    z = len(normals)
    rows = np.vstack([normals.T, np.eye(z)[j]])
    q = null_space(rows)
    f0 = np.linalg.lstsq(rows, np.concatenate([np.zeros(3), [a]]), rcond=None)[0]
    k = q.shape[1]

    a_ub = np.vstack([-q, q.sum(0)])
    b_ub = np.concatenate([f0, [p_max - f0.sum()]])

    def lp(c):                     # min c . y over the polytope f0 + q y >= 0, p <= p_max
        return linprog(c, A_ub=a_ub, b_ub=b_ub, bounds=[(None, None)] * k).fun
    bounds = np.array([(lp(e), -lp(-e)) for e in np.eye(k)])
    p_min = lp(q.sum(0)) + f0.sum()
    y = rng.uniform(bounds[:, 0], bounds[:, 1], size=(n, q.shape[1]))
    f = f0 + y @ q.T
    p = f.sum(1)
    keep = np.all(f >= 0, axis=1) & (p <= p_max) & (rng.random(n) < np.exp(-(p - p_min)))
    return f[keep], p[keep]


def test_fixed_force_matches_box_rejection():
    """f_0 = 0.8 fixed and p <= 5 on a frictionless grain (a polytope, not a cone: p is not
    Gamma; the cap bounds it for the box): every other contact's force against rejection."""
    g = SingleGrain(GRAIN6)
    v = g.force_variables()
    s = g.sample(1.0, 20000, seed=5, chains=2, constraints=[v.normal[0] == 0.8, v.pressure <= 5.0])
    np.testing.assert_allclose(s.normal[:, 0], 0.8, rtol=1e-9)
    f, p = _box_rejection(g.normals, 0, 0.8, 5.0, 1_000_000, np.random.default_rng(6))
    assert len(p) > 20000
    for j in range(1, 6):
        assert_same_law(s.normal[:, j], f[:, j], chains=2, what=f"f_{j}")
    assert_same_law(s.pressure, p, chains=2, what="p")


def test_force_cap_by_constraint_equals_f_max():
    """Frictional grain: f_j <= 1 by constraint and SingleGrain(f_max=1) give the same law."""
    capped = SingleGrain(GRAIN6, mu=0.5, f_max=1.0)
    a = capped.sample(1.0, 20000, seed=7, chains=2, method="rounded")
    free = SingleGrain(GRAIN6, mu=0.5)
    v = free.force_variables()
    b = free.sample(1.0, 20000, seed=8, chains=2, constraints=[v.normal <= 1.0])
    assert b.normal.max() <= 1.0 + 1e-9
    for j in range(3):
        assert_same_law(b.normal[:, j], a.normal[:, j], chains=2, reference_iid=False,
                        reference_chains=2, what=f"f_{j}")
    assert_same_law(b.pressure, a.pressure, chains=2, reference_iid=False, reference_chains=2,
                    what="p")


@pytest.fixture(scope="module")
def dem_fcc():
    """13 fcc grains whose 'DEM' forces are one balanced sample of the free cluster."""
    pk = fcc_ball()
    free = Cluster.from_packing(pk, grains=list(range(1, 14)), mu=0.5)
    s = free.sample(1.0, 50, seed=1, method="rounded")
    return _with_dem_forces(pk, free, (s.normal[-1], s.tangential[-1]))


@pytest.mark.slow
def test_stress_boundary_equals_moment_constraint(dem_fcc):
    """A free cluster with its boundary moment fixed by constraint samples the stress boundary's law."""
    grains = list(range(1, 14))
    stress = Cluster.from_packing(dem_fcc, grains=grains, mu=0.5, boundary="stress")
    a = stress.sample(1.0, 8000, seed=2, chains=2, method="rounded")
    free = Cluster.from_packing(dem_fcc, grains=grains, mu=0.5)
    v = free.force_variables()
    b = free.sample(1.0, 8000, seed=3, chains=2, constraints=[v.moment == dem_moment(free.contacts)])
    np.testing.assert_allclose(free.moment_rows() @ np.concatenate(
        [b.normal[-1], (np.einsum("jab,ja->jb", free.cone.tangents, b.tangential[-1])).ravel()]),
        dem_moment(free.contacts), rtol=1e-6, atol=1e-9)
    assert_cluster_law(b, a, grains=(0, 5), contacts=(0, 20), shares=False)


def test_fixed_boundary_equals_fixed_constraints(dem_fcc):
    """A free cluster with its boundary contacts' variables fixed by constraint to the values
    boundary='fixed' uses samples the same law of the inner contacts and the grains' p_i."""
    grains = list(range(1, 14))
    fixed = Cluster.from_packing(dem_fcc, grains=grains, mu=0.5, boundary="fixed")
    a = fixed.sample(1.0, 8000, seed=4, chains=2, method="rounded")
    free = Cluster.from_packing(dem_fcc, grains=grains, mu=0.5)
    keep_c = ~free.contacts.boundary
    var_keep = np.concatenate([keep_c, np.repeat(keep_c, 2)])
    v = free.force_variables()
    b = free.sample(1.0, 8000, seed=5, chains=2,
                    constraints=[v.x[np.flatnonzero(~var_keep)] == fixed.fixed_values])
    inner = np.flatnonzero(keep_c)
    for g in (0, 5):
        assert_same_law(b.grain_pressure[:, g], a.grain_pressure[:, g], chains=2,
                        reference_iid=False, reference_chains=2, what=f"p_{g}")
    for k in (0, 3):
        assert_same_law(b.normal[:, inner[k]], a.normal[:, k], chains=2, reference_iid=False,
                        reference_chains=2, what=f"f of inner contact {k}")


def test_bad_constraints_get_typed_errors():
    g = SingleGrain(GRAIN6)
    v = g.force_variables()
    with pytest.raises(InfeasibleContactsError, match="infeasible"):
        g.sample(1.0, 100, constraints=[v.normal[0] == -1.0])
    with pytest.raises(InfeasibleContactsError, match="no interior"):
        g.sample(1.0, 100, constraints=[v.normal[0] <= 0.3, v.normal[0] >= 0.3])
    with pytest.raises(UnsupportedConstraintError, match="not supported|not affine|only affine"):
        g.sample(1.0, 100, constraints=[cp.exp(v.normal[0]) <= 2.0])
    other = cp.Variable(6)
    with pytest.raises(UnsupportedConstraintError, match="not this model's force variables"):
        g.sample(1.0, 100, constraints=[other[0] == 1.0])
    with pytest.raises(UnsupportedConstraintError, match="not a cvxpy constraint"):
        g.sample(1.0, 100, constraints=["f_0 = 1"])
    with pytest.raises(InvalidInputError, match="conditioned sampler"):
        g.sample(1.0, 100, method="factorised", constraints=[v.pressure <= 3.0])
    with pytest.raises(InvalidInputError, match="add it as a constraint"):
        g.sample(1.0, 100, total_pressure=2.0, constraints=[v.pressure <= 3.0])
    with pytest.raises(InfeasibleContactsError, match="determine every force"):
        g.sample(1.0, 100, constraints=[v.normal[:3] == [0.5, 0.5, 0.5]])
    sparse_cl = Cluster.from_packing(fcc_ball(), grains=[1, 2, 3, 4], mu=0.5, basis="sparse")
    w = sparse_cl.force_variables()
    with pytest.raises(InvalidInputError, match="dense null-space basis"):
        sparse_cl.sample(1.0, 100, constraints=[w.pressure <= 3.0])
