"""The LAMMPS tilt-servo deck (decks/compress_periodic_tilt_lammps.in) and its random start.

The start: random sequential addition in a periodic cube, no two grains closer than GAP x 2 r by
minimum image, refused when too dense or too small. The deck: a tiny real run (N = 60, short
stages, I = 1e-2, ~20 s) keeps every grain, tilts the box (the servo acts on the shear
stresses), and its final state loads as a triclinic packing whose contact stress is the deck's
own pressure tensor; a start file of another size is refused.
"""
import re
import shutil
import subprocess
from importlib import resources

import numpy as np
import pytest

from dem_reference.random_start import GAP, main, random_spheres, write_data
from ensembles.errors import InvalidInputError

L_REF, N_REF, PHI = 0.3, 80000, 0.2


def _side_radius(n):
    side = L_REF * (n / N_REF) ** (1 / 3)
    return side, (PHI * side**3 / (n * 4 / 3 * np.pi)) ** (1 / 3)


def test_random_spheres_do_not_overlap_by_minimum_image():
    side, r0 = _side_radius(500)
    c = random_spheres(500, side, r0, seed=3)
    assert c.shape == (500, 3) and c.min() >= 0 and c.max() < side
    d = c[:, None] - c[None]
    d -= side * np.round(d / side)
    dist = np.sqrt((d**2).sum(-1))
    np.fill_diagonal(dist, np.inf)
    assert dist.min() >= GAP * 2 * r0
    # uniform: each half of each axis holds about half the grains (binomial, 5 sigma)
    for a in range(3):
        assert abs((c[:, a] < side / 2).sum() - 250) < 5 * np.sqrt(125)
    assert np.array_equal(c, random_spheres(500, side, r0, seed=3))


@pytest.mark.parametrize("args, match", [((10, 0.01, 0.004, 1), "packing fraction"),
                                         ((5, 0.02, 0.004, 1), "under 3 contact distances"),
                                         ((0, 0.1, 0.004, 1), "n >= 1")])
def test_random_spheres_refuses(args, match):
    with pytest.raises(InvalidInputError, match=match):
        random_spheres(*args)


def test_data_file_round_trip(tmp_path):
    side, r0 = _side_radius(40)
    out = tmp_path / "start.data"
    main(["40", repr(side), repr(r0), "5", "2500", str(out)])
    text = out.read_text()
    assert "40 atoms" in text and "0 0 0 xy xz yz" in text
    rows = np.array([list(map(float, l.split())) for l in text.split("Atoms # sphere")[1].strip().splitlines()])
    assert rows.shape == (40, 7) and np.allclose(rows[:, 2], 2 * r0) and np.allclose(rows[:, 3], 2500)
    assert np.allclose(rows[:, 4:], random_spheres(40, side, r0, seed=5))


def _deck(tmp_path):
    deck = tmp_path / "in.tilt"
    deck.write_text(resources.files("dem_reference").joinpath("decks/compress_periodic_tilt_lammps.in").read_text())
    return deck


SHORT = {"t_grow": "0.005", "t_relax": "0.002", "t_max": "0.04", "check_every": "1000"}


def _vars(**extra):
    return [w for k, v in {**SHORT, **extra}.items() for w in ("-var", k, str(v))]


@pytest.mark.lammps
@pytest.mark.skipif(shutil.which("lmp") is None, reason="LAMMPS (lmp) not on PATH (apt-get install -y lammps)")
def test_tilt_deck_runs_keeps_grains_and_tilts(tmp_path):
    n = 60
    side, r0 = _side_radius(n)
    write_data(tmp_path / "start.data", random_spheres(n, side, r0, seed=2), side, r0, 2500.0)
    deck = _deck(tmp_path)
    for sub in ("final", "restart"):
        (tmp_path / sub).mkdir()
    run = subprocess.run(["lmp", "-in", deck.name, "-log", "log.lammps", "-echo", "none"]
                         + _vars(N=n, I="1e-2", t_max="1.5"), cwd=tmp_path,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout[-2000:]
    checks = re.findall(r"DEMCHECK step=(\d+) .*? xy=(\S+) xz=(\S+) yz=(\S+)", run.stdout)
    assert len(checks) >= 3 and "DEMFINAL" in run.stdout
    tilts = np.array([[float(v) for v in row[1:]] for row in checks])
    assert np.abs(tilts[-1]).max() > 0              # the servo sheared the box
    atoms = re.findall(r"^\s+\d+\s+(\d+)\s", run.stdout, re.M)        # thermo rows: step atoms ...
    assert atoms and set(atoms) == {str(n)}
    # the final state loads as a triclinic periodic packing: the deck's tilt, its grains, and
    # the contact stress of the dumped contacts equal to the deck's own pressure tensor
    import dem_reference
    from dem_reference.stress import stress
    pk = dem_reference.load(tmp_path)
    box = dict(line.split(None, 1) for line in (tmp_path / "final" / "box.txt").read_text().splitlines()
               if not line.startswith("#"))
    np.testing.assert_allclose(pk.tilt, [float(v) for v in box["tilt"].split()], rtol=1e-9)
    np.testing.assert_allclose(pk.tilt, tilts[-1], rtol=1e-9)
    assert pk.n_grains == n and pk.periodic.all()
    tensor = np.array([float(v) for v in box["stress"].split()])
    ours = np.asarray(stress(pk)["tensor"])
    p = tensor[:3].mean()
    assert p > 0.5 * 55.5                      # compressed to near the target
    np.testing.assert_allclose(ours[[0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2]], tensor, atol=1e-3 * p)
    # resumed from its restart the packing stays where it was: the contact history (tangential
    # springs) and the contact cutoff survive read_restart (a lost history let a static 60-grain
    # packing slip from 55.5 to 44 Pa within 1000 steps)
    final = re.search(r"DEMFINAL .*? kin=(\S+) .*? pc=(\S+)", run.stdout)
    again = subprocess.run(["lmp", "-in", deck.name, "-log", "log.resume", "-echo", "none"]
                           + _vars(N=n, I="1e-2", t_max="1.6", resume=1, resume_file="final.restart",
                                   stop_step=int(checks[-1][0]) + 1500),
                           cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0, again.stdout[-2000:]
    later = re.findall(r"DEMCHECK .*? kin=(\S+) .*? pc=(\S+)", again.stdout)
    assert later and "Communication cutoff is 0.0" not in again.stdout
    kin0, p0 = (float(v) for v in final.groups())
    kin1, p1 = (float(v) for v in later[-1])
    assert abs(p1 / p0 - 1) < 0.01 and kin1 < 10 * kin0 + 1e-6


@pytest.mark.lammps
@pytest.mark.skipif(shutil.which("lmp") is None, reason="LAMMPS (lmp) not on PATH (apt-get install -y lammps)")
def test_tilt_deck_refuses_a_start_of_another_size(tmp_path):
    side, r0 = _side_radius(60)
    write_data(tmp_path / "start.data", random_spheres(60, side, r0, seed=2), side, r0, 2500.0)
    deck = _deck(tmp_path)
    run = subprocess.run(["lmp", "-in", deck.name, "-log", "log.lammps", "-echo", "none"] + _vars(N=70),
                         cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert run.returncode != 0 and "DEMSTATUS bad_start: 60 grains" in run.stdout


@pytest.fixture(scope="module")
def runner_tilt_run(tmp_path_factory):
    """``run(..., boundary="periodic_tilt")``: stages 1-3 and part of the compression, a stop,
    then the rest resumed from the newest checkpoint (N = 60, ~25 s)."""
    if shutil.which("lmp") is None:
        pytest.skip("LAMMPS (lmp) not on PATH (apt-get install -y lammps)")
    from dem_reference.runner import run, stage_steps
    short = {"t_grow": "0.005", "t_relax": "0.002", "I": "1e-2", "t_max": "1.5", "check_every": "1000"}
    s3 = stage_steps(dict(short, t_insert="0.001", dt="1e-5"))["s3"]
    out = tmp_path_factory.mktemp("tilt") / "P55.5"
    first = run(60, 55.5, out, boundary="periodic_tilt", progress=False,
                overrides=dict(short, stop_step=str(s3 + 30000)))
    start = (out / "start.data").read_text()
    second = run(60, 55.5, out, progress=False, overrides=short)     # boundary from run.json
    return out, first, second, start


@pytest.mark.lammps
def test_runner_drives_the_tilt_deck_and_resumes(runner_tilt_run):
    """The random start written once; run.json names the engine and its version; the final
    block holds the gates from the dumped contacts."""
    out, first, second, start = runner_tilt_run
    assert first["status"] == "stopped" and first["engine"] == "lammps"
    assert first["liggghts_version"].startswith("LAMMPS") and first["insertion"]["ok"]
    assert (out / "relaxed.restart").exists()
    assert (out / "start.data").read_text() == start                 # written once
    assert second["invocations"][-1]["resume_file"].startswith("restart/ckpt.")
    assert second["deck_status"] in ("converged", "max_time")
    gates = second["final"]["gates"]["gates"]
    assert gates["interior_stress"]["value"] == pytest.approx(1.0, abs=0.05)
    assert second["final"]["q_over_p_full"] == pytest.approx(second["final"]["q_over_p"], rel=1e-3)
    assert "tilt" in second["choices"]["servo"]


@pytest.mark.lammps
def test_tilt_run_stashes_and_ships_slim(runner_tilt_run, tmp_path):
    """A tilt run goes through the stash with its LAMMPS deck, and its shipped (slim) dumps load
    to the same triclinic packing as the run folder (pair/local columns named by the deck)."""
    import dem_reference
    from dem_reference import stash
    from dem_reference.runfolder import layouts_for, read_decks, scan_decks
    from dem_reference.slim import slim_dump
    out = runner_tilt_run[0]
    assert stash.save(out.parent, tmp_path / "repo") == ["P55.5"]
    assert (tmp_path / "repo" / "P55.5" / "compress_periodic_tilt_lammps.in").exists()
    assert stash.restore(tmp_path / "back", tmp_path / "repo") == ["P55.5"]
    assert (tmp_path / "back" / "P55.5" / "compress_periodic_tilt_lammps.in").read_text() == \
        (out / "compress_periodic_tilt_lammps.in").read_text()
    ship = tmp_path / "ship"                                         # what stash.ship writes
    ship.mkdir()
    layouts = layouts_for(read_decks(scan_decks(out)))
    # the deck dumps only what the analysis reads: ids and normal / tangential force parts
    assert slim_dump(out / "final" / "pairs.dump", ship / "pairs.dump.gz", "pairs.dump", layouts) == (8, 8)
    assert slim_dump(out / "final" / "atoms.dump", ship / "atoms.dump.gz", "atoms.dump", layouts)[1] >= 8
    shutil.copy2(out / "final" / "box.txt", ship)
    shutil.copy2(out / "compress_periodic_tilt_lammps.in", ship)
    a, b = dem_reference.load(out), dem_reference.load(ship)
    np.testing.assert_array_equal(a.pairs, b.pairs)
    np.testing.assert_allclose(b.positions, a.positions, rtol=1e-12)
    np.testing.assert_allclose(b.force_normal, a.force_normal, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(b.tilt, a.tilt, rtol=1e-12)
    assert np.any(a.tilt != 0)


@pytest.mark.lammps
def test_a_truncated_checkpoint_is_set_aside_and_the_one_before_taken(runner_tilt_run, tmp_path):
    """A run killed while LAMMPS wrote its newest checkpoint: that file is renamed *.bad and the
    run resumes from the checkpoint before it, to the end."""
    from dem_reference.runner import checkpoints, run
    out = tmp_path / "P55.5"
    shutil.copytree(runner_tilt_run[0], out)
    shutil.rmtree(out / "final")
    (out / "final.restart").unlink()
    (out / "final").mkdir()
    newest = checkpoints(out)[-1][1]
    newest.write_bytes(newest.read_bytes()[: newest.stat().st_size // 2])
    short = {"t_grow": "0.005", "t_relax": "0.002", "I": "1e-2", "t_max": "1.5", "check_every": "1000"}
    rec = run(60, 55.5, out, progress=False, overrides=short)
    bad, good = rec["invocations"][-2:]
    assert bad["status"] == "bad_restart" and "Unexpected end of file" in bad["error"]
    assert newest.with_name(newest.name + ".bad").exists()
    assert good["resume_file"] != bad["resume_file"] and rec["deck_status"] in ("converged", "max_time")
    assert (out / "final" / "atoms.dump").exists()


def test_periodic_tilt_without_lammps_is_a_clear_error(tmp_path, monkeypatch):
    from dem_reference.errors import LiggghtsNotFoundError
    from dem_reference.runner import run
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.delenv("DEM_LAMMPS", raising=False)
    with pytest.raises(LiggghtsNotFoundError, match="apt-get install -y lammps"):
        run(60, 55.5, tmp_path / "r", boundary="periodic_tilt", progress=False)
    assert not (tmp_path / "r").exists()


def test_tilt_deck_shares_the_periodic_protocol():
    """One protocol, three boxes: the LAMMPS deck's defaults are the LIGGGHTS decks' (material,
    stages, inertial number, criteria, seeds); its own are the contact-model constants."""
    from dem_reference.runner import DECK_PERIODIC, DECK_TILT, deck_defaults
    tilt, per = deck_defaults(DECK_TILT), deck_defaults(DECK_PERIODIC)
    same = ("N", "P", "r", "Y", "nu", "e", "mu", "rho", "dt", "L_ref", "N_ref", "phi_insert",
            "t_insert", "t_grow", "t_relax", "I", "kp", "t_max", "qp_tol", "ke_tol", "p_tol",
            "n_ok", "check_every", "restart_every", "seed1", "seed2", "seed3", "ke_insert_tol",
            "thermo_every", "skin_frac")
    assert {k: tilt[k] for k in same} == {k: per[k] for k in same}
    e, nu = float(tilt["e"]), float(tilt["nu"])
    beta = abs(np.log(e)) / np.sqrt(np.log(e) ** 2 + np.pi ** 2)
    c = float(tilt["etsuji"])        # LAMMPS' Tsuji polynomial of it = sqrt(5) |beta(e)|
    alpha = np.polyval([4.8218, -18.022, 27.467, -22.348, 11.087, -4.2783, 1.2728], c)
    assert alpha == pytest.approx(np.sqrt(5) * beta, rel=1e-4)
    assert float(tilt["xgt"]) == pytest.approx(np.sqrt(2 * (1 - nu) / (2 - nu)), rel=1e-4)
