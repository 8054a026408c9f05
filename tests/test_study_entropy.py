"""Entropy study (Fig. 4, Eqs. 12-14) on hand-made study records."""
import math

import numpy as np
import pytest

from studies import entropy


def records(P, chi, ainv, slope_true=1.5, M=(0.8, 24.0, 1.0, 1.0)):
    """Study records of one packing: face classes 11..15 with chi_s, contact classes 3..6 with
    alpha^-1_z on log alpha^-1 = slope_true log chi_{s(z)} + const, s(z) = 17 - z."""
    d3 = 8.0
    chis = {s: chi * (1 + 0.05 * (s - 13)) for s in range(11, 16)}
    vol_rows = [{"class": s, "count": 500, "method": "moments", "theta": c * d3, "theta_err": 0.01 * c * d3}
                for s, c in chis.items()]
    const = math.log(2.3e-3) - slope_true * math.log(0.0103)     # one line for every pressure
    frc_rows = [{"class": z, "count": 400 + 100 * z, "method": "moments",
                 "theta": math.exp(const + slope_true * math.log(chis[17 - z])),
                 "theta_err": 0.01 * ainv} for z in range(3, 7)]
    line = {"slope": 1.0, "slope_err": 0.1, "intercept": 0.0, "intercept_err": 0.1}   # not used here
    vol = {"P_wall": P, "d3": d3, "by_vmin": {"fixed": {
        "chi_per_class_over_d3": chi, "classes": vol_rows, "k_v_of_s": line,
        "global": {"k_v": 14.0, "k_err": 0.5, "chi_over_d3": chi, "chi_err": 1e-4}}}}
    frc = {"P_wall": P, "alpha_inv_per_class": ainv, "classes": frc_rows, "k_f_of_z": line,
           "global": {"k": 1.8, "k_err": 0.05, "alpha_inv": ainv, "alpha_inv_err": 1e-5}}
    lnk = {"P_wall": P, "M_v": M[0], "B": M[1], "M_f": M[2], "D": M[3], "M_v_over_M_f": M[0] / M[2],
           "s_of_z": {"slope": -1.0, "intercept": 17.0}}
    return vol, frc, lnk


def test_entropy_per_packing_by_hand():
    vol, frc, lnk = records(55.5, 0.0103, 2.3e-3)
    r = entropy.per_packing(vol, frc, lnk)
    counts = {z: 400 + 100 * z for z in range(3, 7)}
    z_mean = sum(z * n for z, n in counts.items()) / sum(counts.values())
    a_iso = frc["classes"][1]["theta"]                       # the z = 4 class
    lam3 = 0.301 ** 3
    expect = ((-0.8 * z_mean + 24.0) * (1 + math.log(0.0103 / lam3))
              + (1.0 * z_mean - 1.0) * (1 + math.log(2.3e-3 / (math.e * a_iso))))
    assert r["z_mean"] == pytest.approx(z_mean)
    assert r["S_over_N"] == pytest.approx(expect, rel=1e-12)
    assert r["volume_term"] + r["force_term"] == pytest.approx(expect, rel=1e-12)


def test_fig4_slope_recovered_across_pressures_pooled_and_per_packing():
    recs = [records(P, chi, ainv) for P, chi, ainv in
            [(13.9, 0.012, 3e-3), (55.5, 0.0103, 2.3e-3), (222.2, 0.009, 1.9e-3)]]
    res = entropy.analyse(*[[r[i] for r in recs] for i in range(3)])
    f = res["fig4_slope"]
    assert len(res["fig4_points"]) == 12 and f["points"] == 12 and f["dof"] == 10
    assert f["slope"] == pytest.approx(1.5, abs=1e-6) and f["chi2"] < 1e-9 and f["birge"] == 1.0
    assert [r["P_wall"] for r in f["per_packing"]] == [13.9, 55.5, 222.2]
    assert all(r["slope"] == pytest.approx(1.5, abs=1e-6) and r["points"] == 4 for r in f["per_packing"])
    assert res["constancy"]["relative_variation"] is None          # no S/N errors in these records
    assert "no bootstrap errors" in res["constancy"]["why_undefined"]


def test_fig4_pooled_error_carries_the_scatter_between_packings():
    """Offsets between the packings (each on its own line of slope 1.5) make chi^2/dof >> 1: the
    pooled slope's error is the weights' error times the Birge ratio, which the points' own
    bars do not show."""
    recs = [records(P, chi, ainv) for P, chi, ainv in
            [(13.9, 0.012, 3e-3), (55.5, 0.0103, 2.3e-3), (222.2, 0.009, 1.9e-3)]]
    for i, (_, frc, _) in enumerate(recs):
        for row in frc["classes"]:
            row["theta"] *= (1.0, 1.3, 0.8)[i]                        # shift ln alpha^-1 per packing
    f = entropy.analyse(*[[r[i] for r in recs] for i in range(3)])["fig4_slope"]
    assert f["chi2"] / f["dof"] > 4 and f["birge"] == pytest.approx(np.sqrt(f["chi2"] / f["dof"]))
    assert all(r["slope"] == pytest.approx(1.5, abs=1e-6) for r in f["per_packing"])


def rows_with(s_over_n, errs, dof=20.0):
    return [{"S_over_N": s, "S_over_N_err": e, "B": dof, "M_v": 0.0, "M_f": 0.0, "D": 0.0, "z_mean": 4.5}
            for s, e in zip(s_over_n, errs)]


def test_constancy_of_s_over_n_by_hand():
    c = entropy.constancy(rows_with([10.0, 10.3, 9.9], [0.1, 0.1, 0.2]))
    w = np.array([100.0, 100.0, 25.0])
    mean = np.sum(w * [10.0, 10.3, 9.9]) / w.sum()
    chi2 = float(np.sum(w * (np.array([10.0, 10.3, 9.9]) - mean) ** 2))
    from scipy import stats
    assert c["weighted_mean"] == pytest.approx(mean) and c["chi2"] == pytest.approx(chi2) and c["ndof"] == 2
    assert c["p_value"] == pytest.approx(stats.chi2.sf(chi2, 2))
    assert c["weighted_mean_err"] == pytest.approx(np.sqrt(chi2 / 2) / np.sqrt(w.sum()))   # Birge
    assert c["spread"] == pytest.approx(0.4) and c["spread_per_dof"] == pytest.approx(0.4 / 20.0)
    assert c["relative_variation"] == pytest.approx(0.4 / mean) and c["why_undefined"] is None


@pytest.mark.parametrize("values, why", [([0.2, 1.1, -1.7], "changes sign"), ([0.1, 0.2, 0.15], "within 3 sigma")])
def test_relative_variation_undefined_where_the_paper_comparison_is_not(values, why):
    c = entropy.constancy(rows_with(values, [0.6, 0.6, 0.6]))
    assert c["relative_variation"] is None and why in c["why_undefined"] and c["chi2"] >= 0
    text = "\n".join(entropy.constancy_lines(c, 0.03))
    assert "has no counterpart here" in text and "chi^2 =" in text


def test_eq13_sensitivity_follows_its_derivatives():
    """dS/dz under other references: +3 M_v ln(Lambda ratio), and M_f ln(alpha_glob / alpha_iso)
    between the two p0 sources; the default choice is the study's dS/dz."""
    vol, frc, lnk = records(55.5, 0.0103, 2.3e-3)
    r = entropy.per_packing(vol, frc, lnk)
    by = {(c["Lambda_over_d"], c["p0_from"]): c["dS_dz"] for c in r["dS_dz_choices"]}
    assert len(by) == 6 and by[(0.301, "iso_class")] == pytest.approx(r["dS_dz"], rel=1e-12)
    assert by[(0.4, "iso_class")] - by[(0.2, "iso_class")] == pytest.approx(3 * 0.8 * math.log(2.0))
    a_iso, a_glob = frc["classes"][1]["theta"], frc["global"]["alpha_inv"]
    assert by[(0.2, "iso_class")] - by[(0.2, "global")] == pytest.approx(1.0 * math.log(a_glob / a_iso))
    res = entropy.analyse(*[[x] for x in (vol, frc, lnk)])
    assert res["eq13_sensitivity"][0]["within_2.5_sigma"] is None            # no bootstrap errors
    assert "Eq. 13 under other reference scales" in "\n".join(entropy.report(res))


def test_one_packing_leaves_cross_pressure_numbers_empty():
    res = entropy.analyse(*[[x] for x in records(55.5, 0.0103, 2.3e-3)])
    assert res["constancy"] is None and res["fig4_slope"] is None
    assert "needs >= 2 packings" in "\n".join(entropy.report(res))


def test_missing_isostatic_class_is_a_clear_error():
    vol, frc, lnk = records(55.5, 0.0103, 2.3e-3)
    with pytest.raises(ValueError, match="no fitted z = 9 class"):
        entropy.per_packing(vol, frc, lnk, iso_class=9)


def test_link_bootstrap_statistic_matches_the_entropy_study():
    """The link study's bootstrap statistic, on the full sample, gives the entropy study's S/N."""
    import dem_reference
    from studies import forces, link, volumes
    from studies.data import analysed
    folder = dem_reference.reference(55.5)
    vol, frc = volumes.analyse_volumes(folder), forces.analyse_forces(folder)
    lnk = link.analyse_link(folder, n_boot=20)
    row = entropy.per_packing(vol, frc, lnk)
    s_n = row["S_over_N"]
    _, t = analysed(folder)
    g = t.select(interior=True, rattler=False)
    r = float(np.mean(t.radius))
    vmin = link.VMIN_OVER_VGRAIN * 4.0 / 3.0 * np.pi * r ** 3
    stat = link.entropy_statistic(g.volume, g.pressure, g.faces, g.contacts, vmin, (2 * r) ** 3, 100)
    assert stat[4] == pytest.approx(s_n, rel=1e-9)
    assert stat[6:] == pytest.approx([c["dS_dz"] for c in row["dS_dz_choices"]], rel=1e-9)
    assert len(lnk["bootstrap"]["S_over_N_reps"]) == 20 and lnk["bootstrap"]["S_over_N_sd"] > 0
    assert all(c["dS_dz_err"] > 0 for c in row["dS_dz_choices"])


def test_typed_results_from_records_and_a_missing_key():
    from studies.results import ForcesResult, LinkResult, StudyRecordError, Value, VolumesResult
    vol, frc, lnk = records(55.5, 0.0103, 2.3e-3)
    v, f, k = VolumesResult.from_record(vol), ForcesResult.from_record(frc), LinkResult.from_record(lnk)
    assert v.chi_per_class == Value(0.0103, None) and v.k_v == Value(14.0, 0.5)
    assert v.classes[13].theta.value == pytest.approx(0.0103) and f.counts[4] == 800
    assert k.s_of_z.slope == Value(-1.0, None) and k.M_f.value == 1.0 and k.S_over_N_err is None
    assert entropy.per_packing(v, f, k) == entropy.per_packing(vol, frc, lnk)   # typed or records
    del frc["global"]
    with pytest.raises(StudyRecordError, match="lacks 'global'"):
        entropy.per_packing(vol, frc, lnk)
    with pytest.raises(StudyRecordError, match="lacks 'by_vmin.fixed'"):
        VolumesResult.from_record({"P_wall": 1.0, "by_vmin": {}})


def test_entropy_report_has_its_caption():
    res = entropy.analyse(*[[x] for x in records(55.5, 0.0103, 2.3e-3)])
    text = "\n".join(entropy.report(res))
    assert "Figure fig4:" in text and "natural logarithms (ln)" in text and "Solid line" in text
