"""A small resumable task farm: one JSON file per task, written atomically.

Tasks are dicts with a unique ``key``; ``fn(task) -> dict`` computes one result. A task whose file
exists is not run again, so an interrupted scan resumes where it stopped. Runs serially, on a
local process pool, or on a dask.distributed cluster (``scheduler`` = an address, or "local" for
a LocalCluster). Each task carries its own seed, so results do not depend on where they ran.
"""
from __future__ import annotations

import json
import os
from concurrent.futures import ProcessPoolExecutor, as_completed

from tqdm.auto import tqdm

from ensembles.provenance import write_json_atomic


def task_path(outdir, key: str) -> str:
    return os.path.join(outdir, "tasks", f"{key}.json")


def load_results(outdir, tasks) -> list[dict]:
    """Results of the tasks that are done, in task order."""
    out = []
    for t in tasks:
        p = task_path(outdir, t["key"])
        if os.path.exists(p):
            with open(p) as fh:
                out.append(json.load(fh))
    return out


def _run_one(fn, task, outdir):
    result = {"task": task, **fn(task)}
    write_json_atomic(task_path(outdir, task["key"]), result)
    return task["key"]


def run_tasks(fn, tasks, outdir, *, workers: int = 1, scheduler: str | None = None,
              progress: bool = True) -> list[dict]:
    """Run the tasks not done yet; return all results (done before or now) in task order."""
    keys = [t["key"] for t in tasks]
    if len(set(keys)) != len(keys):
        raise ValueError("task keys must be unique")
    todo = [t for t in tasks if not os.path.exists(task_path(outdir, t["key"]))]
    bar = tqdm(total=len(tasks), initial=len(tasks) - len(todo), disable=not progress, unit="task")
    if scheduler is not None:
        from dask.distributed import Client, LocalCluster, as_completed as dask_completed
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True) \
            if scheduler == "local" else None
        with Client(cluster if cluster is not None else scheduler) as client:
            futures = [client.submit(_run_one, fn, t, outdir, pure=False) for t in todo]
            for fut in dask_completed(futures):
                fut.result()
                bar.update(1)
        if cluster is not None:
            cluster.close()
    elif workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for fut in as_completed([pool.submit(_run_one, fn, t, outdir) for t in todo]):
                fut.result()
                bar.update(1)
    else:
        for t in todo:
            _run_one(fn, t, outdir)
            bar.update(1)
    bar.close()
    return load_results(outdir, tasks)
