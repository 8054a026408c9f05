"""The speed-vs-error study: its exact reference and its outputs."""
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
    assert main(["--out", str(tmp_path), "--repeats", "2", "--budgets", "500", "2000"]) == 0
    table = (tmp_path / "speed_vs_error.md").read_text().splitlines()
    assert len(table) == 2 + 2 * 4 * 2
    assert (tmp_path / "speed_vs_error.png").stat().st_size > 0
