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
