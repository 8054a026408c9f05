"""The wall-free protocol (issue #18 item 2): periodic Voronoi cells, the analysis and gates of a
periodic packing, the runner's --boundary argument, and a small LIGGGHTS run of
decks/compress_periodic.in (skipped without liggghts).

Fast tests need no LIGGGHTS: the periodic tessellation of a seeded random configuration is
checked against the central copy of its 3x3x3 replica in a walled box; a simple cubic lattice of
overlapping grains in a periodic box (shifted so that grains and bonds straddle the period) has a
known stress f/a^2, cells a^3 and every grain interior.
"""
import io
import json
import shutil
from contextlib import redirect_stderr, redirect_stdout

import numpy as np
import pytest

import dem_reference
from dem_reference.errors import DumpFormatError, InvalidInputError
from lattices import cubic_lattice
from dem_reference.voronoi import CoincidentPointsError, VoronoiInputError, tessellate

HAVE = shutil.which("liggghts") is not None
PER = np.array([True, True, True])


def needs_liggghts(test):
    skip = pytest.mark.skipif(not HAVE, reason="liggghts not on PATH (apt-get install -y liggghts)")
    return pytest.mark.liggghts(skip(test))


# --------------------------------------------------------------------------- periodic Voronoi
def _random(n=120, seed=7):
    rng = np.random.default_rng(seed)
    box = np.array([[-0.3, 0.9], [0.1, 1.1], [2.0, 3.4]])
    pts = box[:, 0] + rng.random((n, 3)) * (box[:, 1] - box[:, 0])
    return pts, box


def test_periodic_cells_tile_the_box_and_match_the_replicated_walled_cells():
    pts, box = _random()
    cells = tessellate(pts, box, periodic=PER)
    vbox = float(np.prod(box[:, 1] - box[:, 0]))
    assert abs(cells.volume.sum() / vbox - 1) < 1e-9
    assert np.all(cells.face_neighbor >= 0)                      # no wall faces
    assert cells.periodic.tolist() == [True, True, True]
    # the same cells as the central copy of the 27 periodic copies tessellated in walled boxes
    ext = box[:, 1] - box[:, 0]
    shifts = np.array([[i, j, k] for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)])
    big = np.concatenate([pts + s * ext for s in shifts])
    wide = np.column_stack([box[:, 0] - ext, box[:, 1] + ext])
    ref = tessellate(big, wide)
    centre = int(np.flatnonzero((shifts == 0).all(axis=1))[0]) * len(pts)
    np.testing.assert_allclose(cells.volume, ref.volume[centre:centre + len(pts)], rtol=1e-9)
    np.testing.assert_array_equal(cells.n_faces(), ref.n_faces()[centre:centre + len(pts)])


def test_periodic_neighbours_are_symmetric_and_translation_invariant():
    pts, box = _random(seed=11)
    cells = tessellate(pts, box, periodic=PER)
    own = cells.face_owner
    faces = sorted(zip(own.tolist(), cells.face_neighbor.tolist(), np.round(cells.face_area, 12)))
    swapped = sorted(zip(cells.face_neighbor.tolist(), own.tolist(), np.round(cells.face_area, 12)))
    assert faces == swapped                                        # i->j with the area of j->i
    # shifted by a vector and wrapped (the readers' wrap happens inside): the same cells
    moved = tessellate(pts + np.array([0.77, -1.31, 0.4]), box, periodic=PER)
    np.testing.assert_allclose(moved.volume, cells.volume, rtol=1e-9)


def test_periodic_refusals():
    pts, box = _random()
    with pytest.raises(VoronoiInputError, match="pyvoro2"):
        tessellate(pts, box, periodic=PER, backend="numba")
    with pytest.raises(VoronoiInputError, match="three booleans"):
        tessellate(pts, box, periodic=(1, 1, 1))
    twin = pts.copy()
    twin[1] = twin[0]
    twin[0, 0], twin[1, 0] = box[0, 0] + 1e-12, box[0, 1] - 1e-12   # coincide through the period
    with pytest.raises(CoincidentPointsError):
        tessellate(twin, box, periodic=PER)
    tessellate(twin, box)                         # with walls they are a box width apart: fine


# --------------------------------------------------------------------------- a lattice packing
def test_periodic_lattice_analysis_and_gates():
    from dem_reference.stress import stress
    from dem_reference.gates import evaluate, format_gates
    a, f = 1e-2, 2e-3
    packing, _ = cubic_lattice(a=a, f=f)
    b = packing.branch_vectors
    np.testing.assert_allclose(np.linalg.norm(b, axis=1), a, rtol=1e-12)  # minimum images
    raw = packing.positions[packing.rows(packing.pairs[:, 1])] - \
        packing.positions[packing.rows(packing.pairs[:, 0])]
    assert np.sum(np.abs(raw).max(axis=1) > 2 * a) == 3 * 64   # bonds through the period exist
    st = stress(packing)
    np.testing.assert_allclose(np.diag(st["tensor"]), f / a ** 2, rtol=1e-12)
    assert st["q_over_p"] < 1e-12
    table = dem_reference.analyse(packing)
    assert table.interior.all() and len(table) == 512
    np.testing.assert_allclose(table.volume, a ** 3, rtol=1e-9)
    assert (table.faces_cut == 6).all() and (table.contacts == 6).all()
    assert abs(table.meta["voronoi_volume_sum"] / table.meta["box_volume"] - 1) < 1e-9
    gates = evaluate(packing)
    assert gates["passed"], gates["failed"]
    m = gates["measured"]
    assert m["interior_stress_over_target"] == pytest.approx(1.0, rel=1e-12)
    assert all(v == pytest.approx(1.0, rel=1e-12) for k in "xyz" for v in m["quarters"][k])
    assert m["n_interior_contacts"] == packing.n_contacts
    assert "all contacts of the periodic box" in format_gates(gates)


# --------------------------------------------------------------------------- the runner's argument
def _main(argv):
    from dem_reference.__main__ import main
    err, out = io.StringIO(), io.StringIO()
    with redirect_stderr(err), redirect_stdout(out):
        code = main(argv)
    return code, err.getvalue()


def test_bad_boundary_is_a_typed_error_and_exit_2(tmp_path):
    from dem_reference.runner import check_boundary, run
    assert check_boundary(None) is None and check_boundary("periodic") == "periodic"
    with pytest.raises(InvalidInputError, match="'walls'.*'periodic'.*got 'torus'"):
        run(300, 55.5, tmp_path / "r", boundary="torus")
    with pytest.raises(InvalidInputError, match="got 3"):
        check_boundary(3)
    code, err = _main(["run", "--grains", "300", "--pressure", "55.5", "--out",
                       str(tmp_path / "r"), "--boundary", "torus"])
    assert code == 2 and "boundary must be" in err and "--boundary periodic" in err
    assert not (tmp_path / "r").exists()                         # refused before anything


def test_boundary_of_a_resumed_run_and_the_periodic_deck_parameters(tmp_path, monkeypatch):
    from dem_reference import runner
    monkeypatch.setattr(runner, "find_liggghts", lambda ranks=1: ["liggghts"])
    out = tmp_path / "w"
    out.mkdir()
    (out / "run.json").write_text(json.dumps({"status": "stopped", "parameters": {}}))
    with pytest.raises(InvalidInputError, match="boundary 'walls', not 'periodic'"):
        runner.run(300, 55.5, out, boundary="periodic")         # an old record: a walls run
    code, err = _main(["run", "--grains", "300", "--pressure", "55.5", "--out", str(out),
                       "--boundary", "periodic"])
    assert code == 2 and "--boundary walls" in err
    src = tmp_path / "src"
    src.mkdir()
    (src / "run.json").write_text(json.dumps({"boundary": "periodic", "parameters": {}}))
    with pytest.raises(InvalidInputError, match="--from run .* boundary 'periodic', not 'walls'"):
        runner.run(300, 27.8, tmp_path / "w2", source=src, boundary="walls")
    with pytest.raises(ValueError, match="mu_wall.*compress_periodic.in"):   # no walls, no mu_wall
        runner.run(300, 55.5, tmp_path / "p", boundary="periodic", overrides={"mu_wall": "0.5"})
    assert not (tmp_path / "p" / "stl").exists()
    per = runner.deck_defaults(runner.DECK_PERIODIC)
    walls = runner.deck_defaults(runner.DECK)
    same = ("N", "P", "r", "Y", "nu", "e", "mu", "rho", "dt", "L_ref", "N_ref", "phi_insert",
            "t_insert", "t_grow", "t_relax", "I", "kp", "t_max", "qp_tol", "ke_tol", "p_tol",
            "n_ok", "check_every", "restart_every", "seed1", "seed2", "seed3", "ke_insert_tol",
            "qp_full")
    assert {k: per[k] for k in same} == {k: walls[k] for k in same}   # one protocol, two boxes
    assert "mu_wall" not in per and "stl" not in per


def test_box_file_reader(tmp_path):
    from dem_reference.runner import read_box_file
    good = tmp_path / "box.txt"
    good.write_text("# compress_periodic.in box: step 10 P 55.5 status converged boundary periodic\n"
                    "# axis lo_m hi_m (periodic)\nx 0 1\ny 0 2\nz 0 3\n# stress\n"
                    "stress 1 2 3 0 0 0\n")
    bf = read_box_file(good)
    assert bf["step"] == 10 and bf["status"] == "converged" and bf["box"][2].tolist() == [0, 3]
    bad = tmp_path / "bad.txt"
    bad.write_text(good.read_text().replace("stress 1 2 3 0 0 0\n", ""))
    with pytest.raises(DumpFormatError, match="not a complete box file"):
        read_box_file(bad)


# --------------------------------------------------------------------------- LIGGGHTS
N, P = 500, 55.5
#: shortened stages, 10x the production I, a smaller box (L_ref 0.26: phi 0.46 after growth, so
#: the compression is short) and loose criteria: both LIGGGHTS tests together 47 s on a 2-core
#: machine running three other LIGGGHTS processes (2026-12-17)
SHORT = {"t_grow": "0.05", "t_relax": "0.02", "I": "5e-3", "L_ref": "0.26", "qp_tol": "0.3",
         "ke_tol": "1e-5", "p_tol": "2e-2", "t_max": "4"}


@pytest.fixture(scope="module")
def periodic_run(tmp_path_factory):
    from dem_reference.runner import stage_steps, run
    out = tmp_path_factory.mktemp("dem_periodic") / "run"
    s3 = stage_steps(dict(SHORT, t_insert="0.001", dt="1e-5"))["s3"]
    first = run(N, P, out, boundary="periodic", progress=False, nice=10,
                overrides=dict(SHORT, stop_step=str(s3 + 3000)))
    assert first["status"] == "stopped"
    second = run(N, P, out, progress=False, nice=10, overrides=SHORT)   # boundary from run.json
    return out, second, s3


@needs_liggghts
def test_periodic_run_compresses_to_the_target(periodic_run):
    from dem_reference.stress import stress
    from dem_reference.dumps import read_dump
    from dem_reference.runner import read_box_file
    out, rec, s3 = periodic_run
    assert rec["boundary"] == "periodic" and rec["choices"]["boundary"] == "periodic"
    assert rec["deck"]["path"] == "compress_periodic.in" and not (out / "stl").exists()
    assert rec["deck_status"] == "converged", rec.get("final")
    invs = rec["invocations"]
    assert [i["status"] for i in invs] == ["stopped", "converged"]
    assert invs[1]["stages"] == [4] and invs[1]["first_step"] >= s3 + 3000  # resumed in stage 4
    assert rec["insertion"]["atoms"] == N and rec["insertion"]["ok"]
    packing = dem_reference.load(out)
    assert packing.n_grains == N and packing.periodic.tolist() == [True, True, True]
    # the box shrank about its centre, the grains were remapped with it
    side0 = rec["box_side_initial_m"]
    box = read_box_file(out / "final" / "box.txt")["box"]
    side = box[:, 1] - box[:, 0]
    assert np.all(side < 0.95 * side0)
    if float(rec["parameters"]["servo_axes"]):     # each axis on its own normal stress (default)
        assert 0 < np.ptp(side) / side.mean() < 0.05
    else:                                          # one rate for all three
        assert np.allclose(side, side[0], rtol=1e-12)
    np.testing.assert_allclose(box.mean(axis=1), side0 / 2, rtol=1e-9)
    raw = read_dump(out / "final" / "atoms.dump")
    x = np.column_stack([raw.columns[c] for c in "xyz"])
    skin = float(rec["parameters"]["skin_frac"]) * 2 * float(rec["parameters"]["r"])
    assert np.all(x > box[:, 0] - skin) and np.all(x < box[:, 1] + skin)
    # pressure at the target: the dumps' contact stress, and the deck's own (box.txt) beside it
    st = stress(packing)
    assert abs(st["p"] / P - 1) < float(SHORT["p_tol"])
    assert rec["final"]["p_contacts_deck_Pa"] == pytest.approx(st["p"], rel=1e-5)
    # q/p: the deck's six virial components against the symmetric part of the dumps' tensor; they
    # differ by the tensor's antisymmetric part at most (tangential forces: f x l is not symmetric;
    # ``asymmetry`` = |sigma - sigma^T| / (2 |sigma|), |sigma| ~ sqrt(3) p)
    slack = 2 * np.sqrt(3) * st["asymmetry"] + 1e-6
    assert abs(rec["final"]["q_over_p"] - st["q_over_p"]) <= slack
    assert rec["final"]["phi"] > 0.5
    # every grain interior; the periodic cells tile the box
    table = dem_reference.analyse(packing)
    assert table.interior.all()
    assert abs(table.volume.sum() / np.prod(packing.box[:, 1] - packing.box[:, 0]) - 1) < 1e-9
    # minimum-image contacts: no branch vector longer than the contact distance, some contacts
    # go through the period
    b = np.linalg.norm(packing.branch_vectors, axis=1)
    rows = packing.rows(packing.pairs.ravel()).reshape(-1, 2)
    reach = packing.radii[rows[:, 0]] + packing.radii[rows[:, 1]]
    assert np.all(b < reach * (1 + 1e-9))
    naive = np.abs(packing.positions[rows[:, 1]] - packing.positions[rows[:, 0]]).max(axis=1)
    assert np.sum(naive > 0.5 * side[0]) > 0
    gates = rec["final"]["gates"]
    assert gates["measured"]["interior_stress_over_target"] == pytest.approx(st["p"] / P, rel=1e-9)
    assert gates["measured"]["n_interior_contacts"] == packing.n_contacts


@needs_liggghts
def test_periodic_run_status_and_analyse_commands(periodic_run, tmp_path):
    from dem_reference.analysis_summary import main_analyse
    out, rec, _ = periodic_run
    buf = io.StringIO()
    with redirect_stdout(buf):
        assert _main_status(out) == 0
    text = buf.getvalue()
    assert '"boundary": "periodic"' in text and "all contacts of the periodic box" in text
    buf = io.StringIO()
    with redirect_stdout(buf):
        assert main_analyse([str(out), "--json", str(tmp_path / "s.json")]) == 0
    s = json.loads((tmp_path / "s.json").read_text())
    assert s["counts"]["interior"] == N
    assert abs(s["checks"]["voronoi_volume_sum_over_box"] - 1) < 1e-9


def _main_status(out):
    from dem_reference.__main__ import main
    return main(["status", str(out)])


@pytest.mark.parametrize("boundary, label", [("walls", "p_wall"), ("periodic", "p_contacts")])
def test_plain_progress_names_the_servo_pressure(tmp_path, capsys, boundary, label):
    """The plain progress line (production logs) says which pressure the servo follows."""
    from dem_reference.progress import LogFollower
    from dem_reference.runner import deck_defaults
    log = tmp_path / "run" / "logs" / "log.lammps"
    log.parent.mkdir(parents=True)
    log.write_text("DEMSTAGE 4 compress step=1000\n"
                   "DEMCHECK step=2000 qp=0.01 qpf=0.02 kin=1e-6 pw=55.4\n")
    follow = LogFollower(log, deck_defaults(), enabled="plain", boundary=boundary)
    follow.update()
    out = capsys.readouterr().out
    assert f" {label}=55.4" in out and " pw=" not in out and "stage=compress step=2000" in out
