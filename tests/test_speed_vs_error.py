"""The speed-vs-error study: its exact reference and its outputs."""
import json

import numpy as np

from ensembles.forces import SingleGrain, random_grain
from stat_checks import assert_mean
from studies.speed_vs_error import exact_centroid, main


def test_exact_centroid_matches_uniform_samples():
    g = SingleGrain(random_grain(7, 3, rng=np.random.default_rng(2)))
    c = exact_centroid(g)
    s = g.sample(1.0, 100000, seed=4, method="factorised", chains=2)
    for j in range(g.z):
        assert_mean(s.ratios[:, j], c[j], chains=2, what=f"E[f_{j}/p]")
    assert abs(c.sum() - 1) < 1e-12


def test_study_writes_table_and_figure(tmp_path):
    """The table has its rows, and the errors it reports are errors: the exact (iid) sampler's
    rms error of E[f_1/p] stays within 5 iid standard errors (a wrong centroid, contact or
    normalisation would put it far above), and its k-hat error within 5 of Gamma's."""
    assert main(["--out", str(tmp_path), "--repeats", "2", "--budgets", "500", "2000"]) == 0
    table = (tmp_path / "speed_vs_error.md").read_text().splitlines()
    assert len(table) == 2 + 2 * 4 * 2
    assert (tmp_path / "speed_vs_error.png").stat().st_size > 0
    rows = json.loads((tmp_path / "speed_vs_error.json").read_text())["rows"]
    g = SingleGrain(random_grain(8, 3, rng=np.random.default_rng(7)))
    sd_u1 = g.sample(1.0, 100000, seed=5, method="exact").ratios[:, 0].std()
    exact = [r for r in rows if r["variant"] == "exact" and r["grain"] == "z=8 typical"]
    assert len(exact) == 2
    for r in exact:
        assert r["rms_u1"] < 5 * sd_u1 / np.sqrt(r["n"]), r
        # k-hat / dof - 1 of a Gamma(dof) sample: sd ~ sqrt(2 / n)
        assert r["rms_k_rel"] < 5 * np.sqrt(2.0 / r["n"]), r
