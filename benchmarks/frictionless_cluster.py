"""A frictionless cluster of ~1000 grains (mu = 0: the feasible set is a polytope), our sampler
side by side with hopsy's in one process, on the same cluster and the same target.

    python benchmarks/frictionless_cluster.py [--grains 4000] [--z-mean 6.0] [--size 1000]
        [--ours-samples 2000] [--chrr-samples 4000] [--billiard-samples 2000]
        [--hopsy-round-cap 0] [--json OUT]

The cluster: contact shells around the centre grain of ``dem_reference.synthetic_packing``
(equal spheres in a walled cube; contacts = the z_mean n / 2 closest pairs, z_mean = 6: the
isostatic count of a jammed frictionless packing), grown to ``--size`` grains, free boundaries,
mu = 0, unbalanceable grains dropped (``Cluster.from_packing``). Its degrees of freedom come from
the boundary contacts. The shipped LIGGGHTS packings are frictional (z ~ 4.5-5): at mu = 0 they
are far from a frictionless network.

The target, for every tool: uniform on the slice {A x = 0, c . x = 1, x >= 0} of the cluster's
cone (A: the grains' force balance, c . x = sum_i p_i); p ~ Gamma(dof) is then exact and
independent, so mixing is judged on the shares p_i / P (``Cluster.mixing_values``), which do not
depend on P. ESS (``ensembles.stats.ess``, 2 chains) and split R-hat per grain; the worst grain's
ESS per second of set-up + sampling is the figure of merit.

- ours: ``method='auto'`` (the billiard walk on the slice, its default options; set-up = the
  cluster's construction, interior point, analytic centre and sparse projector, plus the
  sampler's own).
- hopsy: the slice as {z : G z <= h} in null-space coordinates, x = x_c + N T z (N an
  orthonormal basis of null([A; c]) by ``scipy.linalg.null_space``, x_c the cluster's analytic
  centre, T the Dikin rounding there: T^T N^T diag(x_c)^-2 N T = I). Its set-up = the cluster's
  construction (the same one ours uses: the interior point and centre come from it) + the null
  space + the rounding. hopsy's own rounding (``hopsy.round``, PolyRound) did not finish in
  13 min (simplify=True) or 11 min (simplify=False) on this cluster while the machine was busy;
  ``--hopsy-round-cap S`` tries it again for up to S seconds and, if it finishes, adds
  its rows. Proposals: uniform coordinate hit-and-run (thinning = one sweep of the dimension),
  the billiard walk (default step size 1, and 10), uniform hit-and-run (thinning 5) short
  (its steps cost O(m dim)).
- dingo-walk (volesti): its only release (0.1.6) does not install here; the exact errors are in
  the JSON's ``dingo`` entry.

The law check: every tool's mean share per grain against ours, in units of the combined Monte
Carlo error (``ensembles.stats.mcse``); reported as the largest |z| and the fraction above 3.
"""
from __future__ import annotations

import argparse
import resource
import signal
import sys
import time
from pathlib import Path

import numpy as np
from scipy import sparse
from scipy.linalg import null_space

from dem_reference.synthetic import synthetic_packing
from ensembles.forces import Cluster
from ensembles.provenance import provenance, write_json_atomic
from ensembles.stats import ess, mcse, split_rhat

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cluster import grains_near  # noqa: E402  (benchmarks/cluster.py: contact shells to a size)

try:
    import hopsy
except ImportError:      # optional comparison
    hopsy = None

#: Split R-hat above this: the chains have not converged.
RHAT_OK = 1.1

DINGO = {
    "package": "dingo-walk",
    "version_tried": "0.1.6 (the only release on the index)",
    "result": "not usable: import dingo raises ModuleNotFoundError: No module named 'volestipy'",
    "errors": [
        "pip install dingo-walk: building the sdist fails: its build.py (poetry build script) "
        "raises ModuleNotFoundError: No module named 'setuptools' in the isolated build "
        "environment; its dependency sparseqr 1.6.0 fails to compile: fatal error: "
        "SuiteSparseQR_C.h: No such file or directory",
        "with the SuiteSparse headers (apt libsuitesparse-dev), sparseqr built alone and "
        "pip install --no-build-isolation dingo-walk in a virtual environment: installs, but "
        "without its compiled extension volestipy (the sdist ships dingo/volestipy.pyx and the "
        "bindings, not the volesti C++ headers, Eigen or boost it compiles against), so "
        "'import dingo' fails: ModuleNotFoundError: No module named 'volestipy'",
    ],
}


def make_cluster(n, z_mean, size, seed):
    t0 = time.perf_counter()
    packing = synthetic_packing(n, z_mean=z_mean, seed=seed)
    t_pack = time.perf_counter() - t0
    centre, shells, ids = grains_near(packing, size)
    cl = Cluster.from_packing(packing, grains=ids, mu=0.0, boundary="free", basis="sparse")
    info = {"packing": f"dem_reference.synthetic_packing({n}, z_mean={z_mean}, seed={seed})",
            "packing_s": t_pack, "centre_grain": centre, "shells": shells, "grains_cut": len(ids),
            "grains": cl.n_grains, "dropped": len(cl.dropped), "contacts": cl.cone.z,
            "boundary_contacts": int(np.count_nonzero(cl.contacts.b < 0)), "dof": cl.dof,
            "slice_dim": cl.dof - 1, "interior_margin_t_star": float(cl.interior.t_star),
            "cluster_setup_s": cl.setup_seconds}
    return cl, info


def summarise(shares, setup, sample_s):
    """shares (chains, n, grains): per-grain ESS and split R-hat, means and their MCSE."""
    g = shares.shape[2]
    e = np.array([ess(shares[:, :, i]) for i in range(g)])
    r = np.array([split_rhat(shares[:, :, i]) for i in range(g)])
    se = np.array([mcse(shares[:, :, i]) for i in range(g)])
    total = setup + sample_s
    return {"setup_s": setup, "sample_s": sample_s, "samples_per_chain": shares.shape[1],
            "ess_worst": float(e.min()), "ess_median": float(np.median(e)),
            "ess_per_s_worst": float(e.min() / total), "ess_per_s_worst_sampling": float(e.min() / sample_s),
            "rhat_max": float(r.max()), "rhat_median": float(np.median(r)),
            "_mean": shares.mean(axis=(0, 1)), "_mcse": se}


def run_ours(cl, n, seed):
    method = cl.method_for("auto")
    s = cl.sample(1.0, n, seed=seed, chains=2, method=method)
    shares = s.per_chain(cl.mixing_values(s))
    row = summarise(shares, s.setup_seconds, s.seconds)
    info = s.ess.get(f"{method}_chains")
    row.update(tool="ours", settings=f"method='auto' -> {method}, default options, 2 chains x {n // 2}"
               f" (+ burn-in)", chains_info=info)
    return row


def hopsy_problem(cl):
    """The slice for hopsy: G z <= h, x = x_c + N T z (module docstring). Returns (problem,
    shares map (B, b0), seconds)."""
    cone = cl.cone
    t0 = time.perf_counter()
    m_eq = np.vstack([sparse.csr_matrix(cone.A).toarray(), cone.c[None, :]])
    n_basis = null_space(m_eq, rcond=1e-10)
    t_null = time.perf_counter() - t0
    xc = cl.centre                        # analytic centre on the slice (from the cluster's set-up)
    hn = n_basis / xc[:, None]
    chol = np.linalg.cholesky(hn.T @ hn)
    t_mat = np.linalg.inv(chol).T
    nt = n_basis @ t_mat
    problem = hopsy.Problem(-nt, xc)
    shares_map = (cl._incidence @ nt, cl._incidence @ xc)
    return problem, shares_map, {"null_space_s": t_null, "rounding_s": time.perf_counter() - t0 - t_null,
                                 "dim": n_basis.shape[1]}


def run_hopsy(problem, shares_map, setup, proposal, n, thinning, seed, stepsize=None, burn=0.1,
              n_chains=2):
    z0 = np.zeros(problem.A.shape[1])
    chains = [hopsy.MarkovChain(problem, proposal, starting_point=z0) for _ in range(n_chains)]
    if stepsize is not None:
        for c in chains:
            c.proposal.stepsize = stepsize
    rngs = [hopsy.RandomNumberGenerator(seed, i) for i in range(n_chains)]
    t0 = time.perf_counter()
    acc, states = hopsy.sample(chains, rngs, n_samples=n, thinning=thinning)
    dt = time.perf_counter() - t0
    b, b0 = shares_map
    shares = np.einsum("gd,cnd->cng", b, states[:, int(burn * n):]) + b0
    shares /= shares.sum(axis=2, keepdims=True)       # = 1 to round-off (c . x = 1)
    row = summarise(shares, setup, dt)
    row.update(tool="hopsy", acceptance=float(np.mean(acc)),
               settings=f"{proposal.__name__}" + (f" stepsize {stepsize:g}" if stepsize else "") +
               f", thinning {thinning}, {n_chains} chains x {n} ({int(burn * n)} dropped)")
    return row


def try_hopsy_round(problem, cap):
    """hopsy.round on the unrounded null-space problem for at most ``cap`` seconds."""
    def alarm(signum, frame):
        raise TimeoutError
    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(int(cap))
    t0 = time.perf_counter()
    try:
        return hopsy.round(problem, simplify=False), time.perf_counter() - t0
    except TimeoutError:
        return None, time.perf_counter() - t0
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def law_check(rows, ref):
    for r in rows:
        z = (r["_mean"] - ref["_mean"]) / np.sqrt(r["_mcse"] ** 2 + ref["_mcse"] ** 2)
        r["law_z_max"] = float(np.abs(z).max())
        r["law_z_over_3"] = float(np.mean(np.abs(z) > 3))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grains", type=int, default=4000, help="grains of the synthetic packing")
    ap.add_argument("--z-mean", type=float, default=6.0)
    ap.add_argument("--packing-seed", type=int, default=1)
    ap.add_argument("--size", type=int, default=1000, help="target grains of the cluster")
    ap.add_argument("--seed", type=int, default=1, help="the samplers' seed")
    ap.add_argument("--ours-samples", type=int, default=2000, help="ours: samples (paths), both chains")
    ap.add_argument("--chrr-samples", type=int, default=4000, help="hopsy CHRR: sweeps per chain")
    ap.add_argument("--billiard-samples", type=int, default=2000,
                    help="hopsy billiard walk, step size 1: steps per chain (step size 10: a fifth)")
    ap.add_argument("--hr-samples", type=int, default=200, help="hopsy uniform hit-and-run: samples per chain")
    ap.add_argument("--hopsy-round-cap", type=float, default=0.0,
                    help="seconds to let hopsy.round (PolyRound) try; 0: skip it")
    ap.add_argument("--law-size", type=int, default=60,
                    help="grains of the smaller cluster (same packing) on which hopsy's chains run "
                         "long enough to check the law against ours; 0: skip")
    ap.add_argument("--law-samples", type=int, default=20000,
                    help="hopsy CHRR samples per chain there (4 chains, 10 sweeps each); ours: 20000")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    t_wall = time.perf_counter()
    warm = Cluster.from_packing(synthetic_packing(300, z_mean=6.0, seed=2), grains=None,
                                seed_grain=150, shells=2, mu=0.0, basis="sparse")
    warm.sample(1.0, 40, seed=0, chains=2, burn=10)             # numba load, outside the timings
    cl, cluster = make_cluster(args.grains, args.z_mean, args.size, args.packing_seed)
    print(f"cluster: {cluster['grains']} grains ({cluster['dropped']} dropped), {cluster['contacts']} "
          f"contacts ({cluster['boundary_contacts']} boundary), dof {cluster['dof']}, set-up "
          f"{cluster['cluster_setup_s']:.1f} s", flush=True)
    rows = [run_ours(cl, args.ours_samples, args.seed)]
    print(f"ours done: {rows[0]['ess_worst']:.0f} worst ESS in {rows[0]['sample_s']:.0f} s", flush=True)
    hopsy_info = None
    if hopsy is not None:
        problem, shares_map, hopsy_info = hopsy_problem(cl)
        setup = cl.setup_seconds + hopsy_info["null_space_s"] + hopsy_info["rounding_s"]
        dim = hopsy_info["dim"]
        print(f"hopsy set-up: null space {hopsy_info['null_space_s']:.0f} s, Dikin rounding "
              f"{hopsy_info['rounding_s']:.1f} s", flush=True)
        for prop, n, thin, step in [
                (hopsy.UniformCoordinateHitAndRunProposal, args.chrr_samples, dim, None),
                (hopsy.BilliardWalkProposal, args.billiard_samples, 1, None),
                (hopsy.BilliardWalkProposal, max(args.billiard_samples // 5, 20), 1, 10.0),
                (hopsy.UniformHitAndRunProposal, args.hr_samples, 5, None)]:
            if n <= 0:
                continue
            rows.append(run_hopsy(problem, shares_map, setup, prop, n, thin, args.seed, step))
            print(f"hopsy {rows[-1]['settings']}: {rows[-1]['ess_worst']:.1f} worst ESS in "
                  f"{rows[-1]['sample_s']:.0f} s", flush=True)
        if args.hopsy_round_cap > 0:
            raw = hopsy.Problem(*_unrounded(cl))
            rounded, t_round = try_hopsy_round(raw, args.hopsy_round_cap)
            hopsy_info["hopsy_round_s"] = t_round
            hopsy_info["hopsy_round_finished"] = rounded is not None
    ours = rows[0]
    law_check(rows[1:], ours)
    law = None
    if hopsy is not None and args.law_size > 0:
        law = law_stage(args)
        print(f"law check on {law['cluster']['grains']} grains (dof {law['cluster']['dof']}): "
              f"hopsy CHRR worst ESS {law['hopsy']['ess_worst']:.0f}, ours {law['ours']['ess_worst']:.0f}; "
              f"mean shares max |z| {law['hopsy']['law_z_max']:.2f}, fraction |z| > 3: "
              f"{law['hopsy']['law_z_over_3']:.3f} (of {law['cluster']['grains']} grains)", flush=True)
    for r in rows:
        # chains that have not converged (R-hat > RHAT_OK) have an ESS no estimator measures:
        # count at most one effective sample per half-chain (generous to them)
        r["converged"] = r["rhat_max"] <= RHAT_OK
        n_chains = 2 * (4 if "4 chains" in r["settings"] else 2)
        r["ess_worst_bound"] = r["ess_worst"] if r["converged"] else max(r["ess_worst"], n_chains)
        r["ess_per_s_worst_bound"] = r["ess_worst_bound"] / (r["setup_s"] + r["sample_s"])
        r["ratio_ours_to_this"] = ours["ess_per_s_worst"] / r["ess_per_s_worst_bound"]
    best = max(rows[1:], key=lambda r: r["ess_per_s_worst_bound"]) if len(rows) > 1 else None
    print(f"\nShares p_i/P of {cluster['grains']} grains (dof {cluster['dof']}); ESS/s includes set-up")
    print("| tool | settings | set-up s | sampling s | ESS worst / median | worst ESS/s | R-hat max | "
          "mean shares vs ours: max abs z (frac > 3) | ours / this (at least) |")
    print("|" + "---|" * 9)
    for r in rows:
        law_col = "-" if r is ours else f"{r['law_z_max']:.1f} ({r['law_z_over_3']:.3f})"
        print(f"| {r['tool']} | {r['settings']} | {r['setup_s']:.1f} | {r['sample_s']:.1f} | "
              f"{r['ess_worst']:.1f} / {r['ess_median']:.0f} | {r['ess_per_s_worst']:.3g}"
              f"{'' if r['converged'] else ' (not converged; <= %.3g)' % r['ess_per_s_worst_bound']} | "
              f"{r['rhat_max']:.3f} | {law_col} | {r['ratio_ours_to_this']:.1f}x |")
    if best is not None:
        print(f"\nours / best other (set-up included): >= {best['ratio_ours_to_this']:.0f}x "
              f"({best['tool']}, {best['settings']}; its worst ESS counted as "
              f"{best['ess_worst_bound']:.0f}); sampling alone: >= "
              f"{ours['ess_per_s_worst_sampling'] * best['sample_s'] / best['ess_worst_bound']:.0f}x")
    out = {"cluster": cluster, "hopsy_setup": hopsy_info, "dingo": DINGO, "law_check": law,
           "rows": [{k: v for k, v in r.items() if not k.startswith("_")} for r in rows],
           "best_other": None if best is None else best["settings"],
           "ratio_vs_best_at_least": None if best is None else best["ratio_ours_to_this"],
           "ratio_vs_best_sampling_at_least": None if best is None else
           ours["ess_per_s_worst_sampling"] * best["sample_s"] / best["ess_worst_bound"],
           "wall_s": time.perf_counter() - t_wall,
           "max_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
    if args.json:
        write_json_atomic(args.json, {**out, "provenance": provenance(
            **vars(args), hopsy=None if hopsy is None else hopsy.__version__)})


def law_stage(args):
    """Ours and hopsy's CHRR on a smaller cluster of the same packing, long enough for hopsy to
    converge: their mean shares per grain must agree within the Monte Carlo errors."""
    cl, info = make_cluster(args.grains, args.z_mean, args.law_size, args.packing_seed)
    ours = run_ours(cl, 20000, args.seed)
    problem, shares_map, _ = hopsy_problem(cl)
    h = run_hopsy(problem, shares_map, 0.0, hopsy.UniformCoordinateHitAndRunProposal,
                  args.law_samples, 10 * problem.A.shape[1], args.seed, n_chains=4)
    law_check([h], ours)
    strip = lambda r: {k: v for k, v in r.items() if not k.startswith("_") and k != "chains_info"}
    return {"cluster": info, "ours": strip(ours), "hopsy": strip(h)}


def _unrounded(cl):
    """(G, h) of the slice in orthonormal null-space coordinates about the analytic centre."""
    cone = cl.cone
    n_basis = null_space(np.vstack([sparse.csr_matrix(cone.A).toarray(), cone.c[None, :]]), rcond=1e-10)
    return -n_basis, cl.centre


if __name__ == "__main__":
    main()
