"""Command line: ``granular-ensembles`` / ``python -m ensembles``.

    granular-ensembles grain --z 8 --mu 0.5 --alpha 2 --samples 100000 --seed 1 --json OUT
    granular-ensembles scan --out results/alpha_scan      (alpha^-1 scan, studies.alpha_scan)
    granular-ensembles reproduce --out results            (paper table from the shipped packings)
"""
from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from .errors import EnsembleError
from .forces import SingleGrain, random_grain
from .provenance import provenance, write_json_atomic
from .stats import fit_moments


def grain_report(samples, grain: SingleGrain) -> dict:
    """dof, k-hat and theta-hat (moments, Eq. 9) with error bars, ESS, timings of one run."""
    p = samples.pressure
    fit = fit_moments(p, 0.0)
    # the asymptotic errors assume iid values: inflate by sqrt(n / ESS) for correlated chains
    inflate = math.sqrt(samples.n / max(samples.ess["pressure"], 1.0))
    return {
        "z": grain.z, "d": grain.d, "mu": grain.mu, "f_max": grain.f_max, "dof": grain.dof,
        "t_star": grain.t_star, "method": samples.method, "alpha": samples.alpha,
        "samples": samples.n, "chains": samples.chains,
        "k_hat": fit.k, "k_err": fit.k_err * inflate,
        "theta_hat": fit.theta, "theta_err": fit.theta_err * inflate, "alpha_inv": 1.0 / samples.alpha,
        "error_bars": "delta method on moments, inflated by sqrt(n/ESS_p)",
        "ess_pressure": samples.ess["pressure"], "ess_f1_over_p": samples.ess["f1_over_p"],
        "ess_min_f_over_p": samples.ess["min_f_over_p"],
        "seconds": samples.seconds, "setup_seconds": samples.setup_seconds,
    }


def _print_report(r: dict) -> None:
    print(f"grain: z={r['z']} d={r['d']} mu={r['mu']:g} f_max={r['f_max']} dof={r['dof']} "
          f"t*={r['t_star']:.3g}")
    print(f"sampler: {r['method']}, {r['samples']} samples in {r['chains']} chain(s), "
          f"{r['seconds']:.3f} s (+ set-up {1e3 * r['setup_seconds']:.2f} ms)")
    print(f"k-hat     = {r['k_hat']:.4f} +- {r['k_err']:.4f}   (dof = {r['dof']})")
    print(f"theta-hat = {r['theta_hat']:.5g} +- {r['theta_err']:.2g}   (1/alpha = {r['alpha_inv']:.5g})")
    print(f"ESS: p {r['ess_pressure']:.0f}, f_1/p {r['ess_f1_over_p']:.0f}, "
          f"min_j f_j/p {r['ess_min_f_over_p']:.0f}")


def cmd_grain(args) -> int:
    if args.normals:
        normals = np.loadtxt(args.normals, ndmin=2)
    else:
        normals = random_grain(args.z, args.d, mu=args.mu, rng=np.random.default_rng(args.seed))
    grain = SingleGrain(normals, mu=args.mu, f_max=args.f_max)
    samples = grain.sample(args.alpha, args.samples, seed=args.seed, chains=args.chains,
                           method=args.method, progress=args.progress)
    report = grain_report(samples, grain)
    _print_report(report)
    if args.json:
        report["normals"] = grain.normals
        report["provenance"] = provenance(**{k: v for k, v in vars(args).items()
                                                              if k != "func"})
        write_json_atomic(args.json, report)
        print(f"wrote {args.json}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="granular-ensembles", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    for name, module in STUDIES.items():
        sub.add_parser(name, help=f"run {module} (see its --help)", add_help=False)
    g = sub.add_parser("grain", help="sample the force network ensemble of one grain")
    g.add_argument("--z", type=int, default=8, help="contact number of a random steric grain")
    g.add_argument("--d", type=int, default=3, choices=(2, 3), help="dimension")
    g.add_argument("--normals", help="text file of contact normals, one row per contact (overrides --z/--d)")
    g.add_argument("--mu", type=float, default=0.0, help="friction coefficient (0 = frictionless)")
    g.add_argument("--f-max", type=float, default=None, help="cap on normal forces")
    g.add_argument("--alpha", type=float, default=1.0, help="inverse angoricity alpha")
    g.add_argument("--samples", type=int, default=100000)
    g.add_argument("--chains", type=int, default=1)
    g.add_argument("--seed", type=int, default=None)
    g.add_argument("--method", default="auto", choices=("auto", "exact", "factorised", "rounded", "plain"))
    g.add_argument("--json", help="write the report with provenance to this JSON file")
    g.add_argument("--progress", action="store_true", help="show a progress bar")
    g.set_defaults(func=cmd_grain)
    return parser


#: Subcommands implemented by a study module's own ``main(argv)``.
STUDIES = {"scan": "studies.alpha_scan", "reproduce": "studies.reproduce_paper"}


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] in STUDIES:
        import importlib
        return importlib.import_module(STUDIES[argv[0]]).main(argv[1:])
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except EnsembleError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
