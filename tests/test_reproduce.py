"""`granular-ensembles reproduce`: the paper table from the shipped packings, its numbers checked
against the studies' own records and its verdicts against its errors."""
import csv
import json
import math

import pytest

import dem_reference
from ensembles.cli import main


def test_reproduce_writes_the_paper_table(tmp_path):
    assert main(["reproduce", "--out", str(tmp_path), "--n-boot", "20"]) == 0
    rows = list(csv.DictReader(open(tmp_path / "paper_table.csv")))
    by = {r["quantity"]: r for r in rows}
    several = len(dem_reference.available()) >= 2
    slope = by["Fig. 4 slope (log alpha^-1 vs log chi)"]["ours"]
    assert len(rows) == 20 and by["M_v"]["ours"] and (slope != "" if several else slope == "")
    assert (by["k_v(s) slope"]["paper"], by["k_v(s) slope"]["paper_err"]) == ("2.9", "0.1")   # the file's
    assert (by["global k_v"]["paper"], by["global k_v"]["paper_err"]) == ("14", "")
    for fig in ("volumes/fig1_P55.5.png", "forces/fig2_P55.5.png", "link/fig3_P55.5.png", "entropy/fig4.png"):
        assert (tmp_path / fig).stat().st_size > 0
    for r in rows:                                   # each verdict is its distance against 2 sigma
        if r["n_sigma"]:
            assert (r["agree_2sigma"] == "True") == (float(r["n_sigma"]) <= 2.0), r["quantity"]
            err = math.hypot(float(r["paper_err"] or 0), float(r["ours_err"] or 0))
            assert float(r["n_sigma"]) == pytest.approx(abs(float(r["ours"]) - float(r["paper"])) / err)
    link = {p["P_wall"]: p for p in json.loads((tmp_path / "link" / "link.json").read_text())["packings"]}[55.5]
    for key in ("M_v", "B", "M_f", "D", "M_v_over_M_f"):          # the larger error of the link study
        row = by["M_v/M_f" if key == "M_v_over_M_f" else key]
        assert float(row["ours"]) == pytest.approx(link[key]) and float(row["ours_err"]) == pytest.approx(link["errors"][key])
    kv = link["k_v_of_s"]
    assert by["M_v"]["chi2_dof"].startswith(f"k_v(s) {kv['chi2']:.3g}/{kv['dof']}; s(z)")
    assert float(by["s(z) slope"]["ours_err"]) == pytest.approx(link["s_of_z"]["slope_err"])
    if several:
        ent = json.loads((tmp_path / "entropy" / "entropy.json").read_text())
        f = ent["fig4_slope"]
        assert float(by["Fig. 4 slope (log alpha^-1 vs log chi)"]["ours_err"]) == pytest.approx(f["slope_err"])
        assert by["Fig. 4 slope (log alpha^-1 vs log chi)"]["chi2_dof"] == f"{f['chi2']:.3g}/{f['dof']}"
        var = by["entropy variation over pressures"]
        c = ent["constancy"]
        assert (var["ours"] == "") == (c["relative_variation"] is None)
        if c["relative_variation"] is None:
            assert var["note"].startswith("not defined: " + c["why_undefined"]) and var["agree_2sigma"] == ""
    md = (tmp_path / "paper_table.md").read_text()
    assert "| quantity | paper | ours | chi^2/dof of our fits |" in md and "Birge ratio" in md


def test_reproduce_on_other_packings_names_them(tmp_path):
    """``--packing``: the table from another reference set (here the periodic, tilted N = 10000
    packing alone): its header names the folders, the numbers are that packing's, and the rows
    that need several pressures say which were used."""
    folder = dem_reference.reference(55.5, grains=10000, boundary="periodic_tilt")
    assert main(["reproduce", "--out", str(tmp_path), "--n-boot", "20", "--packing", str(folder)]) == 0
    md = (tmp_path / "paper_table.md").read_text()
    assert md.startswith("Packings data/packings/P55.5_N10000_tilt at P_wall = [55.5] Pa")
    by = {r["quantity"]: r for r in csv.DictReader(open(tmp_path / "paper_table.csv"))}
    frc = json.loads((tmp_path / "forces" / "forces.json").read_text())["packings"]
    assert [p["folder"] for p in frc] == ["data/packings/P55.5_N10000_tilt"]
    assert by["Fig. 4 slope (log alpha^-1 vs log chi)"]["note"] == "pending: needs all five pressures (used: [55.5])"
    from ensembles.stats import fit_moments
    from studies.data import analysed
    table = analysed(folder)[1]
    g = table.select(interior=True, rattler=False)
    assert table.interior.all() and len(g) == frc[0]["n"]      # a periodic box: every grain interior
    assert float(by["global k (pressure)"]["ours"]) == pytest.approx(fit_moments(g.pressure).k, rel=1e-6)
