"""The alpha^-1 scan: resumable, and the same results serially, on a pool and on dask."""
import pytest

from studies.alpha_scan import make_tasks, run_task, summarise
from studies.farm import load_results, run_tasks

FIELDS = ("k_hat", "k_err", "alpha_mean_p", "dof", "method")


def tiny():
    return make_tasks(z_values=(4, 6), mus=(0.0, 0.5), caps=(None, 1.0), alpha_inv=(0.1, 10.0),
                      geometries=1, samples=2000)


def strip(results):
    return [(r["task"]["key"],) + tuple(r[f] for f in FIELDS) for r in results]


def test_resumed_scan_equals_uninterrupted(tmp_path):
    tasks = tiny()
    full = run_tasks(run_task, tasks, tmp_path / "a", progress=False)
    run_tasks(run_task, tasks[:5], tmp_path / "b", progress=False)          # "killed" after 5
    assert len(load_results(tmp_path / "b", tasks)) == 5
    resumed = run_tasks(run_task, tasks, tmp_path / "b", progress=False)
    assert strip(resumed) == strip(full)
    summarise(full, tmp_path / "a")
    assert (tmp_path / "a" / "summary.csv").read_text().count("\n") == len(tasks) + 1
    assert (tmp_path / "a" / "alpha_scan.png").stat().st_size > 0


def test_pool_and_dask_equal_serial(tmp_path):
    pytest.importorskip("dask.distributed")
    tasks = tiny()[:8]
    serial = run_tasks(run_task, tasks, tmp_path / "s", progress=False)
    pool = run_tasks(run_task, tasks, tmp_path / "p", workers=2, progress=False)
    dask = run_tasks(run_task, tasks, tmp_path / "d", workers=2, scheduler="local", progress=False)
    assert strip(serial) == strip(pool) == strip(dask)


def test_capped_k_leaves_dof_at_large_angoricity(tmp_path):
    """With f_max = 1 (the rounded chain moves p with the forces), k-hat/dof departs from 1 at
    alpha^-1 = 10 but not at 1e-3. (Without a cap p is drawn from Gamma(dof): not tested.)"""
    tasks = make_tasks(z_values=(6,), mus=(0.0,), caps=(1.0,), alpha_inv=(1e-3, 10.0),
                       geometries=1, samples=20000)
    res = {(r["task"]["f_max"], r["task"]["alpha_inv"]): r for r in run_tasks(run_task, tasks, tmp_path, progress=False)}
    assert len(res) == 2
    for key, r in res.items():
        assert r["method"] == "rounded"
        dev = abs(r["k_hat"] - r["dof"]) / r["k_err"]
        if key == (1.0, 10.0):
            assert dev > 10
        else:
            assert dev < 5


def test_cluster_scan_stress_boundary_pins_total_pressure(tmp_path):
    """Clusters of every shipped packing: fixed boundary stress pins the total pressure whatever
    alpha (virial; a chain off the affine set breaks it). Free boundaries draw the total p from
    Gamma(dof) apart from the slice, so their k(total p) is not tested here."""
    import csv

    from studies.alpha_scan import main
    assert main(["--clusters", "--quick", "--out", str(tmp_path), "--workers", "1",
                 "--samples", "2000"]) == 0
    import dem_reference
    rows = list(csv.DictReader(open(tmp_path / "cluster_summary.csv")))
    folders = sorted({r["folder"] for r in rows})
    assert len(folders) == len(dem_reference.available())          # every shipped packing
    for folder in folders:
        mine = [r for r in rows if r["folder"] == folder]
        free = [r for r in mine if r["boundary"] == "free"]
        stress = sorted((r for r in mine if r["boundary"] == "stress"), key=lambda r: float(r["factor"]))
        assert len(free) == 3 and len(stress) == 3
        for r in stress:                     # total p pinned by the boundary stress (virial):
            assert float(r["k_total_over_dof"]) > 1e4      # relative spread < 1e-2 / sqrt(dof)
    assert (tmp_path / "cluster_scan.png").stat().st_size > 0
