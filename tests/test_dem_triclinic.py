"""Triclinic (tilted) periodic boxes: the one home of periodic images (``dem_reference.cell``),
triclinic dump headers, and the analysis of a sheared lattice (branch vectors, stress, Voronoi
cells, gates) where every answer is known. Needed for the tilt-servo references (issue #18:
LAMMPS' tilting box removes the shear an orthorhombic one freezes in)."""
import numpy as np
import pytest

import dem_reference
from dem_reference import cell
from dem_reference.dumps import read_dump
from dem_reference.errors import InvalidInputError
from dem_reference.export import write_contacts, write_grains
from lattices import cubic_lattice
from dem_reference.voronoi import VoronoiInputError, tessellate

PER = np.array([True, True, True])
BOX = np.array([[-0.2, 1.0], [0.1, 1.3], [0.0, 0.9]])
TILT = np.array([0.07, -0.04, 0.03])


def test_cell_reduces_to_the_orthorhombic_formulas():
    rng = np.random.default_rng(1)
    v = rng.normal(size=(50, 3)) * 2
    length = BOX[:, 1] - BOX[:, 0]
    ref = v - length * np.round(v / length)
    for tilt in (None, np.zeros(3)):
        assert np.array_equal(cell.minimum_image(v, BOX, PER, tilt), ref)
    part = np.array([True, False, True])
    got = cell.minimum_image(v, BOX, part)
    assert np.array_equal(got[:, 1], v[:, 1]) and np.array_equal(got[:, [0, 2]], ref[:, [0, 2]])


def test_triclinic_wrap_and_minimum_image():
    rng = np.random.default_rng(2)
    h = cell.lattice(BOX, TILT)
    s = rng.random((40, 3))
    x = cell.cartesian(s, BOX, TILT)
    np.testing.assert_allclose(cell.fractional(x, BOX, TILT), s, atol=1e-14)
    n = rng.integers(-3, 4, size=(40, 3))
    moved = x + n @ h.T                                    # whole cell vectors away
    np.testing.assert_allclose(cell.wrap(moved, BOX, PER, TILT), x, atol=1e-12)
    d = rng.normal(size=(40, 3)) * 0.05                    # short vectors: their own image
    np.testing.assert_allclose(cell.minimum_image(d + n @ h.T, BOX, PER, TILT), d, atol=1e-12)
    assert cell.volume(BOX) == pytest.approx(np.linalg.det(h))


def test_tilt_needs_the_sheared_axis_periodic():
    with pytest.raises(InvalidInputError, match="xy: y"):
        cell.wrap(np.zeros((1, 3)), BOX, [True, False, True], [0.1, 0, 0])
    with pytest.raises(InvalidInputError, match="xz, yz: z"):
        cell.minimum_image(np.zeros((1, 3)), BOX, [True, True, False], [0, 0, 0.1])


def _sheared_lattice(gamma=0.04, a=1e-2, f=2e-3):
    """A simple cubic lattice sheared by gamma in xy in its tilted periodic cell (tests/lattices)."""
    pk, shear = cubic_lattice(a=a, f=f, gamma=gamma)
    return pk, a, gamma, f, shear


def test_sheared_lattice_branch_vectors_stress_cells_and_gates():
    from dem_reference.stress import stress
    from dem_reference.gates import measure
    pk, a, gamma, f, shear = _sheared_lattice()
    bonds = np.repeat(shear @ (np.eye(3) * a), len(pk.ids), axis=1).T   # rows: bond of each pair
    np.testing.assert_allclose(pk.branch_vectors, bonds, atol=1e-14)
    # sigma = (1/V) sum F (x) (-b): each bond's force along it, magnitude f
    v = cell.volume(pk.box)
    expect = sum(len(pk.ids) * f * np.outer(b, b) / np.linalg.norm(b) for b in (shear @ (np.eye(3) * a)).T) / v
    st = stress(pk)
    np.testing.assert_allclose(st["tensor"], expect, rtol=1e-12, atol=1e-12 * np.abs(expect).max())
    cells = tessellate(pk.positions, pk.box, periodic=PER, tilt=pk.tilt)
    np.testing.assert_allclose(cells.volume, a ** 3, rtol=1e-9)        # a lattice: det / n each
    assert np.all(cells.face_neighbor >= 0)
    m = measure(pk)
    assert m["n_interior_contacts"] == pk.n_contacts                   # every midpoint counted
    assert all(q == pytest.approx(1.0, rel=1e-9) for k in "xyz" for q in m["quarters"][k])
    table = dem_reference.analyse(pk)
    assert table.interior.all() and (table.contacts == 6).all()
    np.testing.assert_allclose(table.volume, a ** 3, rtol=1e-9)


def test_triclinic_cells_are_translation_invariant_and_tile_the_cell():
    rng = np.random.default_rng(4)
    pts = cell.cartesian(rng.random((150, 3)), BOX, TILT)
    c = tessellate(pts, BOX, periodic=PER, tilt=TILT)
    assert c.volume.sum() == pytest.approx(cell.volume(BOX), rel=1e-12)
    moved = tessellate(pts + np.array([0.31, -0.77, 0.52]), BOX, periodic=PER, tilt=TILT)
    np.testing.assert_allclose(moved.volume, c.volume, rtol=1e-9)
    tiny = tessellate(cell.cartesian(cell.fractional(pts, BOX, TILT), BOX, TILT * 1e-7), BOX,
                      periodic=PER, tilt=TILT * 1e-7)
    ortho = tessellate(cell.cartesian(cell.fractional(pts, BOX, TILT), BOX), BOX, periodic=PER)
    np.testing.assert_allclose(tiny.volume, ortho.volume, rtol=1e-5)   # continuous in the tilt
    with pytest.raises(VoronoiInputError, match="fully periodic"):
        tessellate(pts, BOX, periodic=[True, True, False], tilt=TILT)


def test_triclinic_dump_header_round_trip(tmp_path):
    pk, *_ = _sheared_lattice(gamma=-0.05)
    pk.tilt = np.array([pk.tilt[0], 0.002, -0.003])
    table = dem_reference.analyse(pk)
    g = write_grains(tmp_path / "grains.dump", pk, table)
    c = write_contacts(tmp_path / "contacts.dump", pk)
    head = g.read_text().splitlines()[4]
    assert head == "ITEM: BOX BOUNDS xy xz yz pp pp pp"
    for path in (g, c):
        d = read_dump(path)
        np.testing.assert_allclose(d.box, pk.box, atol=1e-15)
        np.testing.assert_allclose(d.tilt, pk.tilt, atol=1e-15)
        assert d.periodic.tolist() == [True] * 3
    # LAMMPS writes each axis' bounding extent: xlo_bound = xlo + min(0, xy, xz, xy + xz)
    bounds = [list(map(float, line.split())) for line in g.read_text().splitlines()[5:8]]
    xy, xz, yz = pk.tilt
    assert bounds[0][0] == pytest.approx(pk.box[0, 0] + min(0, xy, xz, xy + xz))
    assert bounds[1][1] == pytest.approx(pk.box[1, 1] + max(0, yz))


def test_load_reads_a_triclinic_run(tmp_path):
    """``load`` of triclinic dumps (our export's, LAMMPS' header form): the tilt, the periodic
    axes and the sheared minimum-image branch vectors come back."""
    from dem_reference.export import export_ovito
    pk, *_ = _sheared_lattice()
    paths = export_ovito(tmp_path, pk, dem_reference.analyse(pk))
    back = dem_reference.load(atoms=paths["grains"], pairs=paths["contacts"], walls=False)
    np.testing.assert_allclose(back.tilt, pk.tilt, atol=1e-15)
    assert back.periodic.tolist() == [True] * 3 and back.n_contacts == pk.n_contacts
    np.testing.assert_allclose(back.branch_vectors, pk.branch_vectors, atol=1e-15)
