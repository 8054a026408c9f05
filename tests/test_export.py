"""Results out for OVITO: the per-grain dump and the contact network, read back with ``ovito``."""
import numpy as np
import pytest

import dem_reference
from dem_reference.errors import InvalidInputError
from dem_reference.export import CONTACT_COLUMNS, export_ovito, fne_columns, write_final
from dem_reference.synthetic import synthetic_packing


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    pk = synthetic_packing(150, 0.5, seed=3)
    pk.meta["step"] = 7
    folder = write_final(tmp_path_factory.mktemp("export") / "run", pk)
    p = dem_reference.load(folder)
    return p, dem_reference.analyse(p)


def test_ovito_reads_grains_and_contacts(run, tmp_path):
    io = pytest.importorskip("ovito.io", reason="ovito not installed (pip install ovito; it is "
                                                "in the test extra)")
    from ovito.modifiers import LoadTrajectoryModifier
    p, table = run
    ids = p.ids[:5]
    fne = (ids, np.arange(20.0).reshape(4, 5))
    paths = export_ovito(tmp_path, p, table, fne=fne)
    pipe = io.import_file(str(paths["grains"]))
    d = pipe.compute()
    parts = d.particles
    assert np.array_equal(parts.identifiers, p.ids)
    assert np.allclose(parts.positions, p.positions, rtol=1e-15, atol=0)
    assert np.allclose(parts["Radius"], p.radii, rtol=1e-6, atol=0)   # OVITO: single precision
    for c in ("pressure", "volume", "contacts", "faces", "interior", "rattler"):
        assert np.allclose(np.asarray(parts[c], float), np.asarray(table[c], float),
                           rtol=1e-6, atol=0), c
    assert np.allclose(parts["fne_mean"][:5], np.arange(20.0).reshape(4, 5).mean(axis=0))
    assert np.all(np.isnan(parts["fne_mean"][5:]))
    mod = LoadTrajectoryModifier()
    mod.source.load(str(paths["contacts"]), columns=["Particle Identifiers.1",
                                                     "Particle Identifiers.2",
                                                     *CONTACT_COLUMNS[2:]])
    pipe.modifiers.append(mod)
    bonds = pipe.compute().particles.bonds
    topo = np.asarray(bonds["Topology"])
    assert np.array_equal(p.ids[topo], p.pairs)
    assert np.allclose(bonds["fn"], np.linalg.norm(p.force_normal, axis=1), rtol=1e-6, atol=0)
    assert np.allclose(bonds["fx"], p.force[:, 0], rtol=1e-6, atol=1e-12)


def test_dumps_read_back_by_our_reader(run, tmp_path):
    p, table = run
    paths = export_ovito(tmp_path, p, table)
    from dem_reference.dumps import read_dump
    g, c = read_dump(paths["grains"]), read_dump(paths["contacts"])
    assert g.timestep == 7 and np.array_equal(g.columns["pressure"], table.pressure)
    assert np.array_equal(c.columns["fnx"], p.force_normal[:, 0])


def test_bad_table_and_fne(run, tmp_path):
    p, table = run
    with pytest.raises(InvalidInputError, match="rows are not the packing's grains"):
        export_ovito(tmp_path, p, table.select(interior=True))
    with pytest.raises(InvalidInputError, match="grain_pressure must be"):
        fne_columns(p, p.ids[:3], np.zeros((4, 5)))
    with pytest.raises(InvalidInputError, match="not grains of this packing"):
        fne_columns(p, np.array([10 ** 6]), np.zeros((4, 1)))
