"""The shipped LIGGGHTS reference packings load and are what their records say."""
import json

import numpy as np
import pytest

import dem_reference
from dem_reference import gates
from ensembles.errors import InvalidInputError


@pytest.mark.parametrize("pressure", dem_reference.available())
def test_shipped_packing_loads_and_matches_its_record(pressure):
    folder = dem_reference.reference(pressure)
    rec = json.loads((folder / "run.json").read_text())
    assert rec["status"] == "converged" and rec["liggghts_version"].startswith("LIGGGHTS")
    pk = dem_reference.load(folder)
    assert pk.n_grains == rec["grains"] and pk.n_contacts > pk.n_grains
    box = np.asarray(rec["final"]["box"])
    np.testing.assert_allclose(pk.box, box, rtol=1e-9)
    assert np.all(pk.positions >= pk.box[:, 0]) and np.all(pk.positions <= pk.box[:, 1])
    phi = np.sum(4 / 3 * np.pi * pk.radii ** 3) / np.prod(np.diff(pk.box, axis=1))
    assert abs(phi - rec["final"]["phi_walls"]) < 1e-3
    assert rec["final"]["q_over_p"] < 1e-2 and abs(rec["final"]["p_walls_Pa"] / pressure - 1) < 1e-2


def test_unknown_pressure_is_a_clear_error():
    with pytest.raises(InvalidInputError, match="no shipped reference packing"):
        dem_reference.reference(1.0)
    with pytest.raises(InvalidInputError, match="no packing P55.5_N5 "):
        dem_reference.reference(55.5, grains=5)


def test_old_larger_packing_is_what_its_readme_says():
    """The old N = 20000 at 55.5 Pa (2 ranks, the faulty insertion flag; mechanisms/): a real
    static state (force balance, contacts = overlaps are checked as for every run), but
    shear-locked: the walls' normal stresses are isotropic to q/p 6e-3 while the full contact
    stress, shear included, has q/p 0.22 (data/packings/README.md)."""
    from dem_reference.stress import stress
    from dem_reference.reference import REPOSITORY_DATA
    folder = REPOSITORY_DATA / "mechanisms" / "P55.5_N20000_overlap"
    rec = json.loads((folder / "run.json").read_text())
    assert rec["grains"] == 20000 and rec["ranks"] == 2 and rec["status"] == "converged"
    assert 55.5 in dem_reference.available() and len(dem_reference.available()) == len(set(dem_reference.available()))
    st = stress(dem_reference.load(folder))
    assert st["q_over_p_diagonal"] < 1e-2 < 0.2 < st["q_over_p"] < 0.25
    assert abs(st["p"] / 55.5 - 1) < 5e-3


def test_stress_profile_averages_to_the_contact_pressure_and_shows_the_gradient():
    from dem_reference.stress import stress, stress_profile
    pk = dem_reference.load(dem_reference.reference(55.5))
    prof = stress_profile(pk)
    p_contacts = stress(pk, walls=False)["p"]
    for axis in "xyz":
        assert np.mean(prof[axis]) == pytest.approx(p_contacts, rel=1e-12)
    from dem_reference.reference import REPOSITORY_DATA
    x = stress_profile(dem_reference.load(REPOSITORY_DATA / "mechanisms" / "P55.5_N20000_overlap"))["x"]
    assert np.all(np.diff(x) > 0) and x[-1] > 1.5 * x[0]      # graded: 39 ... 71 Pa


def test_analyse_takes_the_folder_reference_returns(p55):
    """dem_reference.analyse(dem_reference.reference(55.5)) loads the folder itself."""
    tab = dem_reference.analyse(dem_reference.reference(55.5))
    assert len(tab) == p55.n_grains and np.array_equal(tab.id, p55.ids)
    assert tab.meta["voronoi_volume_sum"] == pytest.approx(np.prod(np.diff(p55.box, axis=1)), rel=1e-9)
    assert len(tab.select(interior=True, rattler=False)) > 0


def test_packings_are_found_in_the_repository_data_folder_and_the_environment(tmp_path, monkeypatch):
    """The N = 20000 packing lives in data/packings (not in the wheel); a folder named by
    GRANULAR_ENSEMBLES_DATA is searched too, after the package and the repository."""
    import importlib
    ref = importlib.import_module("dem_reference.reference")
    big = dem_reference.reference(55.5, grains=20000)
    assert big.parent == ref.REPOSITORY_DATA and big.name == "P55.5_N20000"
    assert not (ref.PACKINGS / "P55.5_N20000").exists()
    assert dem_reference.reference(55.5, grains=10000) == dem_reference.reference(55.5)
    mine = tmp_path / "P55.5_N7000_periodic"
    mine.mkdir()
    (mine / "run.json").write_text("{}")
    with pytest.raises(InvalidInputError, match="GRANULAR_ENSEMBLES_DATA"):
        dem_reference.reference(55.5, grains=7000, boundary="periodic")
    monkeypatch.setenv("GRANULAR_ENSEMBLES_DATA", str(tmp_path))
    assert dem_reference.reference(55.5, grains=7000, boundary="periodic") == mine
    tilt = tmp_path / "P55.5_N7000_tilt"
    tilt.mkdir()
    (tilt / "run.json").write_text("{}")
    assert dem_reference.reference(55.5, grains=7000, boundary="periodic_tilt") == tilt
    names = [f.name for f in dem_reference.packings("P55.5_N")]
    assert names[-2:] == ["P55.5_N7000_periodic", "P55.5_N7000_tilt"] and "P55.5_N20000" in names
    with pytest.raises(InvalidInputError, match="boundary must be"):
        dem_reference.reference(55.5, grains=7000, boundary="open")


def test_results_name_the_data_folder_without_machine_paths(tmp_path, monkeypatch):
    """Results label a packing of the repository's data folder data/packings/NAME wherever they
    are run from (no absolute path of the machine)."""
    from studies import data
    monkeypatch.chdir(tmp_path)
    assert data.label(dem_reference.reference(55.5, grains=20000)) == "data/packings/P55.5_N20000"
    assert data.label(dem_reference.reference(55.5)) == "dem_reference/packings/P55.5"
    from dem_reference.reference import REPOSITORY_DATA
    assert data.label(REPOSITORY_DATA / "mechanisms" / "P55.5_N10000_I1.4e-3") == \
        "data/packings/mechanisms/P55.5_N10000_I1.4e-3"


def test_reference_refuses_what_it_would_misread():
    """grains=20000.7 returned the N = 20000 packing, grains=0 looked for N = 10000, a list
    boundary or a string pressure failed raw."""
    for args, kw, match in (((55.5,), dict(grains=20000.7), "whole number of grains"),
                            ((55.5,), dict(grains=0), "whole number of grains"),
                            ((55.5,), dict(grains=True), "whole number of grains"),
                            ((55.5,), dict(boundary=["walls"]), "boundary must be one of"),
                            (("abc",), {}, "wall pressure in Pa"), ((None,), {}, "wall pressure in Pa")):
        with pytest.raises(InvalidInputError, match=match):
            dem_reference.reference(*args, **kw)
    assert dem_reference.reference("55.5") == dem_reference.reference(55.5)


def test_paper_size_reference_is_what_its_readme_says():
    """N = 80000 at 55.5 Pa, the tilted periodic box (2 ranks): every gate recomputed from the
    shipped dumps passes, and equals what the run recorded in run.json from its full dumps (the
    shipped dumps keep only the columns the analysis reads); tilt strains stay under 1e-4."""
    folder = dem_reference.reference(55.5, grains=80000, boundary="periodic_tilt")
    rec = json.loads((folder / "run.json").read_text())
    assert rec["grains"] == 80000 and rec["ranks"] == 2 and rec["status"] == "converged"
    pk = dem_reference.load(folder)
    assert pk.n_grains == 80000 and np.asarray(pk.periodic).all()
    block = gates.evaluate(pk)
    assert block["failed"] == []
    recorded = rec["final"]["gates"]["gates"]
    for name in ("interior_stress", "q_over_p"):
        assert block["gates"][name]["value"] == pytest.approx(recorded[name]["value"], rel=1e-9)
    assert block["gates"]["quarters"]["deviation"] == pytest.approx(recorded["quarters"]["deviation"], rel=1e-9)
    assert abs(block["gates"]["interior_stress"]["value"] - 1) < 1e-3
    assert block["gates"]["q_over_p"]["value"] < 2e-3
    side = np.diff(np.asarray(rec["final"]["box"]), axis=1).ravel()
    assert np.max(np.abs(pk.tilt)) / side.min() < 1e-4


def test_tilted_5000_reference_is_what_its_readme_says():
    """N = 5000 at 55.5 Pa, tilted periodic box (item 5's smallest): the gates recomputed from
    the shipped dumps equal run.json's, and fail only the quarters (0.059, chance at this size)."""
    folder = dem_reference.reference(55.5, grains=5000, boundary="periodic_tilt")
    rec = json.loads((folder / "run.json").read_text())
    assert rec["grains"] == 5000 and rec["status"] == "converged_gates_failed: quarters"
    block = gates.evaluate(dem_reference.load(folder))
    assert block["failed"] == ["quarters"]
    recorded = rec["final"]["gates"]["gates"]
    for name in ("interior_stress", "q_over_p"):
        assert block["gates"][name]["value"] == pytest.approx(recorded[name]["value"], rel=1e-9)
    assert block["gates"]["quarters"]["deviation"] == pytest.approx(0.0585, abs=5e-4)
    assert round(block["gates"]["interior_stress"]["value"], 4) == 0.9998
    assert round(block["gates"]["q_over_p"]["value"], 4) == 0.0049


def gates_as_recorded(pk, rec):
    """The gates recomputed from a shipped packing's dumps, checked equal (1e-9) to the ones its
    run recorded from the full dumps: the failed list, each value and the quarters' deviation."""
    block = gates.evaluate(pk)
    recorded = rec["final"]["gates"]
    assert block["failed"] == recorded["failed"]
    for name in ("interior_stress", "q_over_p"):
        assert block["gates"][name]["value"] == pytest.approx(
            recorded["gates"][name]["value"], rel=1e-9)
    assert block["gates"]["quarters"]["deviation"] == pytest.approx(
        recorded["gates"]["quarters"]["deviation"], rel=1e-9)
    return block


def test_tilted_20000_reference_passes_every_gate_as_recorded():
    """N = 20000 at 55.5 Pa, tilted periodic box (item 5): the gates recomputed from the shipped
    dumps equal run.json's and all pass (p/P 1.0000, quarters 0.035, q/p 0.0026), as its README
    says; the run was resumed from a checkpoint, so this also checks the resumed state."""
    folder = dem_reference.reference(55.5, grains=20000, boundary="periodic_tilt")
    rec = json.loads((folder / "run.json").read_text())
    assert rec["grains"] == 20000 and rec["ranks"] == 2 and rec["status"] == "converged"
    assert rec["invocations"][-1]["resume_file"] == "restart/ckpt.1700000.restart"
    pk = dem_reference.load(folder)
    assert pk.n_grains == 20000 and np.asarray(pk.periodic).all()
    side = np.diff(np.asarray(rec["final"]["box"]), axis=1).ravel()
    assert np.max(np.abs(pk.tilt)) / side.min() < 1e-4
    block = gates_as_recorded(pk, rec)
    assert block["failed"] == [] and block["passed"]
    assert round(block["gates"]["interior_stress"]["value"], 4) == 1.0000
    assert round(block["gates"]["quarters"]["deviation"], 3) == 0.035
    assert round(block["gates"]["q_over_p"]["value"], 4) == 0.0026


def test_walled_20000_remake_is_what_its_readme_says():
    """N = 20000 at 55.5 Pa with walls, remade with the fixed insertion flag (item 1): all 20000
    grains, stages 1-3 on 1 rank, the gates recomputed from the shipped dumps equal run.json's and
    all three fail (interior p/P 0.732, quarters 0.180, q/p 0.0169) - not the old packing's frozen
    shear (q/p 0.323, now mechanisms/P55.5_N20000_overlap)."""
    folder = dem_reference.reference(55.5, grains=20000)
    rec = json.loads((folder / "run.json").read_text())
    assert rec["grains"] == 20000 and rec["boundary"] == "walls" and rec["ranks"] == 2
    assert rec["insertion"]["atoms"] == 20000 and rec["insertion"]["ok"]
    assert rec["invocations"][0]["ranks"] == 1 and rec["invocations"][0]["stages"] == [1, 2, 3]
    flags = [line.split("check_dist_from_subdomain_border")[1].split()[0]
             for line in (folder / "compress.in").read_text().splitlines()
             if "check_dist_from_subdomain_border" in line and not line.lstrip().startswith("#")]
    assert flags == ["yes"]                     # the fixed insertion flag (item 1)
    pk = dem_reference.load(folder)
    assert pk.n_grains == 20000
    block = gates_as_recorded(pk, rec)
    assert block["failed"] == ["interior_stress", "quarters", "q_over_p"]
    assert round(block["gates"]["interior_stress"]["value"], 3) == 0.732
    assert round(block["gates"]["quarters"]["deviation"], 3) == 0.180
    assert round(block["gates"]["q_over_p"]["value"], 4) == 0.0169


def test_walled_5000_reference_is_what_its_readme_says():
    """N = 5000 at 55.5 Pa with walls (item 5's smallest walled box): the gates recomputed from
    the shipped dumps equal run.json's, and all three fail (interior p/P 0.669, quarters 0.249,
    q/p 0.101), as the README says."""
    folder = dem_reference.reference(55.5, grains=5000)
    rec = json.loads((folder / "run.json").read_text())
    assert rec["grains"] == 5000 and rec["boundary"] == "walls"
    block = gates.evaluate(dem_reference.load(folder))
    assert block["failed"] == ["interior_stress", "quarters", "q_over_p"]
    recorded = rec["final"]["gates"]["gates"]
    for name in ("interior_stress", "q_over_p"):
        assert block["gates"][name]["value"] == pytest.approx(recorded[name]["value"], rel=1e-9)
    assert round(block["gates"]["interior_stress"]["value"], 3) == 0.669
    assert round(block["gates"]["quarters"]["deviation"], 3) == 0.249
    assert round(block["gates"]["q_over_p"]["value"], 3) == 0.101
