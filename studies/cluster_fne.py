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
Also: the correlation, grain by grain, of the DEM pressure with the sampled mean pressure, and
(free boundaries) the sampled k over the DEM's by the inner grains' depth below the cluster's
boundary (``by_depth``: does the free boundary drive the difference?).
On clusters of 1000+ grains the samplers that mix are the billiard walk (free boundaries,
ensembles.forces.samplers.billiard) and Riemannian HMC (ensembles.forces.samplers.rhmc); ``--method auto`` picks
the billiard with free boundaries at every size, rhmc with fixed stress on large clusters.
Their runs show progress and checkpoint each cluster in --out (checkpoint_P*.npz: rerun the same
command to resume a killed run). The billiard runs with float32 columns and one metric and
one column cache shared by the chains (``billiard_options``). ``--cache-gb``: that cache's size
(default: a quarter of the memory); one too small for every contact holds those hit most (a
whole interior of 8780 grains needs 17 GB in float32 for all).
Writes cluster_fne.json, cluster_fne.md and fig2_sampler_P*.png/pdf (studies.cluster_fne_figure).
"""
from __future__ import annotations

import argparse
import os

import numpy as np

from ensembles.errors import InfeasibleContactsError, InvalidInputError
from ensembles.forces import Cluster
from ensembles.forces.samplers.billiard import BilliardOptions
from ensembles.forces.contact_network import select_shells
from ensembles.provenance import provenance, write_json_atomic
from ensembles.stats import ess as _ess, fit_by_class, fit_moments, split_rhat, weighted_mean

from . import data, paper
from .args import at_least, packing_folder

BATCHES = 10      # per chain, for the error of pooled per-class fits
#: fewest inner grains of a contact class for its pooled fit, and for its histogram and the k_f(z) line
MIN_FIT_GRAINS, MIN_PLOT_GRAINS = 3, 5
#: fewest grains of a class for the DEM's fits: the cluster's inner grains, the whole interior
DEM_SAME_MIN, DEM_ALL_MIN = 10, 100
#: depth bins of ``by_depth`` (the last one: this deep or deeper) and the fewest grains of a
#: class within a bin for its fit
DEPTH_BINS, DEPTH_MIN_GRAINS = 4, 20
#: Default samples per cluster: rhmc trajectories or billiard paths (175 grains: 400 rhmc
#: trajectories gave share ESS 141-286) or local-move sweeps.
LONG_SAMPLES, LOCAL_SAMPLES = 400, 4000


def inner_nonrattlers(cl, table):
    """(mask over the cluster's grains, their rows in ``table``): the inner grains (no contact
    leaving the cluster) that are not rattlers, the grains compared with the DEM."""
    cc = cl.contacts
    inner = np.ones(cl.n_grains, bool)
    inner[cc.a[cc.boundary]] = False
    rows = {int(i): k for k, i in enumerate(table.id)}
    trow = np.array([rows[int(i)] for i in cl.grain_ids])
    return inner & ~table.rattler[trow], trow


def share_mixing(s, mix, cols, chains):
    """Per column of ``mix`` in ``cols`` (the values the chains move, ``Cluster.mixing_values``):
    ESS and split R-hat over the chains of samples ``s`` (R-hat NaN with one chain)."""
    ess = np.array([_ess(s.per_chain(mix[:, j])) for j in cols])
    rhat = (np.array([split_rhat(s.per_chain(mix[:, j])) for j in cols]) if chains > 1
            else np.full(len(cols), np.nan))
    return ess, rhat


def centre_grain(pk, table):
    """Id of the interior non-rattler grain nearest the packing's centre."""
    ids = table.select(interior=True, rattler=False).id
    pos = pk.positions[pk.rows(ids)]
    return int(ids[np.argmin(np.linalg.norm(pos - pk.box.mean(axis=1), axis=1))])


def paper_record():
    """The paper's numbers this study compares with (cluster_fne.json's "paper")."""
    t = lambda path: float(paper.target(path).value)  # noqa: E731
    return {"k_f_slope": t("forces.k_f_of_z.slope"), "k_f_intercept": t("forces.k_f_of_z.intercept"),
            "per_z_alpha_inv_N": t("forces.per_z_alpha_inv")}


def pooled_class_fits(p, z, chains, min_grains=MIN_FIT_GRAINS):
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


def _corr(a, b):
    """Pearson correlation; NaN (no warning) with fewer than two grains."""
    return float(np.corrcoef(a, b)[0, 1]) if len(a) >= 2 else float("nan")


def _series_ess(v, chains):
    try:
        return float(_ess(v.reshape(chains, -1)))
    except InvalidInputError:     # a constant series (e.g. one sample per chain): no estimate
        return float("nan")


def _kt(x):
    m, v = x.mean(), x.var(ddof=1)
    return m * m / v, v / m


def boundary_depth(cl) -> np.ndarray:
    """Per cluster grain, its contact steps to the nearest grain with a contact leaving the
    cluster (0 for those; -1 where none is reachable)."""
    a, b = cl.contact_ends
    edge = b >= 0
    nbr = [[] for _ in range(cl.n_grains)]
    for i, j in zip(a[edge], b[edge]):
        nbr[i].append(j)
        nbr[j].append(i)
    depth = np.full(cl.n_grains, -1)
    frontier = np.unique(cl.contacts.a[cl.contacts.boundary])
    depth[frontier] = 0
    d = 0
    while frontier.size:
        d += 1
        nxt = np.unique([h for g in frontier for h in nbr[g] if depth[h] < 0]).astype(int)
        depth[nxt] = d
        frontier = nxt
    return depth


def by_depth(p_s, z_in, depth_in, chains, dem_all, deepest=DEPTH_BINS):
    """The free boundary's reach: per depth of the inner grains (1, 2, .., ``deepest``+ contact
    steps from the nearest boundary grain), the pooled per-class fits of the sampled pressures
    and their k over the DEM's whole-interior k, class by class and as one inverse-variance mean
    over the classes (Birge-scaled; chi^2/dof beside it). A free boundary that drives the FNE's
    excess over the DEM would show it falling with depth."""
    out = {}
    for d in range(1, deepest + 1):
        sel = depth_in >= d if d == deepest else depth_in == d
        if not sel.any():
            continue
        fits = pooled_class_fits(p_s[:, sel], z_in[sel], chains, min_grains=DEPTH_MIN_GRAINS)
        ratios = {c: (f["k"] / dem_all[c].k, f["k"] / dem_all[c].k * np.hypot(
                      f["k_err"] / f["k"], dem_all[c].k_err / dem_all[c].k))
                  for c, f in fits.items() if c in dem_all}
        row = {"grains": int(sel.sum()), "classes": fits,
               "k_over_dem": {c: {"ratio": r, "err": e} for c, (r, e) in ratios.items()}}
        if ratios:
            wm = weighted_mean([r for r, _ in ratios.values()], [e for _, e in ratios.values()])
            row["mean_k_over_dem"] = {"value": wm.value, "error": wm.err, "chi2": wm.chi2,
                                      "dof": wm.dof}
        out[f"{d}+" if d == deepest else str(d)] = row
    return out


def billiard_options(cl, cache_bytes, chains):
    """The billiard's settings here: float32 columns, one metric and one column cache shared by
    the chains, which run in threads (``BilliardOptions.share_metric``): on the whole interior
    of a 10000-grain packing 361 s of sampling against 472 s with a cache per chain; where the
    cache holds only some contacts it holds those hit most (1184 grains, a cache for half the
    contacts: 112 s against 318 s with two caches of a quarter each, the same memory and
    reflections; records/benchmarks/RESULTS.md)."""
    return BilliardOptions(cache_bytes=cache_bytes, cache_dtype="float32", share_metric=True,
                           workers=chains)


def sample_cluster(pk, ids, boundary, alpha, samples, seed, chains=2, method="auto", burn=None,
                   checkpoint_dir=None, cache_bytes=None, tag="interior", progress=True):
    """The cluster of grains ``ids`` of packing ``pk`` and its samples at ``alpha``:
    (cluster, samples, number of samples). Long runs (rhmc, billiard) show progress and
    checkpoint in ``checkpoint_dir`` (a file named by pressure, boundary, ``tag``, method,
    samples and seed)."""
    cl = Cluster.from_packing(pk, grains=ids, mu=pk.mu, boundary=boundary,
                              basis="sparse" if method in ("rhmc", "billiard") else "auto")
    chosen = cl.method_for(method)
    long_run = chosen in ("rhmc", "billiard")
    if samples is None:       # one sample is a trajectory or a path (~1 effective sample of a share)
        samples = LONG_SAMPLES if long_run else LOCAL_SAMPLES
    kw = {}
    if long_run:              # progress bar, and a checkpoint to resume from
        kw = {"progress": progress}
        if chosen == "billiard":
            kw["options"] = billiard_options(cl, cache_bytes, chains)
        if checkpoint_dir is not None:
            kw["checkpoint"] = os.path.join(
                checkpoint_dir, f"checkpoint_P{pk.meta.get('pressure')}_{boundary}_{tag}_"
                f"{chosen}_n{samples}_seed{seed}.npz")
    s = cl.sample(alpha, samples, seed=seed, chains=chains, method=method, burn=burn, **kw)
    return cl, s, samples


def _class_fits(fits):
    return {int(c): {"grains": int(fits.counts[c]), "k": f.k, "k_err": f.k_err,
                     "alpha_inv": f.theta, "alpha_inv_err": f.theta_err}
            for c, f in fits.fits["moments"].items()}


def run_cluster(folder, shells, boundary, samples, seed, chains=2, method="auto", burn=None,
                checkpoint_dir=None, cache_bytes=None):
    """One cluster of a packing (``shells`` around the centre grain, or None: the whole
    interior) sampled with ``boundary`` at the DEM's alpha, compared class by class with the
    DEM (module docstring). Returns the result dict (arrays under keys starting with _)."""
    pk, table = data.analysed(folder)
    interior = table.select(interior=True, rattler=False)
    alpha = 1.0 / fit_moments(interior.pressure, 0.0).theta
    ids = interior.id if shells is None else select_shells(pk, centre_grain(pk, table), shells)
    cl, s, samples = sample_cluster(pk, ids, boundary, alpha, samples, seed, chains, method, burn,
                                    checkpoint_dir, cache_bytes,
                                    tag="interior" if shells is None else shells)
    ok, trow = inner_nonrattlers(cl, table)
    p_s, z_in, dem_p = s.grain_pressure[:, ok], table.contacts[trow][ok], table.pressure[trow][ok]
    sampled = pooled_class_fits(p_s, z_in, chains)
    dem_same = fit_by_class(dem_p, z_in, methods=("moments",), min_count=DEM_SAME_MIN)
    dem_all = fit_by_class(interior.pressure, interior.contacts, methods=("moments",),
                           min_count=DEM_ALL_MIN)
    mean_sampled = p_s.mean(axis=0)
    scale = float(dem_p.mean() / mean_sampled.mean())      # free: alpha_mean = alpha / scale
    mix = cl.mixing_values(s)      # shares p_i / P with free boundaries (see its docstring)
    ess, rhat = share_mixing(s, mix, np.flatnonzero(ok), chains)
    res = {"folder": data.label(folder), "P_wall": pk.meta.get("pressure"), "boundary": boundary,
           "shells": shells, "grains": cl.n_grains, "inner_grains": int(ok.sum()),
           "contacts": cl.cone.z, "dof": cl.dof, "dropped": len(cl.dropped),
           "dem_residual": cl.dem_residual, "alpha": alpha, "samples": samples, "chains": chains,
           "seed": seed, "setup_s": cl.setup_seconds, "sample_s": s.seconds,  # resumed: all runs'
           "ess_worst": float(min(ess)), "ess_median": float(np.median(ess)),
           "ess_of": "p_i/P" if boundary == "free" else "p_i",
           "rhat_median": float(np.median(rhat)), "rhat_max": float(np.max(rhat)),
           "method": s.method, "chains_info": s.ess.get(f"{s.method}_chains"),
           "sampled": sampled, "dem_same_grains": _class_fits(dem_same),
           "dem_interior": _class_fits(dem_all), "mean_p_ratio_dem_over_sampled": scale,
           "corr_dem_p_vs_sampled_mean": _corr(dem_p, mean_sampled),
           "inner_grains_per_z": {int(c): int(n) for c, n in zip(*np.unique(z_in, return_counts=True))}}
    if boundary == "free":
        res["alpha_matching_mean_p"] = alpha / scale
    res["k_f_of_z_dem"] = dem_all.line("moments").as_dict()
    # the sampled line through the classes drawn (>= MIN_PLOT_GRAINS inner grains), and through
    # the classes the DEM's line takes (like for like: its slope beside the DEM's)
    drawn = [c for c in sampled if sampled[c]["grains"] >= MIN_PLOT_GRAINS]
    same = [c for c in drawn if c in dem_all.fits["moments"]]
    for key, classes in (("k_f_of_z_sampled", drawn), ("k_f_of_z_sampled_dem_classes", same)):
        if len(classes) >= 2:
            res[key] = _line(sampled, classes)
    if boundary == "free":
        res["by_depth"] = by_depth(p_s, z_in, boundary_depth(cl)[ok], chains, dem_all.fits["moments"])
    res["_p"], res["_z"], res["_dem_p"] = p_s, z_in, dem_p
    return res


def _line(sampled, classes):
    """Weighted line k = a z + b through the sampled classes ``classes`` (Birge-scaled)."""
    from ensembles.stats import linear_fit
    return linear_fit(np.array(classes, float), np.array([sampled[c]["k"] for c in classes]),
                      np.array([sampled[c]["k_err"] for c in classes])).as_dict()


def parser():
    ap = argparse.ArgumentParser(prog="granular-ensembles cluster", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/cluster", help="output folder (default: %(default)s)")
    ap.add_argument("--packing", nargs="*", default=None, type=packing_folder,
                    help="packing folders (default: every shipped reference packing)")
    ap.add_argument("--shells", type=at_least(1, "contact shells around the centre grain"), default=5,
                    help="contact shells around the centre grain (default: %(default)s)")
    ap.add_argument("--interior", action="store_true",
                    help="the whole interior (non-rattlers) as one cluster instead of shells (default: off)")
    ap.add_argument("--boundary", nargs="+", default=["free", "stress"],
                    help="boundary conditions to sample, each in turn (default: %(default)s)")
    ap.add_argument("--samples", type=at_least(1), default=None,
                    help=f"per cluster (default {LONG_SAMPLES} for rhmc and billiard, {LOCAL_SAMPLES} otherwise)")
    ap.add_argument("--seed", type=int, default=1, help="random seed (default: %(default)s)")
    ap.add_argument("--method", default="auto", choices=("auto", "local", "rhmc", "billiard"),
                    help="sampler (ensembles.forces.samplers' method; auto: the billiard walk with free "
                         "boundaries, Riemannian HMC (stress) on large clusters, local moves on small) "
                         "(default: %(default)s)")
    ap.add_argument("--burn", type=int, default=None, help="burn-in per chain (default: the sampler's)")
    ap.add_argument("--cache-gb", type=float, default=None,
                    help="the billiard's column cache, shared by the chains (default: a quarter of "
                         "the memory)")
    return ap


def main(argv=None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    if args.cache_gb is not None:
        if not args.cache_gb > 0:
            ap.error("--cache-gb must be > 0")
    cache_bytes = None if args.cache_gb is None else int(args.cache_gb * 1e9)
    os.makedirs(args.out, exist_ok=True)
    everything, failed = [], []
    for folder in data.folders(args.packing):
        shells = None if args.interior else args.shells
        results = []
        for b in args.boundary:
            try:
                results.append(run_cluster(folder, shells, b, args.samples, args.seed,
                                           method=args.method, burn=args.burn,
                                           checkpoint_dir=args.out, cache_bytes=cache_bytes))
            except InfeasibleContactsError as err:     # reported, not sampled
                failed.append({"folder": data.label(folder), "boundary": b, "shells": shells,
                               "error": str(err), "t_star": err.t_star})
                print(f"{folder} {b}: {err}", flush=True)
        if results:
            from .cluster_fne_figure import figure
            figure(results, os.path.join(args.out, f"fig2_sampler_P{results[0]['P_wall']}"))
        everything.extend(results)
    from .cluster_fne_report import report_lines, too_few
    lines = report_lines(everything, failed)
    with open(os.path.join(args.out, "cluster_fne.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    clean = [{k: v for k, v in r.items() if not k.startswith("_")} for r in everything]
    for r in clean:
        r["not_fitted"] = too_few(r)
    write_json_atomic(os.path.join(args.out, "cluster_fne.json"),
                      {"clusters": clean, "not_sampled": failed, "paper": paper_record(),
                       "provenance": provenance(**vars(args))})
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
