"""Bad input to the single-grain sampler: a typed error with a clear message, never a NaN or a hang."""
import json
import subprocess
import sys

import numpy as np
import pytest

from ensembles.errors import ContactGeometryError, InfeasibleContactsError, InvalidInputError
from ensembles.forces.samplers.hit_and_run import HitAndRunOptions
from ensembles.forces import NormalsWarning, SingleGrain, random_grain

GOOD = random_grain(6, 3, rng=np.random.default_rng(0))


@pytest.mark.parametrize("bad,match", [
    (np.full((6, 3), np.nan), "NaN or inf"),
    (np.vstack([GOOD[:5], [[np.inf, 0, 0]]]), "NaN or inf"),
    (np.vstack([GOOD[:5], [[0, 0, 0]]]), "zero length"),
    (np.vstack([GOOD[:5], GOOD[:1]]), "coincide"),
    (GOOD[:3], "at least 4 contacts"),
    (GOOD[:, :2][:2], "at least 3 contacts"),
    (GOOD.ravel(), "shape"),
    (np.zeros((6, 4)), "shape"),
    (GOOD[None], "shape"),
])
def test_bad_normals(bad, match):
    with pytest.raises(ContactGeometryError, match=match):
        SingleGrain(bad)


def test_non_unit_normals_are_normalised_with_warning():
    with pytest.warns(NormalsWarning, match="normalised"):
        g = SingleGrain(GOOD * 2.5)
    np.testing.assert_allclose(g.normals, GOOD, atol=1e-12)


def test_infeasible_contacts_raise_with_t_star():
    hemisphere = np.abs(GOOD) * [1, 1, 1]        # all normals in one octant: cannot balance
    with pytest.raises(InfeasibleContactsError, match="cannot hold") as err:
        SingleGrain(hemisphere)
    assert err.value.t_star is not None and err.value.t_star <= 1e-9
    with pytest.raises(InfeasibleContactsError, match="friction cones"):
        SingleGrain(hemisphere, mu=0.1)


def test_friction_rescues_a_frictionless_infeasible_set():
    """Three contacts in 2D, a 190 degree gap: infeasible frictionless, feasible with mu = 1."""
    ang = np.radians([0, 100, 170])
    n = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    with pytest.raises(InfeasibleContactsError):
        SingleGrain(n)
    assert SingleGrain(n, mu=1.0).t_star > 0


@pytest.mark.parametrize("kw,match", [
    ({"mu": -0.1}, "mu must be finite and >= 0"),
    ({"mu": np.nan}, "mu must be finite"),
    ({"mu": "a"}, "mu must be a number"),
    ({"f_max": 0.0}, "f_max must be finite and > 0"),
    ({"f_max": -1.0}, "f_max must be finite and > 0"),
    ({"f_max": np.inf}, "f_max must be finite"),
])
def test_bad_parameters(kw, match):
    with pytest.raises(InvalidInputError, match=match):
        SingleGrain(GOOD, **kw)


@pytest.mark.parametrize("alpha", [0.0, -1.0, np.nan, np.inf, "x"])
def test_bad_alpha(alpha):
    with pytest.raises(InvalidInputError, match="alpha"):
        SingleGrain(GOOD).sample(alpha, 100)


@pytest.mark.parametrize("kw,match", [
    ({"n": 0}, "n must be a positive integer"),
    ({"n": 10.5}, "n must be a positive integer"),
    ({"n": 100, "chains": 3}, "chains must be a positive integer dividing"),
    ({"n": 100, "chains": 0}, "chains"),
    ({"n": 100, "method": "magic"}, "method must be one of"),
    ({"n": 100, "options": HitAndRunOptions(direction="gaussian"), "method": "exact"},
     "the exact sampler takes no options"),
    ({"n": 100, "direction": "up"}, "takes no argument 'direction'"),
    ({"n": 100, "thin": 0}, "thin must be >= 1"),
])
def test_bad_sample_arguments(kw, match):
    with pytest.raises(InvalidInputError, match=match):
        SingleGrain(GOOD).sample(1.0, **kw)


def test_method_needs_its_assumptions():
    with pytest.raises(InvalidInputError, match="scale invariance"):
        SingleGrain(GOOD, f_max=1.0).sample(1.0, 100, method="factorised")
    with pytest.raises(InvalidInputError, match="polytope"):
        SingleGrain(GOOD, mu=0.5).sample(1.0, 100, method="exact")


@pytest.mark.parametrize("kw,match", [({"z": 13}, "at most 12"), ({"z": 3}, "z must be an integer > d"),
                                      ({"z": 5, "d": 4}, "d must be 2 or 3")])
def test_bad_random_grain(kw, match):
    with pytest.raises(InvalidInputError, match=match):
        random_grain(**kw)


def test_cli_grain_writes_report(tmp_path):
    out = tmp_path / "g.json"
    r = subprocess.run([sys.executable, "-m", "ensembles", "grain", "--z", "6", "--mu", "0.5", "--alpha",
                        "2", "--samples", "20000", "--seed", "1", "--json", str(out)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    rep = json.loads(out.read_text())
    assert rep["dof"] == 12 and abs(rep["k_hat"] - 12) < 5 * rep["k_err"]
    assert rep["provenance"]["parameters"]["seed"] == 1 and rep["provenance"]["versions"]["numpy"]
    assert "k-hat" in r.stdout


def test_cli_bad_input_is_a_clear_error(tmp_path):
    f = tmp_path / "n.txt"
    np.savetxt(f, np.abs(GOOD))
    r = subprocess.run([sys.executable, "-m", "ensembles", "grain", "--normals", str(f)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "cannot hold" in r.stderr and "Traceback" not in r.stderr


def test_sampler_options_validate_their_fields():
    from ensembles.forces.samplers.billiard import BilliardOptions
    from ensembles.forces.samplers.local import LocalOptions
    from ensembles.forces.samplers.rhmc import RHMCOptions
    for make, match in ((lambda: HitAndRunOptions(direction="up"), "direction must be"),
                        (lambda: LocalOptions(global_moves=0), "global_moves must be"),
                        (lambda: BilliardOptions(length=-1.0), "path length must be"),
                        (lambda: BilliardOptions(cache_bytes=-5), "cache_bytes must be"),
                        (lambda: RHMCOptions(step_size=0.0), "step_size must be"),
                        (lambda: RHMCOptions(target_accept=1.5), "target_accept must lie")):
        with pytest.raises(InvalidInputError, match=match):
            make()


def test_cli_missing_or_unreadable_normals_file(tmp_path):
    for path, text in ((tmp_path / "missing.txt", None), (tmp_path / "words.txt", "a b c\n")):
        if text is not None:
            path.write_text(text)
        r = subprocess.run([sys.executable, "-m", "ensembles", "grain", "--normals", str(path)],
                           capture_output=True, text=True)
        assert r.returncode == 2, r.stderr
        assert "cannot read --normals" in r.stderr and "Traceback" not in r.stderr


def test_grain_report_takes_the_larger_of_ess_and_between_chain_errors():
    """Two chains whose p means differ by far more than their ESS says: the report's error grows
    to the between-chain spread (issue #19), and says so."""
    from types import SimpleNamespace

    from ensembles.cli import grain_report
    rng = np.random.default_rng(1)
    p = np.concatenate([rng.gamma(12, 1.0, 5000), rng.gamma(12, 1.0, 5000) + 3.0])
    s = SimpleNamespace(pressure=p, n=p.size, chains=2, ess={"pressure": float(p.size),
                        "f1_over_p": 1.0, "min_f_over_p": 1.0}, method="factorised", alpha=1.0,
                        seconds=0.0, setup_seconds=0.0,
                        per_chain=lambda v: v.reshape(2, -1))
    g = SimpleNamespace(z=6, d=3, mu=0.5, f_max=None, dof=12, t_star=0.1)
    rep = grain_report(s, g)
    assert rep["error_inflation"] > 10 and "between-chain" in rep["error_bars"]
    one = grain_report(SimpleNamespace(**{**vars(s), "pressure": p[:5000], "n": 5000, "chains": 1,
                                          "ess": {**s.ess, "pressure": 5000.0}}), g)
    assert one["error_inflation"] == 1.0 and "ESS" in one["error_bars"]


def test_interior_point_and_random_grain_check_their_input():
    """interior_point used to call six zero normals feasible (t* 0.167), read mu = -0.5 or NaN as
    frictionless and fail inside numpy on NaN normals or a 1D array; random_grain took any mu."""
    from ensembles.errors import ContactGeometryError
    from ensembles.forces import interior_point, random_grain
    g = random_grain(6, 3, rng=np.random.default_rng(0))
    for normals, match in ((np.zeros((6, 3)), "zero length"), (np.full((6, 3), np.nan), "NaN"),
                           (g[:, 0], "shape")):
        with pytest.raises(ContactGeometryError, match=match):
            interior_point(normals)
    for mu in (-0.5, float("nan"), True, "x"):
        with pytest.raises(InvalidInputError, match="mu must be"):
            interior_point(g, mu=mu)
        with pytest.raises(InvalidInputError, match="mu must be"):
            random_grain(6, mu=mu)
    assert interior_point(g, mu=0.5).t_star > 0


def test_seed_is_checked():
    """A negative, fractional, bool or string seed reached numpy's SeedSequence (a raw
    ValueError or TypeError); a whole float or numpy integer is the same seed as the int."""
    grain = SingleGrain(random_grain(6, 3, rng=np.random.default_rng(0)))
    for seed in (-1, 1.5, "x", True):
        with pytest.raises(InvalidInputError, match="seed must be None or an integer >= 0"):
            grain.sample(1.0, 10, seed=seed)
    same = [grain.sample(1.0, 10, seed=s).pressure for s in (3, 3.0, np.int64(3))]
    assert np.array_equal(same[0], same[1]) and np.array_equal(same[0], same[2])


def test_normals_that_are_not_numbers_and_bad_rng():
    from ensembles.errors import ContactGeometryError
    for normals in ([["a", "b", "c"]] * 6, [[1, 0, 0], [0, 1]]):
        with pytest.raises(ContactGeometryError, match="array of numbers"):
            SingleGrain(normals)
    for rng in ("x", -1, 1.5):
        with pytest.raises(InvalidInputError, match="rng must be"):
            random_grain(6, rng=rng)
