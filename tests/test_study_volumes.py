"""The Voronoi-volume study on the shipped packing: it runs, and the per-class laws describe the data."""
import json

import dem_reference
from studies.volumes import main


def test_volume_study_on_shipped_packing(tmp_path):
    assert main(["--out", str(tmp_path), "--packing", str(dem_reference.reference(55.5))]) == 0
    res = json.loads((tmp_path / "volumes.json").read_text())["packings"][0]
    for name in ("fixed", "fitted"):
        b = res["by_vmin"][name]
        assert b["global"]["k_v"] > 1 and b["k_v_of_s"]["slope"] > 0     # more faces, more cells
        assert b["ks_mixture_p"] > 1e-3                                  # the class laws fit the data
        assert min(b["ks_per_class_p"].values()) > 1e-4
    assert (tmp_path / "fig1_P55.5.png").stat().st_size > 0
    assert "Figure fig1_P*: Fig. 1." in (tmp_path / "volumes.md").read_text()         # the caption
    assert json.loads((tmp_path / "volumes.json").read_text())["paper"]["k_v_slope"] == 2.9


def test_equation_of_state_recovers_A_across_packings():
    from studies.volumes import VMIN_OVER_VGRAIN, equation_of_state
    A = 0.045
    recs = [{"P_wall": P, "phi": phi,
             "by_vmin": {"fixed": {"global": {"chi_over_d3": A * (1 / phi - VMIN_OVER_VGRAIN), "chi_err": 1e-4}}}}
            for P, phi in ((13.9, 0.58), (55.5, 0.60), (222.2, 0.62))]
    eos = equation_of_state(recs)
    assert abs(eos["A_over_d3"] - A) < 1e-12 and eos["chi2"] < 1e-12 and eos["ndof"] == 2
    assert all(abs(r["A_over_d3"] - A) < 1e-12 for r in eos["rows"])
    assert "A_over_d3" not in equation_of_state(recs[:1])        # one packing: no common A
