"""alpha^-1 scan of single grains: k-hat/dof and alpha <p> against the angoricity.

    granular-ensembles scan --out results/alpha_scan [--workers 2] [--scheduler ADDRESS|local]
    granular-ensembles scan --clusters [--shells 2] ...      (clusters: studies.cluster_scan)

One task per (alpha^-1, geometry, seed): random steric grains with z = 4..12 in 3D, frictionless
and frictional (mu = 0.5), with and without a force cap f_max = 1. Without a cap the ensemble is
scale invariant, so k = dof at every alpha^-1; with a cap k leaves the dof count once alpha^-1 is
no longer small against f_max (the regime of the Cardenas-Barrantes single-grain study).
Each task writes its own JSON atomically: an interrupted scan resumes where it stopped, and the
same seeds give the same results serially, on a process pool or on dask.distributed.
"""
from __future__ import annotations

import argparse
import csv
import math
import os
import zlib

import numpy as np

from ensembles.forces import SingleGrain, random_grain
from ensembles.provenance import provenance, write_json_atomic
from ensembles.stats import fit_moments

from .args import at_least
from .farm import run_tasks


def make_tasks(z_values=(4, 6, 8, 10, 12), mus=(0.0, 0.5), caps=(None, 1.0),
               alpha_inv=tuple(np.logspace(-3, 1, 5)), geometries=3, samples=20000, d=3):
    tasks = []
    for z in z_values:
        for mu in mus:
            for cap in caps:
                for g in range(geometries):
                    for a in alpha_inv:
                        key = f"z{z}_d{d}_mu{mu:g}_cap{cap}_g{g}_ainv{a:.3e}"
                        tasks.append({"key": key, "z": z, "d": d, "mu": mu, "f_max": cap,
                                      "geometry_seed": 1000 * z + g, "alpha_inv": float(a),
                                      "seed": zlib.crc32(key.encode()), "samples": samples})
    return tasks


def run_task(task: dict) -> dict:
    """Sample one grain at one angoricity; return k-hat, alpha <p> with errors and timings."""
    normals = random_grain(task["z"], task["d"], mu=task["mu"],
                           rng=np.random.default_rng(task["geometry_seed"]))
    grain = SingleGrain(normals, mu=task["mu"], f_max=task["f_max"])
    alpha = 1.0 / task["alpha_inv"]
    s = grain.sample(alpha, task["samples"], seed=task["seed"], chains=2)
    fit = fit_moments(s.pressure)
    inflate = math.sqrt(s.n / max(s.ess["pressure"], 1.0))
    ap = alpha * s.pressure
    return {"dof": grain.dof, "method": s.method, "k_hat": fit.k, "k_err": fit.k_err * inflate,
            "alpha_mean_p": float(ap.mean()),
            "alpha_mean_p_err": float(ap.std(ddof=1) / math.sqrt(max(s.ess["pressure"], 1.0))),
            "ess_pressure": s.ess["pressure"], "ess_f1_over_p": s.ess["f1_over_p"],
            "seconds": s.seconds, "setup_seconds": s.setup_seconds}


def summarise(results, outdir):
    """summary.csv (one row per task) and a figure of k-hat/dof against alpha^-1 / f_max."""
    cols = ["z", "mu", "f_max", "geometry_seed", "alpha_inv", "dof", "method", "k_hat", "k_err",
            "alpha_mean_p", "alpha_mean_p_err", "ess_pressure", "seconds"]
    path = os.path.join(outdir, "summary.csv")
    tmp = path + ".tmp"
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in results:
            row = {**r["task"], **r}
            w.writerow([row[c] for c in cols])
    os.replace(tmp, path)
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ax, mu in zip(axes, (0.0, 0.5)):
        for cap, style in ((None, "o--"), (1.0, "s-")):
            zs = sorted({r["task"]["z"] for r in results})
            for z in zs:
                rows = [r for r in results if r["task"]["z"] == z and r["task"]["mu"] == mu
                        and r["task"]["f_max"] == cap]
                if not rows:
                    continue
                a = np.array(sorted({r["task"]["alpha_inv"] for r in rows}))
                k = [np.mean([r["k_hat"] / r["dof"] for r in rows if r["task"]["alpha_inv"] == x]) for x in a]
                ax.plot(a, k, style, label=f"z={z}{'' if cap is None else ', capped'}", ms=4)
        ax.set_xscale("log")
        ax.set_xlabel(r"$\alpha^{-1} / f_{max}$ (cap) or $\alpha^{-1}$ (no cap)")
        ax.set_title(f"mu = {mu:g}")
    axes[0].set_ylabel(r"$\hat k$ / dof")
    axes[1].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    for ext in ("png", "pdf"):
        fig.savefig(os.path.join(outdir, f"alpha_scan.{ext}"), dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="granular-ensembles scan", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/alpha_scan", help="output folder (default: %(default)s)")
    ap.add_argument("--workers", type=at_least(1, "worker processes"), default=os.cpu_count() or 1,
                    help="local worker processes (default: the CPU count, here %(default)s)")
    ap.add_argument("--scheduler", default=None,
                    help="dask.distributed scheduler address, or 'local' for a LocalCluster "
                         "(default: none, a local process pool)")
    ap.add_argument("--samples", type=at_least(1), default=20000, help="samples per task (default: %(default)s)")
    ap.add_argument("--quick", action="store_true",
                    help="a small grid (z = 4, 8; 3 alphas) (default: off, the full grid)")
    ap.add_argument("--clusters", action="store_true",
                    help="scan clusters of the shipped packings instead (studies.cluster_scan) (default: off)")
    ap.add_argument("--shells", type=at_least(1, "contact shells"), default=2,
                    help="cluster size in contact shells (--clusters) (default: %(default)s)")
    args = ap.parse_args(argv)
    if args.clusters:
        from . import cluster_scan, data
        tasks = [t for f in data.folders(None) for t in cluster_scan.make_tasks(
            f, shells=args.shells, samples=args.samples,
            factors=(0.1, 1.0, 10.0) if args.quick else tuple(np.logspace(-2, 2, 5)))]
        os.makedirs(args.out, exist_ok=True)
        write_json_atomic(os.path.join(args.out, "scan.json"),
                          {"n_tasks": len(tasks), "provenance": provenance(**vars(args))})
        results = run_tasks(cluster_scan.run_task, tasks, args.out, workers=args.workers,
                            scheduler=args.scheduler)
        cluster_scan.summarise(results, args.out)
        print(f"{len(results)} cluster tasks; summary in {args.out}/cluster_summary.csv, figure cluster_scan.png")
        return 0
    if args.quick:
        tasks = make_tasks(z_values=(4, 8), alpha_inv=(1e-2, 1e-1, 1.0), geometries=1, samples=args.samples)
    else:
        tasks = make_tasks(samples=args.samples)
    os.makedirs(args.out, exist_ok=True)
    write_json_atomic(os.path.join(args.out, "scan.json"),
                      {"n_tasks": len(tasks), "provenance": provenance(**vars(args))})
    results = run_tasks(run_task, tasks, args.out, workers=args.workers, scheduler=args.scheduler)
    summarise(results, args.out)
    print(f"{len(results)} tasks; summary in {args.out}/summary.csv, figure alpha_scan.png")
    return 0
