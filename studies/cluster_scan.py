"""alpha^-1 scan of clusters cut from a shipped packing (``granular-ensembles scan --clusters``).

One task per (alpha^-1, boundary, seed) on the cluster of the packing's central grain plus
``shells`` contact shells; alpha^-1 in multiples of the DEM's own (global k-gamma fit of the
interior pressures). Per task: k-hat/dof of the total pressure (exactly 1 for free boundaries),
the mean over the inner grains of each grain's k-hat, and alpha <p> of the inner grains. With free
boundaries the ensemble is scale invariant (per-grain k-hat flat in alpha^-1); with the boundary
stress fixed to the DEM's, the scale is set by the boundary and alpha^-1 shapes the networks.
"""
from __future__ import annotations

import math
import os
import zlib

import numpy as np

from ensembles.forces import Cluster
from ensembles.forces.contact_network import select_shells
from ensembles.stats import ess, fit_moments

from . import data
from .cluster_fne import centre_grain


def make_tasks(folder, boundaries=("free", "stress"), factors=tuple(np.logspace(-2, 2, 5)),
               shells=2, samples=4000, seeds=1):
    tasks = []
    for b in boundaries:
        for f in factors:
            for s in range(seeds):
                key = f"cluster_P{os.path.basename(str(folder))}_sh{shells}_{b}_x{f:.3e}_s{s}"
                tasks.append({"key": key, "folder": str(folder), "boundary": b, "factor": float(f),
                              "shells": shells, "samples": samples, "seed": zlib.crc32(key.encode())})
    return tasks


def run_task(task: dict) -> dict:
    pk, table = data.analysed(task["folder"])
    alpha_dem_inv = fit_moments(table.select(interior=True, rattler=False).pressure, 0.0).theta
    alpha = 1.0 / (task["factor"] * alpha_dem_inv)
    ids = select_shells(pk, centre_grain(pk, table), task["shells"])
    cl = Cluster.from_packing(pk, grains=ids, mu=pk.mu,
                              boundary=task["boundary"])
    s = cl.sample(alpha, task["samples"], seed=task["seed"], chains=2)
    inner = np.ones(cl.n_grains, bool)
    inner[cl.contacts.a[cl.contacts.boundary]] = False
    gp = s.grain_pressure[:, inner]
    k_grain = [m_ * m_ / v for m_, v in zip(gp.mean(axis=0), gp.var(axis=0, ddof=1))]
    ess_p = float(ess(s.per_chain(s.pressure))) if np.std(s.pressure) > 0 else float(s.n)
    fit = fit_moments(s.pressure)
    return {"grains": cl.n_grains, "inner": int(inner.sum()), "dof": cl.dof, "method": s.method,
            "alpha": alpha, "alpha_dem_inv": alpha_dem_inv,
            "k_total_over_dof": fit.k / cl.dof,
            "k_total_err": fit.k_err * math.sqrt(s.n / max(ess_p, 1.0)) / cl.dof,
            "k_grain_mean": float(np.mean(k_grain)), "k_grain_median": float(np.median(k_grain)),
            "alpha_mean_p_inner": float(alpha * gp.mean()),
            "ess_worst_inner": float(min(ess(s.per_chain(gp[:, j])) for j in range(gp.shape[1]))),
            "seconds": s.seconds, "setup_seconds": s.setup_seconds}


def summarise(results, outdir):
    """cluster_summary.csv and a figure of per-grain k-hat and alpha <p> against alpha^-1."""
    import csv
    cols = ["folder", "boundary", "factor", "grains", "inner", "dof", "k_total_over_dof", "k_total_err",
            "k_grain_mean", "k_grain_median", "alpha_mean_p_inner", "ess_worst_inner", "seconds"]
    path = os.path.join(outdir, "cluster_summary.csv")
    with open(path + ".tmp", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for r in results:
            row = {**r["task"], **r}
            w.writerow([row[c] for c in cols])
    os.replace(path + ".tmp", path)
    from . import plots
    fig, (ax, bx) = plots.figure(2, (10, 4))
    folders = sorted({r["task"]["folder"] for r in results})
    for folder in folders:
        name = os.path.basename(folder)
        for b, fmt in (("free", "o-"), ("stress", "s-")):
            rows = sorted((r for r in results if r["task"]["boundary"] == b and r["task"]["folder"] == folder),
                          key=lambda r: r["task"]["factor"])
            if rows:
                x = [r["task"]["factor"] for r in rows]
                ax.plot(x, [r["k_grain_mean"] for r in rows], fmt, label=f"{name} {b}: mean per-grain k")
                ax.plot(x, [r["k_total_over_dof"] for r in rows], fmt.replace("-", ":"),
                        label=f"{name} {b}: k(total p)/dof")
                bx.plot(x, [r["alpha_mean_p_inner"] for r in rows], fmt, label=f"{name} {b}")
    for a in (ax, bx):
        a.set_xscale("log")
        a.set_xlabel(r"$\alpha^{-1}$ / DEM $\alpha^{-1}$")
        a.legend(fontsize=5, ncol=2)
    ax.set_yscale("log")
    bx.set_ylabel(r"$\alpha \langle p \rangle$ (inner grains)")
    plots.save(fig, os.path.join(outdir, "cluster_scan"))
