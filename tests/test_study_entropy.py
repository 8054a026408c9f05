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


def test_fig4_slope_recovered_across_pressures_and_variation():
    recs = [records(P, chi, ainv) for P, chi, ainv in
            [(13.9, 0.012, 3e-3), (55.5, 0.0103, 2.3e-3), (222.2, 0.009, 1.9e-3)]]
    res = entropy.analyse(*[[r[i] for r in recs] for i in range(3)])
    assert len(res["fig4_points"]) == 12
    assert res["fig4_slope"]["slope"] == pytest.approx(1.5, abs=1e-6)
    s = np.array([r["S_over_N"] for r in res["per_packing"]])
    assert res["variation"] == pytest.approx((s.max() - s.min()) / abs(s.mean()))


def test_one_packing_leaves_cross_pressure_numbers_empty():
    res = entropy.analyse(*[[x] for x in records(55.5, 0.0103, 2.3e-3)])
    assert res["variation"] is None and res["fig4_slope"] is None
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
    lnk = link.analyse_link(folder, n_boot=3)
    s_n = entropy.per_packing(vol, frc, lnk)["S_over_N"]
    _, t = analysed(folder)
    g = t.select(interior=True, rattler=False)
    r = float(np.mean(t.radius))
    vmin = link.VMIN_OVER_VGRAIN * 4.0 / 3.0 * np.pi * r ** 3
    stat = link.entropy_statistic(g.volume, g.pressure, g.faces, g.contacts, vmin, (2 * r) ** 3, 100)
    assert stat[4] == pytest.approx(s_n, rel=1e-9)
    assert len(lnk["bootstrap"]["S_over_N_reps"]) == 3 and lnk["bootstrap"]["S_over_N_sd"] > 0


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
