"""`granular-ensembles reproduce`: the paper table from the shipped packings."""
import csv

import dem_reference
from ensembles.cli import main


def test_reproduce_writes_the_paper_table(tmp_path):
    assert main(["reproduce", "--out", str(tmp_path), "--n-boot", "10"]) == 0
    rows = list(csv.DictReader(open(tmp_path / "paper_table.csv")))
    by = {r["quantity"]: r for r in rows}
    several = len(dem_reference.available()) >= 2
    slope = by["Fig. 4 slope (log alpha^-1 vs log chi)"]["ours"]
    assert len(rows) == 20 and by["M_v"]["ours"] and (slope != "" if several else slope == "")
    assert by["s(z) slope"]["agree_2sigma"] in ("True", "False")
    assert (by["k_v(s) slope"]["paper"], by["k_v(s) slope"]["paper_err"]) == ("2.9", "0.1")   # the file's
    assert (by["global k_v"]["paper"], by["global k_v"]["paper_err"]) == ("14", "")
    for fig in ("volumes/fig1_P55.5.png", "forces/fig2_P55.5.png", "link/fig3_P55.5.png", "entropy/fig4.png"):
        assert (tmp_path / fig).stat().st_size > 0
