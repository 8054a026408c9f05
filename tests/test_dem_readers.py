"""Readers of LIGGGHTS dumps and dem_reference.load on our deck's final files.

The reading tests run on a small synthetic packing written in decks/compress.in's layout
(dem_reference.export.write_final; no LIGGGHTS needed); the bad-input cases are edited copies of
its files. The tests marked ``liggghts`` read the output of a tiny real LIGGGHTS run (150 grains,
shortened stages, stopped by t_max while still compressing), made once per session.
"""
import gzip
import json
import shutil

import numpy as np
import pytest

import dem_reference
from dem_reference import readers
from dem_reference.errors import DumpFormatError
from dem_reference.export import write_final
from dem_reference.synthetic import synthetic_packing
from ensembles.errors import EnsembleError



def needs_liggghts(test):
    skip = pytest.mark.skipif(shutil.which("liggghts") is None,
                              reason="liggghts not on PATH (apt-get install -y liggghts)")
    return pytest.mark.liggghts(skip(test))


TINY = {"t_grow": "0.02", "t_relax": "0.01", "I": "5e-3", "t_max": "0.6", "check_every": "1000"}
N_SYNTH = 150


@pytest.fixture(scope="session")
def run_dir(tmp_path_factory):
    from dem_reference.runner import run
    out = tmp_path_factory.mktemp("dem_readers") / "run"
    rec = run(150, 55.5, out, overrides=TINY, progress=False, nice=10)
    assert rec["status"] == "max_time"
    return out


@pytest.fixture(scope="session")
def own_dir(tmp_path_factory):
    """A synthetic packing written as our deck writes a final state, with a run.json."""
    pk = synthetic_packing(N_SYNTH, 0.5, seed=1)
    pk.meta["step"] = 1000
    pk.meta["atom_force"] = np.zeros((N_SYNTH, 3))
    out = tmp_path_factory.mktemp("own") / "final"
    write_final(out, pk, status="max_time", pressure=55.5)
    (out / "run.json").write_text(json.dumps({"parameters": {"N": str(N_SYNTH), "mu_wall": "0.0"}}))
    return out


@pytest.fixture
def final(own_dir, tmp_path):
    """A writable copy of the synthetic run's final folder (with its run.json)."""
    dst = tmp_path / "final"
    shutil.copytree(own_dir, dst)
    return dst


def _lines(path):
    return path.read_text().splitlines(keepends=True)


@needs_liggghts
def test_atom_dump_by_name(run_dir):
    a = readers.read_atoms(run_dir / "final" / "atoms.dump")
    assert a["ids"].shape == (150,) and np.all(np.diff(a["ids"]) > 0)
    assert a["positions"].shape == (150, 3) and np.allclose(a["radii"], 2.89e-3)
    assert a["f"].shape == (150, 3) and a["v"].shape == (150, 3)


def test_columns_found_by_name_not_position(own_dir, final):
    path = final / "atoms.dump"
    lines = _lines(path)
    k = next(i for i, ln in enumerate(lines) if ln.startswith("ITEM: ATOMS"))
    names = lines[k].split()[2:]
    perm = list(reversed(range(len(names))))
    lines[k] = "ITEM: ATOMS " + " ".join(names[p] for p in perm) + "\n"
    for i in range(k + 1, len(lines)):
        vals = lines[i].split()
        lines[i] = " ".join(vals[p] for p in perm) + "\n"
    path.write_text("".join(lines))
    a, b = readers.read_atoms(path), readers.read_atoms(own_dir / "atoms.dump")
    assert np.array_equal(a["ids"], b["ids"]) and np.array_equal(a["positions"], b["positions"])


def test_named_local_header_equals_compute_header(own_dir, final):
    path = final / "pairs.dump"
    lines = _lines(path)
    k = next(i for i, ln in enumerate(lines) if ln.startswith("ITEM: ENTRIES"))
    lines[k] = "ITEM: ENTRIES " + " ".join(readers.local_names("pair", readers.PAIR_KEYWORDS)) + "\n"
    path.write_text("".join(lines))
    a, b = readers.read_pairs(path), readers.read_pairs(own_dir / "pairs.dump")
    assert np.array_equal(a["pairs"], b["pairs"]) and np.array_equal(a["force"], b["force"])
    assert len(a["pairs"]) > 0


def test_deck_computes_match_reader_layout():
    from dem_reference.runner import DECK
    deck = DECK.read_text()
    assert "compute pgl all pair/gran/local " + " ".join(readers.PAIR_KEYWORDS) in deck
    assert "compute wgl all wall/gran/local " + " ".join(readers.WALL_KEYWORDS) in deck


def test_load_fills_packing(own_dir):
    p = dem_reference.load(own_dir)
    assert isinstance(p, dem_reference.Packing) and p.n_grains == N_SYNTH
    assert p.pairs.shape == (p.n_contacts, 2) and p.force.shape == (p.n_contacts, 3)
    assert p.wall_index.shape == p.wall_grain.shape == (len(p.wall_force),) and len(p.wall_force)
    assert p.meta["pressure"] == 55.5 and p.meta["status"] == "max_time"
    assert p.meta["frictionless_walls"] is True and p.meta["step"] == 1000


@needs_liggghts
def test_load_fills_liggghts_packing(run_dir):
    p = dem_reference.load(run_dir)
    q = dem_reference.load(run_dir / "final")
    assert isinstance(p, dem_reference.Packing) and p.n_grains == 150
    assert np.array_equal(p.pairs, q.pairs)
    assert p.pairs.shape == (p.n_contacts, 2) and p.force.shape == (p.n_contacts, 3)
    assert p.force_normal.shape == p.force_tangential.shape == p.contact_point.shape
    assert np.allclose(p.force_normal + p.force_tangential, p.force, rtol=0, atol=1e-9)
    assert p.wall_index.shape == p.wall_grain.shape == (len(p.wall_force),)
    assert set(p.wall_index.tolist()) <= set(range(6))
    assert p.box.shape == (3, 2) and np.all(p.box[:, 1] > p.box[:, 0])
    assert p.branch_vectors.shape == (p.n_contacts, 3)
    assert p.meta["pressure"] == 55.5 and p.meta["liggghts_version"].startswith("LIGGGHTS")
    assert p.meta["parameters"]["N"] == "150" and p.meta["status"] == "max_time"
    assert p.meta["frictionless_walls"] is True


def test_gzip_files(own_dir, final):
    for name in ("atoms.dump", "pairs.dump", "walls.dump", "walls.txt"):
        src = final / name
        with open(src, "rb") as fi, gzip.open(str(src) + ".gz", "wb") as fo:
            fo.write(fi.read())
        src.unlink()
    p, q = dem_reference.load(final), dem_reference.load(own_dir)
    assert np.array_equal(p.positions, q.positions) and np.array_equal(p.force, q.force)
    assert np.array_equal(p.wall_force, q.wall_force)


def test_truncated_gzip(final):
    data = gzip.compress((final / "atoms.dump").read_bytes())
    (final / "atoms.dump").unlink()
    (final / "atoms.dump.gz").write_bytes(data[: len(data) // 2])
    with pytest.raises(DumpFormatError, match="truncated"):
        dem_reference.load(final)


@pytest.mark.parametrize("cut", ["rows", "mid_row", "header"])
def test_truncated_dump(final, cut):
    path = final / "atoms.dump"
    lines = _lines(path)
    if cut == "rows":
        text = "".join(lines[:-20])
    elif cut == "mid_row":
        text = "".join(lines[:-1]) + lines[-1][:10]
    else:
        text = "".join(lines[:6])
    path.write_text(text)
    with pytest.raises(DumpFormatError, match="truncated|values") as exc:
        readers.read_atoms(path)
    assert str(path) in str(exc.value)
    assert isinstance(exc.value, EnsembleError) and isinstance(exc.value, ValueError)


def test_missing_column(final):
    path = final / "atoms.dump"
    lines = _lines(path)
    k = next(i for i, ln in enumerate(lines) if ln.startswith("ITEM: ATOMS"))
    names = lines[k].split()[2:]
    drop = names.index("radius")
    lines[k] = "ITEM: ATOMS " + " ".join(n for n in names if n != "radius") + "\n"
    for i in range(k + 1, len(lines)):
        vals = lines[i].split()
        lines[i] = " ".join(v for j, v in enumerate(vals) if j != drop) + "\n"
    path.write_text("".join(lines))
    with pytest.raises(DumpFormatError, match="radius"):
        readers.read_atoms(path)


def test_missing_local_column(final):
    path = final / "pairs.dump"
    lines = _lines(path)
    k = next(i for i, ln in enumerate(lines) if ln.startswith("ITEM: ENTRIES"))
    names = readers.local_names("pair", readers.PAIR_KEYWORDS)
    keep = [j for j, n in enumerate(names) if n != "id2"]
    lines[k] = "ITEM: ENTRIES " + " ".join(names[j] for j in keep) + "\n"
    for i in range(k + 1, len(lines)):
        vals = lines[i].split()
        lines[i] = " ".join(vals[j] for j in keep) + "\n"
    path.write_text("".join(lines))
    with pytest.raises(DumpFormatError, match="id2"):
        readers.read_pairs(path)


def test_duplicate_ids(final):
    path = final / "atoms.dump"
    lines = _lines(path)
    k = next(i for i, ln in enumerate(lines) if ln.startswith("ITEM: NUMBER OF ATOMS"))
    lines[k + 1] = f"{int(lines[k + 1]) + 1}\n"
    lines.append(lines[-1])
    path.write_text("".join(lines))
    with pytest.raises(DumpFormatError, match="duplicate atom id"):
        readers.read_atoms(path)


def test_duplicate_contacts(final):
    path = final / "pairs.dump"
    lines = _lines(path)
    k = next(i for i, ln in enumerate(lines) if ln.startswith("ITEM: NUMBER OF ENTRIES"))
    lines[k + 1] = f"{int(lines[k + 1]) + 1}\n"
    lines.append(lines[-1])
    path.write_text("".join(lines))
    with pytest.raises(DumpFormatError, match="duplicate contact"):
        readers.read_pairs(path)


def test_grain_outside_walls(final):
    path = final / "walls.txt"
    lines = _lines(path)
    row = lines[2].split()  # xlo: move the wall inwards by two diameters
    row[1] = repr(float(row[1]) + 4 * 1.0)  # the synthetic grains' diameter is 1
    lines[2] = " ".join(row) + "\n"
    path.write_text("".join(lines))
    with pytest.raises(DumpFormatError, match="outside the walls"):
        dem_reference.load(final)


def test_files_from_different_steps(final):
    path = final / "walls.dump"
    lines = _lines(path)
    lines[1] = f"{int(lines[1]) + 5}\n"
    path.write_text("".join(lines))
    with pytest.raises(DumpFormatError, match="different time steps"):
        dem_reference.load(final)


def test_unknown_compute_layout(final):
    path = final / "pairs.dump"
    path.write_text(path.read_text().replace("c_pgl[", "c_other["))
    with pytest.raises(DumpFormatError, match="keyword"):
        readers.read_pairs(path)


def test_missing_file_and_incomplete_walls(final, tmp_path):
    with pytest.raises(DumpFormatError, match="not a directory"):
        dem_reference.load(tmp_path / "nothing")
    (final / "walls.dump").unlink()
    with pytest.raises(DumpFormatError, match="walls.dump"):
        dem_reference.load(final)
    (final / "walls.txt").write_text("".join(_lines(final / "walls.txt")[:4]))
    with pytest.raises(DumpFormatError, match="walls file"):
        readers.read_wall_file(final / "walls.txt")


def test_lost_grains(final):
    path = final / "atoms.dump"
    lines = _lines(path)
    k = next(i for i, ln in enumerate(lines) if ln.startswith("ITEM: NUMBER OF ATOMS"))
    lines[k + 1] = f"{int(lines[k + 1]) - 1}\n"
    path.write_text("".join(lines[:-1]))
    with pytest.raises(DumpFormatError, match="lost"):
        dem_reference.load(final)


def test_not_a_dump(tmp_path):
    path = tmp_path / "x.dump"
    path.write_text("hello\nworld\n")
    with pytest.raises(DumpFormatError, match="not a LIGGGHTS text dump"):
        readers.read_dump(path)
    path.write_text("")
    with pytest.raises(DumpFormatError, match="empty"):
        readers.read_dump(path)
