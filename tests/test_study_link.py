"""The s-z link study on the shipped packing: laws composed consistently, bootstrap reproducible."""
import json

import pytest

import dem_reference
from studies.link import analyse_link, main


def test_link_study_on_shipped_packing(tmp_path):
    assert main(["--out", str(tmp_path), "--n-boot", "20"]) == 0
    r = json.loads((tmp_path / "link.json").read_text())["packings"][0]
    sz, kv = r["s_of_z"], r["k_v_of_s"]
    assert sz["slope"] < 0                                     # more contacts, fewer faces
    assert r["M_v"] == pytest.approx(-kv["slope"] * sz["slope"])
    assert r["B"] == pytest.approx(kv["slope"] * sz["intercept"] + kv["intercept"])
    assert r["M_v_over_M_f"] == pytest.approx(r["M_v"] / r["M_f"])
    for line in (sz, kv, r["k_f_of_z"]):            # chi^2/dof reported, the Birge ratio applied
        assert line["dof"] == line["n"] - 2 and line["birge"] == pytest.approx(
            max(1.0, (line["chi2"] / line["dof"]) ** 0.5))
    boot = {**r["bootstrap"]["sd"], "M_v_over_M_f": r["bootstrap"]["M_v_over_M_f_sd"]}
    first = {k: r[f"{k}_err"] for k in ("M_v", "B", "M_f", "D", "M_v_over_M_f")}
    assert r["errors"] == {k: max(first[k], boot[k]) for k in first}          # the larger of the two
    assert r["M_f_err"] == pytest.approx(r["k_f_of_z"]["slope_err"])
    assert (tmp_path / "fig3_P55.5.png").stat().st_size > 0
    md = (tmp_path / "link.md").read_text()
    assert "Figure fig3_P*" in md and "colour bar" in md


def test_bootstrap_is_reproducible():
    a = analyse_link(dem_reference.reference(55.5), n_boot=20, seed=3)["bootstrap"]
    b = analyse_link(dem_reference.reference(55.5), n_boot=20, seed=3)["bootstrap"]
    assert a == b
