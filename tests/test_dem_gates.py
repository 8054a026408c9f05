"""Quality gates from the interior contacts (dem_reference.gates, issue #18 item 3).

Synthetic packings (dem_reference.synthetic geometry) get contact forces F = M l built so that the
interior Love-Weber stress is exactly a chosen tensor: uniform isotropic (passes), graded along x
(fails "quarters"), sheared (fails "q_over_p"), against a wrong target (fails
"interior_stress"). The runner's final block and status are checked on such a packing written in
the deck's layout (no LIGGGHTS).
"""
import dataclasses
import json
import math

import numpy as np
import pytest

from dem_reference import gates
from dem_reference.errors import InvalidInputError
from dem_reference.export import write_final
from dem_reference.synthetic import synthetic_packing

P0 = 50.0  # Pa (any unit: the gates are ratios)


@pytest.fixture(scope="module")
def geometry():
    """8000 grains, side ~19 d: interior ~13 d, ~6900 interior contacts (forces set below)."""
    return synthetic_packing(8000, 0.58, seed=2, forces="zero")


def with_stress(pk, sigma, grade=0.0, wall_pressure=P0):
    """``pk`` with contact forces whose interior stress (midpoint rule, 3 d margin) is ``sigma``
    (3 x 3), times 1 + grade (x_mid - x_centre) / L_x per contact; wall forces = wall_pressure."""
    r = pk.rows(pk.pairs.ravel()).reshape(-1, 2)
    x = pk.positions
    lvec = x[r[:, 0]] - x[r[:, 1]]
    mid = 0.5 * (x[r[:, 0]] + x[r[:, 1]])
    region = gates.interior_region(pk)
    inside = np.all((mid >= region[:, 0]) & (mid <= region[:, 1]), axis=1)
    fabric = lvec[inside].T @ lvec[inside] / np.prod(region[:, 1] - region[:, 0])
    force = lvec @ (np.asarray(sigma, float) @ np.linalg.inv(fabric)).T
    centre, length = region[0].mean(), region[0, 1] - region[0, 0]
    force *= (1.0 + grade * (mid[:, :1] - centre) / length)
    u = lvec / np.linalg.norm(lvec, axis=1)[:, None]
    normal = np.einsum("ij,ij->i", force, u)[:, None] * u
    box = np.asarray(pk.box, float)
    side = box[:, 1] - box[:, 0]
    wall_force = np.zeros((len(pk.wall_index), 3))
    for face in range(6):
        on = pk.wall_index == face
        a = face // 2
        area = np.prod(np.delete(side, a))
        wall_force[on, a] = (1 if face % 2 == 0 else -1) * wall_pressure * area / max(on.sum(), 1)
    return dataclasses.replace(pk, force=force, force_normal=normal,
                               force_tangential=force - normal, wall_force=wall_force,
                               meta=dict(pk.meta, pressure=P0))


def shear(tau):
    s = np.eye(3) * P0
    s[0, 2] = s[2, 0] = tau
    return s


def test_uniform_isotropic_stress_passes(geometry):
    block = gates.evaluate(with_stress(geometry, np.eye(3) * P0))
    json.dumps(block)
    m = block["measured"]
    assert block["passed"] and block["failed"] == [] and block["unchecked"] == []
    assert m["interior_stress_over_target"] == pytest.approx(1.0, abs=1e-12)
    assert m["q_over_p"] < 1e-12 and m["n_interior_contacts"] > 5000
    assert block["gates"]["quarters"]["deviation"] < gates.QUARTERS_TOL
    for k in "xyz":
        assert np.mean(m["quarters"][k]) == pytest.approx(1.0, abs=1e-12)
    assert gates.gated_status("converged", block) == "converged"
    assert "FAIL" not in gates.format_gates(block)


def test_graded_stress_fails_quarters(geometry):
    block = gates.evaluate(with_stress(geometry, np.eye(3) * P0, grade=0.4))
    assert block["failed"] == ["quarters"] and not block["passed"]
    x = block["measured"]["quarters"]["x"]
    assert x[0] < 0.9 and x[-1] > 1.1 and np.all(np.diff(x) > 0)  # graded along x only
    assert gates.gated_status("converged", block) == "converged_gates_failed: quarters"
    assert "FAIL quarters" in gates.format_gates(block)


def test_slab_noise_matches_independent_contact_scatter_and_ignores_a_grade(geometry):
    """dem_reference.stress.slab_noise against a case with a known answer: each contact's force
    times 1 + eps with eps iid N(0, 1), which adds 1.0 sqrt(sum t^2) / sum t over a slab's
    contacts' trace contributions t to the relative sd in quadrature with the geometry's own
    scatter (slab_noise of the packing without eps); a grade along x must not count as
    scatter."""
    from dem_reference.stress import _branches, slab_noise
    base = with_stress(geometry, np.eye(3) * P0)
    eps = np.random.default_rng(5).normal(0.0, 1.0, len(base.pairs))
    region = gates.interior_region(base)

    def noisy(pk):
        f = pk.force * (1.0 + eps)[:, None]
        return dataclasses.replace(pk, force=f, force_normal=pk.force_normal * (1.0 + eps)[:, None])

    pk = noisy(base)
    got = slab_noise(pk, region)
    r = pk.rows(pk.pairs.ravel()).reshape(-1, 2)
    _, mid = _branches(pk, r, pk.positions, pk.box)
    t = np.einsum("ca,ca->c", base.force, pk.positions[r[:, 0]] - pk.positions[r[:, 1]]) / 3.0
    x = mid[:, 0]
    edges = np.linspace(region[0, 0], region[0, 1], 5)
    inside = np.all((mid >= region[:, 0]) & (mid <= region[:, 1]), axis=1)
    expect = [np.sqrt(np.sum(t[s] ** 2)) / np.sum(t[s]) for s in
              (inside & (x >= lo) & (x < hi) for lo, hi in zip(edges[:-1], edges[1:]))]
    assert got["cells"] % 4 == 0 and got["cells_per_slab"] == got["cells"] ** 3 // 4
    geometry_sd = slab_noise(base, region)["relative_sd"]
    assert np.mean(expect) > geometry_sd          # the added scatter dominates
    # 4^3 cells: the sd comes from ~54 residual dof, so its own relative error is ~10%; 3 of those
    assert got["relative_sd"] == pytest.approx(np.hypot(geometry_sd, np.mean(expect)), rel=0.3)
    graded = slab_noise(noisy(with_stress(geometry, np.eye(3) * P0, grade=0.4)), region)
    assert graded["relative_sd"] == pytest.approx(got["relative_sd"], rel=0.15)
    block = gates.evaluate(noisy(with_stress(geometry, np.eye(3) * P0, grade=0.4)))
    q = block["gates"]["quarters"]
    assert q["noise_sd"] == pytest.approx(graded["relative_sd"])
    assert q["deviation_over_noise"] == pytest.approx(q["deviation"] / q["noise_sd"])
    assert q["deviation_over_noise"] > 3 and "slab noise sd" in gates.format_gates(block)


@pytest.mark.parametrize("kw, word", [({"slabs": 0}, "slabs"), ({"slabs": 2.5}, "slabs"),
                                      ({"min_cell_d": 0.0}, "min_cell_d"),
                                      ({"min_cell_d": float("nan")}, "min_cell_d")])
def test_slab_noise_refuses_bad_arguments(geometry, kw, word):
    from dem_reference.analysis import AnalysisInputError
    from dem_reference.stress import slab_noise
    with pytest.raises(AnalysisInputError, match=word):
        slab_noise(geometry, gates.interior_region(geometry), **kw)


def test_sheared_stress_fails_q_over_p(geometry):
    block = gates.evaluate(with_stress(geometry, shear(0.05 * P0)))
    g = block["gates"]["q_over_p"]
    assert block["failed"] == ["q_over_p"]
    assert g["value"] == pytest.approx(math.sqrt(3) * 0.05, rel=1e-9)   # q of a pure xz shear
    assert block["measured"]["max_shear_over_p"] == pytest.approx(0.05, rel=1e-9)
    assert g["limit"] == gates.Q_OVER_P_SMALL                             # N = 8000 <= 10000
    assert gates.gated_status("converged", block) == "converged_gates_failed: q_over_p"


def test_wrong_target_fails_interior_stress_and_all_failures_are_named(geometry):
    pk = with_stress(geometry, shear(0.05 * P0), grade=0.4)
    block = gates.evaluate(pk, target=1.2 * P0)
    assert block["failed"] == ["interior_stress", "quarters", "q_over_p"]
    assert block["gates"]["interior_stress"]["deviation"] == pytest.approx(1 - 1 / 1.2, abs=0.01)
    assert gates.gated_status("converged", block) == \
        "converged_gates_failed: interior_stress, quarters, q_over_p"
    assert gates.gated_status("max_time", block) == "max_time"   # not converged anyway


def test_without_target_the_stress_gate_is_unchecked(geometry):
    pk = with_stress(geometry, np.eye(3) * P0)
    pk.meta.pop("pressure")
    block = gates.evaluate(pk)
    assert block["unchecked"] == ["interior_stress"] and block["failed"] == []
    assert not block["passed"]
    assert gates.gated_status("converged", block) == "converged_gates_unchecked: interior_stress"
    assert "n/a  interior_stress" in gates.format_gates(block)


@pytest.mark.parametrize("recorded", [float("nan"), -1.0, "55.5 Pa", None])
def test_a_recorded_pressure_that_is_no_number_leaves_the_stress_gate_unchecked(geometry, recorded):
    """(a foreign run, or write_final's NaN default): analyse must not fail on it"""
    pk = with_stress(geometry, np.eye(3) * P0)
    pk.meta["pressure"] = recorded
    assert gates.evaluate(pk)["unchecked"] == ["interior_stress"]


def test_packing_without_interior_fails_every_gate():
    pk = synthetic_packing(150, 0.5, seed=1)   # side ~5.4 d < 2 x 3 d
    pk.meta["pressure"] = 1.0
    block = gates.evaluate(pk)
    assert block["failed"] == list(gates.NAMES)
    assert "too small" in block["gates"]["quarters"]["reason"]
    assert "too small" in gates.format_gates(block)


def test_q_over_p_limit_rule():
    lim = gates.q_over_p_limit
    assert lim(10000) == lim(5000) == lim(1) == 2e-2
    assert lim(80000) == lim(10 ** 6) == 1e-2
    assert lim(20000) == pytest.approx(2e-2 * 2 ** (-1 / 3))
    assert lim(40000) == pytest.approx(2e-2 * 4 ** (-1 / 3))
    ns = [10000, 15000, 20000, 40000, 60000, 80000]
    assert all(np.diff([lim(n) for n in ns]) < 0)
    for bad in (0, -5, 1.5, True, "10000", None):
        with pytest.raises(InvalidInputError, match="n_grains"):
            lim(bad)


@pytest.mark.parametrize("target", [0.0, -1.0, float("nan"), float("inf"), "abc"])
def test_bad_target_is_refused(geometry, target):
    with pytest.raises(InvalidInputError, match="target pressure"):
        gates.evaluate(geometry, target=target)


def test_gated_status_and_deck_converged():
    assert gates.gated_status("converged", None, "DumpFormatError: x") == \
        "converged_gates_unchecked: DumpFormatError: x"
    assert gates.gated_status("stopped", None) == "stopped"
    assert gates.deck_converged({"status": "converged"})
    assert gates.deck_converged({"status": "converged_gates_failed: quarters",
                                 "deck_status": "converged"})
    assert not gates.deck_converged({"status": "converged_gates_failed: quarters"})
    assert not gates.deck_converged({"status": "failed", "deck_status": "converged"})
    assert not gates.deck_converged({"status": "max_time", "deck_status": "max_time"})


# --------------------------------------------------------------------------- runner (no LIGGGHTS)
def _run_dir(tmp_path, pk, name):
    """A run directory as the runner leaves it before _finish: final/ in the deck's layout."""
    out = tmp_path / name
    write_final(out / "final", pk, status="converged", pressure=P0)
    record = {"format": "dem_reference.run/1", "status": "converged", "pressure": P0,
              "grains": pk.n_grains,
              "invocations": [{"k": 1, "log": "logs/log.001.lammps", "status": "converged",
                               "last_check": {"kin": 1e-8, "tc": 1.0, "qpf": 1e-4}}],
              "parameters": {"N": str(pk.n_grains), "r": repr(float(pk.radii[0])),
                             "mu_wall": "0.0", "P": str(P0), "dt": "1e-5"}}
    (out / "run.json").write_text(json.dumps(record))
    return out, record


def test_runner_status_names_the_failed_gate(geometry, tmp_path, capsys):
    from dem_reference.__main__ import main
    from dem_reference.runner import _finish, write_json_atomic
    out, rec = _run_dir(tmp_path, with_stress(geometry, np.eye(3) * P0, grade=0.4), "graded")
    _finish(out, rec)
    assert rec["status"] == "converged_gates_failed: quarters"
    assert rec["deck_status"] == "converged"
    gate = rec["final"]["gates"]
    assert gate["failed"] == ["quarters"] and rec["final"]["p_walls_Pa"] == pytest.approx(P0)
    assert gate["measured"]["interior_stress_over_target"] == pytest.approx(1.0, abs=0.02)
    write_json_atomic(out / "run.json", rec)
    assert main(["status", str(out)]) == 0
    text = capsys.readouterr().out
    assert '"status": "converged_gates_failed: quarters"' in text
    assert '"deck_status": "converged"' in text
    assert "FAIL quarters" in text and "PASS interior_stress" in text
    assert "recorded in run.json" in text


def test_runner_status_of_a_passing_run_and_of_unreadable_dumps(geometry, tmp_path):
    from dem_reference.runner import _finish
    out, rec = _run_dir(tmp_path, with_stress(geometry, np.eye(3) * P0), "uniform")
    _finish(out, rec)
    assert rec["status"] == "converged" and rec["final"]["gates"]["passed"]
    (out / "final" / "pairs.dump").write_text("ITEM: TIMESTEP\n")    # truncated contact dump
    rec["status"] = "converged"
    _finish(out, rec)
    assert rec["status"].startswith("converged_gates_unchecked: ")
    assert rec["final"]["gates"] is None and rec["final"]["gates_error"]
    assert rec["deck_status"] == "converged"


def test_status_computes_gates_of_an_old_record(tmp_path, capsys):
    """Shipped packings predate the gates: status computes them from the dumps and says so."""
    from dem_reference import reference
    from dem_reference.__main__ import main
    assert main(["status", str(reference(55.5))]) == 0
    text = capsys.readouterr().out
    assert "computed now from the final dumps" in text
    assert "FAIL interior_stress  p_int/P_target = 0.7173" in text


def test_shipped_55_5_gates_as_in_the_readme():
    """The gate's interior stress and q/p against the Love-Weber sum written out here: sigma =
    -(1/V) sum F_i (x) l_ij over the contacts whose midpoint lies in the interior box (F_i the
    force on the pair's first grain, l_ij the branch vector to the second), q = sqrt(3/2 s:s);
    then the README's rounded figures."""
    from dem_reference import load, reference
    pk = load(reference(55.5))
    block = gates.evaluate(pk)
    m = block["measured"]
    region = gates.interior_region(pk)
    r = pk.rows(pk.pairs.ravel()).reshape(-1, 2)
    branch = pk.positions[r[:, 1]] - pk.positions[r[:, 0]]
    mid = pk.positions[r[:, 0]] + 0.5 * branch
    inside = np.all((mid >= region[:, 0]) & (mid <= region[:, 1]), axis=1)
    sigma = -np.einsum("ca,cb->ab", pk.force[inside], branch[inside]) / np.prod(np.diff(region, axis=1))
    p = np.trace(sigma) / 3
    dev = 0.5 * (sigma + sigma.T) - p * np.eye(3)
    assert m["n_interior_contacts"] == int(inside.sum())
    assert m["interior_stress_over_target"] == pytest.approx(p / pk.meta["pressure"], rel=1e-12)
    assert m["q_over_p"] == pytest.approx(np.sqrt(1.5 * np.sum(dev * dev)) / p, rel=1e-12)
    assert m["interior_stress_over_target"] == pytest.approx(0.7173, abs=5e-5)
    assert m["q_over_p"] == pytest.approx(0.0409, abs=5e-5)
    assert [round(v, 2) for v in m["quarters"]["x"]] == [1.04, 0.89, 0.95, 1.13]
    assert block["failed"] == ["interior_stress", "quarters", "q_over_p"]
