"""Clusters on the 55.5 Pa reference packing and on small frictional networks: grain balance
recomputed from the sampled forces (not from the model's matrix), the frictionless model on a
frictional packing, the DEM check, box selection, and a frictional two-grain cluster against
rejection sampling."""
import numpy as np
import pytest
from scipy.linalg import null_space

from ensembles.errors import InfeasibleContactsError, InvalidInputError
from ensembles.forces import Cluster
from ensembles.forces.cluster import DEM_CONE_TOLERANCE
from ensembles.forces.contact_network import cluster_contacts, dem_cone_excess, moment_rows, select_box
from ensembles.forces.geometry import tangent_basis
from stat_checks import assert_same_law
from reference import ClusterReference
from test_cluster import R, _with_dem_forces, fcc_ball, make_packing
from test_cluster_sparse import _centre_grain


def grain_imbalance(cl, normal, tangential):
    """Largest net force and (frictional) torque on a cluster grain over the samples, from the
    contact geometry directly (force on a: -f n + t), relative to the sample's mean grain load
    (sum of |F| on a grain, and of |r| |F|): a grain momentarily carrying 1e-4 of the typical
    load cannot be balanced better than 1e-12 of its own (the chain's round-off is relative to
    the whole network)."""
    cc = cl.contacts
    force = -normal[..., None] * cc.normal                                  # (n, M, 3) on grain a
    if tangential is not None:
        force = force + tangential
    net_f, net_t, load_f, load_t = [], [], [], []
    for k in range(cl.n_grains):
        on_a, on_b = cc.a == k, cc.b == k
        f = np.concatenate([force[:, on_a], -force[:, on_b]], axis=1)
        r = np.broadcast_to(np.concatenate([cc.ra[on_a], cc.rb[on_b]]), f.shape)
        size = np.linalg.norm(f, axis=2)
        net_f.append(np.linalg.norm(f.sum(axis=1), axis=1))
        net_t.append(np.linalg.norm(np.cross(r, f).sum(axis=1), axis=1))
        load_f.append(size.sum(axis=1))
        load_t.append((size * np.linalg.norm(r, axis=2)).sum(axis=1))
    worst_f = np.max(np.array(net_f) / np.mean(load_f, axis=0))
    # frictionless: the force line is the line of centres, so no torque (the dump's contact
    # point sits ~1e-9 off that line)
    worst_t = np.max(np.array(net_t) / np.mean(load_t, axis=0)) if tangential is not None else 0.0
    return max(worst_f, worst_t)


def test_stress_boundary_on_the_packing_keeps_grains_balanced_and_stress_fixed(p55):
    """15 grains (two shells) of the 55.5 Pa packing, frictional, fixed boundary stress: along the
    whole chain every grain is balanced to 1e-9 and the boundary force moment stays at the DEM's
    (its symmetric part)."""
    cl = Cluster.from_packing(p55, seed_grain=_centre_grain(p55), shells=2, mu=0.5, boundary="stress")
    assert cl.dof > 0 and cl.dem_residual < 1e-3
    out = cl.sample(1.0, 400, seed=3, chains=2)
    assert grain_imbalance(cl, out.normal, out.tangential) < 1e-9
    cc = cl.contacts
    tang = tangent_basis(cc.normal)
    mom = moment_rows(cc, tang, cl.mu)
    tau = np.einsum("cak,nca->nck", tang, out.tangential).reshape(len(out.normal), -1)
    x = np.concatenate([out.normal, tau], axis=1)
    scale = (np.abs(mom) @ np.abs(x.T)).T
    # the symmetric part of the DEM's boundary moment, from its forces directly
    F, xc = cc.dem_force[cc.boundary], cc.point[cc.boundary]
    xc = xc - xc.mean(axis=0)                     # about the boundary contacts' mean point
    dem = np.einsum("ca,cb->ab", F, xc)
    target = 0.5 * (dem + dem.T)[[0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2]]
    assert np.max(np.abs((mom @ x.T).T - target) / scale) < 1e-9
    # its antisymmetric part (net boundary torque, dropped) is the DEM's small imbalance
    assert np.abs(dem - dem.T).max() < 1e-2 * np.abs(dem).max()
    assert np.std(out.pressure) > 0 and np.all(np.linalg.norm(out.tangential, axis=2) <=
                                               0.5 * out.normal * (1 + 1e-9) + 1e-12)


def test_frictionless_model_on_the_frictional_packing(p55):
    """mu = 0 on the 55.5 Pa packing (DEM mu = 0.5): grains that frictionless contacts cannot hold
    (fewer than 4 contacts, or all in a half-space) are dropped; what is left is sampled with
    normal forces only, balanced; the DEM's tangential forces are reported as outside the model."""
    g = _centre_grain(p55)
    cl = Cluster.from_packing(p55, seed_grain=g, shells=2, mu=0.0)
    fr = Cluster.from_packing(p55, seed_grain=g, shells=2, mu=0.5)
    assert len(cl.dropped) > 0 and len(fr.dropped) == 0
    assert cl.n_grains + len(cl.dropped) == fr.n_grains
    count = np.bincount(np.concatenate([cl.contacts.a, cl.contacts.b[cl.contacts.b >= 0]]),
                        minlength=cl.n_grains)
    assert count.min() >= 4
    assert cl.dof == cl.contacts.a.size - 3 * cl.n_grains     # normal forces minus force balance
    assert cl.dem_cone_excess > 0.1 and cl.dem_outside > 0
    assert fr.dem_cone_excess < DEM_CONE_TOLERANCE
    out = cl.sample(1.0, 300, seed=1, chains=2)
    assert out.tangential is None and np.all(out.normal >= 0)
    assert grain_imbalance(cl, out.normal, out.tangential) < 1e-9
    with pytest.raises(InfeasibleContactsError, match="frictionless contacts alone cannot carry"):
        Cluster.from_packing(p55, seed_grain=g, shells=2, mu=0.0, boundary="stress")


def test_fixed_boundary_is_the_nearest_balanced_network():
    """Fixed boundary forces (on the reference packings every cut is degenerate: dof 0 up to
    ~170 grains, no interior beyond): 13 fcc grains whose "DEM" forces are a balanced network
    perturbed by ~1e-4, like the DEM's residual. The boundary takes the forces of the nearest
    balanced network, so every grain balances to 1e-9, and the shift is reported."""
    pk0 = fcc_ball()
    grains = list(range(1, 14))
    free = Cluster.from_packing(pk0, grains=grains, mu=0.5)
    s = free.sample(1.0, 100, seed=1, method="rounded")
    f, t = s.normal[-1], s.tangential[-1]
    rng = np.random.default_rng(4)
    f = f * (1 + 1e-4 * rng.standard_normal(f.shape))
    pk = _with_dem_forces(pk0, free, (f, t))
    cl = Cluster.from_packing(pk, grains=grains, mu=0.5, boundary="fixed")
    assert cl.dof > 0
    assert 1e-6 < cl.dem_residual < 1e-3 and 0 < cl.dem_shift < 1e-3
    out = cl.sample(1.0, 300, seed=2, chains=2)
    cc = cl.contacts
    normal = np.zeros((len(out.normal), cc.a.size))
    tangential = np.zeros((len(out.normal), cc.a.size, 3))
    normal[:, ~cc.boundary], tangential[:, ~cc.boundary] = out.normal, out.tangential
    tang = tangent_basis(cc.normal)
    x_bal = cl.fixed_values                         # the boundary contacts' (f, tau)
    nb = int(cc.boundary.sum())
    normal[:, cc.boundary] = x_bal[:nb]
    tangential[:, cc.boundary] = np.einsum("cak,ck->ca", tang[cc.boundary], x_bal[nb:].reshape(nb, 2))
    assert grain_imbalance(cl, normal, tangential) < 1e-9
    dem = np.concatenate([f[cc.boundary], np.einsum("cak,ca->ck", tang[cc.boundary], t[cc.boundary]).ravel()])
    assert 0 < np.linalg.norm(x_bal - dem) <= 1e-3 * np.linalg.norm(dem)


def test_box_selection():
    pk = fcc_ball()
    lo, hi = np.full(3, -0.6), np.full(3, 0.6)       # the centre grain and no neighbour (at 0.71)
    assert Cluster.from_packing(pk, box=(lo, hi), mu=0.5).grain_ids.tolist() == [1]
    inside = np.all(np.abs(pk.positions) <= 1.8, axis=1)
    assert select_box(pk, (3 * lo, 3 * hi)).tolist() == pk.ids[inside].tolist() and inside.sum() > 13
    wide = Cluster.from_packing(pk, box=(3 * lo, 3 * hi), mu=0.5)
    assert set(wide.grain_ids) | set(wide.dropped) == set(pk.ids[inside])
    with pytest.raises(InvalidInputError, match="x0 < x1"):
        Cluster.from_packing(pk, box=(hi, lo))
    for ragged in (((0, 0, 0), (1, 1)), ("a", "b"), [lo]):
        with pytest.raises(InvalidInputError, match="box must be"):
            Cluster.from_packing(pk, box=ragged)
    with pytest.raises(InvalidInputError, match="no grain centre lies in the box"):
        Cluster.from_packing(pk, box=(lo + 5, hi + 5))
    with pytest.raises(InvalidInputError, match="give one of"):
        Cluster.from_packing(pk, box=(lo, hi), grains=[1])


def test_dem_cone_excess():
    """A contact 0.1 (of the mean force) outside its cone, one tensile by 0.05, one inside."""
    n = np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 1]])
    t = np.array([[0, 1.0, 0], [1, 0, 0], [1, 0, 0]])
    force = -np.array([1.0, 1.0, -0.05])[:, None] * n + np.array([0.6, 0.2, 0.0])[:, None] * t
    pk = make_packing(np.vstack([[0, 0, 0], 2 * R * n]), [(1, 2), (1, 3), (1, 4)], force)
    _, cc = cluster_contacts(pk, [1])
    mean = np.mean(np.linalg.norm(force, axis=1))
    np.testing.assert_allclose(dem_cone_excess(cc, 0.5), np.array([0.1, 0.0, 0.05]) / mean, rtol=1e-12)
    np.testing.assert_allclose(dem_cone_excess(cc, 0.0), np.array([0.6, 0.2, 0.05]) / mean, rtol=1e-12)


def _frictional_pair():
    """Grains 1 (origin) and 2 (+x) touching; each has two more, outside neighbours roughly
    opposite the shared contact: 5 frictional contacts, 15 variables, 12 balance rows, dof 3."""
    def unit(v):
        return np.asarray(v, float) / np.linalg.norm(v)
    c2 = np.array([2 * R, 0, 0])
    out1 = [unit([-1, 0.35, 0.2]), unit([-1, -0.35, -0.25])]
    out2 = [unit([1, 0.3, -0.2]), unit([1, -0.3, 0.25])]
    centres = [[0, 0, 0], c2] + [2 * R * v for v in out1] + [c2 + 2 * R * v for v in out2]
    return make_packing(centres, [(1, 2), (1, 3), (1, 4), (2, 5), (2, 6)])


def test_frictional_two_grain_cluster_against_rejection():
    """mu = 0.5, free boundary: the slice {sum_i p_i = 1} (2-dimensional) sampled exactly by
    rejection from a box in an orthonormal null-space basis of independently written balance
    rows; the default sampler's per-contact shares f_c/P and |t_c|/P and the grain shares p_i/P
    against it."""
    pk = _frictional_pair()
    mu = 0.5
    cl = Cluster.from_packing(pk, grains=[1, 2], mu=mu)
    pos, M = pk.positions, len(pk.pairs)
    normal = np.array([(pos[j - 1] - pos[i - 1]) / np.linalg.norm(pos[j - 1] - pos[i - 1]) for i, j in pk.pairs])
    # variables per contact: f, and the tangential force's 3 components t (with t . n = 0)
    rows = []
    for g in (1, 2):       # force and torque on grain g; contact (i, j) acts -f n + t on i
        for axis in range(3):
            fr, tr = np.zeros((M, 4)), np.zeros((M, 4))
            for c, (i, j) in enumerate(pk.pairs):
                s = 1.0 if i == g else -1.0 if j == g else 0.0
                if s == 0:
                    continue
                r = pk.contact_point[c] - pos[g - 1]
                e = np.eye(3)[axis]
                fr[c] = s * np.r_[-normal[c] @ e, e]
                # torque axis-component of r x F: (r x F) . e = F . (e x r)
                w = np.cross(e, r)
                tr[c] = s * np.r_[-normal[c] @ w, w]
            rows += [fr.ravel(), tr.ravel()]
    tangent_rows = [np.kron(np.eye(M)[c], np.r_[0, normal[c]]) for c in range(M)]
    pressure_row = np.kron(np.where(np.arange(M) == 0, 2.0, 1.0), [1, 0, 0, 0])
    eq = np.array(rows + tangent_rows)
    basis = null_space(np.vstack([eq, pressure_row]))
    assert basis.shape[1] == cl.dof - 1 == 2
    x0 = np.linalg.lstsq(np.vstack([eq, pressure_row]), np.r_[np.zeros(len(eq)), 1.0], rcond=None)[0]
    # every variable is bounded on the slice (f <= 1, |t| <= mu f): a box for the null coordinates
    half = np.sqrt(M * (1 + mu ** 2)) + np.linalg.norm(x0)
    rng = np.random.default_rng(0)
    ref = []
    while sum(len(r) for r in ref) < 40000:
        y = rng.uniform(-half, half, size=(400000, basis.shape[1]))
        x = (x0 + y @ basis.T).reshape(-1, M, 4)
        inside = np.all(mu * x[:, :, 0] >= np.linalg.norm(x[:, :, 1:], axis=2), axis=1)
        ref.append(x[inside])
    ref = np.concatenate(ref)[:40000]
    assert len(ref) == 40000
    s = cl.sample(1.0, 40000, seed=3, chains=2)
    P = s.pressure[:, None]
    for c in (0, 1, 3):
        assert_same_law(s.normal[:, c] / P[:, 0], ref[:, c, 0], chains=2, what=f"f_{c}/P")
        assert_same_law(np.linalg.norm(s.tangential[:, c], axis=1) / P[:, 0],
                        np.linalg.norm(ref[:, c, 1:], axis=1), chains=2, what=f"|t_{c}|/P")
    p1_ref = ref[:, 0, 0] + ref[:, 1, 0] + ref[:, 2, 0]
    assert_same_law(s.grain_pressure[:, 0] / P[:, 0], p1_ref, chains=2, what="p_1/P")


def _frictional_triple():
    """Grains 1, 2, 3 in a row along x (1-2 and 2-3 touching); 1 and 3 each with two outside
    neighbours roughly opposite their inner contact, 2 with two roughly opposite each other
    across y: 8 frictional contacts, 24 variables, 18 balance rows, dof 6."""
    def unit(v):
        return np.asarray(v, float) / np.linalg.norm(v)
    c2, c3 = np.array([2 * R, 0, 0]), np.array([4 * R, 0, 0])
    out1 = [unit([-1, 0.35, 0.2]), unit([-1, -0.35, -0.25])]
    out2 = [unit([0.1, 1, 0.15]), unit([-0.1, -1, 0.1])]
    out3 = [unit([1, 0.3, -0.2]), unit([1, -0.3, 0.25])]
    centres = ([[0, 0, 0], c2, c3] + [2 * R * v for v in out1] + [c3 + 2 * R * v for v in out3]
               + [c2 + 2 * R * v for v in out2])
    return make_packing(centres, [(1, 2), (2, 3), (1, 4), (1, 5), (3, 6), (3, 7), (2, 8), (2, 9)])


@pytest.mark.parametrize("method", ["billiard", "factorised", "rounded"])
def test_three_grain_frictional_free_cluster_against_rejection(method):
    """The smallest free-boundary frictional cluster with a grain inside (grain 2 touches only
    cluster grains along x): every contact's f_c / P and |t_c| / P and every grain's p_i / P
    against exact rejection draws on the slice {P = 1} of balance rows written independently
    of ensembles.forces (tests/reference.ClusterReference), for the billiard (the default),
    the factorised chain and the rounded chain on the cone."""
    pk = _frictional_triple()
    cl = Cluster.from_packing(pk, grains=[1, 2, 3], mu=0.5, basis="dense")
    ref = ClusterReference(pk, [1, 2, 3], 0.5, "free", 1.0)
    assert cl.dof - 1 == ref.basis.shape[1] == 5
    x = ref.sample(20000, np.random.default_rng(1))
    f_ref, t_ref = ref.split(x)
    points = np.asarray(pk.contact_point)[ref.pairs]
    col = [int(np.argmin(np.linalg.norm(points - p, axis=1))) for p in cl.contacts.point]
    assert sorted(col) == list(range(ref.z))
    s = cl.sample(1.0, 20000, seed=2, chains=2, method=method)
    P = s.pressure[:, None]
    for k, c in enumerate(col):
        assert_same_law(s.normal[:, k] / P[:, 0], f_ref[:, c], chains=2, what=f"{method} f_{k}/P")
        assert_same_law(np.linalg.norm(s.tangential[:, k], axis=1) / P[:, 0],
                        np.linalg.norm(t_ref[:, c], axis=1), chains=2, what=f"{method} |t_{k}|/P")
    order = [ref.grain_of[r] for r in pk.rows(cl.grain_ids)]
    shares = ref.grain_pressures(x)[:, order]
    for g in range(3):
        assert_same_law(s.grain_pressure[:, g] / P[:, 0], shares[:, g], chains=2,
                        what=f"{method} p_{g}/P")
