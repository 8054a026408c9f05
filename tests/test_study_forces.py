"""The pressure-per-grain study on the shipped packing: it runs, and the per-z laws describe the data."""
import json

import dem_reference
from studies.forces import main


def test_force_study_on_shipped_packing(tmp_path):
    assert main(["--out", str(tmp_path), "--packing", str(dem_reference.reference(55.5))]) == 0
    res = json.loads((tmp_path / "forces.json").read_text())["packings"][0]
    assert res["k_f_of_z"]["slope"] > 0                       # more contacts, more force freedom
    assert min(res["ks_per_class_p"].values()) > 1e-4          # each class is k-gamma
    assert (tmp_path / "fig2_P55.5.png").stat().st_size > 0
    assert "dotted: the least-squares fit" in (tmp_path / "forces.md").read_text()   # the caption
    assert json.loads((tmp_path / "forces.json").read_text())["paper"]["k_f_slope"] == 0.63
