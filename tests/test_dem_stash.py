"""dem_reference.stash: carry unfinished runs through the repository and ship finished ones."""
import gzip
import json

from dem_reference import stash
from dem_reference.dumps import header_names
from dem_reference.export import write_final
from dem_reference.layouts import builtin_layouts
from dem_reference.synthetic import synthetic_packing


def fake_run(root, name, status, step=None):
    run = root / name
    for sub in ("final", "logs", "restart", "stl"):
        (run / sub).mkdir(parents=True)
    (run / "run.json").write_text(json.dumps({"status": status}))
    (run / "compress.in").write_text("# deck\n")
    (run / "logs" / "log.001.lammps").write_text("\n".join(f"line {i}" for i in range(200)))
    if status == "converged":   # real dumps (shipped slim), the other files as text
        write_final(run / "final", synthetic_packing(40, 0.5, seed=2))
        for name_ in stash.FINAL:
            if name_ not in stash.SHIPPED_COLUMNS:
                (run / "final" / name_).write_text(f"{name_} contents\n")
    if step is not None:
        (run / "restart" / f"ckpt.{step}.restart").write_bytes(b"restart bytes")
    return run


def test_ship_copies_converged_runs_only_and_once(tmp_path):
    runs, packings = tmp_path / "runs", tmp_path / "packings"
    fake_run(runs, "P13.9", "converged")
    fake_run(runs, "P27.8", "running", step=1000)
    assert stash.ship(runs, packings) == ["P13.9"]
    dst = packings / "P13.9"
    for name in stash.FINAL:
        if name not in stash.SHIPPED_COLUMNS:
            assert gzip.open(dst / f"{name}.gz").read().decode() == f"{name} contents\n"
    names = header_names(dst / "pairs.dump.gz", builtin_layouts())
    assert names == list(stash.SHIPPED_COLUMNS["pairs.dump"])      # 21 columns -> 11
    excerpt = (dst / "log_excerpt.txt").read_text().splitlines()
    assert excerpt[0] == "line 0" and excerpt[30] == "..." and excerpt[-1] == "line 199"
    assert stash.ship(runs, packings) == []            # already shipped


def test_ship_takes_gated_runs_and_periodic_files(tmp_path):
    runs, packings = tmp_path / "runs", tmp_path / "packings"
    run = fake_run(runs, "P55.5", "converged")
    (run / "final" / "walls.txt").unlink()
    (run / "final" / "walls.dump").unlink()
    (run / "compress.in").rename(run / "compress_periodic.in")
    (run / "run.json").write_text(json.dumps({"status": "converged_gates_failed: q_over_p",
                                              "deck_status": "converged"}))
    other = fake_run(runs, "P27.8", "converged")
    (other / "run.json").write_text(json.dumps({"status": "max_time", "deck_status": "max_time"}))
    assert stash.ship(runs, packings) == ["P55.5"]          # deck converged; max_time is not
    dst = packings / "P55.5"
    assert gzip.open(dst / "box.txt.gz").read().decode() == "box.txt contents\n"
    assert (dst / "compress_periodic.in").exists() and not (dst / "walls.txt.gz").exists()


def test_save_then_restore_round_trip(tmp_path, monkeypatch):
    runs, repo, back = tmp_path / "runs", tmp_path / "repo", tmp_path / "back"
    fake_run(runs, "P27.8", "running", step=1000)
    assert stash.save(runs, repo) == ["P27.8"]
    assert stash.restore(back, repo) == ["P27.8"]
    assert (back / "P27.8" / "restart" / "ckpt.1000.restart").read_bytes() == b"restart bytes"
    stashed = sorted(repo.rglob("*.gz"))
    before = [f.read_bytes() for f in stashed]
    monkeypatch.setattr(gzip.time, "time", lambda: 1.0e9)   # a later save, same contents:
    assert stash.save(runs, repo) == ["P27.8"]        # the same bytes (no time in the header)
    assert [f.read_bytes() for f in stashed] == before



def test_a_restored_run_ships_the_head_of_its_first_log(tmp_path):
    """A run stashed, restored elsewhere (its logs stay behind) and resumed there ships the head
    of its first invocation's log, not of the resumed one's."""
    runs, repo, back, packings = (tmp_path / d for d in ("runs", "repo", "back", "packings"))
    fake_run(runs, "P55.5", "running", step=1000)
    stash.save(runs, repo)
    assert (repo / "P55.5" / stash.LOG_HEAD).read_text().splitlines() == [f"line {i}" for i in range(30)]
    stash.restore(back, repo)
    run = back / "P55.5"
    assert not list((run / "logs").glob("log.*"))
    (run / "logs" / "log.002.lammps").write_text("\n".join(f"resumed {i}" for i in range(100)))
    stash.save(back, repo)                      # a second stash keeps the first log's head
    assert (repo / "P55.5" / stash.LOG_HEAD).read_text().startswith("line 0\n")
    write_final(run / "final", synthetic_packing(40, 0.5, seed=2))
    (run / "run.json").write_text(json.dumps({"status": "converged"}))
    assert stash.ship(back, packings) == ["P55.5"]
    excerpt = (packings / "P55.5" / "log_excerpt.txt").read_text().splitlines()
    assert excerpt[:2] == ["line 0", "line 1"] and excerpt[30] == "..." and excerpt[-1] == "resumed 99"
    assert not (packings / "P55.5" / stash.LOG_HEAD).exists()


def test_shipped_run_records_hold_no_machine_paths():
    """run.json of the shipped packings: paths relative to the run directory, executables by name."""
    import re
    from pathlib import Path
    records = sorted((Path(stash.__file__).parent / "packings").glob("*/run.json"))
    assert records
    for path in records:
        text = path.read_text()
        assert not re.search(r'(^|[\s"=])/(work|usr|tmp|root|home)/', text), path
        rec = json.loads(text)
        assert rec["parameters"]["out"] == "." and rec["deck"]["path"] == "compress.in"
        assert all(not i["log"].startswith("/") for i in rec["invocations"])
        if rec.get("source"):
            assert rec["source"]["run"] == "../P55.5"


def test_atomic_json_has_a_plain_files_mode(tmp_path):
    """run.json and the summaries are readable as any file the user writes (not mkstemp's 0600)."""
    import os
    from dem_reference.provenance import write_json_atomic
    path = tmp_path / "run.json"
    write_json_atomic(path, {"a": 1})
    umask = os.umask(0)
    os.umask(umask)
    assert (path.stat().st_mode & 0o777) == (0o666 & ~umask)
    assert json.loads(path.read_text()) == {"a": 1}
