"""End-to-end LIGGGHTS run of decks/compress.in (300 grains, shortened stages, I = 5e-3).

The run is interrupted twice without killing anything (``stop_step`` during growth, then a
``t_max`` that ends the compression early) and resumed from its checkpoints until the static limit
state. Then: every contact's force accounts for the grains' total forces, the contact list is the
set of overlapping pairs, the wall contacts are the grains that overlap a wall, and the state
meets the deck's stop criterion.
"""
import json
import shutil

import numpy as np
import pytest

import dem_reference
from dem_reference.corrections import sliding
from dem_reference.errors import LiggghtsNotFoundError

HAVE = shutil.which("liggghts") is not None


def needs_liggghts(test):
    skip = pytest.mark.skipif(not HAVE, reason="liggghts not on PATH (apt-get install -y liggghts)")
    return pytest.mark.liggghts(skip(test))


SHORT = {"t_grow": "0.05", "t_relax": "0.02", "I": "5e-3"}
N, P = 300, 55.5


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    from dem_reference.runner import run
    out = tmp_path_factory.mktemp("dem_e2e") / "run"
    kw = dict(progress=False, nice=10)
    first = run(N, P, out, overrides=dict(SHORT, stop_step="3000", t_max="0.3"), **kw)
    assert first["status"] == "stopped"
    second = run(N, P, out, overrides=dict(SHORT, t_max="0.3"), **kw)
    assert second["status"] == "max_time"
    third = run(N, P, out, overrides=dict(SHORT, t_max="8"), **kw)
    return out, third


def _balance(p):
    """Per grain: (sum of contact forces, sum of |contact force|), grain-grain plus wall."""
    F, S = np.zeros((p.n_grains, 3)), np.zeros(p.n_grains)
    r = p.rows(p.pairs.ravel()).reshape(-1, 2)
    m = np.linalg.norm(p.force, axis=1)
    np.add.at(F, r[:, 0], p.force)
    np.add.at(F, r[:, 1], -p.force)
    np.add.at(S, r[:, 0], m)
    np.add.at(S, r[:, 1], m)
    rw = p.rows(p.wall_grain)
    np.add.at(F, rw, p.wall_force)
    np.add.at(S, rw, np.linalg.norm(p.wall_force, axis=1))
    return F, S, r


@needs_liggghts
def test_resumed_run_reaches_static_state(tiny):
    out, rec = tiny
    assert rec["deck_status"] == "converged"
    assert rec["status"].startswith("converged_gates_failed") and "gates" in rec["final"]  # no 3 d interior at 300 grains
    invs = rec["invocations"]
    assert [i["status"] for i in invs] == ["stopped", "max_time", "converged"]
    assert invs[0]["stages"] == [1, 2] and invs[0]["resume_file"] is None
    assert invs[1]["stages"] == [2, 3, 4] and "ckpt." in invs[1]["resume_file"]
    assert invs[2]["stages"] == [4] and invs[2]["first_step"] >= invs[1]["end_step"] - 10
    fin = rec["final"]
    assert fin["q_over_p"] < 1e-2
    # the walls' q/p (normal stresses) is the diagonal part of the contact stress from the dumps;
    # the full q/p (shear included: the servo walls cannot see it) is recorded beside it
    from dem_reference.stress import stress
    st = stress(dem_reference.load(out))
    assert abs(st["q_over_p_diagonal"] - fin["q_over_p"]) < 2e-3
    assert fin["q_over_p_full"] == pytest.approx(st["q_over_p"], rel=1e-12)
    assert fin["q_over_p_full"] >= st["q_over_p_diagonal"] - 1e-12
    # the deck's own full q/p (per-atom pair virials, at its last check) agrees with the dumps'
    assert fin["q_over_p_full_deck"] == pytest.approx(stress(dem_reference.load(out), walls=False)["q_over_p"], rel=2e-2)
    assert all(abs(s / P - 1) < 1e-2 for s in fin["wall_stress_Pa"])
    assert fin["kin_over_Pd3"] < float(rec["parameters"]["ke_tol"])
    assert 0.45 < fin["phi_walls"] < 0.65
    saved = json.loads((out / "run.json").read_text())
    assert saved["liggghts_version"].startswith("LIGGGHTS-PUBLIC")
    assert saved["parameters"]["mu_wall"] == "0.0" and saved["choices"]["wall_friction"] == 0.0
    # frictionless walls run without tangential history (the deck says which model it took)
    assert saved["choices"]["wall_tangential"] == "no_history"
    assert "DEMWALLS tangential=no_history" in (out / "logs" / "log.001.lammps").read_text()
    assert saved["timings"]["particle_steps_per_s"] > 0
    assert (out / "relaxed.restart").exists() and (out / "final.restart").exists()


def _consistency(p, skip_sliding):
    """|sum of contact forces - atom force| / sum |contact forces| per grain with contacts, and
    the residual |sum F| / sum |F|; optionally without the grains that touch a sliding contact."""
    F, S, r = _balance(p)
    ok = S > 0
    if skip_sliding:
        mu = float(p.meta["parameters"]["mu"])
        ok[r[sliding(p.force_normal, p.force_tangential, mu)].ravel()] = False
    rel = np.linalg.norm(F - p.meta["atom_force"], axis=1)[ok] / S[ok]
    return rel, np.linalg.norm(F, axis=1)[ok] / S[ok], ok.mean()


@needs_liggghts
def test_force_balance(tiny):
    out, _ = tiny
    # as dumped: grains whose contacts all stick (sliding ones are misreported by LIGGGHTS)
    raw = dem_reference.load(out, repair=False)
    rel, residual, kept = _consistency(raw, skip_sliding=True)
    assert kept > 0.8 and rel.max() <= 1e-6
    # with the sliding contacts recovered from the atom forces (dem_reference.corrections)
    p = dem_reference.load(out)
    rel, residual, kept = _consistency(p, skip_sliding=False)
    # the least-squares residual of the recovered sliding forces, relative to the largest grain
    # force sum: 6e-11 on this run with tangential history at the walls, 8e-9 without (another
    # trajectory, one sliding contact between two lightly loaded grains); bounded an order of
    # magnitude below the 1e-6 the balance itself is held to
    assert p.meta["repair_residual"] < 1e-7 and rel.max() <= 1e-6
    F, S, _ = _balance(p)
    assert np.all(p.meta["atom_force"][S == 0] == 0)  # grains without contacts feel no force
    # static state: the net force on a grain is small against its contact forces
    assert np.median(residual) < 1e-2


@needs_liggghts
def test_contacts_are_overlapping_pairs(tiny):
    from scipy.spatial import cKDTree
    out, _ = tiny
    p = dem_reference.load(out)
    pairs = cKDTree(p.positions).query_pairs(2 * p.radii.max(), output_type="ndarray")
    dist = np.linalg.norm(p.positions[pairs[:, 0]] - p.positions[pairs[:, 1]], axis=1)
    over = pairs[dist < p.radii[pairs[:, 0]] + p.radii[pairs[:, 1]]]
    expect = {tuple(sorted(x)) for x in p.ids[over].tolist()}
    listed = {tuple(sorted(x)) for x in p.pairs.tolist()}
    assert len(listed) == p.n_contacts and listed == expect
    walls = set()
    for k in range(6):
        a = k // 2
        gap = p.positions[:, a] - p.box[a, 0] if k % 2 == 0 else p.box[a, 1] - p.positions[:, a]
        walls |= {(k, int(i)) for i in p.ids[gap < p.radii]}
    assert set(zip(p.wall_index.tolist(), p.wall_grain.tolist())) == walls
    # branch vectors are as long as the sum of radii minus the overlap
    assert np.all(np.linalg.norm(p.branch_vectors, axis=1) < 2 * p.radii.max())


@needs_liggghts
def test_bad_newest_checkpoint_is_skipped(tiny, tmp_path):
    from dem_reference.runner import checkpoints, run
    out, _ = tiny
    copy = tmp_path / "run"
    shutil.copytree(out, copy)
    step, newest = checkpoints(copy)[-1]
    data = newest.read_bytes()
    (copy / "restart" / f"ckpt.{step + 1000}.restart").write_bytes(data[: len(data) // 2])
    rec = run(N, P, copy, overrides=dict(SHORT, t_max="8.5"), progress=False, nice=10)
    assert rec["invocations"][-2]["status"] == "bad_restart"
    assert rec["deck_status"] == "converged" and rec["status"].startswith("converged")
    assert (copy / "restart" / f"ckpt.{step + 1000}.restart.bad").exists()


@needs_liggghts
def test_other_parameters_refused(tiny, tmp_path):
    from dem_reference.runner import run
    out, _ = tiny
    with pytest.raises(ValueError, match="other parameters"):
        run(N, P, out, overrides=dict(SHORT, mu_wall="0.5", t_max="8"), progress=False)


@pytest.mark.slow
@needs_liggghts
def test_other_pressure_from_relaxed_state(tiny, tmp_path):
    from dem_reference.runner import run
    out, first = tiny
    rec = run(N, 111.1, tmp_path / "P111", source=out, progress=False, nice=10)
    assert rec["deck_status"] == "converged" and rec["source"]["restart"].endswith("relaxed.restart")
    assert rec["parameters"]["I"] == "5e-3" and rec["parameters"]["seed1"] == \
        first["parameters"]["seed1"]
    assert abs(rec["final"]["p_walls_Pa"] / 111.1 - 1) < 1e-2
    assert rec["invocations"][0]["stages"] == [4]


@pytest.mark.parametrize("ranks", [1, 2])
def test_missing_liggghts(monkeypatch, tmp_path, ranks):
    from dem_reference.runner import run
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.delenv("DEM_LIGGGHTS", raising=False)
    with pytest.raises(LiggghtsNotFoundError, match="apt-get install -y liggghts"):
        run(N, P, tmp_path / "x", ranks=ranks, progress=False)


@needs_liggghts
@pytest.mark.skipif(shutil.which("mpirun") is None, reason="needs mpirun for 2 ranks")
def test_two_ranks_resume_and_output(tiny, tmp_path):
    from dem_reference.runner import run
    out, _ = tiny
    copy = tmp_path / "run"
    shutil.copytree(out, copy)
    rec = run(N, P, copy, ranks=2, overrides=dict(SHORT, t_max="8.5"), progress=False, nice=10)
    assert rec["deck_status"] == "converged" and rec["invocations"][-1]["ranks"] == 2
    assert rec["invocations"][-1]["per_stage"]["compress"]["ranks"] == 2
    p = dem_reference.load(copy)  # no duplicate contacts across the two subdomains
    rel, _, _ = _consistency(p, skip_sliding=False)
    assert rel.max() <= 1e-6


def test_repair_sliding_recovers_applied_forces():
    from dem_reference.corrections import project_wall_forces, repair_sliding
    rng = np.random.default_rng(0)
    rows = np.array([[0, 1], [1, 2], [2, 3], [0, 3]])
    fn = rng.normal(size=(4, 3))
    ft = 0.2 * rng.normal(size=(4, 3))
    ft -= (np.sum(ft * fn, axis=1) / np.sum(fn * fn, axis=1))[:, None] * fn  # Ft ⟂ Fn
    limit = 0.5 * np.linalg.norm(fn, axis=1) / np.linalg.norm(ft, axis=1)  # mu = 0.5
    ft *= np.where(np.arange(4) == 1, 1.0, 0.3)[:, None] * limit[:, None]  # contact 1 slides
    applied = fn + ft
    atom = np.zeros((4, 3))
    np.add.at(atom, rows[:, 0], applied)
    np.add.at(atom, rows[:, 1], -applied)
    wrong_t = ft.copy()
    wrong_t[1] *= 3.0  # reported uncapped
    force, force_t, info = repair_sliding(rows, fn + wrong_t, fn, wrong_t, np.zeros(0, int),
                                          np.zeros((0, 3)), atom, 0.5)
    assert info["sliding_contacts"] == 1 and info["repair_residual"] < 1e-12
    assert np.allclose(force, applied) and np.allclose(force_t, ft)
    w = project_wall_forces(np.array([0, 3, 5]), np.ones((3, 3)))
    assert np.array_equal(w, [[1, 0, 0], [0, 1, 0], [0, 0, 1]])


# ---- issue 18: the insertion check, 1 rank vs 2 ranks, insert on 1 rank and compress on 2 -------
# The end of stage 1 of the N = 2000 2-rank run with the old `check_dist_from_subdomain_border no`
# (thermo row at step 100 and the DEMINSERTED line, as LIGGGHTS printed them): all grains are in
# but they overlap across the processor plane and explode (0.070 J; 1 rank gives 0).
OLD_LOG = """DEMSTAGE 1 insert step=0
    Step           Time    Atoms             ke           erot            kin         kinrot             pw             qp            qpf           phiw             tc 
       0              0        0              0              0              0              0              0              0              0              0         -0.701 
INFO: Particle insertion ins: inserted 2000 particle templates (mass 3.375000e-01) at step 1
     100          0.001     2000    0.070426939   0.0079519259      3.2857334      0.3709931      36.896699      1.5501903     0.51678961     0.29957693           -0.7 
Loop time of 0.0400985 on 2 procs for 100 steps with 2000 atoms, finish time Wed Dec 16 22:02:03 2026
DEMINSERTED atoms={atoms}
DEMSTAGE 2 grow step=100
"""


def _insertion_from(text, tmp_path):
    from dem_reference.progress import LogFollower
    from dem_reference.runner import deck_defaults
    log = tmp_path / "log.lammps"
    log.write_text(text)
    follow = LogFollower(log, deck_defaults(), enabled=False)
    follow.update()
    return follow.insertion


def test_insertion_check_rejects_the_old_two_rank_insertion(tmp_path):
    from dem_reference.errors import LiggghtsRunError
    from dem_reference.runner import check_insertion
    hot = _insertion_from(OLD_LOG.format(atoms=2000), tmp_path)
    assert hot == {"step": 100, "ke": 0.070426939, "kin": 3.2857334, "kinrot": 0.3709931,
                   "atoms": 2000}
    with pytest.raises(LiggghtsRunError, match=r"kinetic energy .* 0\.0704 J.*--insert-ranks 1"):
        check_insertion(hot, 2000, 2, 1e-9)
    # too few grains (what `yes` could do on many ranks): the message says how many and what to do
    short = _insertion_from(OLD_LOG.format(atoms=1990).replace("0.070426939", "0")
                            .replace("3.2857334", "0"), tmp_path)
    with pytest.raises(LiggghtsRunError, match=r"inserted 1990 of 2000 grains on 2 rank.*"
                                               r"--insert-ranks 1"):
        check_insertion(short, 2000, 2, 1e-9)
    with pytest.raises(LiggghtsRunError, match=r"inserted 1990 of 2000 grains on 1 rank.*phi_insert"):
        check_insertion(short, 2000, 1, 1e-9)
    with pytest.raises(LiggghtsRunError, match="without a `DEMINSERTED atoms=` line"):
        check_insertion(_insertion_from(OLD_LOG.split("DEMINSERTED")[0], tmp_path), 2000, 2, 1e-9)
    # a clean insertion (the same log with `yes`: zero kinetic energy) passes; so does the new
    # deck's DEMINSERTED line with its own ke and kin
    clean = OLD_LOG.format(atoms=2000).replace("0.070426939", "0").replace("3.2857334", "0")
    check_insertion(_insertion_from(clean, tmp_path), 2000, 2, 1e-9)
    new = _insertion_from("DEMSTAGE 1 insert step=0\nDEMINSERTED atoms=2000 ke=0 kin=0\n", tmp_path)
    assert new == {"atoms": 2000, "ke": 0, "kin": 0}
    check_insertion(new, 2000, 2, 1e-9)


@pytest.mark.parametrize("kw, match", [({"ranks": 0}, "ranks must be"),
                                       ({"insert_ranks": "two"}, "insert_ranks must be"),
                                       ({"insert_ranks": 0}, "insert_ranks must be"),
                                       ({"ranks": 1.5}, "ranks must be")])
def test_bad_rank_counts_refused(tmp_path, kw, match):
    from dem_reference.runner import run
    with pytest.raises(ValueError, match=match):
        run(N, P, tmp_path / "x", progress=False, **kw)
    assert not (tmp_path / "x").exists()


SHORT3 = {"t_grow": "0.05", "t_relax": "0.02", "I": "5e-3"}   # stages 1-3: 7100 steps


def _no_machine_paths(out):
    text = (out / "run.json").read_text()
    assert str(out) not in text and str(out.parent) not in text
    assert shutil.which("liggghts") not in text


@needs_liggghts
@pytest.mark.skipif(shutil.which("mpirun") is None, reason="needs mpirun for 2 ranks")
def test_two_rank_relaxed_state_matches_one_rank(tmp_path):
    """Same deck and seed, N = 1000, stages 1-3 only: all grains in and at rest after insertion on
    both, and the same kinetic energy at the end of stage 3 (the old deck: 0.07 J at step 100 on 2
    ranks, 200x the 1-rank relaxed energy at the end of stage 3)."""
    from dem_reference.runner import run, stage_steps, deck_defaults
    n = 1000
    s3 = stage_steps(dict(deck_defaults(), **SHORT3))["s3"]
    recs = {}
    for ranks in (1, 2):
        out = tmp_path / f"r{ranks}"
        recs[ranks] = run(n, P, out, ranks=ranks, insert_ranks=ranks, progress=False, nice=10,
                          overrides=dict(SHORT3, stop_step=str(s3)))
        rec = recs[ranks]
        assert rec["status"] == "stopped" and (out / "relaxed.restart").exists()
        assert [i["ranks"] for i in rec["invocations"]] == [ranks]
        ins = rec["insertion"]
        assert ins["ok"] and ins["atoms"] == n and ins["ranks"] == ranks
        assert ins["step"] == 100 and ins["ke"] == 0 and ins["kin"] == 0
        assert rec["relaxed_state"]["step"] == s3 and rec["relaxed_state"]["ke"] > 0
        _no_machine_paths(out)
    ratio = recs[2]["relaxed_state"]["ke"] / recs[1]["relaxed_state"]["ke"]
    assert 0.5 < ratio < 2.0, ratio


@needs_liggghts
@pytest.mark.skipif(shutil.which("mpirun") is None, reason="needs mpirun for 2 ranks")
def test_insert_on_one_rank_compress_on_two_resumes(tmp_path):
    """--insert-ranks 1 --ranks 2: stages 1-3 on one rank, the compression on two; stopped in
    stage 2 (as a killed run), it resumes there on one rank and loses nothing."""
    from dem_reference.runner import run
    out = tmp_path / "run"
    kw = dict(ranks=2, insert_ranks=1, progress=False, nice=10)
    first = run(N, P, out, overrides=dict(SHORT3, stop_step="3000", t_max="0.05"), **kw)
    assert first["status"] == "stopped" and first["invocations"][0]["ranks"] == 1
    rec = run(N, P, out, overrides=dict(SHORT3, t_max="0.05"), **kw)
    invs = rec["invocations"]
    assert [(i["ranks"], i["stages"], i["status"]) for i in invs] == [
        (1, [1, 2], "stopped"), (1, [2, 3], "stopped"), (2, [4], "max_time")]
    assert invs[1]["first_step"] == invs[0]["end_step"]          # resumed where it stopped
    assert invs[2]["resume_file"] == "restart/ckpt.7100.restart"
    assert invs[2]["per_stage"]["compress"]["ranks"] == 2
    assert rec["insertion"]["ranks"] == 1 and rec["relaxed_state"]["ranks"] == 1
    assert (out / "relaxed.restart").exists() and (out / "final.restart").exists()
    assert rec["parameters"]["stop_step"] == "-1" and rec["insert_ranks"] == 1
    _no_machine_paths(out)


@needs_liggghts
@pytest.mark.skipif(shutil.which("mpirun") is None, reason="needs mpirun for 2 ranks")
def test_failed_insertion_falls_back_to_one_rank(tmp_path, monkeypatch):
    """The old deck (`check_dist_from_subdomain_border no`) on 2 ranks: the check stops stage 1,
    writes no restart, and `insert_ranks="auto"` redoes stages 1-3 on one rank; with
    ``insert_ranks=2`` the run stops with the message instead."""
    import dem_reference.runner as runner
    from dem_reference.errors import LiggghtsRunError
    old = tmp_path / "old.in"
    old.write_text(runner.DECK.read_text().replace("check_dist_from_subdomain_border yes",
                                                   "check_dist_from_subdomain_border no"))
    monkeypatch.setattr(runner, "DECK", old)
    n = 1000
    with pytest.raises(LiggghtsRunError, match=r"kinetic energy at the end of stage 1.*"
                                               r"--insert-ranks 1"):
        runner.run(n, P, tmp_path / "strict", ranks=2, insert_ranks=2, progress=False,
                   overrides=dict(SHORT3, stop_step="2000"))
    strict = json.loads((tmp_path / "strict" / "run.json").read_text())
    assert strict["status"] == "failed" and strict["insertion"]["ok"] is False
    assert strict["insertion"]["atoms"] == n and strict["insertion"]["kin"] > 1e-3
    assert runner.checkpoints(tmp_path / "strict") == []
    rec = runner.run(n, P, tmp_path / "auto", ranks=2, progress=False,
                     overrides=dict(SHORT3, stop_step="2000"))
    assert [(i["ranks"], i["status"]) for i in rec["invocations"]] == [(2, "insert_failed"),
                                                                       (1, "stopped")]
    assert rec["insert_ranks_used"] == 1 and rec["insertion"]["ok"] and rec["insertion"]["ke"] == 0
    assert "stages 1-3 redone on 1 rank" in rec["notes"][0]


def _record(params):
    return {"parameters": params, "boundary": "walls"}


def test_runs_recorded_before_wall_history_keep_the_history():
    """A run (or the --from source of one) recorded before the deck had ``wall_history`` wrote
    its restart files with tangential history at the walls: resumed, or compressed from, it keeps
    that model (LIGGGHTS refuses a restart written with another contact-history model); a new
    run takes -1 (history only with wall friction)."""
    from dem_reference.run_params import deck_defaults, protocol_choices, resolve_parameters
    new = resolve_parameters(300, 55.5, 1, {}, None, None, False)
    assert new["wall_history"] == "-1"
    assert protocol_choices(new, "walls")["wall_tangential"] == "no_history"
    rough = resolve_parameters(300, 55.5, 1, {"mu_wall": "0.5"}, None, None, False)
    assert protocol_choices(rough, "walls")["wall_tangential"] == "history"
    old = {k: v for k, v in new.items() if k != "wall_history"}
    resumed = resolve_parameters(300, 55.5, 1, {}, _record(old), None, False)
    assert resumed["wall_history"] == "1"
    assert protocol_choices(resumed, "walls")["wall_tangential"] == "history"
    source = dict(old, P="55.5")
    src = {"parameters": source, "final": {"step": 100}}
    assert resolve_parameters(300, 111.1, 1, {}, None, src, False)["wall_history"] == "1"
    with pytest.raises(ValueError, match="other parameters"):      # asked for another model
        resolve_parameters(300, 55.5, 1, {"wall_history": "0"}, _record(old), None, False)
    assert "wall_history" in deck_defaults()


def test_deck_copy_says_where_it_came_from(tmp_path):
    """A new --from run copies the source run's deck and records it by a relative path; a
    resumed run's copy is already there (None: its record keeps the origin it wrote first)."""
    from dem_reference.runner import DECK, _copy_deck
    src, out = tmp_path / "src", tmp_path / "out"
    src.mkdir(), out.mkdir()
    (src / "compress.in").write_text("# the source run's deck\n")
    deck, origin = _copy_deck(out, "walls", src, DECK)
    assert origin == "../src/compress.in" and deck.read_text() == "# the source run's deck\n"
    assert _copy_deck(out, "walls", src, DECK) == (deck, None)
    fresh = tmp_path / "fresh"
    fresh.mkdir()
    assert _copy_deck(fresh, "walls", None, DECK)[1] == "dem_reference/decks/compress.in"
