"""Cluster force network ensemble: one-grain and two-grain clusters against independent results."""
import numpy as np
import pytest
from scipy.linalg import null_space
from scipy.optimize import linprog

from dem_reference.packing import Packing
from ensembles.errors import InfeasibleContactsError, InvalidInputError
from ensembles.forces.samplers.hit_and_run import HitAndRunOptions
from ensembles.forces import Cluster, SingleGrain, random_grain
from reference import ClusterReference
from stat_checks import assert_cluster_law, assert_mean, assert_prescribed_law, assert_same_law

R = 0.5


def make_packing(centres, pairs, forces=None):
    """Equal spheres (radius R) at ``centres`` (ids 1..), contacts ``pairs`` (ids), midpoint
    contact points, given forces on the first grain (zeros by default)."""
    pos = np.asarray(centres, float)
    pairs = np.asarray(pairs, int)
    cp = 0.5 * (pos[pairs[:, 0] - 1] + pos[pairs[:, 1] - 1])
    f = np.zeros((len(pairs), 3)) if forces is None else np.asarray(forces, float)
    return Packing(np.arange(1, len(pos) + 1), pos, np.full(len(pos), R), pairs, f, f, f * 0, cp,
                   np.zeros(0, int), np.zeros(0, int), np.zeros((0, 3)), np.array([[-9, 9]] * 3, float), {})


def star(normals):
    n = np.asarray(normals)
    centres = np.vstack([[0, 0, 0], 2 * R * n])
    return make_packing(centres, [(1, k + 2) for k in range(len(n))])


def two_grains(seed=4, outside=4):
    """Grains 1 at the origin and 2 at +x, touching; each with ``outside`` more outside neighbours."""
    rng = np.random.default_rng(seed)
    n1 = random_grain(outside + 1, 3, rng=rng)
    n1 = n1 @ _rot_to_x(n1[0]).T          # first contact of grain 1 points along +x
    n2 = random_grain(outside + 1, 3, rng=rng)
    n2 = n2 @ _rot_to_x(n2[0]).T * np.array([-1, 1, 1])   # first contact of grain 2 along -x
    c2 = np.array([2 * R, 0, 0])
    centres = [[0, 0, 0], c2] + [2 * R * v for v in n1[1:]] + [c2 + 2 * R * v for v in n2[1:]]
    pairs = [(1, 2)] + [(1, 3 + k) for k in range(outside)] + \
        [(2, 3 + outside + k) for k in range(outside)]
    return make_packing(centres, pairs)


def fcc_ball(shells=2.05):
    """fcc grains (touching neighbours at 2R) within ``shells`` neighbour distances of the origin;
    contacts between all touching pairs. The origin grain is id 1, its 12 neighbours ids 2..13."""
    g = np.array([(i, j, k) for i in range(-3, 4) for j in range(-3, 4) for k in range(-3, 4)
                  if (i + j + k) % 2 == 0], float) * (2 * R / np.sqrt(2))
    g = g[np.linalg.norm(g, axis=1) <= shells * 2 * R + 1e-9]
    g = g[np.argsort(np.linalg.norm(g, axis=1), kind="stable")]
    d = np.linalg.norm(g[:, None] - g[None], axis=2)
    i, j = np.nonzero(np.triu(np.abs(d - 2 * R) < 1e-9))
    return make_packing(g, np.stack([i + 1, j + 1], axis=1))


def _rot_to_x(v):
    """A rotation taking unit vector v to +x."""
    v = v / np.linalg.norm(v)
    x = np.array([1.0, 0, 0])
    w = np.cross(v, x)
    s, c = np.linalg.norm(w), v @ x
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([-1.0, -1.0, 1.0])
    k = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]) / s
    return np.eye(3) + s * k + (1 - c) * k @ k


@pytest.mark.parametrize("method", ["rounded", "auto"])
@pytest.mark.parametrize("mu", [0.0, 0.5])
def test_one_grain_cluster_equals_single_grain(mu, method):
    """Against SingleGrain's sampler: the rounded chain (p not factorised: its Gamma law is
    tested) and the cluster's default sampler (the billiard, p drawn apart), on f_j / p."""
    n = random_grain(6, 3, mu=mu, rng=np.random.default_rng(3))
    cl = Cluster.from_packing(star(n), grains=[1], mu=mu)
    g = SingleGrain(n, mu=mu)
    assert cl.dof == g.dof
    a = cl.sample(1.0, 20000, seed=1, chains=2, method=method)
    b = g.sample(1.0, 20000, seed=2, chains=2)
    if a.method == "rounded":
        assert_mean(a.pressure, g.dof, chains=2)
    for j in range(6):
        assert_same_law(a.ratios[:, j], b.ratios[:, j], chains=2, reference_iid=False, reference_chains=2)
    np.testing.assert_allclose(a.grain_pressure[:, 0], a.pressure, rtol=1e-12)


def test_two_grain_cluster_against_lp_rejection():
    """Frictionless, free boundary: the slice {sum_i p_i = 1} sampled exactly by rejection."""
    pk = two_grains()
    cl = Cluster.from_packing(pk, grains=[1, 2], mu=0.0)
    pos = pk.positions
    # independent constraints: force on grain g from contact (i, j) is -f n (g = i) or +f n (g = j)
    A = np.zeros((6, len(pk.pairs)))
    for c, (i, j) in enumerate(pk.pairs):
        n = (pos[j - 1] - pos[i - 1]) / np.linalg.norm(pos[j - 1] - pos[i - 1])
        A[3 * (i - 1):3 * i, c] -= n               # i is grain 1 or 2 in every pair
        if j == 2:
            A[3:6, c] += n
    w = np.ones(len(pk.pairs))
    w[0] = 2.0                                      # the shared contact is in both pressures
    assert cl.dof == len(pk.pairs) - 6
    eq = np.vstack([A, w])
    rhs = np.r_[np.zeros(6), 1.0]
    basis = null_space(eq)
    x0 = linprog(np.zeros(len(w)), A_eq=eq, b_eq=rhs, bounds=[(0, None)] * len(w)).x
    lo, hi = [], []
    for k in range(basis.shape[1]):
        for sgn, store in ((1, lo), (-1, hi)):
            r = linprog(sgn * basis[:, k], A_eq=eq, b_eq=rhs, bounds=[(0, None)] * len(w))
            store.append(basis[:, k] @ r.x - basis[:, k] @ x0)
    rng = np.random.default_rng(0)
    y = np.array(lo) + (np.array(hi) - np.array(lo)) * rng.random((400000, basis.shape[1]))
    x = x0 + y @ basis.T
    ref = x[np.all(x >= 0, axis=1)][:30000]
    s = cl.sample(1.0, 40000, seed=3, chains=2)
    u = s.normal / s.pressure[:, None]
    for c in (0, 1, 5):
        assert_same_law(u[:, c], ref[:, c], chains=2, what=f"f_{c}/p")
    # grain 1's share p_1 / P: the shared contact and its 4 outside ones (P = 1 on the slice)
    assert_same_law(s.grain_pressure[:, 0] / s.pressure, ref[:, :5].sum(axis=1), chains=2,
                    what="p_1/P")


def test_total_pressure_gamma_frictional_two_grains():
    """The rounded chain moves p with the forces (it does not draw p from Gamma, as the
    factorised samplers do): alpha p against iid Gamma(dof) in mean and quantiles."""
    cl = Cluster.from_packing(two_grains(5), grains=[1, 2], mu=0.5)
    assert cl.dof == 3 * 9 - 12
    s = cl.sample(2.0, 20000, seed=4, chains=2, method="rounded")
    ap = 2.0 * s.pressure
    ref = np.random.default_rng(5).gamma(cl.dof, size=40000)
    assert_same_law(ap, ref, chains=2, what="alpha p")
    assert_mean(ap ** 2, cl.dof * (cl.dof + 1), chains=2)


def test_isostatic_two_grain_cluster():
    """Frictionless, each grain with the shared contact and 3 outside ones: 7 forces, 6 balance
    rows, dof 1; the unique balanced network (null vector of independently written rows) fixes
    every ratio f_c / p (p ~ Gamma(1) is drawn apart: not tested)."""
    pk = two_grains(9, outside=3)
    cl = Cluster.from_packing(pk, grains=[1, 2], mu=0.0)
    assert cl.dof == 1 and len(cl.dropped) == 0
    pos = pk.positions
    A = np.zeros((6, len(pk.pairs)))
    for c, (i, j) in enumerate(pk.pairs):
        n = (pos[j - 1] - pos[i - 1]) / np.linalg.norm(pos[j - 1] - pos[i - 1])
        A[3 * (i - 1):3 * i, c] -= n
        if j == 2:
            A[3:6, c] += n
    ref = null_space(A)[:, 0]
    ref = ref / (ref.sum() + ref[0])           # p = sum of grain pressures: shared contact twice
    s = cl.sample(2.0, 4000, seed=1, chains=2)
    np.testing.assert_allclose(s.normal / s.pressure[:, None], np.broadcast_to(ref, s.normal.shape),
                               atol=1e-9)
    assert s.ess["min_f_over_p"] == s.n         # determined, not stuck


def _with_dem_forces(pk, cl, sample_row):
    """A packing whose forces are one sample of a free cluster (balanced by construction)."""
    cc = cl.contacts
    f, t = sample_row
    force = -f[:, None] * cc.normal + t
    n_pairs = len(pk.pairs)
    return Packing(pk.ids, pk.positions, pk.radii, pk.pairs, force[:n_pairs], -f[:n_pairs, None] * cc.normal[:n_pairs],
                   t[:n_pairs], pk.contact_point, pk.wall_index, pk.wall_grain, pk.wall_force, pk.box, {})


def with_contact_points(pk, points):
    """The packing with other contact points (torque arms; ``make_packing`` puts them midway)."""
    return Packing(pk.ids, pk.positions, pk.radii, pk.pairs, pk.force, pk.force, pk.force * 0,
                   np.asarray(points, float), pk.wall_index, pk.wall_grain, pk.wall_force, pk.box, {})


def balanced(pk, grains, mu, seed=1):
    """``pk`` with "DEM" forces: one free-boundary sample of the cluster (balanced exactly)."""
    free = Cluster.from_packing(pk, grains=grains, mu=mu)
    s = free.sample(1.0, 100, seed=seed, method="rounded")
    t = s.tangential[-1] if mu > 0 else np.zeros(s.normal.shape[1:] + (3,))
    return _with_dem_forces(pk, free, (s.normal[-1], t))


# Prescribed boundaries on equal touching spheres pin the total pressure (virial: sum of f times
# branch length is fixed by the boundary's forces or stress), so exp(-alpha P) would be flat on
# the affine set. These cases vary the arms so that alpha P spreads by ~3-5 and the tilt counts.
def stress_star():
    """One frictional grain (z = 5, dof 3) with boundary stress, contact points 0.6-1.4 R from
    its centre along the normals; alpha P spans ~3 on the set."""
    n = random_grain(5, 3, mu=0.5, rng=np.random.default_rng(3))
    arms = np.random.default_rng(4).uniform(0.3, 0.7, 5)
    pk = make_packing(np.vstack([[0, 0, 0], 2 * R * n]), [(1, k + 2) for k in range(5)])
    return balanced(with_contact_points(pk, arms[:, None] * n), [1], 0.5), [1], 0.5, "stress", 10.0


def fixed_ball():
    """13 fcc grains, centres jittered by 0.06 R (branch lengths differ), frictionless, fixed
    boundary forces: dof 3; alpha P spans ~5 on the set."""
    pk = fcc_ball()
    pos = pk.positions + 0.03 * np.random.default_rng(2).standard_normal(pk.positions.shape)
    grains = list(range(1, 14))
    return balanced(make_packing(pos, pk.pairs), grains, 0.0), grains, 0.0, "fixed", 1000.0


PRESCRIBED = {"stress": stress_star, "fixed": fixed_ball}


def prescribed_reference(case, n=20000, seed=0):
    """(packing, grains, mu, boundary, alpha) of a PRESCRIBED case and exact draws of its law
    from ``reference.ClusterReference``: grain pressures and normal forces by packing pair."""
    pk, grains, mu, boundary, alpha = PRESCRIBED[case]()
    ref = ClusterReference(pk, grains, mu, boundary, alpha)
    x = ref.sample(n, np.random.default_rng(seed))
    return (pk, grains, mu, boundary, alpha), ref, x


def check_prescribed(cl, s, pk, ref, x, chains, what):
    """``s`` (a run on ``cl``) against the reference draws: every grain's p_i and every sampled
    contact's f_c (matched to the packing's pairs by contact point)."""
    cc = cl.contacts
    keep = ~cc.boundary if cl.boundary == "fixed" else np.ones(len(cc.a), bool)
    points = np.asarray(pk.contact_point)[ref.pairs]
    col = [int(np.argmin(np.linalg.norm(points - p, axis=1))) for p in cc.point[keep]]
    assert len(set(col)) == len(col) == s.normal.shape[1]
    order = [ref.grain_of[r] for r in pk.rows(cl.grain_ids)]
    assert_prescribed_law(s, range(len(col)), ref.grain_pressures(x)[:, order],
                          x[:, :ref.z][:, col], chains, what=what)


@pytest.fixture(scope="module", params=sorted(PRESCRIBED))
def prescribed(request):
    return prescribed_reference(request.param)


@pytest.mark.parametrize("method", ["rounded", "local"])
def test_prescribed_boundary_law_against_rejection(prescribed, method):
    """Stress and fixed boundaries (dense basis): the rounded chain on the affine set and the
    local sampler against exact rejection draws of exp(-alpha P) on the set: every grain's p_i
    and every contact's f_c."""
    (pk, grains, mu, boundary, alpha), ref, x = prescribed
    cl = Cluster.from_packing(pk, grains=grains, mu=mu, boundary=boundary, basis="dense")
    assert cl.dof == ref.basis.shape[1] == 3
    s = cl.sample(alpha, 20000, seed=2, chains=4, method=method)
    check_prescribed(cl, s, pk, ref, x, 4, f"{boundary} {method}")


@pytest.mark.parametrize("boundary", ["stress", "fixed"])
def test_prescribed_boundaries_keep_balance_along_the_chain(boundary):
    """13 fcc grains (a centre and its 12 neighbours) inside a second shell; "DEM" forces are one
    free-boundary sample, so they balance exactly."""
    pk0 = fcc_ball()
    grains = list(range(1, 14))
    free = Cluster.from_packing(pk0, grains=grains, mu=0.5)
    s = free.sample(1.0, 100, seed=1, method="rounded")
    pk = _with_dem_forces(pk0, free, (s.normal[-1], s.tangential[-1]))
    cl = Cluster.from_packing(pk, grains=grains, mu=0.5, boundary=boundary)
    assert cl.dof > 0
    assert cl.dem_residual < 1e-12
    out = cl.sample(1.0, 1000, seed=2, chains=2)
    a = cl.cone.A
    b = a @ cl.cone.anchor
    x = np.concatenate([out.normal, np.einsum("cak,nca->nck", cl.cone.tangents, out.tangential).reshape(len(out.normal), -1)], axis=1)
    scale = np.abs(a) @ np.abs(x.T)
    rel = np.abs(a @ x.T - b[:, None]) / np.maximum(scale, 1e-300)
    assert rel.max() < 1e-9
    assert np.all(np.linalg.norm(out.tangential, axis=2) <= 0.5 * out.normal * (1 + 1e-9) + 1e-12)
    assert np.std(out.pressure) > 0          # it moves


def test_no_dof_and_bad_arguments():
    n = random_grain(4, 3, rng=np.random.default_rng(1))
    with pytest.raises(InfeasibleContactsError, match="no force degrees of freedom"):
        Cluster.from_packing(star(n), grains=[1], mu=0.0, boundary="fixed")
    with pytest.raises(InvalidInputError, match="boundary must be one of"):
        Cluster.from_packing(star(n), grains=[1], boundary="open")
    with pytest.raises(InvalidInputError, match="not a grain id"):
        Cluster.from_packing(star(n), seed_grain=99)
    with pytest.raises(InvalidInputError, match="give one of grains"):
        Cluster.from_packing(star(n))


def test_grain_ids_are_checked_not_coerced():
    """A bool mask would have been read as ids 0 and 1 (a one-grain cluster), fractional ids
    truncated, an id beyond the largest an IndexError, seed_grain=True grain 1 and shells=1.9
    one shell: each is refused with what to give instead."""
    pk = fcc_ball()
    cases = [(dict(grains=np.ones(len(pk.ids), bool)), r"packing.ids\[mask\]"),
             (dict(grains=np.array([1.0, 2.6])), "must be integers"),
             (dict(grains=[1, 2, 999]), r"not grain ids of this packing: \[999\]"),
             (dict(grains=[]), "grains is empty"),
             (dict(seed_grain=True), "seed_grain must be an integer"),
             (dict(seed_grain=1.5), "seed_grain must be an integer"),
             (dict(seed_grain=1, shells=1.9), "shells must be an integer >= 0"),
             (dict(seed_grain=1, shells=-1), "shells must be an integer >= 0")]
    for kw, match in cases:
        with pytest.raises(InvalidInputError, match=match):
            Cluster.from_packing(pk, **kw)
    whole = Cluster.from_packing(pk, grains=np.array([1.0, 2.0, 3.0, 4.0]), mu=0.5)
    assert whole.grain_ids.tolist() == [1, 2, 3, 4]
    with pytest.raises(InvalidInputError, match="not grain ids"):
        pk.rows([0])
    with pytest.raises(InvalidInputError, match="packing must be a dem_reference Packing"):
        Cluster.from_packing(None, seed_grain=1)


def test_cluster_from_a_run_folder_as_analyse_takes_one():
    import dem_reference
    folder = dem_reference.reference(55.5)
    a = Cluster.from_packing(folder, seed_grain=5000, shells=1)
    b = Cluster.from_packing(dem_reference.load(folder), seed_grain=5000, shells=1)
    assert a.grain_ids.tolist() == b.grain_ids.tolist() and a.dof == b.dof


def test_frictionless_model_on_a_frictional_packing():
    cl0 = Cluster.from_packing(two_grains(7), grains=[1, 2], mu=0.0)
    cl5 = Cluster.from_packing(two_grains(7), grains=[1, 2], mu=0.5)
    assert cl0.dof == 9 - 6 and cl5.dof == 27 - 12


@pytest.mark.parametrize("mu", [0.0, 0.5])
def test_local_moves_same_law_as_dense_factorised_chain(mu):
    """4 fcc grains (a centre and 3 neighbours) with free boundaries: the local-move sampler
    (sparse null vectors of each grain's own contacts + rounded rows) and the dense factorised
    chain agree on per-grain shares p_i / P and slice ratios. (On the 13-grain ball the dense chains
    reach ESS 3-80 in 20000 samples, local moves ~1800: no reference there.)"""
    cl = Cluster.from_packing(fcc_ball(), grains=[1, 2, 3, 4], mu=mu)
    cl.local_radius = 0        # radius 1 would cover the whole 4-grain cluster
    lm = cl.local_moves()
    assert lm.n > 0 and lm.mean_support < cl.cone.z      # sparse: fewer contacts than the cluster
    a = cl.sample(1.0, 20000, seed=5, chains=2, method="local")
    b = cl.sample(1.0, 20000, seed=6, chains=2, method="factorised")
    assert a.method == "local"
    # the centre grain and one of its neighbours, two contacts
    assert_cluster_law(a, b, grains=(0, 2), contacts=(0, 7))


def test_local_method_is_for_clusters():
    g = SingleGrain(random_grain(6, 3, rng=np.random.default_rng(2)), mu=0.5)
    with pytest.raises(InvalidInputError, match="local sampler is for clusters"):
        g.sample(1.0, 100, method="local")


def test_cluster_with_no_interior_point_is_reported():
    """Frictionless contacts along +-x, +-y and +z: the +z force cannot be balanced, so every
    network has f_z = 0 (t* = 0): with the automatic removal off, a clear 'no interior' error;
    with it on, the grain is removed and nothing is left."""
    n = np.array([[1.0, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]])
    with pytest.raises(InfeasibleContactsError, match="has no interior"):
        Cluster.from_packing(star(n), grains=[1], mu=0.0, drop_unbalanceable=False)
    with pytest.raises(InfeasibleContactsError, match="no grain of the cluster can be held"):
        Cluster.from_packing(star(n), grains=[1], mu=0.0)


def test_grains_left_with_too_few_contacts_are_removed_and_listed():
    """Grain 2 touches grain 1 and one outside grain only: two frictionless contacts cannot hold
    it, so it is dropped (``dropped``) and the cluster is grain 1 with free boundary contacts."""
    n1 = random_grain(6, 3, rng=np.random.default_rng(8))
    c2 = 2 * R * n1[0]
    centres = np.vstack([[0, 0, 0], 2 * R * n1, c2 + 2 * R * np.array([0, 0, 1.0])])
    pairs = [(1, k + 2) for k in range(6)] + [(2, 8)]
    cl = Cluster.from_packing(make_packing(centres, pairs), grains=[1, 2], mu=0.0)
    assert cl.dropped.tolist() == [2] and cl.grain_ids.tolist() == [1]
    assert cl.dof == SingleGrain(n1, mu=0.0).dof


def test_isostatic_grain_dof_one():
    """z = d + 1 frictionless contacts: an isostatic grain, dof 1; the force ratios are fixed
    (the unique balanced network): ESS n, determined (p ~ Gamma(1) is drawn apart)."""
    n = random_grain(4, 3, rng=np.random.default_rng(11))
    cl = Cluster.from_packing(star(n), grains=[1], mu=0.0)
    assert cl.dof == 1
    s = cl.sample(2.0, 4000, seed=1, chains=2)
    ref = null_space(n.T)[:, 0]
    ref = ref / ref.sum()
    np.testing.assert_allclose(s.ratios, np.broadcast_to(ref, s.ratios.shape), atol=1e-9)
    assert s.ess["f1_over_p"] == s.ess["min_f_over_p"] == s.n


def test_microcanonical_fixed_total_pressure():
    """Fixed total p: every sample has it exactly, and the slice shares f_j/p keep the canonical
    law (the canonical ensemble factorises into p and the uniform slice)."""
    cl = Cluster.from_packing(fcc_ball(), grains=[1, 2, 3, 4], mu=0.5)
    cl.local_radius = 0
    a = cl.sample(1.0, 10000, seed=2, chains=2, method="local", total_pressure=3.5)
    np.testing.assert_allclose(a.pressure, 3.5, rtol=1e-9)
    b = cl.sample(1.0, 10000, seed=3, chains=2, method="local")
    for c in (0, 7):
        assert_same_law(a.ratios[:, c], b.ratios[:, c], chains=2, reference_iid=False,
                        reference_chains=2, what=f"f_{c}/p")
    with pytest.raises(InvalidInputError, match="fixed total pressure needs"):
        cl.sample(1.0, 100, method="rounded", total_pressure=1.0)
    with pytest.raises(InvalidInputError, match="total_pressure must be finite and > 0"):
        cl.sample(1.0, 100, method="local", total_pressure=-1.0)
    with pytest.raises(InvalidInputError, match="the local sampler takes a LocalOptions"):
        cl.sample(1.0, 100, method="local", options=HitAndRunOptions(direction="gaussian"))
