"""The cluster force network ensemble against the DEM (paper Fig. 2, from the sampler's side).

    python -m studies.cluster_fne --out results/cluster [--packing DIR ...] [--shells 5 | --interior]
                                  [--boundary free stress] [--samples N] [--seed 1]
                                  [--method auto|local|rhmc|billiard] [--burn N] [--cache-gb G]

Per packing: a cluster of the grain nearest the packing's centre plus ``shells`` contact shells,
or (``--interior``) every interior non-rattler grain (sparse basis, ``basis='auto'``),
sampled with each boundary condition at the DEM's angoricity (alpha from the global k-gamma fit
of the DEM's interior pressures). Its inner grains (no contact leaving the cluster) are grouped by
their DEM contact number z; per class, k and alpha^-1 of the sampled pressures (all inner grains of
the class, all samples pooled; errors from batch means over the chains) beside the DEM's own fits
(the whole interior, and the same inner grains). With free boundaries the cone makes forces scale
as 1/alpha exactly, so the second choice of alpha (sampled mean p of the inner grains = the DEM's)
only rescales alpha^-1: it is reported from the same samples. With fixed boundary stress the
scale is set by the boundary, and alpha changes the shape: only the DEM alpha is sampled.
Also: the correlation, grain by grain, of the DEM pressure with the sampled mean pressure.
On clusters of 1000+ grains the samplers that mix are the billiard walk (free boundaries,
ensembles.forces.billiard) and Riemannian HMC (ensembles.forces.rhmc); ``--method auto`` picks
the billiard with free boundaries at every size, rhmc with fixed stress on large clusters.
Their runs show progress and checkpoint each cluster in --out (checkpoint_P*.npz: rerun the same
command to resume a killed run). ``--cache-gb``: the billiard's column cache per chain (a whole
interior of 8780 grains needs 34 GB for all its contacts; the default, a quarter of the memory,
holds 18% of them).
Writes cluster_fne.json, cluster_fne.md and fig2_sampler_P*.png/pdf.
"""
from __future__ import annotations

import argparse
import os

import numpy as np

from ensembles.errors import InfeasibleContactsError, InvalidInputError
from ensembles.forces import Cluster, billiard
from ensembles.forces.contact_network import select_shells
from ensembles.provenance import provenance, write_json_atomic
from ensembles.stats import KGamma, ess as _ess, fit_by_class, fit_moments, split_rhat

from . import data, plots

PAPER = {"k_f_slope": 0.63, "k_f_intercept": -0.5, "per_z_alpha_inv_N": 0.0036}
BATCHES = 10      # per chain, for the error of pooled per-class fits
#: Default samples per cluster: rhmc trajectories or billiard paths (175 grains: 400 rhmc
#: trajectories gave share ESS 141-286) or local-move sweeps.
LONG_SAMPLES, LOCAL_SAMPLES = 400, 4000


def centre_grain(pk, table):
    """Id of the interior non-rattler grain nearest the packing's centre."""
    m = table.interior & ~table.rattler
    ids = table.id[m]
    pos = pk.positions[pk.rows(ids)]
    return int(ids[np.argmin(np.linalg.norm(pos - pk.box.mean(axis=1), axis=1))])


def pooled_class_fits(p, z, chains, min_grains=3):
    """Moments fits (k, alpha^-1) per class of the pooled samples p (n, grains), classes z (grains,);
    standard errors from the spread of the fit over ``BATCHES`` consecutive batches per chain."""
    out = {}
    n = p.shape[0]
    for c in np.unique(z):
        cols = np.flatnonzero(z == c)
        if cols.size < min_grains:
            continue
        vals = p[:, cols]
        k, theta = _kt(vals.ravel())
        batches = vals.reshape(chains * BATCHES, n // (chains * BATCHES), cols.size)
        kb = np.array([_kt(b.ravel()) for b in batches])
        se = kb.std(axis=0, ddof=1) / np.sqrt(len(kb))
        # the chain's own mixing of the fitted quantity: ESS of the class's k, sample by sample
        k_t = vals.mean(axis=1) ** 2 / vals.var(axis=1, ddof=1)
        out[int(c)] = {"grains": int(cols.size), "k": k, "k_err": float(se[0]), "alpha_inv": theta,
                       "alpha_inv_err": float(se[1]), "mean_p": float(vals.mean()),
                       "k_ess": _series_ess(k_t, chains)}
    return out


def _series_ess(v, chains):
    try:
        return float(_ess(v.reshape(chains, -1)))
    except InvalidInputError:     # a constant series (e.g. one sample per chain): no estimate
        return float("nan")


def _kt(x):
    m, v = x.mean(), x.var(ddof=1)
    return m * m / v, v / m


def run_cluster(folder, shells, boundary, samples, seed, chains=2, method="auto", burn=None,
                checkpoint_dir=None):
    pk, table = data.analysed(folder)
    m = table.interior & ~table.rattler
    g = fit_moments(table.pressure[m], 0.0)
    alpha = 1.0 / g.theta
    ids = table.id[m] if shells is None else select_shells(pk, centre_grain(pk, table), shells)
    cl = Cluster.from_packing(pk, grains=ids, mu=pk.mu,
                              boundary=boundary,
                              basis="sparse" if method in ("rhmc", "billiard") else "auto")
    chosen = cl.method_for(method)
    long_run = chosen in ("rhmc", "billiard")
    if samples is None:       # one sample is a trajectory or a path (~1 effective sample of a share)
        samples = LONG_SAMPLES if long_run else LOCAL_SAMPLES
    kw = {}
    if long_run:              # progress bar, and a checkpoint to resume from
        kw = {"progress": True}
        if checkpoint_dir is not None:
            kw["checkpoint"] = os.path.join(checkpoint_dir, f"checkpoint_P{pk.meta.get('pressure')}_"
                                            f"{boundary}_{'interior' if shells is None else shells}_{chosen}"
                                            f"_n{samples}_seed{seed}.npz")
    s = cl.sample(alpha, samples, seed=seed, chains=chains, method=method, burn=burn, **kw)
    seconds = s.seconds       # a resumed run's include those of the runs before (checkpoint)
    cc = cl.contacts
    inner = np.ones(cl.n_grains, bool)
    inner[cc.a[cc.boundary]] = False
    rows = {int(i): k for k, i in enumerate(table.id)}
    trow = np.array([rows[int(i)] for i in cl.grain_ids])
    z = table.contacts[trow]
    ok = inner & ~table.rattler[trow]
    p_s = s.grain_pressure[:, ok]
    z_in = z[ok]
    sampled = pooled_class_fits(p_s, z_in, chains)
    dem_p = table.pressure[trow][ok]
    dem_same = fit_by_class(dem_p, z_in, methods=("moments",), min_count=10)
    dem_all = fit_by_class(table.pressure[m], table.contacts[m], methods=("moments",), min_count=100)
    mean_sampled = s.grain_pressure[:, ok].mean(axis=0)
    scale = float(dem_p.mean() / mean_sampled.mean())      # free: alpha_mean = alpha / scale
    mix = cl.mixing_values(s)      # shares p_i / P with free boundaries (see its docstring)
    ess = [_ess(s.per_chain(mix[:, j])) for j in np.flatnonzero(ok)]
    rhat = [split_rhat(s.per_chain(mix[:, j])) for j in np.flatnonzero(ok)] if chains > 1 else [np.nan]
    res = {"folder": str(folder), "P_wall": pk.meta.get("pressure"), "boundary": boundary,
           "shells": shells, "grains": cl.n_grains, "inner_grains": int(ok.sum()),
           "contacts": cl.cone.z, "dof": cl.dof, "dropped": len(cl.dropped),
           "dem_residual": cl.dem_residual, "alpha": alpha, "samples": samples, "chains": chains,
           "seed": seed, "setup_s": cl.setup_seconds, "sample_s": seconds,
           "ess_worst": float(min(ess)), "ess_median": float(np.median(ess)),
           "ess_of": "p_i/P" if boundary == "free" else "p_i",
           "rhat_median": float(np.median(rhat)), "rhat_max": float(np.max(rhat)),
           "method": s.method, "chains_info": s.ess.get(f"{s.method}_chains"),
           "sampled": sampled,
           "dem_same_grains": {int(c): {"grains": int(dem_same.counts[c]), "k": f.k, "k_err": f.k_err,
                                        "alpha_inv": f.theta, "alpha_inv_err": f.theta_err}
                               for c, f in dem_same.fits["moments"].items()},
           "dem_interior": {int(c): {"grains": int(dem_all.counts[c]), "k": f.k, "k_err": f.k_err,
                                     "alpha_inv": f.theta, "alpha_inv_err": f.theta_err}
                            for c, f in dem_all.fits["moments"].items()},
           "mean_p_ratio_dem_over_sampled": scale,
           "corr_dem_p_vs_sampled_mean": float(np.corrcoef(dem_p, mean_sampled)[0, 1])}
    if boundary == "free":
        res["alpha_matching_mean_p"] = alpha / scale
    lines = [c for c in sampled if sampled[c]["grains"] >= 5]
    if len(lines) >= 2:
        from ensembles.joint.link import linear_fit
        x = np.array(lines, float)
        res["k_f_of_z_sampled"] = linear_fit(x, np.array([sampled[c]["k"] for c in lines]),
                                             np.array([sampled[c]["k_err"] for c in lines])).as_dict()
    res["k_f_of_z_dem"] = dem_all.line("moments").as_dict()
    res["_p"], res["_z"], res["_dem_p"] = p_s, z_in, dem_p
    return res


def _histograms(ax, p, z, classes, fits, what):
    """Per-class histograms of p (steps, sqrt(n) bins, 4-30) and the k-gamma of each class's fit (dashed)."""
    import matplotlib.pyplot as plt
    for col, c in zip(plt.cm.viridis(np.linspace(0, 1, max(len(classes), 1))), classes):
        x = p[..., z == c].ravel()
        h, e = np.histogram(x, bins=int(np.clip(np.sqrt(x.size), 4, 30)), density=True)
        ax.stairs(h, e, color=col, label=f"z={c}")
        f = fits.get(c)
        if f is not None:
            grid = np.linspace(e[0], e[-1], 200)
            ax.plot(grid, KGamma(f["k"], f["alpha_inv"]).pdf(grid), "--", color=col, lw=0.8)
    ax.set_xlabel("p (N)")
    ax.set_ylabel("density")
    ax.set_title(what, fontsize=9)
    if classes:
        ax.legend(fontsize=7)


def figure(results, path_base):
    """Fig. 2 from the sampler's side: per-z pressure histograms of the sampled networks and of
    the DEM (the same inner grains), each with its k-gamma fits (dashed); k against z with the
    fitted k_f(z) lines (sampler, DEM's whole interior) and the paper's; <p> alpha and the per-z
    alpha^-1 against z (sampled at the DEM's alpha, and rescaled to the alpha matching the DEM's
    mean p where the boundary is free), beside the DEM's."""
    fig, (ax, dx, bx, mx, tx) = plots.figure(5, (22, 4.2))
    res0 = results[0]
    classes = sorted(c for c in res0["sampled"] if res0["sampled"][c]["grains"] >= 5)
    _histograms(ax, res0["_p"], res0["_z"], classes, res0["sampled"],
                f"sampled ({res0['boundary']} boundary), dashed: k-gamma fits")
    _histograms(dx, res0["_dem_p"], res0["_z"], classes, res0["dem_same_grains"],
                "DEM, the same inner grains, dashed: k-gamma fits")
    alpha = res0["alpha"]
    x = np.array(sorted(res0["dem_interior"]), float)
    for i, (res, fmt) in enumerate(zip(results, ("o", "s", "^"))):
        cs = sorted(res["sampled"])
        label, col = f"sampler, {res['boundary']} boundary", f"C{i}"
        sam = [res["sampled"][c] for c in cs]
        bx.errorbar(cs, [v["k"] for v in sam], [v["k_err"] for v in sam], fmt=fmt, color=col,
                    label=label)
        line = res.get("k_f_of_z_sampled")
        if line:
            bx.plot(x, line["slope"] * x + line["intercept"], "-", lw=0.8, color=col,
                    label=f"{label}: {line['slope']:.2f} z {line['intercept']:+.2f}")
        mx.plot(cs, [v["mean_p"] * alpha for v in sam], fmt, color=col, label=label)
        tx.errorbar(cs, [v["alpha_inv"] for v in sam], [v["alpha_inv_err"] for v in sam], fmt=fmt,
                    color=col, label=f"{label}, DEM alpha")
        if "alpha_matching_mean_p" in res:
            r = res["mean_p_ratio_dem_over_sampled"]     # free: forces scale as 1 / alpha
            tx.errorbar(cs, [v["alpha_inv"] * r for v in sam], [v["alpha_inv_err"] * r for v in sam],
                        fmt=fmt, color=col, mfc="none", label=f"{label}, alpha matching <p>")
    for key, fmt, label in (("dem_interior", "kD", "DEM, whole interior"),
                            ("dem_same_grains", "kx", "DEM, the same inner grains")):
        dem = res0[key]
        cs = sorted(dem)
        bx.errorbar(cs, [dem[c]["k"] for c in cs], [dem[c]["k_err"] for c in cs], fmt=fmt, label=label)
        mx.plot(cs, [dem[c]["k"] * dem[c]["alpha_inv"] * alpha for c in cs], fmt, label=label)
        tx.errorbar(cs, [dem[c]["alpha_inv"] for c in cs], [dem[c]["alpha_inv_err"] for c in cs],
                    fmt=fmt, label=label)
    line = res0["k_f_of_z_dem"]
    bx.plot(x, line["slope"] * x + line["intercept"], "k-", lw=0.8,
            label=f"DEM interior: {line['slope']:.2f} z {line['intercept']:+.2f}")
    bx.plot(x, PAPER["k_f_slope"] * x + PAPER["k_f_intercept"], "k--", label="paper: 0.63 z - 0.5")
    if res0["P_wall"] == 55.5:
        tx.axhline(PAPER["per_z_alpha_inv_N"], color="k", ls="--", lw=0.8, label="paper (55.5 Pa)")
    bx.set_xlabel("contacts z")
    bx.set_ylabel("k")
    bx.set_yscale("log")
    bx.legend(fontsize=6)
    mx.set_xlabel("contacts z")
    mx.set_ylabel("<p> alpha (alpha: the DEM's)")
    mx.legend(fontsize=7)
    tx.set_xlabel("contacts z")
    tx.set_ylabel("alpha^-1 per z (N)")
    tx.set_yscale("log")
    tx.legend(fontsize=6)
    fig.suptitle(f"P_wall = {res0['P_wall']} Pa: cluster of {res0['grains']} grains "
                 f"({res0['inner_grains']} inner) at the DEM's alpha")
    plots.save(fig, path_base)


def table_lines(results):
    lines = ["| P_wall | boundary | grains (inner) | dof | z | grains in class | k sampled | k DEM (same grains) | "
             "k DEM (interior) | alpha^-1 sampled (N) | alpha^-1 DEM (interior) (N) | ESS of k |",
             "|" + "---|" * 12]
    for r in results:
        for c in sorted(r["sampled"]):
            s = r["sampled"][c]
            d1, d2 = r["dem_same_grains"].get(c), r["dem_interior"].get(c)
            f1 = f"{d1['k']:.2f}({d1['k_err']:.2f})" if d1 else "-"
            f2 = f"{d2['k']:.2f}({d2['k_err']:.2f})" if d2 else "-"
            a2 = f"{d2['alpha_inv']:.2e}({d2['alpha_inv_err']:.0e})" if d2 else "-"
            lines.append(f"| {r['P_wall']} | {r['boundary']} | {r['grains']} ({r['inner_grains']}) | "
                         f"{r['dof']} | {c} | {s['grains']} | {s['k']:.2f}({s['k_err']:.2f}) | {f1} | "
                         f"{f2} | {s['alpha_inv']:.2e}({s['alpha_inv_err']:.0e}) | {a2} | "
                         f"{s.get('k_ess', float('nan')):.0f} |")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/cluster")
    ap.add_argument("--packing", nargs="*", default=None, help="folders (default: the shipped packings)")
    ap.add_argument("--shells", type=int, default=5)
    ap.add_argument("--interior", action="store_true",
                    help="the whole interior (non-rattlers) as one cluster instead of shells")
    ap.add_argument("--boundary", nargs="+", default=["free", "stress"])
    ap.add_argument("--samples", type=int, default=None,
                    help=f"per cluster (default {LONG_SAMPLES} for rhmc and billiard, {LOCAL_SAMPLES} otherwise)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--method", default="auto", choices=("auto", "local", "rhmc", "billiard"),
                    help="sampler (ForceEnsemble.sample's method; auto: the billiard walk with free "
                         "boundaries, Riemannian HMC (stress) on large clusters, local moves on small)")
    ap.add_argument("--burn", type=int, default=None, help="burn-in per chain (default: the sampler's)")
    ap.add_argument("--cache-gb", type=float, default=None,
                    help="the billiard's column cache per chain (default: a quarter of the memory)")
    args = ap.parse_args(argv)
    if args.cache_gb is not None:
        if not args.cache_gb > 0:
            ap.error("--cache-gb must be > 0")
        billiard.CACHE_BYTES = int(args.cache_gb * 1e9)
    os.makedirs(args.out, exist_ok=True)
    everything, failed = [], []
    for folder in data.folders(args.packing):
        shells = None if args.interior else args.shells
        results = []
        for b in args.boundary:
            try:
                results.append(run_cluster(folder, shells, b, args.samples, args.seed,
                                           method=args.method, burn=args.burn,
                                           checkpoint_dir=args.out))
            except InfeasibleContactsError as err:     # reported, not sampled
                failed.append({"folder": str(folder), "boundary": b, "shells": shells,
                               "error": str(err), "t_star": err.t_star})
                print(f"{folder} {b}: {err}", flush=True)
        if results:
            figure(results, os.path.join(args.out, f"fig2_sampler_P{results[0]['P_wall']}"))
        everything.extend(results)
    lines = table_lines(everything)
    for f in failed:
        lines.append(f"\n{f['folder']}, {f['boundary']} boundary: not sampled: {f['error']}")
    for r in everything:
        lines.append(f"\nP_wall {r['P_wall']}, {r['boundary']}: corr(DEM p_i, sampled <p_i>) = "
                     f"{r['corr_dem_p_vs_sampled_mean']:.3f}; <p> DEM / sampled = "
                     f"{r['mean_p_ratio_dem_over_sampled']:.3f}; ESS of {r['ess_of']} worst "
                     f"{r['ess_worst']:.0f}, median "
                     f"{r['ess_median']:.0f}, split R-hat median / max {r['rhat_median']:.3f} / "
                     f"{r['rhat_max']:.3f} ({r['method']}); set-up {r['setup_s']:.1f} s, sampling "
                     f"{r['sample_s']:.1f} s")
    with open(os.path.join(args.out, "cluster_fne.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    clean = [{k: v for k, v in r.items() if not k.startswith("_")} for r in everything]
    write_json_atomic(os.path.join(args.out, "cluster_fne.json"),
                      {"clusters": clean, "not_sampled": failed, "paper": PAPER,
                       "provenance": provenance(**vars(args))})
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
