"""The pressure-per-grain study on the shipped packing: it runs, and the per-z laws describe the data."""
import json

import numpy as np
import pytest
from scipy import stats

import dem_reference
from studies.forces import main
from test_study_volumes import refitted_p_values_are_sane


def test_force_study_on_shipped_packing(tmp_path):
    assert main(["--out", str(tmp_path), "--packing", str(dem_reference.reference(55.5))]) == 0
    res = json.loads((tmp_path / "forces.json").read_text())["packings"][0]
    assert res["k_f_of_z"]["slope"] > 0                       # more contacts, more force freedom
    from studies.data import analysed
    g = analysed(dem_reference.reference(55.5))[1].select(interior=True, rattler=False)
    plain = {str(r["class"]): stats.kstest(g.pressure[g.contacts == r["class"]],
                                           stats.gamma(r["k"], scale=r["theta"]).cdf).pvalue
             for r in res["classes"] if r["method"] == "moments"}
    refitted_p_values_are_sane(res["ks_per_class_p"], plain)
    line, fit = res["k_f_of_z"], res["alpha_inv_per_class_fit"]
    assert line["birge"] == pytest.approx(max(1.0, np.sqrt(line["chi2"] / line["dof"])))
    assert fit["dof"] == len(plain) - 1 and res["alpha_inv_per_class_err"] > 0
    assert (tmp_path / "fig2_P55.5.png").stat().st_size > 0
    assert "dotted: the least-squares fit" in (tmp_path / "forces.md").read_text()   # the caption
    assert json.loads((tmp_path / "forces.json").read_text())["paper"]["k_f_slope"] == 0.63
