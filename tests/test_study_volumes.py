"""The Voronoi-volume study on the shipped packing: it runs, and the per-class laws describe the data."""
import json

import numpy as np
import pytest
from scipy import stats

import dem_reference
from studies.volumes import main


def refitted_p_values_are_sane(p_values, plain):
    """Bootstrap p-values: multiples of 1/201 in (0, 1], and (refitting makes the null distances
    smaller) no larger than the plain KS p-value against the same fit, up to resampling noise."""
    for c, p in p_values.items():
        assert 0 < p <= 1 and abs(p * 201 - round(p * 201)) < 1e-9
        assert p <= plain[c] + 0.1, (c, p, plain[c])


def test_volume_study_on_shipped_packing(tmp_path):
    assert main(["--out", str(tmp_path), "--packing", str(dem_reference.reference(55.5))]) == 0
    res = json.loads((tmp_path / "volumes.json").read_text())["packings"][0]
    from studies.data import analysed
    g = analysed(dem_reference.reference(55.5))[1].select(interior=True, rattler=False)
    for name in ("fixed", "fitted"):
        b = res["by_vmin"][name]
        assert b["global"]["k_v"] > 1 and b["k_v_of_s"]["slope"] > 0     # more faces, more cells
        assert "ks2_sampler_per_class_p" not in b and "refitted" in b["ks_method"]
        vmin = b["V_min_over_v_grain"] * res["v_grain"]
        plain = {}
        for row in b["classes"]:
            if row["method"] == "moments":
                x = g.volume[g.faces == row["class"]]
                plain[str(row["class"])] = stats.kstest(x, stats.gamma(row["k"], loc=vmin, scale=row["theta"]).cdf).pvalue
        refitted_p_values_are_sane(b["ks_per_class_p"], plain)
        assert 0 < b["ks_mixture_p"] <= 1
        line, fit = b["k_v_of_s"], b["chi_per_class_fit"]
        assert line["birge"] == pytest.approx(max(1.0, np.sqrt(line["chi2"] / line["dof"])))
        assert fit["dof"] == len(plain) - 1 and fit["birge"] >= 1.0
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
    assert all(abs(r["A_over_d3"] - A) < 1e-12 for r in eos["rows"]) and eos["birge"] == 1.0
    assert "A_over_d3" not in equation_of_state(recs[:1])        # one packing: no common A
    # A's scattered beyond their errors: the weighted line through the origin keeps its value
    # sum(w x y) / sum(w x^2) and its error grows by the Birge ratio
    for r, f in zip(recs, (1.0, 1.1, 0.9)):
        r["by_vmin"]["fixed"]["global"]["chi_over_d3"] *= f
    eos = equation_of_state(recs)
    x = np.array([1 / phi - VMIN_OVER_VGRAIN for phi in (0.58, 0.60, 0.62)])
    y = np.array([r["by_vmin"]["fixed"]["global"]["chi_over_d3"] for r in recs])
    w = 1e8 * np.ones(3)
    assert eos["A_over_d3"] == pytest.approx(np.sum(w * x * y) / np.sum(w * x * x))
    assert eos["chi2"] == pytest.approx(np.sum(w * (y - eos["A_over_d3"] * x) ** 2))
    assert eos["A_err"] == pytest.approx(np.sqrt(eos["chi2"] / 2) / np.sqrt(np.sum(w * x * x)))
