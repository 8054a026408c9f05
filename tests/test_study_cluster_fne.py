"""studies.cluster_fne on a small cluster of the shipped 55.5 Pa packing."""
import json

import numpy as np
import pytest

import dem_reference

from studies import cluster_fne, cluster_fne_report


def test_pooled_class_fits_recover_gamma_shape():
    rng = np.random.default_rng(0)
    p = np.concatenate([rng.gamma(3.0, 0.5, size=(4000, 6)), rng.gamma(8.0, 0.5, size=(4000, 4))], axis=1)
    z = np.array([4] * 6 + [6] * 4)
    fits = cluster_fne.pooled_class_fits(p, z, chains=2)
    for c, k in ((4, 3.0), (6, 8.0)):
        assert abs(fits[c]["k"] - k) < 5 * fits[c]["k_err"]
        assert abs(fits[c]["alpha_inv"] - 0.5) < 5 * fits[c]["alpha_inv_err"]
    assert cluster_fne.pooled_class_fits(p[:, :2], z[:2], chains=2) == {}     # < 3 grains: not fitted


def test_cluster_study_writes_table_json_and_figure(tmp_path):
    assert cluster_fne.main(["--out", str(tmp_path), "--shells", "4", "--samples", "400",
                             "--boundary", "free"]) == 0
    res = json.load(open(tmp_path / "cluster_fne.json"))["clusters"][0]
    assert res["boundary"] == "free" and res["dof"] > 0 and res["inner_grains"] > 0
    # grain by grain, the DEM's pressure and the sampled mean correlate (0.86-0.95 on these
    # 37-58 inner grains, 2026-12-24); a grain order mixed up between the two would give r ~ 0
    # with sd ~ 1/sqrt(40) = 0.16, so 0.5 is ~3 sd above that and far below what is seen
    clusters = json.load(open(tmp_path / "cluster_fne.json"))["clusters"]
    assert all(c["corr_dem_p_vs_sampled_mean"] > 0.5 for c in clusters)
    assert all(np.isfinite(v["k"]) and v["k"] > 0 and v["k_ess"] > 1 for v in res["sampled"].values())
    assert (tmp_path / "fig2_sampler_P55.5.png").stat().st_size > 0
    # the like-for-like line: the sampled classes the DEM's line takes, the same weighted fit
    same = sorted(int(c) for c in res["sampled"] if int(c) in {int(d) for d in res["dem_interior"]}
                  and res["sampled"][c]["grains"] >= cluster_fne.MIN_PLOT_GRAINS)
    line = res["k_f_of_z_sampled_dem_classes"]           # 4 shells: 3 such classes
    from ensembles.stats import linear_fit
    ref = linear_fit(np.array(same, float), np.array([res["sampled"][str(c)]["k"] for c in same]),
                     np.array([res["sampled"][str(c)]["k_err"] for c in same]))
    assert len(same) >= 2 and line["n"] == len(same) and line["slope"] == pytest.approx(ref.slope)
    assert res["k_f_of_z_sampled"]["n"] >= line["n"]
    assert "k_f(z) slope over the DEM's classes" in (tmp_path / "cluster_fne.md").read_text()
    assert sum(row["grains"] for row in res["by_depth"].values()) == res["inner_grains"]
    assert "by depth below the free boundary" in (tmp_path / "cluster_fne.md").read_text()


def test_cluster_without_interior_or_dof_is_reported_not_sampled(tmp_path):
    """Fixed boundary forces on a 2-shell cluster leave no freedom (or no interior): the study
    records why, samples the other boundary, and still writes its outputs."""
    assert cluster_fne.main(["--out", str(tmp_path), "--shells", "2", "--samples", "200",
                             "--boundary", "fixed", "free", "--packing",
                             str(dem_reference.reference(55.5))]) == 0
    out = json.load(open(tmp_path / "cluster_fne.json"))
    assert [r["boundary"] for r in out["clusters"]] == ["free"]
    (miss,) = out["not_sampled"]
    assert miss["boundary"] == "fixed" and ("no force degrees" in miss["error"] or "no interior" in miss["error"])
    assert "not sampled" in (tmp_path / "cluster_fne.md").read_text()


def test_cache_size_must_be_positive(tmp_path, capsys):
    with pytest.raises(SystemExit):
        cluster_fne.main(["--out", str(tmp_path), "--cache-gb", "0"])
    assert "--cache-gb must be > 0" in capsys.readouterr().err


def test_too_few_names_the_classes_their_counts_and_the_minimum():
    assert cluster_fne_report.too_few({"inner_grains_per_z": {3: 4, 4: 7}}) is None
    why = cluster_fne_report.too_few({"inner_grains_per_z": {3: 1, 4: 7}})
    assert why.startswith("1 of 2 contact classes have fewer than the 3 inner grains a fit needs")
    assert "z = 3: 1" in why and "z = 4" not in why
    assert "every contact class" in cluster_fne_report.too_few({"inner_grains_per_z": {4: 1}})
    assert "no inner grain" in cluster_fne_report.too_few({"inner_grains_per_z": {}})


def test_empty_cluster_says_why_in_stdout_table_json_and_figure(tmp_path, capsys, monkeypatch):
    """One shell around the centre grain: one inner grain, no class to fit; the study says so."""
    from studies import plots
    said = []
    monkeypatch.setattr(plots, "say_empty", lambda ax, why, **kw: said.append(why))
    assert cluster_fne.main(["--out", str(tmp_path), "--shells", "1", "--samples", "200",
                             "--boundary", "free", "--packing", str(dem_reference.reference(55.5))]) == 0
    res = json.load(open(tmp_path / "cluster_fne.json"))["clusters"][0]
    assert res["inner_grains"] == 1 and res["sampled"] == {} and sum(res["inner_grains_per_z"].values()) == 1
    why = "every contact class has fewer than the 3 inner grains a fit needs"
    assert res["not_fitted"].startswith(why)
    md = (tmp_path / "cluster_fne.md").read_text()
    assert "not fitted (< 3 inner grains)" in md and why in md and "Figure fig2_sampler_P*" in md
    assert why in capsys.readouterr().out
    assert len(said) == 2 and all("fewer than the 5 inner grains a histogram needs" in w for w in said)
    assert (tmp_path / "fig2_sampler_P55.5.png").stat().st_size > 0


def test_boundary_depth_is_the_contact_distance_to_the_free_boundary():
    """Depth 0 exactly for grains with a contact leaving the cluster; every deeper grain has a
    neighbour one step shallower and none two steps shallower (a breadth-first distance)."""
    from ensembles.forces import Cluster
    pk = dem_reference.load(dem_reference.reference(55.5))
    cl = Cluster.from_packing(pk, seed_grain=cluster_fne.centre_grain(pk, dem_reference.analyse(pk)),
                              shells=4, mu=0.5)
    depth = cluster_fne.boundary_depth(cl)
    on_boundary = np.zeros(cl.n_grains, bool)
    on_boundary[cl.contacts.a[cl.contacts.boundary]] = True
    assert np.array_equal(depth == 0, on_boundary) and depth.max() >= 2
    a, b = cl.contact_ends
    edge = b >= 0
    for g in np.flatnonzero(depth > 0):
        nb = np.r_[b[edge][a[edge] == g], a[edge][b[edge] == g]]
        assert depth[nb].min() == depth[g] - 1


def test_by_depth_recovers_a_law_that_does_not_depend_on_depth():
    """Gamma pressures with the DEM's k in every class at every depth: k over the DEM's ~1 in
    every bin within its error; a class whose DEM k is not known is left out of the ratio."""
    from types import SimpleNamespace
    rng = np.random.default_rng(3)
    z = np.repeat([4, 5, 6], 120)
    depth = np.tile(np.repeat([1, 2, 3, 4, 5], 24), 3)
    k_true = {4: 3.0, 5: 5.0, 6: 8.0}
    p = np.column_stack([rng.gamma(k_true[c], 1.0, 4000) for c in z])
    dem = {c: SimpleNamespace(k=k, k_err=0.01 * k) for c, k in k_true.items() if c != 6}
    out = cluster_fne.by_depth(p, z, depth, 2, dem, deepest=4)
    assert list(out) == ["1", "2", "3", "4+"] and out["4+"]["grains"] == 2 * 72
    for row in out.values():
        assert sorted(row["k_over_dem"]) == [4, 5] and sorted(row["classes"]) == [4, 5, 6]
        m = row["mean_k_over_dem"]
        assert abs(m["value"] - 1.0) < 5 * m["error"] and m["error"] < 0.05
