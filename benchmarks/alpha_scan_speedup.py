"""Speed-up of the alpha^-1 scan on 2 workers (process pool and dask LocalCluster) over serial.

    python benchmarks/alpha_scan_speedup.py [--workers 2] [--samples 20000] [--json OUT]

One script, one machine, side by side: the same task grid (z = 4..12, mu = 0 and 0.5, with and
without a cap, 5 alphas, 1 geometry) run serially, on a process pool and on a dask LocalCluster,
each into a fresh folder (the LocalCluster is started first and its start timed apart); the numba cache is warmed first so no run pays compilation (workers
load the cached kernels). Checks that the three give identical results, and prints wall times
and speed-ups. Goal (issue): >= 1.8x on 2 workers. Read ratios, not absolute times, and run it on
an otherwise idle machine (other jobs take the second core).
"""
from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

from ensembles.provenance import provenance, write_json_atomic
from studies.alpha_scan import make_tasks, run_task
from studies.farm import run_tasks


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--samples", type=int, default=20000)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    tasks = make_tasks(z_values=(4, 6, 8, 10, 12), geometries=1, samples=args.samples)
    for t in tasks[:: max(1, len(tasks) // 8)]:     # warm the numba cache (and the OS file cache)
        run_task(dict(t, samples=200))
    times, results = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        from dask.distributed import LocalCluster
        t0 = time.perf_counter()
        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True)
        times["dask_start"] = time.perf_counter() - t0
        for name, kw in (("serial", {"workers": 1}), ("pool", {"workers": args.workers}),
                         ("dask", {"workers": args.workers, "scheduler": cluster.scheduler_address})):
            out = os.path.join(tmp, name)
            t0 = time.perf_counter()
            res = run_tasks(run_task, tasks, out, progress=False, **kw)
            times[name] = time.perf_counter() - t0
            strip = lambda r: {k: v for k, v in r.items() if not k.endswith("seconds")}  # noqa: E731
            results[name] = json.dumps([strip(r) for r in res], sort_keys=True)
            print(f"{name}: {len(tasks)} tasks in {times[name]:.1f} s", flush=True)
    cluster.close()
    same = results["serial"] == results["pool"] == results["dask"]
    report = {"tasks": len(tasks), "workers": args.workers, "seconds": times,
              "speedup_pool": times["serial"] / times["pool"],
              "speedup_dask": times["serial"] / times["dask"],
              "speedup_dask_with_start": times["serial"] / (times["dask"] + times["dask_start"]),
              "identical_results": same,
              "cpus": os.cpu_count()}
    print(f"speed-up on {args.workers} workers: pool {report['speedup_pool']:.2f}x, "
          f"dask {report['speedup_dask']:.2f}x ({report['speedup_dask_with_start']:.2f}x counting the "
          f"{times['dask_start']:.1f} s LocalCluster start); identical results: {same}")
    if args.json:
        write_json_atomic(args.json, {**report, "provenance": provenance(**vars(args))})
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
