"""dem_reference.slim: shipped dumps keep only the columns the analysis reads, and read the same."""
import gzip
import json
import shutil

import numpy as np
import pytest

import dem_reference
from dem_reference import slim
from dem_reference.dumps import header_names
from dem_reference.errors import DumpFormatError
from dem_reference.export import write_final
from dem_reference.layouts import builtin_layouts
from dem_reference.synthetic import synthetic_packing

N = 120


@pytest.fixture
def final(tmp_path):
    """A synthetic packing written as our deck writes a final state (21 contact columns)."""
    pk = synthetic_packing(N, 0.5, seed=3)
    pk.meta["step"] = 1000
    rng = np.random.default_rng(0)
    pk.meta["atom_force"] = rng.normal(size=(N, 3)) * 1e-7
    pk.meta["atom_velocity"] = rng.normal(size=(N, 3)) * 1e-6
    out = tmp_path / "final"
    write_final(out, pk, status="converged", pressure=55.5)
    (out / "run.json").write_text(json.dumps({"parameters": {"N": str(N), "mu_wall": "0.0"}}))
    return out


def test_slim_folder_reads_the_same(final, tmp_path):
    whole = tmp_path / "whole"
    shutil.copytree(final, whole)
    done = slim.slim_folder(final)
    assert done["pairs.dump"][:2] == (21, 11)
    assert "atoms.dump" not in done          # its 12 columns are all read: left as it is
    lay = builtin_layouts()
    assert header_names(final / "pairs.dump.gz", lay) == list(slim.SHIPPED_COLUMNS["pairs.dump"])
    assert not (final / "pairs.dump").exists()
    a, b = dem_reference.load(whole), dem_reference.load(final)
    for k in ("ids", "positions", "radii", "pairs", "force_normal", "contact_point", "wall_force"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    scale = np.abs(a.force).max()
    np.testing.assert_allclose(b.force, a.force, rtol=0, atol=1e-12 * scale)       # fn + ft
    np.testing.assert_allclose(b.force_tangential, a.force_tangential, rtol=0, atol=1e-12 * scale)
    np.testing.assert_array_equal(a.meta["atom_velocity"], b.meta["atom_velocity"])
    assert slim.slim_folder(final) == {}                 # already slim: left as it is


def test_contact_dump_without_split_keeps_total_force(final, tmp_path):
    lay = builtin_layouts()
    names = header_names(final / "pairs.dump", lay)
    kept = slim.shipped_columns("pairs.dump", [n for n in names if not n.startswith("ft")])
    assert kept[:2] == ["id1", "id2"] and {"fx", "fy", "fz"} <= set(kept)
    assert "x1" not in kept and "periodic" not in kept


def test_truncated_dump_is_refused_and_leaves_nothing(final, tmp_path):
    path = final / "pairs.dump"
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:-3]) + "\n")
    dst = tmp_path / "pairs.dump.gz"
    with pytest.raises(DumpFormatError, match="truncated"):
        slim.slim_dump(path, dst, "pairs.dump")
    assert not dst.exists() and not (tmp_path / "pairs.dump.gz.part").exists()


def test_short_row_is_refused(final, tmp_path):
    path = final / "pairs.dump"
    lines = path.read_text().splitlines()
    lines[12] = " ".join(lines[12].split()[:5])
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(DumpFormatError, match="line 13: 5 values, the header has 21"):
        slim.slim_dump(path, tmp_path / "p.gz", "pairs.dump")


def test_cli_reports_columns_and_sizes(final, capsys):
    assert slim.main([str(final)]) == 0
    out = capsys.readouterr().out
    assert "pairs.dump: 21 -> 11 columns" in out
    with gzip.open(final / "pairs.dump.gz", "rt") as fh:
        head = [next(fh) for _ in range(10)]
    assert head[0].startswith("ITEM: TIMESTEP") and head[8].split()[2:5] == ["id1", "id2", "fnx"]
    assert len(head[9].split()) == 11
