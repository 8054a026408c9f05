"""Bad input as a user meets it on the study commands: refused before any work with a message
that says what is wrong (argparse, exit status 2, no traceback)."""
import importlib
import os
import subprocess
import sys

import pytest

import dem_reference
from ensembles.errors import InvalidInputError


def assert_refused(capsys, module, argv, match):
    """Run ``studies.<module>.main(argv)``: it must exit 2 and say ``match`` on stderr."""
    with pytest.raises(SystemExit) as exc:
        importlib.import_module(f"studies.{module}").main(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and match in err, err
    return err


@pytest.mark.parametrize("n_boot", ["-3", "0", "1", "19", "many"])
def test_reproduce_refuses_a_bad_n_boot_before_any_work(tmp_path, capsys, n_boot):
    out = tmp_path / "results"
    msg = "is not an integer" if n_boot == "many" else "give an integer >= 20"
    assert_refused(capsys, "reproduce_paper", ["--out", str(out), "--n-boot", n_boot], msg)
    assert not out.exists()                                # nothing was run or written


def test_link_refuses_too_few_replicates(tmp_path, capsys):
    assert_refused(capsys, "link", ["--out", str(tmp_path), "--n-boot", "1"], "argument --n-boot: 1 is too small")
    from studies.link import analyse_link
    with pytest.raises(InvalidInputError, match="n_boot must be an int >= 20"):
        analyse_link(dem_reference.reference(55.5), n_boot=1)


def test_scan_refuses_zero_workers(tmp_path, capsys):
    assert_refused(capsys, "alpha_scan", ["--out", str(tmp_path / "scan"), "--workers", "0", "--quick"],
            "argument --workers: 0 is too small: give an integer >= 1")
    assert not (tmp_path / "scan").exists()


@pytest.mark.parametrize("module", ["volumes", "forces", "link", "cluster_fne"])
def test_a_missing_packing_folder_is_named(tmp_path, capsys, module):
    out = tmp_path / "out"
    err = assert_refused(capsys, module, ["--out", str(out), "--packing", "/nonexistent"],
                         "/nonexistent: no such directory; give a packing folder")
    assert "Traceback" not in err and not out.exists()     # refused before any work


def test_a_folder_without_the_final_dumps_is_named(tmp_path, capsys):
    (tmp_path / "run" / "final").mkdir(parents=True)
    (tmp_path / "run" / "final" / "atoms.dump.gz").write_bytes(b"")
    err = assert_refused(capsys, "volumes", ["--out", str(tmp_path), "--packing", str(tmp_path / "run")],
                  "not a finished packing, it lacks pairs.dump, walls.dump, walls.txt, (or, periodic: box.txt)")
    assert "atoms.dump," not in err


def test_a_periodic_packing_folder_is_accepted(tmp_path):
    """A periodic box has box.txt in place of the walls' files (the shipped periodic packings)."""
    from studies.args import packing_folder
    folder = dem_reference.reference(55.5, grains=10000, boundary="periodic")
    assert packing_folder(str(folder)) == str(folder)
    (tmp_path / "atoms.dump").write_text("")
    (tmp_path / "pairs.dump").write_text("")
    (tmp_path / "box.txt").write_text("")
    assert packing_folder(str(tmp_path)) == str(tmp_path)


def test_min_count_and_entropy_inputs(tmp_path, capsys):
    out = tmp_path / "out"
    err = assert_refused(capsys, "forces", ["--out", str(out), "--min-count", "2"],
                         "give an integer >= 3")
    assert "--min-count" in err and not out.exists()
    err = assert_refused(capsys, "entropy", ["--volumes", "missing.json", "--forces", "f",
                                             "--link", "l"], "missing.json: no such file")
    assert "--volumes" in err
    other = tmp_path / "other.json"
    other.write_text('{"rows": []}')
    err = assert_refused(capsys, "entropy", ["--out", str(out), "--volumes", str(other),
                                             "--forces", str(other), "--link", str(other)],
                         "not a study record (no 'packings')")
    assert str(other) in err and not out.exists()


def test_python_m_study_with_a_missing_packing_exits_2_without_traceback(tmp_path):
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    run = subprocess.run([sys.executable, "-m", "studies.volumes", "--out", str(tmp_path),
                          "--packing", "/nonexistent"], capture_output=True, text=True, env=env, timeout=120)
    assert run.returncode == 2 and "Traceback" not in run.stderr
    assert "error: argument --packing: /nonexistent: no such directory" in run.stderr
