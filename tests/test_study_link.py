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
    assert (tmp_path / "fig3_P55.5.png").stat().st_size > 0
    md = (tmp_path / "link.md").read_text()
    assert "Figure fig3_P*" in md and "colour bar" in md


def test_bootstrap_is_reproducible():
    a = analyse_link(dem_reference.reference(55.5), n_boot=5, seed=3)["bootstrap"]
    b = analyse_link(dem_reference.reference(55.5), n_boot=5, seed=3)["bootstrap"]
    assert a == b
