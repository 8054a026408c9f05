"""dem_reference.load on runs made with other decks: LIGGGHTS and LAMMPS, any file names.

Reading tests edit files written from a synthetic packing (no binary needed); the tests marked
``liggghts`` / ``lammps`` make a tiny real run of a deck unlike decks/compress.in and load it.
"""
import dataclasses
import shutil
import subprocess

import numpy as np
import pytest

import dem_reference
from dem_reference import layouts, readers
from dem_reference.errors import DumpFormatError
from dem_reference.export import write_final
from dem_reference.stl import write_plates
from dem_reference.synthetic import synthetic_packing
from ensembles.cli import main as cli

N = 120
SIDE = 0.04                     # the LIGGGHTS test box, m


@pytest.fixture(scope="module")
def packing():
    pk = synthetic_packing(N, 0.5, seed=2)
    pk.meta["step"] = 500
    return pk


def _foreign(pk, folder, step=500):
    """The packing as another LIGGGHTS deck might dump it: other names, diameter, scaled
    coordinates, named local columns in LIGGGHTS' order, no walls.txt, the deck beside them."""
    write_final(folder / "tmp", pk)
    lo, length = pk.box[:, 0], pk.box[:, 1] - pk.box[:, 0]
    lines = (folder / "tmp" / "atoms.dump").read_text().splitlines()
    head = lines[:8] + ["ITEM: ATOMS xs ys zs id diameter"]
    rows = [" ".join(repr(float(v)) for v in (x - lo) / length) + f" {i} {float(2 * r)!r}"
            for i, x, r in zip(pk.ids, pk.positions, pk.radii)]
    head[1] = str(step)
    (folder / "grains.txt").write_text("\n".join(head + rows) + "\n")
    for src, dst, cid in (("pairs.dump", "contacts.txt", "cc"), ("walls.dump", "wallc.txt", "ww")):
        text = (folder / "tmp" / src).read_text().replace("c_pgl[", f"c_{cid}[")
        (folder / dst).write_text(text.replace("c_wgl[", f"c_{cid}[").replace(
            "ITEM: TIMESTEP\n500\n", f"ITEM: TIMESTEP\n{step}\n"))
    (folder / "in.deck").write_text(
        "atom_style granular\nvariable lo index 0\n"
        "compute cc all pair/gran/local contactPoint force_tangential force_normal &\n"
        "    force id pos\ncompute ww all wall/gran/local contactPoint force id\n")
    shutil.rmtree(folder / "tmp")
    return folder


def test_liggghts_columns_in_liggghts_order():
    mixed = ("contactPoint", "force_tangential", "id", "force", "pos", "force_normal")
    assert layouts.local_names("pair", mixed) == layouts.local_names("pair", layouts.PAIR_KEYWORDS)
    assert layouts.local_names("wall", ("force", "pos", "id"))[:9] == [
        "wcpx", "wcpy", "wcpz", "x", "y", "z", "wall", "tri", "id"]
    assert len(layouts.column_names(("pair", ("id", "history", "delta")), 9)) == 9


def test_parse_deck():
    info = layouts.parse_deck(
        "variable zl index 0.5\nboundary p p f\n"
        "compute pl all pair/local fx fy fz p1 p2 p3 cutoff radius\n"
        "compute pp all property/local patom1 patom2 cutoff radius\n"
        "fix f all wall/gran hertz/history 2000 NULL 50 NULL 0.5 1 zplane ${zl} NULL\n"
        "fix g all wall/gran model hertz tangential history primitive type 2 xplane 0.1\n")
    assert info["boundary"] == ["p", "p", "f"]
    assert info["computes"]["pl"] == ("lammps", ("fx", "fy", "fz", "p1", "p2", "p3"))
    assert layouts.column_names(info["computes"]["pp"], 2) == ["id1", "id2"]
    assert (2, "lo", 0.5) in info["planes"] and (0, None, 0.1) in info["planes"]


def test_foreign_folder_equals_own_layout(packing, tmp_path):
    own = write_final(tmp_path / "own", packing)
    p = dem_reference.load(_foreign(packing, tmp_path / "foreign"))
    q = dem_reference.load(own)
    assert np.allclose(p.positions, q.positions, rtol=0, atol=1e-12)
    for f in ("ids", "radii", "pairs", "force", "force_normal", "wall_index", "wall_grain",
              "wall_force"):
        assert np.array_equal(getattr(p, f), getattr(q, f)), f
    # no contact points in the wall dump: walls at the least overlapping grain's surface, within
    # the smallest wall overlap of the synthetic packing (~1e-2 d)
    assert np.allclose(p.box, q.box, rtol=0, atol=2e-2) and "grain surfaces" in p.meta["walls"]["xlo"]
    e = dem_reference.load(atoms=tmp_path / "foreign" / "grains.txt",
                           pairs=tmp_path / "foreign" / "contacts.txt",
                           walls=tmp_path / "foreign" / "wallc.txt",
                           deck=tmp_path / "foreign" / "in.deck")
    assert np.array_equal(e.force, p.force) and np.array_equal(e.box, p.box)


def test_unwrapped_periodic_and_minimum_image(packing, tmp_path):
    folder = _foreign(packing, tmp_path / "f")
    text = (folder / "grains.txt").read_text().replace("ff ff ff", "pp pp pp")
    (folder / "grains.txt").write_text(text)
    p = dem_reference.load(folder, walls=False)
    assert p.periodic.all() and len(p.wall_grain) == 0
    assert set(p.meta["walls"]) == {"x", "y", "z"}
    lines = text.splitlines()
    lines[8] = "ITEM: ATOMS xu yu zu id diameter"
    L = packing.box[:, 1] - packing.box[:, 0]
    for k in range(9, len(lines)):
        s = [float(v) for v in lines[k].split()]
        x = packing.box[:, 0] + np.array(s[:3]) * L + L * np.array([1, -2, 0]) * (k % 2)
        lines[k] = " ".join(repr(float(v)) for v in x) + f" {int(s[3])} {s[4]!r}"
    (folder / "grains.txt").write_text("\n".join(lines) + "\n")
    q = dem_reference.load(folder, walls=False)
    assert np.allclose(q.positions, p.positions, rtol=0, atol=1e-9)
    b = q.branch_vectors
    assert np.all(np.linalg.norm(b, axis=1) <= 1.01 * q.radii.max() * 2)


def test_snapshots_by_index_and_timestep(packing, tmp_path):
    a = _foreign(packing, tmp_path / "a", step=500)
    b = _foreign(packing, tmp_path / "b", step=700)
    for name in ("grains.txt", "contacts.txt", "wallc.txt"):
        (a / name).write_text((a / name).read_text() + (b / name).read_text())
    assert dem_reference.load(a).meta["step"] == 700
    assert dem_reference.load(a, snapshot=0).meta["step"] == 500
    assert dem_reference.load(a, timestep=500).meta["snapshots"] == [500, 700]
    with pytest.raises(DumpFormatError, match="snapshot 5 out of range"):
        dem_reference.load(a, snapshot=5)


# --------------------------------------------------------------------------- bad input
def test_two_candidate_atom_dumps(packing, tmp_path):
    folder = _foreign(packing, tmp_path / "f")
    shutil.copy(folder / "grains.txt", folder / "grains_copy.txt")
    with pytest.raises(DumpFormatError, match=r"2 candidate atom dumps \(grains.txt, "
                                              r"grains_copy.txt\); pass atoms="):
        dem_reference.load(folder)
    assert dem_reference.load(folder, atoms="grains.txt").n_grains == N


def test_dumps_from_different_timesteps(packing, tmp_path):
    folder = _foreign(packing, tmp_path / "f")
    text = (folder / "contacts.txt").read_text().replace("TIMESTEP\n500\n", "TIMESTEP\n900\n")
    (folder / "contacts.txt").write_text(text)
    with pytest.raises(DumpFormatError, match=r"contacts.txt: no snapshot at timestep 500 .*"
                                              r"different time steps.*\[900\]"):
        dem_reference.load(folder)


def test_column_count_matches_no_layout(packing, tmp_path):
    folder = _foreign(packing, tmp_path / "f")
    (folder / "in.deck").unlink()                     # no deck: only our deck's pgl is known
    for name, cid in (("contacts.txt", "cc"), ("wallc.txt", "ww")):
        text = (folder / name).read_text().replace(f"c_{cid}[", "c_pgl[")
        (folder / name).write_text(text)
    lines = (folder / "contacts.txt").read_text().splitlines()
    lines[8] = " ".join(lines[8].split()[:-3])         # 18 of pgl's 21 columns
    lines[9:] = [" ".join(ln.split()[:-3]) for ln in lines[9:]]
    (folder / "contacts.txt").write_text("\n".join(lines) + "\n")
    with pytest.raises(DumpFormatError, match=r"contacts.txt: 18 columns of compute 'pgl' match "
                                              r"no known layout.*deck"):
        dem_reference.load(folder, walls=False)


def test_grains_outside_the_deck_walls(packing, tmp_path):
    folder = _foreign(packing, tmp_path / "f")
    (folder / "in.deck").write_text((folder / "in.deck").read_text() +
                                    "fix w all wall/gran model hertz primitive type 2 xplane 1.5\n")
    with pytest.raises(DumpFormatError, match=r"grains.txt: \d+ grain\(s\) outside the walls.*"
                                              r"in.deck: fix wall/gran xplane"):
        dem_reference.load(folder, walls=False)


def test_missing_contacts_or_ids_say_what_to_add(packing, tmp_path):
    folder = _foreign(packing, tmp_path / "f")
    (folder / "contacts.txt").unlink()
    with pytest.raises(DumpFormatError, match="no dump of the grain-grain contacts.*pair/gran/local"
                                              ".*property/local patom1 patom2"):
        dem_reference.load(folder)
    text = (folder / "grains.txt").read_text().replace("xs ys zs id diameter", "xs ys zs ident "
                                                                             "diameter")
    (folder / "grains.txt").write_text(text)
    with pytest.raises(DumpFormatError, match=r"missing column\(s\) id .*dump dA all custom"):
        readers.read_atoms(folder / "grains.txt")


def test_analyse_cli_on_a_foreign_run(packing, tmp_path, capsys):
    folder = _foreign(packing, tmp_path / "f")
    assert cli(["analyse", str(folder), "--out", str(tmp_path / "out")]) == 0
    for name in ("grains.csv", "summary.json", "grains.dump", "contacts.dump"):
        assert (tmp_path / "out" / name).exists()
    table = dem_reference.GrainTable.from_csv(tmp_path / "out" / "grains.csv")
    assert np.array_equal(table.pressure, dem_reference.analyse(dem_reference.load(folder)).pressure)
    assert cli(["analyse", str(folder), "--out", str(tmp_path / "o2"), "--timestep", "3"]) == 2
    assert "no snapshot at timestep 3" in capsys.readouterr().err


# --------------------------------------------------------------------------- real runs
LIGGGHTS_DECK = """# grains grown in a fixed box of six mesh plates: a deck unlike compress.in
units           si
atom_style      granular
atom_modify     map array
boundary        f f f
newton          off
communicate     single vel yes
region          dom block -0.004 0.044 -0.004 0.044 -0.004 0.044 units box
create_box      2 dom
neighbor        0.0006 bin
neigh_modify    delay 0
fix m1 all property/global youngsModulus peratomtype 5e6 5e6
fix m2 all property/global poissonsRatio peratomtype 0.45 0.45
fix m3 all property/global coefficientRestitution peratomtypepair 2 0.3 0.3 0.3 0.3
fix m4 all property/global coefficientFriction peratomtypepair 2 0.5 0.0 0.0 0.0
pair_style      gran model hertz tangential history
pair_coeff      * *
timestep        1e-5
fix integr all nve/sphere
fix p0 all mesh/surface file plates/wall_xlo.stl type 2
fix p1 all mesh/surface file plates/wall_xhi.stl type 2
fix p2 all mesh/surface file plates/wall_ylo.stl type 2
fix p3 all mesh/surface file plates/wall_yhi.stl type 2
fix p4 all mesh/surface file plates/wall_zlo.stl type 2
fix p5 all mesh/surface file plates/wall_zhi.stl type 2
fix box all wall/gran model hertz tangential history mesh n_meshes 6 meshes p0 p1 p2 p3 p4 p5
compute contacts all pair/gran/local force_tangential id force contactPoint force_normal pos
compute wallc all wall/gran/local force pos id
region ins block 0.001 0.039 0.001 0.039 0.001 0.039 units box
fix pts all particletemplate/sphere 15485863 atom_type 1 density constant 2500 radius constant 0.0016
fix pdd all particledistribution/discrete 32452843 1 pts 1.0
fix ins all insert/pack seed 49979687 distributiontemplate pdd vel constant 0. 0. 0. &
    maxattempt 10000 insert_every once overlapcheck yes all_in yes particles_in_region 300 region ins
run 1
variable dgrow equal 0.0032+(0.0064-0.0032)*step/20000
fix grow all adapt 1 atom diameter v_dgrow reset no
run 20000
unfix grow
set group all diameter 0.0064
set group all density 2500
run 20000
dump g all custom 1000 grains.txt x y z id type diameter fx fy fz vx vy vz
dump c all local 1000 contacts.txt %s
dump w all local 1000 wallcontacts.txt %s
run 2000
""" % (" ".join(f"c_contacts[{k}]" for k in range(1, 22)),
       " ".join(f"c_wallc[{k}]" for k in range(1, 13)))


def _own_from_liggghts(src, dst):
    """The LIGGGHTS run's files rewritten by hand (numpy, not the loader) in compress.in's
    layout, with the plates' exact positions in walls.txt."""
    dst.mkdir()
    lines = (src / "grains.txt").read_text().splitlines()
    k = max(i for i, ln in enumerate(lines) if ln.startswith("ITEM: TIMESTEP"))
    names, rows = lines[k + 8].split()[2:], [ln.split() for ln in lines[k + 9:]]
    col = {n: [r[names.index(n)] for r in rows] for n in names}
    out = lines[k:k + 8] + ["ITEM: ATOMS id type x y z radius fx fy fz"]
    out += [" ".join([col["id"][i], col["type"][i], col["x"][i], col["y"][i], col["z"][i],
                      repr(float(col["diameter"][i]) / 2), col["fx"][i], col["fy"][i],
                      col["fz"][i]]) for i in range(len(rows))]
    (dst / "atoms.dump").write_text("\n".join(out) + "\n")
    for name, new, cid in (("contacts.txt", "pairs.dump", "pgl"),):
        text = (src / name).read_text().split("ITEM: TIMESTEP")[-1]
        (dst / new).write_text(("ITEM: TIMESTEP" + text).replace("c_contacts[", f"c_{cid}["))
    text = "ITEM: TIMESTEP" + (src / "wallcontacts.txt").read_text().split("ITEM: TIMESTEP")[-1]
    wl = text.splitlines()
    wl[8] = "ITEM: ENTRIES " + " ".join(f"c_wgl[{k}]" for k in range(1, 10))
    wl[9:] = [" ".join(r.split()[6:12] + ["0", "0", "0"]) for r in wl[9:]]
    (dst / "walls.dump").write_text("\n".join(wl) + "\n")
    step = lines[k + 1]
    walls = [f"# compress.in walls: step {step} P 0 status converged (mesh index = row - 1)", "#"]
    walls += [f"{n} {v!r} 0 0 0 1 0" for n, v in zip(readers.WALL_NAMES, (0.0, SIDE) * 3)]
    (dst / "walls.txt").write_text("\n".join(walls) + "\n")
    return dst


@pytest.mark.liggghts
@pytest.mark.skipif(shutil.which("liggghts") is None,
                    reason="liggghts not on PATH (apt-get install -y liggghts)")
def test_liggghts_run_of_another_deck(tmp_path):
    run = tmp_path / "run"
    write_plates(run / "plates", SIDE)
    (run / "grow.lig").write_text(LIGGGHTS_DECK)
    subprocess.run(["liggghts", "-in", "grow.lig", "-log", "log.liggghts"], cwd=run, check=True,
                   capture_output=True, timeout=300)
    p = dem_reference.load(run)
    q = dem_reference.load(_own_from_liggghts(run, tmp_path / "own"))
    assert p.meta["snapshots"] == [41000, 42000] and p.meta["step"] == 42000
    assert np.array_equal(p.box, q.box) and "contact points" in p.meta["walls"]["zhi"]
    assert p.n_grains == 300 and p.n_contacts > 300 and len(p.wall_grain) > 30
    a, b = dem_reference.analyse(p), dem_reference.analyse(q)
    for c in a.columns:
        assert np.array_equal(a[c], b[c]), c
    assert a.contacts.mean() > 3 and a.pressure.max() > 0


LAMMPS_DECK = """# grains on a lattice fall onto a floor under gravity, squeezed sideways (periodic x, y)
units           lj
atom_style      sphere
boundary        p p f
newton          off
comm_modify     vel yes
region          box block 0 6 0 6 0 20
create_box      1 box
lattice         sc 1.2
region          fill block 0 5 0 5 1 11
create_atoms    1 region fill
variable        dd atom 0.9+0.2*random(0,1,12345)
set             group all diameter v_dd
set             group all density 1.0
velocity        all create 0.1 4321 loop geom
pair_style      %s
pair_coeff      * * %s
timestep        0.001
neighbor        0.2 bin
neigh_modify    delay 0
fix             int all nve/sphere
fix             grav all gravity 1.0 vector 0 0 -1
fix             floor all wall/gran hertz/history 2000.0 NULL 50.0 NULL 0.5 1 zplane 0.0 NULL
fix             squeeze all deform 1 x final 0 5.4 y final 0 5.4 remap x
fix             damp all viscous 0.5
run             10000
unfix           squeeze
run             10000
compute         pl all pair/local fx fy fz p1 p2 p3 cutoff radius
compute         pp all property/local patom1 patom2 cutoff radius
dump            a all custom 1000 grains.lammpstrj id type xs ys zs diameter vx vy vz fx fy fz
dump            c all local 1000 contacts.lammpstrj c_pp[1] c_pp[2] c_pl[1] c_pl[2] c_pl[3] &
                c_pl[4] c_pl[5] c_pl[6]
run             2000
"""
STYLES = {"gran/hertz/history": ("gran/hertz/history 2000.0 NULL 50.0 NULL 0.5 1", ""),
          "granular": ("granular", "hertz 2000.0 50.0 tangential linear_history 1000.0 1.0 0.5")}


@pytest.mark.lammps
@pytest.mark.skipif(shutil.which("lmp") is None,
                    reason="LAMMPS (lmp) not on PATH (apt-get install -y lammps)")
@pytest.mark.parametrize("style", sorted(STYLES))
def test_lammps_granular_run(tmp_path, style):
    (tmp_path / "in.settle").write_text(LAMMPS_DECK % STYLES[style])
    subprocess.run(["lmp", "-in", "in.settle", "-log", "log.lammps"], cwd=tmp_path, check=True,
                   capture_output=True, timeout=300)
    p = dem_reference.load(tmp_path)
    assert p.periodic.tolist() == [True, True, False] and p.meta["walls"]["zlo"].endswith(
        "fix wall/gran zplane") and p.box[2, 0] == 0.0 and "extent" in p.meta["walls"]["zhi"]
    assert p.n_grains == 396 and p.n_contacts > 396
    # minimum image: every contact's branch vector is shorter than the two radii
    rows = p.rows(p.pairs.ravel()).reshape(-1, 2)
    reach = p.radii[rows].sum(axis=1)
    assert np.all(np.linalg.norm(p.branch_vectors, axis=1) < reach)
    # force on id1 from id2: contact forces + gravity + damping = the dumped atom forces
    total = np.zeros((p.n_grains, 3))
    np.add.at(total, rows[:, 0], p.force)
    np.add.at(total, rows[:, 1], -p.force)
    mass = np.pi / 6 * (2 * p.radii) ** 3
    other = -0.5 * p.meta["atom_velocity"] - mass[:, None] * np.array([0, 0, 1.0])
    free = p.positions[:, 2] - p.radii > 1e-3                   # not touching the floor
    resid = np.abs(total + other - p.meta["atom_force"])[free]
    assert resid.max() < 1e-4 * np.abs(p.force).max()
    table = dem_reference.analyse(p, interior_diameters=0.5)
    assert len(table) == 396 and table.pressure.max() > 0


# --------------------------------------------------------------------------- periodic clusters
def _wrapped(pk, seed_row):
    """The packing periodic along x and y: every position shifted so that grain ``seed_row``
    sits 0.1 box lengths from the low faces, then wrapped into the box; contact points wrapped
    on their own (odd ones one more box length along y), as a dump may write them."""
    lo, length = pk.box[:, 0], pk.box[:, 1] - pk.box[:, 0]
    periodic = np.array([True, True, False])
    shift = periodic * (lo + 0.1 * length - pk.positions[seed_row])

    def wrap(x):
        return np.where(periodic, lo + np.mod(x - lo, length), x)
    cp = wrap(pk.contact_point + shift)
    cp[1::2, 1] += length[1]
    return dataclasses.replace(pk, positions=wrap(pk.positions + shift), contact_point=cp,
                               periodic=periodic)


@pytest.mark.parametrize("boundary", ["free", "stress"])
def test_cluster_of_a_periodic_packing_uses_minimum_images(packing, boundary):
    from ensembles.errors import InfeasibleContactsError
    from ensembles.forces import Cluster
    from ensembles.forces.contact_network import dem_moment
    lo, length = packing.box[:, 0], packing.box[:, 1] - packing.box[:, 0]
    row = int(np.argmin(np.linalg.norm(packing.positions - (lo + length / 2), axis=1)))
    seed = int(packing.ids[row])
    q = _wrapped(packing, row)
    a = Cluster.from_packing(packing, seed_grain=seed, shells=2, mu=0.5, boundary=boundary)
    b = Cluster.from_packing(q, seed_grain=seed, shells=2, mu=0.5, boundary=boundary)
    ca, cb = a.contacts, b.contacts
    raw = np.abs(q.positions[q.rows(q.pairs[:, 1])] - q.positions[q.rows(q.pairs[:, 0])])
    inside = np.isin(q.pairs, b.grain_ids).any(axis=1)
    assert np.any(raw[inside, :2] > length[:2] / 2)       # the cluster has contacts across the box
    assert np.array_equal(a.grain_ids, b.grain_ids) and np.array_equal(ca.a, cb.a)
    for name in ("normal", "ra", "rb", "dem_force"):
        assert np.allclose(getattr(ca, name), getattr(cb, name), rtol=0, atol=1e-12), name
    # points: the unwrapped cluster, one rigid shift from the original's
    assert np.ptp(cb.point - ca.point, axis=0).max() < 1e-12
    assert np.allclose(dem_moment(cb), dem_moment(ca), rtol=1e-12, atol=1e-12)
    assert b.dem_residual == pytest.approx(a.dem_residual, rel=1e-9) and b.dof == a.dof
    # the same grains taken as not periodic: normals pos[j] - pos[i] across the box, no balance
    with pytest.raises(InfeasibleContactsError):
        Cluster.from_packing(dataclasses.replace(q, periodic=np.zeros(3, bool)), seed_grain=seed,
                             shells=2, mu=0.5, boundary=boundary)
