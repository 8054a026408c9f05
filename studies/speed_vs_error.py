"""Speed against error of the single-grain samplers, against exact theory.

    python -m studies.speed_vs_error --out results/speed_vs_error [--repeats 8]

For a frictionless grain (z = 8, typical and near-degenerate) the exact answers are known: k = dof
for the pressure, and E[f_1/p] = the first coordinate of the slice polytope's centroid, computed
exactly from its triangulation (sum of simplex centroids weighted by volume). For each sampler
variant and sample budget, ``repeats`` independent runs give the root-mean-square error of k-hat
(relative to dof) and of the estimate of E[f_1/p], against the mean CPU time of a run (set-up
included). Table (CSV, Markdown) and figure (PNG, PDF).
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np

from ensembles.forces import SingleGrain, near_degenerate_grain, random_grain
from ensembles.forces.samplers.exact import triangulation
from ensembles.provenance import provenance, write_json_atomic

VARIANTS = ("exact", "factorised", "rounded", "plain")
BUDGETS = (1000, 3000, 10000, 30000, 100000)


def exact_centroid(grain: SingleGrain) -> np.ndarray:
    """Centroid of the frictionless slice from its triangulation (exact up to round-off)."""
    tri = triangulation(grain)
    corners = tri.vertices[tri.simplices]                 # (simplices, q+1, z)
    return np.einsum("s,sz->z", tri.weights, corners.mean(axis=1))


def measure(grain, centroid, variant, n, repeats):
    t_k, t_u, secs = [], [], []
    for r in range(repeats):
        g = SingleGrain(grain.normals)                    # fresh grain: set-up counted
        t0 = time.process_time()
        s = g.sample(1.0, n, seed=1000 * r + n, method=variant)
        secs.append(time.process_time() - t0)
        p = s.pressure
        t_k.append(p.mean() ** 2 / p.var(ddof=1) / g.dof - 1.0)
        t_u.append(s.ratios[:, 0].mean() - centroid[0])
    return {"variant": variant, "n": n, "cpu_s": float(np.mean(secs)),
            "rms_k_rel": float(np.sqrt(np.mean(np.square(t_k)))),
            "rms_u1": float(np.sqrt(np.mean(np.square(t_u)))), "repeats": repeats}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="granular-ensembles speed-vs-error", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/speed_vs_error", help="output folder (default: %(default)s)")
    ap.add_argument("--repeats", type=int, default=8,
                    help="independent runs per (grain, variant, budget) (default: %(default)s)")
    ap.add_argument("--budgets", type=int, nargs="+", default=list(BUDGETS),
                    help="samples per run (default: %(default)s)")
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    grains = {"z=8 typical": random_grain(8, 3, rng=np.random.default_rng(7)),
              "z=8 t*z=1e-4": near_degenerate_grain(8, 3, 1e-4, rng=np.random.default_rng(7))}
    SingleGrain(grains["z=8 typical"]).sample(1.0, 1000, seed=0, method="rounded")   # numba load
    rows = []
    for name, normals in grains.items():
        g = SingleGrain(normals)
        centroid = exact_centroid(g)
        for variant in VARIANTS:
            for n in args.budgets:
                row = {"grain": name, "dof": g.dof, **measure(g, centroid, variant, n, args.repeats)}
                rows.append(row)
                print(f"{name:14s} {variant:10s} n={n:6d} cpu {row['cpu_s']:.4f} s  "
                      f"rms(k/dof-1) {row['rms_k_rel']:.2e}  rms(u1) {row['rms_u1']:.2e}", flush=True)
    write_json_atomic(os.path.join(args.out, "speed_vs_error.json"),
                      {"rows": rows, "provenance": provenance(**vars(args))})
    with open(os.path.join(args.out, "speed_vs_error.md"), "w") as fh:
        fh.write("| grain | variant | n | CPU s | rms(k-hat/dof - 1) | rms(E[f_1/p] error) |\n")
        fh.write("|---|---|---|---|---|---|\n")
        for r in rows:
            fh.write(f"| {r['grain']} | {r['variant']} | {r['n']} | {r['cpu_s']:.4f} | "
                     f"{r['rms_k_rel']:.2e} | {r['rms_u1']:.2e} |\n")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 2, figsize=(10, 8), sharex=True)
    for col, name in enumerate(grains):
        for variant in VARIANTS:
            rr = [r for r in rows if r["grain"] == name and r["variant"] == variant]
            t = [r["cpu_s"] for r in rr]
            axes[0, col].loglog(t, [r["rms_k_rel"] for r in rr], "o-", label=variant)
            axes[1, col].loglog(t, [r["rms_u1"] for r in rr], "o-", label=variant)
        axes[0, col].set_title(name)
        axes[1, col].set_xlabel("CPU seconds per run (set-up included)")
    axes[0, 0].set_ylabel("rms(k-hat / dof - 1)")
    axes[1, 0].set_ylabel("rms error of E[f_1/p]")
    axes[0, 0].legend()
    fig.tight_layout()
    for ext in ("png", "pdf"):
        fig.savefig(os.path.join(args.out, f"speed_vs_error.{ext}"), dpi=120)
    print(f"wrote {args.out}/speed_vs_error.{{json,md,png,pdf}}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
