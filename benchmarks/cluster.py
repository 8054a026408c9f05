"""Cluster FNE performance: dof, set-up, ESS/s of per-grain pressures, memory, against size.

    python benchmarks/cluster.py --packing DIR [--sizes 10 100 1000 interior] [--samples 2000]
                                 [--mu 0.5] [--methods local rounded sparse rhmc] [--global-moves 8]
                                 [--rhmc-samples 200] [--billiard-samples 400]
                                 [--burn rhmc:10 billiard:40]
    python benchmarks/cluster.py --synthetic 5000 ...      (a synthetic packing, geometry only)

Clusters are contact shells around the grain nearest the packing's centre, grown until they
reach each target size; ``interior`` is every interior non-rattler grain (dem_reference.analyse).
Method ``sparse`` is the local sampler on a cluster built with basis='sparse' (no dense
null-space basis: sparse factorisation, projected Gaussian moves); ``rhmc`` is Riemannian HMC
(ensembles.forces.samplers.rhmc) on the same sparse cluster, one sample per trajectory; ``billiard`` the
billiard walk (ensembles.forces.samplers.billiard, free boundaries), one sample per path. These run beyond
ensembles.forces.cluster.MAX_DENSE_VARIABLES. Per cluster: grains, contacts, dof, set-up seconds (constraints, null
space, interior point, rounding), sampling seconds, ESS of every grain's pressure (worst and
median) and the cost per effective sample of the worst grain, for each sampler method on the same
cluster (side by side, same process; with free boundaries the ESS is that of the shares p_i / P,
see ``Cluster.mixing_values``); then the fitted exponent of that cost against the number of
grains per method. One process, one core; read ratios, not absolute times.
"""
from __future__ import annotations

import argparse
import resource
import time

import numpy as np

import dem_reference
from ensembles.forces.samplers.hit_and_run import rounding
from ensembles.forces.samplers.billiard import BilliardOptions
from ensembles.forces.samplers.local import LocalOptions
from ensembles.forces import Cluster
from ensembles.forces.contact_network import select_shells
from ensembles.provenance import provenance, write_json_atomic
from ensembles.stats import ess, split_rhat


def cluster_parser(doc, size="1000"):
    """An argument parser with the options every free-boundary cluster benchmark takes:
    ``--packing``, ``--size`` (grains around the centre, or 'interior'), ``--mu``, ``--json``."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--packing", required=True)
    ap.add_argument("--size", default=size, help="grains around the packing's centre, or 'interior'")
    ap.add_argument("--mu", type=float, default=0.5)
    ap.add_argument("--json", default=None, help="write the numbers (with provenance) here")
    return ap


def free_cluster(args):
    """(Cluster, set-up seconds) of ``args.packing`` / ``size`` / ``mu``: free boundaries, the
    sparse basis, as the billiard benchmarks use it."""
    pk = dem_reference.load(args.packing)
    _, _, ids = grains_near(pk, args.size)
    t0 = time.perf_counter()
    cl = Cluster.from_packing(pk, grains=ids, mu=args.mu, boundary="free", basis="sparse")
    return cl, time.perf_counter() - t0


def grains_near(packing, target):
    if target == "interior":
        from dem_reference import analyse
        t = analyse(packing)
        return None, None, t.select(interior=True, rattler=False).id
    target = int(target)
    centre = packing.box.mean(axis=1)
    seed = int(packing.ids[np.argmin(np.linalg.norm(packing.positions - centre, axis=1))])
    shells, ids = 0, np.array([seed])
    while len(ids) < target:
        shells += 1
        ids = select_shells(packing, seed, shells)
    return seed, shells, ids


def run(packing, target, mu, samples, boundary, method, global_moves=None, burn=None,
        billiard=None, length_factor=None):
    """One row. ``billiard``: BilliardOptions fields (dict) for method 'billiard';
    ``length_factor``: its path length in units of sqrt(dof) (None: the sampler's)."""
    seed, shells, ids = grains_near(packing, target)
    t0 = time.perf_counter()
    sparse = method in ("sparse", "rhmc", "billiard")
    cl = Cluster.from_packing(packing, grains=ids, mu=mu, boundary=boundary,
                              basis="sparse" if sparse else "dense")
    if not sparse:
        rounding(cl, 0)
    if method in ("local", "sparse"):
        cl.local_moves()
    setup = time.perf_counter() - t0
    f_dem = -np.sum(cl.contacts.dem_force * cl.contacts.normal, axis=1)
    local = LocalOptions() if global_moves is None else LocalOptions(global_moves=global_moves)
    kw = ({"options": local, "method": "local"} if method == "sparse" else
          {"method": method, "burn": burn} if method in ("rhmc", "billiard") else {"method": method})
    if method == "billiard":
        length = None if length_factor is None else length_factor * np.sqrt(cl.dof)
        opts = dict(billiard or {})
        fraction = opts.pop("cache_fraction", None)
        if fraction is not None:         # the columns of this share of the contacts, per cache
            width = cl.cone.d if cl.cone.frictional else 1
            opts["cache_bytes"] = (int(fraction * cl.cone.z) * cl.cone.m * width
                                   * np.dtype(opts.get("cache_dtype", "float64")).itemsize)
        kw["options"] = BilliardOptions(**opts, length=length)
    s = cl.sample(1.0 / np.mean(np.abs(f_dem)), samples, seed=1, chains=2, **kw)
    v = cl.mixing_values(s)
    e = np.array([ess(s.per_chain(v[:, i])) for i in range(cl.n_grains)])
    rhat = np.array([split_rhat(s.per_chain(v[:, i])) for i in range(cl.n_grains)])
    cv = v.std(axis=0) / np.abs(v.mean(axis=0))
    return {"method": method, "target": target, "grains": cl.n_grains, "shells": shells, "contacts": cl.cone.z,
            "dof": cl.dof, "setup_s": setup, "sample_s": s.seconds, "steps": s.steps,
            "ess_worst": float(e.min()), "ess_median": float(np.median(e)),
            "ess_per_s_worst": float(e.min() / s.seconds), "ess_per_s_median": float(np.median(e) / s.seconds),
            "s_per_effective_sample": float(s.seconds / max(e.min(), 1e-9)),
            "ess_of": "p_i/P" if boundary == "free" else "p_i",
            "cv_median": float(np.median(cv)),
            "rhat_median": float(np.median(rhat)), "rhat_max": float(rhat.max()),
            "rhmc_chains": s.ess.get("rhmc_chains"), "billiard_chains": s.ess.get("billiard_chains"),
            "max_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            # the largest chain process's peak (billiard workers > 1): memory in all is about
            # max_rss_mb + workers x this
            "max_rss_children_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024}


def burn_for(specs, method):
    """Burn-in of ``method`` from --burn's values (N, or METHOD:N); None: the sampler's default."""
    burn = None
    for spec in specs:
        name, _, value = spec.rpartition(":")
        if name in ("", method):
            burn = int(value)
    return burn


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--packing", help="a run directory or final-state folder")
    src.add_argument("--synthetic", type=int, help="grains of a synthetic packing (free boundaries only)")
    ap.add_argument("--sizes", nargs="+", default=["10", "100", "1000"],
                    help="target grains per cluster, or 'interior'")
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--mu", type=float, default=0.5)
    ap.add_argument("--boundary", default="free")
    ap.add_argument("--methods", nargs="+", default=["local", "rounded"],
                    help="sampler methods (dense basis), 'sparse', 'rhmc' and 'billiard' (sparse basis)")
    ap.add_argument("--global-moves", type=int, default=None,
                    help="projected Gaussian moves per sweep of the sparse sampler")
    ap.add_argument("--rhmc-samples", type=int, default=None,
                    help="samples (trajectories) for rhmc, default --samples")
    ap.add_argument("--billiard-samples", type=int, default=None,
                    help="samples (paths) for billiard, default --samples")
    ap.add_argument("--burn", nargs="+", default=[],
                    help="rhmc, billiard: burn-in steps per chain (default: the sampler's): N for "
                         "both, or METHOD:N each (e.g. rhmc:10 billiard:40)")
    ap.add_argument("--workers", type=int, default=1,
                    help="billiard: chains run at a time, each in its own process (BilliardOptions.workers)")
    ap.add_argument("--cache-dtype", default="float64", choices=("float64", "float32"),
                    help="billiard: the projector columns' type (BilliardOptions.cache_dtype; "
                         "float32 halves the cache)")
    ap.add_argument("--rounds", type=int, default=BilliardOptions.rounds,
                    help="billiard: re-roundings of the metric in burn-in (BilliardOptions.rounds; "
                         "each refills every contact's columns)")
    ap.add_argument("--share-metric", action="store_true",
                    help="billiard: one metric adapted from the pooled chains, one cache, chains "
                         "in threads (BilliardOptions.share_metric)")
    ap.add_argument("--cache-fraction", type=float, default=None,
                    help="billiard: a column cache for this share of the contacts (one per chain, "
                         "or one in all with --share-metric); default: BilliardOptions' cap")
    ap.add_argument("--length-factors", nargs="+", type=float, default=[None],
                    help="billiard: path lengths l = F sqrt(dof) to run side by side (default: the "
                         "sampler's, 5 sqrt(dof)); ESS per reflection is printed per row")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    if args.packing:
        packing = dem_reference.load(args.packing)
    else:
        from dem_reference.synthetic import synthetic_packing
        packing = synthetic_packing(args.synthetic, seed=1)
    rows = []
    print(f"ESS of {'p_i/P' if args.boundary == 'free' else 'p_i'} per grain; CV = its sd/mean over the "
          "chain (median grain)")
    print("| method | target | grains | contacts | dof | set-up s | sample s | ESS worst | ESS median | "
          "ESS/s worst | ESS/s median | s per eff. sample (worst) | CV median | R-hat median / max | "
          "max RSS MB |")
    print("|" + "---|" * 15)
    for target in args.sizes:
        for method, factor in [(m, f) for m in args.methods
                               for f in (args.length_factors if m == "billiard" else [None])]:
            samples = (args.rhmc_samples if method == "rhmc" and args.rhmc_samples else
                       args.billiard_samples if method == "billiard" and args.billiard_samples else
                       args.samples)
            billiard = dict(workers=args.workers, cache_dtype=args.cache_dtype, rounds=args.rounds,
                            share_metric=args.share_metric, cache_fraction=args.cache_fraction)
            r = run(packing, target, args.mu, samples, args.boundary, method, args.global_moves,
                    burn_for(args.burn, method), billiard, factor)
            r["length_factor"], r["workers"] = factor, args.workers if method == "billiard" else 1
            for key in ("cache_dtype", "rounds", "share_metric", "cache_fraction"):
                r[key] = billiard[key] if method == "billiard" else None
            if r["billiard_chains"]:
                k = sum(c["reflections_per_step"] * c["trajectories"] for c in r["billiard_chains"])
                r["reflections"] = k
                r["ess_worst_per_1e6_reflections"] = 1e6 * r["ess_worst"] / k
            rows.append(r)
            label = method if factor is None else f"{method} l={factor:g}sqrt(dof)"
            print(f"| {label} | {target} | {r['grains']} | {r['contacts']} | {r['dof']} | "
                  f"{r['setup_s']:.2f} | {r['sample_s']:.2f} | {r['ess_worst']:.0f} | "
                  f"{r['ess_median']:.0f} | {r['ess_per_s_worst']:.3g} | {r['ess_per_s_median']:.3g} | "
                  f"{r['s_per_effective_sample']:.3g} | {r['cv_median']:.3g} | "
                  f"{r['rhat_median']:.3g} / {r['rhat_max']:.3g} | {r['max_rss_mb']:.0f} |"
                  + (f" ESS worst per 1e6 reflections {r['ess_worst_per_1e6_reflections']:.3g}"
                     if "reflections" in r else ""), flush=True)
            if args.json:
                write_json_atomic(args.json, {"rows": rows, "provenance": provenance(**vars(args))})
    for method in args.methods:
        mine = [r for r in rows if r["method"] == method and r["length_factor"] == args.length_factors[0]]
        if len(mine) > 1:
            g = np.log([r["grains"] for r in mine])
            c = np.log([r["s_per_effective_sample"] for r in mine])
            print(f"{method}: cost per effective sample (worst grain) ~ grains^{np.polyfit(g, c, 1)[0]:.2f}")


if __name__ == "__main__":
    main()
