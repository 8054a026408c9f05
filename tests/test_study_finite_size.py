"""The finite-size table: its numbers are those of the pieces it joins, and the local-mean
normalisation removes a large-scale gradient."""
import json

import numpy as np
import pytest

import dem_reference
from dem_reference import gates
from ensembles.stats import fit_mle, fit_moments
from studies import finite_size
from studies.data import analysed


def test_local_mean_normalisation_flattens_a_gradient():
    rng = np.random.default_rng(3)
    x = rng.uniform(0, 1, size=(40000, 3))
    box = np.array([[0.0, 1.0]] * 3)
    base = rng.gamma(3.0, 1.0, size=len(x))
    field = base * (1.0 + 2.0 * x[:, 0])              # the mean triples from x = 0 to x = 1
    flat = finite_size.local_mean_normalised(field, x, box, 4)
    cell_x = np.clip((x[:, 0] * 4).astype(int), 0, 3)
    means = np.array([flat[cell_x == i].mean() for i in range(4)])
    raw = np.array([field[cell_x == i].mean() for i in range(4)])
    assert raw[-1] / raw[0] > 2.0                       # the gradient is there before
    assert np.allclose(means, flat.mean(), rtol=1e-12)  # and each cell's mean is the global one after
    assert flat.mean() == pytest.approx(field.mean(), rel=1e-12)
    # within a cell the shape is kept: k of the normalised field is near the base's 3, the raw one's lower
    assert abs(fit_moments(flat).k - 3.0) < abs(fit_moments(field).k - 3.0)


def test_row_of_the_shipped_packing_joins_its_pieces():
    folder = dem_reference.reference(55.5)
    r = finite_size.row(folder)
    pk, table = analysed(folder)
    g = table.select(interior=True, rattler=False)
    assert r["N"] == 10000 and r["boundary"] == "walls" and r["interior_grains"] == len(g)
    assert r["global"]["moments"]["k"]["value"] == pytest.approx(fit_moments(g.pressure).k)
    assert r["global"]["mle"]["k"]["value"] == pytest.approx(fit_mle(g.pressure, 0.0).k)
    assert r["mean_z"] == pytest.approx(g.contacts.mean())
    m = gates.measure(pk)
    assert r["q_over_p"] == m["q_over_p"]
    assert r["interior_stress_over_target"] == m["interior_stress_over_target"]
    assert set(r["gates_failed"]) == {"interior_stress", "quarters", "q_over_p"}   # issue #18's table
    for line in (*r["k_f_of_z_slope"].values(), r["s_of_z_slope"], r["k_v_of_s_slope"]):
        assert line["err"] > 0 and line["birge"] == pytest.approx(max(1.0, np.sqrt(line["chi2"] / line["dof"])))
    # the like-for-like slopes: the same per-class moments fits, only the common classes
    from ensembles.stats import fit_by_class
    kf = fit_by_class(g.pressure, g.contacts, methods=("moments",), min_count=finite_size.MIN_COUNT)
    assert r["k_f_of_z_slope"]["moments_common"]["value"] == pytest.approx(
        kf.line("moments", between=finite_size.COMMON_Z).slope, rel=1e-12)
    assert r["k_f_of_z_slope"]["moments_common"]["dof"] == finite_size.COMMON_Z[1] - finite_size.COMMON_Z[0] - 1
    assert r["k_v_of_s_slope_common"]["dof"] == finite_size.COMMON_S[1] - finite_size.COMMON_S[0] - 1


def test_command_writes_the_table(tmp_path):
    assert finite_size.main(["--out", str(tmp_path), "--packing", str(dem_reference.reference(55.5))]) == 0
    rows = json.loads((tmp_path / "finite_size.json").read_text())["rows"]
    assert len(rows) == 1 and rows[0]["local_mean_cells"] == 4
    assert "k_f(z) slope (mom / LSQ / local mean)" in (tmp_path / "finite_size.md").read_text()


def test_bad_cells_exit_2(capsys):
    with pytest.raises(SystemExit) as err:
        finite_size.main(["--cells", "0"])
    assert err.value.code == 2 and ">= 1" in capsys.readouterr().err


def test_boundary_names_walls_periodic_and_the_tilted_box():
    from types import SimpleNamespace as NS
    assert finite_size.boundary_of(NS(periodic=np.zeros(3, bool))) == "walls"
    assert finite_size.boundary_of(NS(periodic=np.ones(3, bool), tilt=np.zeros(3))) == "periodic"
    assert finite_size.boundary_of(NS(periodic=np.ones(3, bool), tilt=np.array([0, 1e-5, 0]))) == "periodic_tilt"
    assert finite_size.boundary_of(NS(periodic=np.array([1, 1, 0], bool))) == "mixed (ppw)"
