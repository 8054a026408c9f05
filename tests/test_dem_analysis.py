"""Packing analysis: Voronoi cells (pyvoro2 and the numba clipper) against an independent qhull
computation, contacts against a brute-force overlap search, the stress tensor and rattler rules
on hand-made packings, the GrainTable CSV, the summary (and its fits, ensembles.stats.packing),
both analyse commands and the typed errors.
"""
import json

import numpy as np
import pytest
from scipy.spatial import ConvexHull, Voronoi

from dem_reference.analysis import AnalysisInputError, GrainTable, analyse
from dem_reference.analysis_summary import main_analyse, summary
from dem_reference.stress import stress
from dem_reference.packing import Packing
from dem_reference.synthetic import overlapping_pairs, synthetic_packing
from dem_reference.voronoi import (CoincidentPointsError, PointsOutsideBoxError, VoronoiInputError,
                                   tessellate)
from ensembles.errors import InvalidInputError


@pytest.fixture(scope="module")
def small():
    """~300 grains, phi 0.55, balanced forces."""
    return synthetic_packing(300, phi=0.55, seed=3)


@pytest.fixture(scope="module")
def medium():
    return synthetic_packing(3000, phi=0.58, seed=5)


def make_packing(pos, radii, box, pairs=(), force=None, walls=(), wall_force=None, ids=None,
                 meta=None):
    """A Packing from hand-made arrays; ``force[c]`` = force on pairs[c][0] (normal = along the
    line of centres, the rest tangential)."""
    pos = np.asarray(pos, float)
    n = len(pos)
    ids = np.arange(1, n + 1) if ids is None else np.asarray(ids)
    pairs = np.asarray(pairs, np.int64).reshape(-1, 2)
    m = len(pairs)
    force = np.zeros((m, 3)) if force is None else np.asarray(force, float).reshape(m, 3)
    rows = {int(i): k for k, i in enumerate(ids)}
    if m and all(int(a) in rows for a in pairs.ravel()):
        r = np.array([[rows[int(a)], rows[int(b)]] for a, b in pairs])
        u = pos[r[:, 1]] - pos[r[:, 0]]
        u /= np.linalg.norm(u, axis=1)[:, None]
        fnorm = np.einsum("ij,ij->i", force, u)[:, None] * u
    else:
        fnorm = force.copy()
    walls = np.asarray(walls, np.int64).reshape(-1, 2)
    wf = np.zeros((len(walls), 3)) if wall_force is None else np.asarray(wall_force, float).reshape(-1, 3)
    return Packing(ids=ids, positions=pos, radii=np.full(n, float(radii)) if np.isscalar(radii)
                   else np.asarray(radii, float), pairs=pairs, force=force, force_normal=fnorm,
                   force_tangential=force - fnorm, contact_point=np.zeros((m, 3)),
                   wall_index=walls[:, 0], wall_grain=walls[:, 1], wall_force=wf,
                   box=np.asarray(box, float), meta=dict(meta or {}))


# --------------------------------------------------------------------------- Voronoi
def qhull_cells(points, box):
    """Independent cells: scipy Voronoi of the points and their mirror images in the six walls,
    volumes from ConvexHull of each region, faces from the ridges (area from a hull of the
    ridge's vertices projected on its plane). Returns volumes and {(i, j or wall code): area}."""
    n = len(points)
    allp = [points]
    for a in range(3):
        for side in (0, 1):
            m = points.copy()
            m[:, a] = 2 * box[a, side] - m[:, a]
            allp.append(m)
    vor = Voronoi(np.concatenate(allp))
    vol = np.empty(n)
    for i in range(n):
        vol[i] = ConvexHull(vor.vertices[vor.regions[vor.point_region[i]]]).volume
    faces = {}
    for (a, b), rv in zip(vor.ridge_points, vor.ridge_vertices):
        if a >= n and b >= n:
            continue
        if a >= n:
            a, b = b, a
        if b >= n:  # a mirror image: of i itself -> wall face
            k = b // n - 1
            if b % n != a:
                continue
            code = -(k + 1)
        else:
            code = b
        v = vor.vertices[rv]
        nrm = points[a] - (vor.points[b])
        nrm /= np.linalg.norm(nrm)
        e1 = np.cross(nrm, [1, 0, 0] if abs(nrm[0]) < 0.9 else [0, 1, 0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(nrm, e1)
        area = ConvexHull(np.column_stack([v @ e1, v @ e2])).volume if len(v) >= 3 else 0.0
        faces[(a, code)] = area
        if code >= 0:
            faces[(b, a)] = area
    return vol, faces


@pytest.mark.parametrize("backend", ["pyvoro2", "numba"])
def test_voronoi_against_qhull(small, backend):
    pos, box = small.positions, small.box
    cells = tessellate(pos, box, backend=backend)
    vol, faces = qhull_cells(pos, box)
    assert abs(cells.volume.sum() / np.prod(box[:, 1] - box[:, 0]) - 1) < 1e-9
    np.testing.assert_allclose(cells.volume, vol, rtol=1e-9)
    tiny = 1e-9 * (2 * small.radii.mean()) ** 2  # qhull may split degenerate ridges below this
    for i in range(len(pos)):
        nb, area = cells.faces_of(i)
        ours = {int(j): a for j, a in zip(nb, area) if a > tiny}
        theirs = {j: a for (k, j), a in faces.items() if k == i and a > tiny}
        assert ours.keys() == theirs.keys(), i
        np.testing.assert_allclose([ours[k] for k in ours], [theirs[k] for k in ours], rtol=1e-7,
                                   atol=1e-12)
    assert np.array_equal(cells.n_faces(tiny), np.bincount([k for k, j in faces if faces[(k, j)] > tiny],
                                                           minlength=len(pos)))


def test_backends_agree_and_volumes_sum_to_box(medium):
    a = tessellate(medium.positions, medium.box, backend="pyvoro2")
    b = tessellate(medium.positions, medium.box, backend="numba")
    vbox = np.prod(medium.box[:, 1] - medium.box[:, 0])
    for c in (a, b):
        assert abs(c.volume.sum() / vbox - 1) < 1e-9
        assert np.all(c.face_ptr[1:] >= c.face_ptr[:-1])
    assert np.array_equal(a.n_faces(), b.n_faces())
    assert np.abs(a.volume - b.volume).max() < 1e-9 * a.volume.mean()
    for i in range(0, medium.n_grains, 97):  # same neighbours with the same areas
        (na, aa), (nb, ab) = a.faces_of(i), b.faces_of(i)
        oa, ob = np.argsort(na), np.argsort(nb)
        assert np.array_equal(na[oa], nb[ob])
        np.testing.assert_allclose(aa[oa], ab[ob], rtol=1e-8, atol=1e-12)
    # neighbour relation is symmetric, wall faces have negative codes in -1..-6
    nb = a.face_neighbor
    assert nb.min() >= -6
    own = a.face_owner
    pairs = {(int(i), int(j)) for i, j in zip(own[nb >= 0], nb[nb >= 0])}
    assert all((j, i) in pairs for i, j in pairs)


def test_numba_fallback_to_pyvoro2(small, monkeypatch):
    # cells the clipping code reports as failed are taken from pyvoro2
    from dem_reference import analysis_voronoi_numba as nv
    real = nv._cells

    def failing(xs, ext, nbk, r, pos, vol, nf, nb, area, status):
        out = real(xs, ext, nbk, r, pos, vol, nf, nb, area, status)
        status[::7] = -1
        return out
    monkeypatch.setattr(nv, "_cells", failing)
    c = tessellate(small.positions, small.box, backend="numba")
    ref = tessellate(small.positions, small.box, backend="pyvoro2")
    from dem_reference.voronoi import clip_cells
    assert clip_cells.fallback.size == len(range(0, small.n_grains, 7))
    np.testing.assert_allclose(c.volume, ref.volume, rtol=1e-12)
    assert np.array_equal(c.n_faces(), ref.n_faces())
    for i in range(small.n_grains):
        (na, aa), (nb, ab) = c.faces_of(i), ref.faces_of(i)
        assert np.array_equal(np.sort(na), np.sort(nb))
        np.testing.assert_allclose(np.sort(aa), np.sort(ab), rtol=1e-9, atol=1e-15)


def test_cubic_lattice_cells():
    g = np.arange(4) + 0.5
    x = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    box = np.array([[0, 4.0]] * 3)
    for backend in ("pyvoro2", "numba"):
        c = tessellate(x, box, backend=backend)
        np.testing.assert_allclose(c.volume, 1.0, rtol=1e-12)
        assert np.all(c.n_faces() == 6)
        np.testing.assert_allclose(c.face_area, 1.0, rtol=1e-12)
        corner = np.flatnonzero((x == 0.5).all(axis=1))[0]
        assert sorted(c.faces_of(corner)[0][c.faces_of(corner)[0] < 0]) == [-5, -3, -1]


def test_face_area_cut(medium):
    tab = analyse(medium, face_area_cut=1e-3)
    cells = tessellate(medium.positions, medium.box)
    d = 2 * medium.radii.mean()
    assert np.array_equal(tab.faces, cells.n_faces())
    assert np.array_equal(tab.faces_cut, cells.n_faces(1e-3 * d * d))
    assert np.all(tab.faces_cut <= tab.faces) and np.any(tab.faces_cut < tab.faces)
    assert np.array_equal(analyse(medium, face_area_cut=0).faces_cut, tab.faces)


# --------------------------------------------------------------------------- contacts
def test_contacts_recomputed_from_positions(small):
    p = small
    d = np.linalg.norm(p.positions[:, None] - p.positions[None], axis=2)  # brute force
    i, j = np.nonzero(np.triu(d < p.radii[:, None] + p.radii[None], 1))
    assert {tuple(sorted(x)) for x in p.pairs.tolist()} == set(zip(p.ids[i].tolist(), p.ids[j].tolist()))
    assert np.array_equal(overlapping_pairs(p.positions, p.radii), np.column_stack([i, j]))
    tab = analyse(p)
    assert np.array_equal(tab.contacts_all, np.bincount(np.r_[i, j], minlength=p.n_grains))
    # wall contacts are the grains overlapping a wall
    gap = np.concatenate([p.positions - p.box[:, 0], p.box[:, 1] - p.positions], axis=1)
    assert set(p.wall_grain.tolist()) == set(p.ids[(gap < p.radii[:, None]).any(axis=1)].tolist())


def test_synthetic_forces_balance(small):
    p = small
    r = p.rows(p.pairs.ravel()).reshape(-1, 2)
    net = np.zeros((p.n_grains, 3))
    np.add.at(net, r[:, 0], p.force)
    np.add.at(net, r[:, 1], -p.force)
    np.add.at(net, p.rows(p.wall_grain), p.wall_force)
    assert np.abs(net).max() < 1e-8 * np.linalg.norm(p.force_normal, axis=1).mean()
    np.testing.assert_allclose(p.force_normal + p.force_tangential, p.force, atol=1e-14)
    u = p.branch_vectors / np.linalg.norm(p.branch_vectors, axis=1)[:, None]
    assert np.abs(np.einsum("ij,ij->i", p.force_tangential, u)).max() < 1e-12


def test_contacts_and_pressure_definitions(small):
    p = small
    fn = np.linalg.norm(p.force_normal, axis=1)
    r = p.rows(p.pairs.ravel()).reshape(-1, 2)
    tab = analyse(p)
    press = np.zeros(p.n_grains)
    np.add.at(press, r[:, 0], fn)
    np.add.at(press, r[:, 1], fn)
    np.testing.assert_allclose(tab.pressure, press, rtol=1e-12)
    thr = 0.5 * fn.mean()
    tab2 = analyse(p, force_threshold=0.5)
    z = np.bincount(r[fn > thr].ravel(), minlength=p.n_grains)
    assert np.array_equal(tab2.contacts, z) and tab2.contacts.sum() < tab.contacts.sum()
    np.testing.assert_allclose(tab2.pressure, tab.pressure)  # the threshold only affects counting
    d = 2 * p.radii.mean()
    inner = np.all((p.positions - p.box[:, 0] >= 3 * d) & (p.box[:, 1] - p.positions >= 3 * d), axis=1)
    assert np.array_equal(tab.interior, inner)


# --------------------------------------------------------------------------- stress
def test_stress_two_grains_between_walls():
    # grains of radius 1 at x = 1 and 3 in the box [0,4]x[0,2]x[0,2], squeezed along x by F
    F = 2.0
    p = make_packing([[1, 1, 1], [3, 1, 1]], 1.0, [[0, 4], [0, 2], [0, 2]], pairs=[(1, 2)],
                     force=[[-F, 0, 0]], walls=[(0, 1), (1, 2)], wall_force=[[F, 0, 0], [-F, 0, 0]])
    s = stress(p)
    # grain-grain: F_on_1 (x1 - x2) = (-F)(-2) = 2F; walls: -F_w (r u) = F each; V = 16
    expect = np.zeros((3, 3))
    expect[0, 0] = (2 * F + F + F) / 16
    np.testing.assert_allclose(s["tensor"], expect, atol=1e-15)
    assert s["tensor"][0][0] == pytest.approx(F / 4)  # = the wall pressure F / (2 x 2)
    assert s["p"] == pytest.approx(F / 12)
    assert s["q"] == pytest.approx(F / 4) and s["q_over_p"] == pytest.approx(3.0)
    s_gg = stress(p, region=[[0, 4], [0, 2], [0, 2]])  # no walls, same volume
    assert s_gg["tensor"][0][0] == pytest.approx(2 * F / 16) and s_gg["n_wall_contacts"] == 0


def test_stress_three_grains_with_friction():
    pos = np.array([[1.0, 1.0, 1.0], [2.9, 1.2, 1.1], [1.6, 2.8, 0.9]])
    f12 = np.array([-1.0, -0.3, 0.2])   # on grain 1 from 2
    f13 = np.array([-0.4, -1.5, -0.1])  # on grain 1 from 3
    f23 = np.array([0.6, -0.9, 0.3])    # on grain 2 from 3
    p = make_packing(pos, 1.0, [[0, 5], [0, 4], [0, 3]], pairs=[(1, 2), (1, 3), (2, 3)],
                     force=[f12, f13, f23])
    V = 5 * 4 * 3
    hand = (np.outer(f12, pos[0] - pos[1]) + np.outer(f13, pos[0] - pos[2])
            + np.outer(f23, pos[1] - pos[2])) / V
    s = stress(p)
    np.testing.assert_allclose(s["tensor"], hand, rtol=1e-13)
    # the paper's form: 1/(2V) sum over ordered pairs of f_ij (x) (x_i - x_j)
    ordered = [(0, 1, f12), (1, 0, -f12), (0, 2, f13), (2, 0, -f13), (1, 2, f23), (2, 1, -f23)]
    paper = sum(np.outer(f, pos[i] - pos[j]) for i, j, f in ordered) / (2 * V)
    np.testing.assert_allclose(s["tensor"], paper, rtol=1e-13)
    ev = np.linalg.eigvalsh(0.5 * (hand + hand.T))
    q = np.sqrt(((ev[0] - ev[1]) ** 2 + (ev[1] - ev[2]) ** 2 + (ev[0] - ev[2]) ** 2) / 2)
    assert s["p"] == pytest.approx(np.trace(hand) / 3) and s["q"] == pytest.approx(q)
    # interior conventions: midpoint of (1,2) is at x = 1.95, both grains of (1,2) have x < 3
    mid = stress(p, region=[[0, 2.0], [0, 4], [0, 3]], convention="midpoint")
    assert mid["n_contacts"] == 2 and mid["volume"] == 24  # (1,2) and (1,3): midpoints x < 2
    both = stress(p, region=[[0, 2.0], [0, 4], [0, 3]], convention="both")
    assert both["n_contacts"] == 1  # only (1,3): grain 2 is at x = 2.9
    np.testing.assert_allclose(both["tensor"], np.outer(f13, pos[0] - pos[2]) / 24, rtol=1e-13)


def test_stress_of_synthetic_matches_wall_load(medium):
    # balanced forces: the contact stress over the box equals the wall loads (virial theorem)
    s = stress(medium)
    box = medium.box
    side = box[:, 1] - box[:, 0]
    wi = medium.wall_index
    load = np.array([np.abs(medium.wall_force[wi // 2 == a, a]).sum() / 2 for a in range(3)])
    # sigma_aa V = sum over the two walls of F r + F (L - r) on opposite walls ~ load_a * L_a
    np.testing.assert_allclose(np.diag(s["tensor"]), load * side / np.prod(side), rtol=0.02)


# --------------------------------------------------------------------------- rattlers
def rattler_case():
    """Grains (ids 1..8) in [0,10]^3, all far from the walls except 7 (touching xlo):
    1 - hub with 4 contacts (2, 3, 4, 5); 2 - 2 contacts (1, 3); 3 - 3 contacts (1, 2, 4);
    4 - 2 contacts (1, 3); 5 - 2 contacts (1, 6); 6 - 1 contact (5); 8 - no contact;
    7 - 2 contacts (wall + one to 5 with a numerically zero force) and contact 1-5 force 1."""
    pos = [[5, 5, 5], [6, 5, 5], [5.5, 5.9, 5], [4.5, 5.9, 5], [4, 5, 5], [3, 5, 5], [0.5, 5, 5],
           [8, 8, 8]]
    pairs = [(1, 2), (1, 3), (1, 4), (1, 5), (2, 3), (3, 4), (5, 6), (5, 7)]
    x = np.asarray(pos, float)
    force = []
    for a, b in pairs:
        u = x[b - 1] - x[a - 1]
        force.append(-u / np.linalg.norm(u) * (1e-13 if (a, b) == (5, 7) else 1.0))
    return make_packing(pos, 0.5, [[0, 10]] * 3, pairs=pairs, force=force, walls=[(0, 7)],
                        wall_force=[[1.0, 0, 0]])


def test_rattler_rules_hand_made():
    p = rattler_case()
    ids = lambda tab: set(tab.id[tab.rattler].tolist())  # noqa: E731
    load = analyse(p)
    assert load.contacts.tolist() == [4, 2, 3, 2, 2, 1, 0, 0]  # the 1e-13 contact does not count
    assert load.contacts_all.tolist() == [4, 2, 3, 2, 3, 1, 1, 0]
    assert load.wall_contacts.tolist() == [0, 0, 0, 0, 0, 0, 1, 0]
    # load: 6 (one contact) and 8 (none) and 7 (wall only); then 5 has only 1 left: iterated
    assert ids(load) == {5, 6, 7, 8}
    assert ids(analyse(p, rattler_rule="dplus1")) == {2, 3, 4, 5, 6, 7, 8}
    assert ids(analyse(p, rattler_rule="none")) == set()
    # a grain with 2 loaded contacts carries load under the default rule
    assert not load.rattler[1] and load.pressure[1] == pytest.approx(2.0)
    # a large threshold makes everything a rattler
    assert ids(analyse(p, force_threshold=2.0)) == set(range(1, 9))


def test_rattler_wall_contacts_count():
    # grain 1 touches the xlo wall and grain 2; grain 2 touches grain 1 and the xhi wall
    p = make_packing([[0.5, 1, 1], [1.5, 1, 1]], 0.5, [[0, 2], [0, 2], [0, 2]], pairs=[(1, 2)],
                     force=[[-1.0, 0, 0]], walls=[(0, 1), (1, 2)], wall_force=[[1, 0, 0], [-1, 0, 0]])
    tab = analyse(p, interior_diameters=0)
    assert not tab.rattler.any() and tab.interior.all()
    assert analyse(p, rattler_rule="dplus1").rattler.all()


# --------------------------------------------------------------------------- table, summary, CLI
def test_table_csv_round_trip(small, tmp_path):
    tab = analyse(small)
    path = tmp_path / "grains.csv"
    tab.to_csv(path)
    header = path.read_text().splitlines()[0].split(",")
    assert header[:8] == ["id", "contacts", "faces", "faces_cut", "volume", "pressure", "interior",
                          "rattler"]
    assert header == list(GrainTable.COLUMNS)
    back = GrainTable.from_csv(path)
    for c in GrainTable.COLUMNS:
        assert back[c].dtype == tab[c].dtype and np.array_equal(back[c], tab[c]), c
    sel = tab.select(interior=True, rattler=False)
    assert len(sel) == int((tab.interior & ~tab.rattler).sum()) and sel.interior.all()  # by hand on purpose
    assert np.array_equal(tab.mask(interior=True, rattler=False), tab.interior & ~tab.rattler)
    with pytest.raises(KeyError, match="no column"):
        tab["nope"]
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    with pytest.raises(AnalysisInputError):
        GrainTable.from_csv(bad)


def test_summary(medium):
    """The descriptive summary: counts, stress, packing fraction, sensitivity; no fits, no paper."""
    tab = analyse(medium)
    s = summary(medium, tab)
    json.dumps(s)  # JSON-ready
    assert "fits" not in s and "paper" not in s and "fits" not in s["definitions"]
    assert s["checks"]["voronoi_volume_sum_over_box"] == pytest.approx(1.0, abs=1e-9)
    assert s["parameters"]["rattler_rule"] == "load"
    good = tab.select(interior=True, rattler=False)
    assert s["counts"]["interior_nonrattlers"] == len(good)
    assert s["contacts"]["mean_interior_nonrattlers"] == pytest.approx(good.contacts.mean())
    rules = [r["rule"] for r in s["rattler_sensitivity"]]
    assert rules == ["none", "p>0", "load", "dplus1", "dplus1_iterated"]
    none = s["rattler_sensitivity"][0]
    assert none["n"] == tab.interior.sum()
    assert none["mean_pressure"] == pytest.approx(tab.pressure[tab.interior].mean())
    assert set(none) == {"rule", "description", "n", "mean_contacts", "mean_pressure"}
    vg = 4 / 3 * np.pi * medium.radii**3
    assert s["packing_fraction"]["interior_voronoi"] == pytest.approx(
        vg[tab.interior].sum() / tab.volume[tab.interior].sum())
    assert s["stress"]["interior_midpoint"]["n_contacts"] > s["stress"]["interior_both"]["n_contacts"]


def test_summary_with_fits(medium):
    """ensembles.stats.packing adds the k-gamma fits (the later stage) to the same summary."""
    from ensembles.stats.packing import fit_packing, summary_with_fits
    tab = analyse(medium)
    s = summary_with_fits(medium, tab)
    json.dumps(s)
    desc = summary(medium, tab)
    assert list(s) == [k for k in desc if k != "rattler_sensitivity"] + ["fits", "rattler_sensitivity"]
    assert s["counts"] == desc["counts"] and "fits" in s["definitions"]
    good = tab.select(interior=True, rattler=False)
    d = 2 * medium.radii.mean()
    v = good.volume - 1.325 * np.pi / 6 * d**3
    k = v.mean() ** 2 / v.var(ddof=1)
    assert s["fits"]["volume"]["moments"]["k"] == pytest.approx(k)
    assert s["fits"]["volume"]["moments"]["chi_over_d3"] == pytest.approx(v.var(ddof=1) / v.mean() / d**3)
    from ensembles.stats import fit_mle
    assert s["fits"]["pressure"]["mle"]["k"] == pytest.approx(fit_mle(good.pressure, 0.0).k)
    none = s["rattler_sensitivity"][0]
    kept = tab.select(interior=True)
    assert none["rule"] == "none"
    p_kept = kept.pressure      # with its p = 0 grains: the moments fit at loc just below 0
    assert none["pressure"]["moments"]["k"] == pytest.approx(p_kept.mean() ** 2 / p_kept.var(ddof=1))
    # p = 0 grains are kept under "none" (this packing has them): the likelihood refuses
    assert np.any(kept.pressure <= 0) and "error" in none["pressure"]["mle"]
    assert fit_packing(medium, tab)["volume"] == s["fits"]["volume"]


def test_cli(monkeypatch, medium, tmp_path, capsys):
    import dem_reference.readers as readers
    monkeypatch.setattr(readers, "load", lambda path: medium)
    csv_path, js = tmp_path / "g.csv", tmp_path / "s.json"
    assert main_analyse(["somewhere", "--csv", str(csv_path), "--json", str(js),
                         "--voronoi-backend", "numba"]) == 0
    s = json.loads(js.read_text())
    assert s["parameters"]["voronoi_backend"] == "numba" and "provenance" in s and "fits" not in s
    assert len(GrainTable.from_csv(csv_path)) == medium.n_grains
    assert "rattler rule sensitivity" in capsys.readouterr().out

    def boom(path):
        raise AnalysisInputError("bad run")
    monkeypatch.setattr(readers, "load", boom)
    assert main_analyse(["x"]) == 2 and "error: bad run" in capsys.readouterr().err


def test_cli_with_fits(monkeypatch, medium, tmp_path, capsys):
    """granular-ensembles analyse DIR --out OUT: the table and the summary with fits."""
    import dem_reference.readers as readers
    from ensembles.cli import main
    monkeypatch.setattr(readers, "load", lambda path, **kw: medium)
    out = tmp_path / "out"
    assert main(["analyse", "somewhere", "--out", str(out), "--rattler-rule", "dplus1"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["parameters"]["rattler_rule"] == "dplus1" and "provenance" in s
    assert "k" in s["fits"]["volume"]["moments"] and "pressure" in s["rattler_sensitivity"][0]
    assert len(GrainTable.from_csv(out / "grains.csv")) == medium.n_grains
    text = capsys.readouterr().out
    assert "volumes:" in text and "rattler rule sensitivity (pressure, moments)" in text

    def boom(path, **kw):
        raise AnalysisInputError("bad run")
    monkeypatch.setattr(readers, "load", boom)
    assert main(["analyse", "x", "--out", str(out)]) == 2 and "error: bad run" in capsys.readouterr().err


# --------------------------------------------------------------------------- bad input
def test_points_outside_walls():
    box = np.array([[0, 1.0]] * 3)
    with pytest.raises(PointsOutsideBoxError, match="outside the walls"):
        tessellate([[0.5, 0.5, 0.5], [1.2, 0.5, 0.5]], box)
    p = make_packing([[0.5, 0.5, 0.5], [0.5, 0.5, -0.1]], 0.1, box)
    with pytest.raises(PointsOutsideBoxError) as err:
        analyse(p)
    assert isinstance(err.value, InvalidInputError) and isinstance(err.value, ValueError)
    # on the walls is fine (half-open intervals are handled)
    c = tessellate([[0, 0.5, 0.5], [1.0, 0.5, 0.5]], box, backend="numba")
    np.testing.assert_allclose(c.volume, [0.5, 0.5])


def test_coincident_points():
    box = np.array([[0, 1.0]] * 3)
    with pytest.raises(CoincidentPointsError, match="closer than"):
        tessellate([[0.5, 0.5, 0.5], [0.5, 0.5, 0.5], [0.2, 0.2, 0.2]], box)
    with pytest.raises(CoincidentPointsError):
        analyse(make_packing([[0.5, 0.5, 0.5], [0.5, 0.5, 0.5 + 1e-9]], 0.1, box))
    c = tessellate([[0.5, 0.5, 0.5], [0.5, 0.5, 0.5 + 1e-3]], box)  # close but distinct
    assert c.volume.sum() == pytest.approx(1.0)


def test_bad_input_errors():
    box = np.array([[0, 1.0]] * 3)
    with pytest.raises(AnalysisInputError, match="empty packing"):
        analyse(make_packing(np.zeros((0, 3)), 0.1, box))
    with pytest.raises(VoronoiInputError, match="no points"):
        tessellate(np.zeros((0, 3)), box)
    with pytest.raises(VoronoiInputError, match="box"):
        tessellate([[0.5, 0.5, 0.5]], [[1, 0], [0, 1], [0, 1]])
    with pytest.raises(VoronoiInputError, match="not finite"):
        tessellate([[0.5, np.nan, 0.5]], box)
    with pytest.raises(VoronoiInputError, match="backend"):
        tessellate([[0.5, 0.5, 0.5]], box, backend="freud")
    p = make_packing([[0.3, 0.5, 0.5], [0.7, 0.5, 0.5]], 0.25, box, pairs=[(1, 9)], force=[[1, 0, 0]])
    with pytest.raises(AnalysisInputError, match="absent"):
        analyse(p)
    good = make_packing([[0.3, 0.5, 0.5], [0.7, 0.5, 0.5]], 0.25, box)
    for kw in ({"rattler_rule": "dplus2"}, {"force_threshold": -1.0}, {"face_area_cut": -1},
               {"interior_diameters": np.nan}):
        with pytest.raises(AnalysisInputError):
            analyse(good, **kw)
    with pytest.raises(AnalysisInputError, match="not of this packing"):
        summary(good, analyse(make_packing([[0.3, 0.5, 0.5]], 0.25, box)))
    with pytest.raises(AnalysisInputError, match="expected a GrainTable"):
        summary(good, {"id": good.ids})
    with pytest.raises(AnalysisInputError, match="Packing or a run directory"):
        analyse({"positions": [[0.5, 0.5, 0.5]]})
    from ensembles.stats.packing import fit_packing
    with pytest.raises(AnalysisInputError, match="not of this packing"):
        fit_packing(good, analyse(make_packing([[0.3, 0.5, 0.5]], 0.25, box)))
    with pytest.raises(InvalidInputError):
        synthetic_packing(1)


def test_summary_text_of_a_packing_without_interior_contacts(small):
    """300 grains: no contact midpoint lies 3 d inside the walls; the text says so (it used to
    raise a TypeError formatting the interior q/p of no contacts)."""
    from dem_reference.analysis_summary import format_summary, summary
    s = summary(small, analyse(small))
    assert s["stress"]["interior_midpoint"]["n_contacts"] == 0
    assert s["stress"]["interior_midpoint"]["q_over_p"] is None
    assert "no contact midpoint lies in the interior" in format_summary(s)


def test_summary_carries_the_quality_gates(medium):
    """summary() holds dem_reference.gates' block (interior contacts, quarters, q/p) and the text
    prints each gate with PASS / FAIL / n/a (this packing has no target pressure)."""
    from dem_reference.analysis_summary import format_summary
    s = summary(medium, analyse(medium))
    g = s["gates"]
    json.dumps(g)
    assert set(g["gates"]) == {"interior_stress", "quarters", "q_over_p"}
    assert g["unchecked"] == ["interior_stress"] and g["measured"]["n_grains"] == 3000
    mid = s["stress"]["interior_midpoint"]
    assert g["measured"]["p_interior_Pa"] == pytest.approx(mid["p"])   # same 3 d interior
    assert g["measured"]["q_over_p"] == pytest.approx(mid["q_over_p"])
    text = format_summary(s)
    assert "quality gates" in text and "n/a  interior_stress" in text


def test_stress_profile_of_a_region(medium):
    """stress_profile over a region (the gates' quarters): the slabs' mean is the region's p."""
    from dem_reference.stress import stress_profile
    box = np.asarray(medium.box, float)
    region = box + np.array([[3.0, -3.0]] * 3)
    prof = stress_profile(medium, bins=4, region=region)
    p = stress(medium, region=region)["p"]
    for k in "xyz":
        assert len(prof[k]) == 4 and np.mean(prof[k]) == pytest.approx(p, rel=1e-9)
    for bad in (0, 1.5, True):
        with pytest.raises(AnalysisInputError, match="bins"):
            stress_profile(medium, bins=bad)


def test_stress_across_a_periodic_boundary():
    """A contact across the periodic x boundary: branch vector by the minimum image and midpoint
    wrapped into the box, so the stress equals that of the same pair inside the box."""
    import dataclasses
    box = [[0, 4], [0, 4], [0, 4]]
    f = [[-1.0, 0, 0]]  # on grain 1 (at the high side), pushed to -x: away from grain 2 across x = 4
    across = dataclasses.replace(make_packing([[3.85, 2, 2], [0.05, 2, 2]], 0.15, box, [[1, 2]], f),
                                 periodic=np.array([True, False, False]))
    inside = make_packing([[1.9, 2, 2], [2.1, 2, 2]], 0.15, box, [[1, 2]], f)
    a, b = stress(across, walls=False), stress(inside, walls=False)
    assert np.allclose(a["tensor"], b["tensor"]) and a["p"] == pytest.approx(0.2 / 64 / 3)
    near_hi = np.array([[3.9, 4.0], [0, 4], [0, 4]])    # the midpoint: x = 3.95
    near_lo = np.array([[0.0, 0.1], [0, 4], [0, 4]])
    assert stress(across, region=near_hi)["n_contacts"] == 1
    assert stress(across, region=near_lo)["n_contacts"] == 0


def test_select_and_from_csv_refuse_what_they_would_misread(small, tmp_path):
    """select(rattler='False') matched no row (a string is never equal to a bool), an unknown
    column was a bare KeyError, a list a broadcasting error; from_csv read 'true' as False and a
    short row as an IndexError."""
    table = analyse(small)
    assert len(table.select(interior=True, rattler=False)) == int((table.interior & ~table.rattler).sum())
    assert len(table.select(contacts=np.int64(4))) == int((table.contacts == 4).sum())
    for kw, match in ((dict(rattler="False"), "True or False"), (dict(interior=1), "True or False"),
                      (dict(intr=True), "no column 'intr'"), (dict(faces=[5, 6]), "one number"),
                      (dict(contacts=True), "one number")):
        with pytest.raises(AnalysisInputError, match=match):
            table.select(**kw)
    table.to_csv(tmp_path / "t.csv")
    head, first, *rest = (tmp_path / "t.csv").read_text().splitlines()
    for name, line in (("lower", first.replace("True", "true").replace("False", "false")),
                       ("short", ",".join(first.split(",")[:3]))):
        (tmp_path / f"{name}.csv").write_text("\n".join([head, line, *rest]) + "\n")
    with pytest.raises(AnalysisInputError, match="must hold True or False"):
        GrainTable.from_csv(tmp_path / "lower.csv")
    with pytest.raises(AnalysisInputError, match="line 2 has 3 fields"):
        GrainTable.from_csv(tmp_path / "short.csv")
    assert len(GrainTable.from_csv(tmp_path / "t.csv")) == len(table)


def test_analyse_and_load_check_their_options_before_the_work(small):
    """force_threshold=None, face_area_cut='x' and a list rattler_rule were raw TypeErrors (the
    threshold only after the tessellation); load(margin=nan) gave NaN walls that failed later."""
    import dem_reference
    for kw, match in ((dict(force_threshold=None), "force_threshold"),
                      (dict(face_area_cut="x"), "face_area_cut"),
                      (dict(interior_diameters=True), "interior_diameters"),
                      (dict(rattler_rule=["load"]), "rattler_rule")):
        with pytest.raises(AnalysisInputError, match=match):
            analyse(small, **kw)
    ref = dem_reference.reference(55.5)
    for margin in (float("nan"), float("inf"), -1.0, "x"):
        with pytest.raises(InvalidInputError, match="margin must be a finite number"):
            dem_reference.load(atoms=str(ref / "atoms.dump.gz"), pairs=str(ref / "pairs.dump.gz"),
                               walls=False, margin=margin)
