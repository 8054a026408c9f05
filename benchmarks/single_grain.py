"""Speed against error of the single-grain samplers, side by side with hopsy, in one process.

    python benchmarks/single_grain.py [--samples N] [--json OUT] [--cases SUBSTR ...]

Per case (frictionless z = 6, 8, 12 typical and near-degenerate, frictional z = 4, 6) and per
variant: hit-and-run steps/s, ESS/s of p and of u = f_1/p over the sampling time, ESS_u per
second of user time (the wall clock of what a user waits for on a fresh model of this grain:
construction, set-up (rounding or triangulation), sampling, packaging: "user s"), the time of
the first read of the ESS summary (``s.ess``, computed on demand: "summary s"), set-up time per
grain (median over several grains of the same kind, after a warm-up so numba's one-off loading
is excluded), and the error of k-hat (moments) against the exact dof in units of its standard
error. hopsy (optional) is run on the same grain: rounded slice, uniform coordinate hit-and-run,
p drawn from Gamma; its user time is its set-up (constraints, rounding) + sampling, and its best
thinning (by ESS_u per second of that) is kept. The ratio columns divide by hopsy's ESS_u per
user second: ours by user time (the goal's measure, set-up included), ours with our ESS summary
added (hopsy's ESS is computed outside its timing), and sampling alone. Ratios between rows are
what to read: the machines are shared and noisy. The row marked "auto" is the sampler
``method='auto'`` runs.
"""
from __future__ import annotations

import argparse
import math
import time

import numpy as np

from ensembles.forces.samplers.exact import triangulation
from ensembles.forces.samplers.hit_and_run import rounding
from ensembles.forces import SingleGrain, near_degenerate_grain, random_grain
from ensembles.provenance import provenance, write_json_atomic
from ensembles.stats import ess, fit_moments

try:
    import hopsy
except ImportError:      # optional comparison
    hopsy = None

CASES = [  # name, z, d, mu, t* z of a near-degenerate grain (None: typical random steric grain)
    ("z=6 typical", 6, 3, 0.0, None), ("z=8 typical", 8, 3, 0.0, None), ("z=12 typical", 12, 3, 0.0, None),
    ("z=6 degenerate", 6, 3, 0.0, 1e-4), ("z=8 degenerate", 8, 3, 0.0, 1e-4),
    ("z=12 degenerate", 12, 3, 0.0, 1e-4),
    ("z=4 mu=0.5", 4, 3, 0.5, None), ("z=6 mu=0.5", 6, 3, 0.5, None),
]
VARIANTS = ("plain", "rounded", "factorised", "exact")
#: The exact sampler is benchmarked up to this slice dimension (z = 12 frictionless: 8; its
#: pulling triangulation takes ~0.2 s there, qhull's Delaunay took 7-10 s).
EXACT_MAX_DIM = 8


def make_grain(z, d, mu, tz, seed):
    rng = np.random.default_rng(seed)
    if tz is None:
        return random_grain(z, d, mu=mu, rng=rng)
    return near_degenerate_grain(z, d, tz, rng=rng)


def setup_ms(z, d, mu, tz, method, n_grains=7):
    """Median set-up (construction + rounding or triangulation) per grain, in ms."""
    times = []
    for i in range(n_grains):
        normals = make_grain(z, d, mu, tz, 1000 + i)
        t0 = time.perf_counter()
        g = SingleGrain(normals, mu=mu)
        if method == "exact":
            triangulation(g)
        elif method != "plain":
            rounding(g, 0)
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def khat_error(p, dof, ess_p):
    fit = fit_moments(p)
    return (fit.k - dof) / (fit.k_err * math.sqrt(len(p) / max(ess_p, 1.0)))


def run_ours(normals, mu, method, n):
    """One variant on a fresh model of these normals: its set-up is its own. ``user_s`` is what a
    user waits for, by the wall clock: the model's construction and the sample() call (set-up,
    sampling, packaging); ``summary_s`` is the first read of ``s.ess`` (computed on demand)."""
    t0 = time.perf_counter()
    g = SingleGrain(normals, mu=mu)
    s = g.sample(1.0, n, seed=1, method=method)
    user = time.perf_counter() - t0
    t0 = time.perf_counter()
    summary = s.ess
    summary_s = time.perf_counter() - t0
    total = s.seconds + s.setup_seconds
    ess_u = summary["f1_over_p"]
    return {"steps_per_s": s.steps / s.seconds if s.steps else float("nan"),
            "ess_p_per_s": summary["pressure"] / s.seconds, "ess_u_per_s": ess_u / s.seconds,
            "ess_u_per_s_total": ess_u / total, "ess_u": ess_u,
            "ess_u_per_s_user": ess_u / user, "ess_u_per_s_user_summary": ess_u / (user + summary_s),
            "k_err_sigma": khat_error(s.pressure, g.dof, summary["pressure"]), "seconds": s.seconds,
            "grain_setup_s": s.setup_seconds, "user_s": user, "summary_s": summary_s}


def run_hopsy(g, n):
    """hopsy's best on the frictionless slice; None for frictional grains (no exact cones)."""
    if hopsy is None or g.mu > 0:
        return None
    z = g.z
    t0 = time.perf_counter()
    prob = hopsy.Problem(-np.eye(z), np.zeros(z))
    prob = hopsy.add_equality_constraints(prob, np.vstack([g.normals.T, np.ones((1, z))]),
                                          np.r_[np.zeros(g.d), 1.0])
    prob = hopsy.round(prob)
    x0 = hopsy.transform(prob, [g.interior.x])[0]
    setup = time.perf_counter() - t0
    best = None
    for thinning in sorted({1, g.dof - 1}):
        chain = hopsy.MarkovChain(prob, hopsy.UniformCoordinateHitAndRunProposal, starting_point=x0)
        rng = hopsy.RandomNumberGenerator(1)
        t0 = time.perf_counter()
        _, states = hopsy.sample(chain, rng, n_samples=n, thinning=thinning)
        p = np.random.default_rng(1).gamma(g.dof, 1.0, n)
        dt = time.perf_counter() - t0
        u = states[0][:, 0]
        row = {"steps_per_s": n * thinning / dt, "ess_p_per_s": ess(p) / dt, "ess_u_per_s": ess(u) / dt,
               "ess_u_per_s_total": ess(u) / (dt + setup), "ess_u": ess(u),
               "k_err_sigma": khat_error(p, g.dof, ess(p)), "seconds": dt, "grain_setup_s": setup,
               "setup_ms": 1e3 * setup, "thinning": thinning, "user_s": dt + setup,
               "ess_u_per_s_user": ess(u) / (dt + setup), "summary_s": float("nan")}
        if best is None or row["ess_u_per_s_total"] > best["ess_u_per_s_total"]:
            best = row
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=200_000)
    ap.add_argument("--json", default=None)
    ap.add_argument("--cases", nargs="*", default=None,
                    help="run only the cases whose name contains one of these strings")
    ap.add_argument("--variants", nargs="*", default=list(VARIANTS), choices=VARIANTS)
    args = ap.parse_args(argv)
    warm = SingleGrain(random_grain(6, 3, mu=0.5, rng=0), mu=0.5)
    for m in ("factorised", "rounded", "plain"):
        warm.sample(1.0, 1000, seed=0, method=m)            # numba load, outside the timings
    SingleGrain(random_grain(6, 3, rng=0)).sample(1.0, 1000, seed=0)
    SingleGrain(random_grain(10, 3, rng=0)).sample(1.0, 1000, seed=0, method="exact")
    rows = []
    header = ("| case | dof | t* z | variant | steps/s | ESS_p/s | ESS_u/s | ESS_u/s user | "
              "user s | summary s | set-up ms (median) | k-hat err (sigma) | "
              "vs hopsy (user time) | vs hopsy (user + our ESS summary) | vs hopsy (sampling) |")
    print(header)
    print("|" + "---|" * 15)
    cases = [c for c in CASES if args.cases is None or any(k in c[0] for k in args.cases)]
    for name, z, d, mu, tz in cases:
        normals = make_grain(z, d, mu, tz, 7)
        g = SingleGrain(normals, mu=mu)
        auto = g.method_for("auto", n=args.samples)
        res = {}
        for method in args.variants:
            if method == "exact" and (mu > 0 or g.dof - 1 > EXACT_MAX_DIM):
                continue
            r = run_ours(normals, mu, method, args.samples)
            r["setup_ms"] = setup_ms(z, d, mu, tz, method)
            res[method] = r
        h = run_hopsy(g, args.samples)
        if h is not None:
            res["hopsy"] = h
        for method, r in res.items():
            def vs(key, hkey="ess_u_per_s_user"):
                return f"{r[key] / h[hkey]:.1f}x" if h is not None and key in r else "n/a"
            steps = "-" if not np.isfinite(r["steps_per_s"]) else f"{r['steps_per_s']:.3g}"
            label = method + (" (auto)" if method == auto else "")
            summary = "-" if not np.isfinite(r["summary_s"]) else f"{r['summary_s']:.2f}"
            with_summary = vs("ess_u_per_s_user_summary") if method != "hopsy" else "1.0x"
            print(f"| {name} | {g.dof} | {g.t_star * z:.2g} | {label} | {steps} | "
                  f"{r['ess_p_per_s']:.3g} | {r['ess_u_per_s']:.3g} | {r['ess_u_per_s_user']:.3g} | "
                  f"{r['user_s']:.2f} | {summary} | {r['setup_ms']:.2f} | "
                  f"{r['k_err_sigma']:+.1f} | {vs('ess_u_per_s_user')} | {with_summary} | "
                  f"{vs('ess_u_per_s', 'ess_u_per_s')} |", flush=True)
            rows.append({"case": name, "z": z, "d": d, "mu": mu, "dof": g.dof, "t_star_z": g.t_star * z,
                         "variant": method, "auto": method == auto, **r})
    if args.json:
        write_json_atomic(args.json, {"rows": rows, "provenance": provenance(**vars(args),
                                      hopsy=None if hopsy is None else hopsy.__version__)})
    if hopsy is None:
        print("hopsy is not installed (pip install '.[bench]'): no comparison column")


if __name__ == "__main__":
    main()
