"""Command line: ``granular-ensembles`` / ``python -m ensembles``.

    granular-ensembles grain --z 8 --mu 0.5 --alpha 2 --samples 100000 --seed 1 --json OUT
    granular-ensembles analyse RUN --out OUT     (per-grain table, summary, OVITO dumps, Fig. 1-3)
    granular-ensembles scan --out results/alpha_scan      (alpha^-1 scan)
    granular-ensembles reproduce --out results            (paper table from the shipped packings)

The study commands (analyse, scan, reproduce, ...) are not part of the library: installed
packages declare them as entry points of the group ``granular_ensembles.commands`` (``name =
"module:main"``, ``main(argv) -> int``), and this command lists and runs whatever is declared
there.
"""
from __future__ import annotations

import argparse
import sys

#: entry-point group of the subcommands implemented by other packages (the studies)
COMMANDS_GROUP = "granular_ensembles.commands"
METHODS = ("auto", "exact", "factorised", "rounded", "plain")


def plugin_commands() -> dict:
    """{name: entry point} of the installed ``granular_ensembles.commands`` entry points."""
    from importlib.metadata import entry_points
    return {ep.name: ep for ep in entry_points(group=COMMANDS_GROUP)}


def _summary_line(ep) -> str:
    """First line of the docstring of an entry point's module, read without importing it."""
    import ast
    from importlib.util import find_spec
    module = ep.value.split(":")[0]
    try:
        spec = find_spec(module)
        with open(spec.origin, encoding="utf-8") as fh:
            doc = ast.get_docstring(ast.parse(fh.read())) or ""
    except (ImportError, AttributeError, OSError, SyntaxError, TypeError, ValueError):
        doc = ""
    first = doc.strip().splitlines()[0].rstrip(".") if doc.strip() else "run it"
    return f"{first} [{module}; see its --help]"


# --------------------------------------------------------------------------- grain
def grain_report(samples, grain) -> dict:
    """dof, k-hat and theta-hat (moments, Eq. 9) with error bars, ESS, timings of one run."""
    import math

    from .stats import fit_moments, mcse_between_chains
    p = samples.pressure
    fit = fit_moments(p, 0.0)
    # the asymptotic errors assume iid values: inflate by sqrt(n / ESS) for correlated chains,
    # or, with several chains, by the between-chain error of <p> over its iid one if larger
    inflate = math.sqrt(samples.n / max(samples.ess["pressure"], 1.0))
    how = "delta method on moments, inflated by sqrt(n/ESS_p)"
    if samples.chains > 1 and p.std() > 0:
        between = mcse_between_chains(samples.per_chain(p)) / (p.std(ddof=1) / math.sqrt(samples.n))
        if between > inflate:
            inflate = between
            how = ("delta method on moments, inflated by the between-chain error of <p> over its "
                   "iid error (larger than sqrt(n/ESS_p))")
    return {
        "z": grain.z, "d": grain.d, "mu": grain.mu, "f_max": grain.f_max, "dof": grain.dof,
        "t_star": grain.t_star, "method": samples.method, "alpha": samples.alpha,
        "samples": samples.n, "chains": samples.chains,
        "k_hat": fit.k, "k_err": fit.k_err * inflate,
        "theta_hat": fit.theta, "theta_err": fit.theta_err * inflate, "alpha_inv": 1.0 / samples.alpha,
        "error_bars": how, "error_inflation": inflate,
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
    import numpy as np

    from .forces import SingleGrain, random_grain
    from .provenance import provenance, write_json_atomic
    if args.normals:
        try:
            normals = np.loadtxt(args.normals, ndmin=2)
        except (OSError, ValueError) as err:
            print(f"error: cannot read --normals {args.normals}: {err} (a text file, one contact "
                  "normal per row, d = 2 or 3 columns)", file=sys.stderr)
            return 2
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


def _add_grain(sub) -> None:
    g = sub.add_parser("grain", help="sample the force network ensemble of one grain")
    g.add_argument("--z", type=int, default=8, help="contact number of a random steric grain (default 8)")
    g.add_argument("--d", type=int, default=3, choices=(2, 3), help="dimension (default 3)")
    g.add_argument("--normals", help="text file of contact normals, one row per contact; overrides "
                                     "--z/--d (default: a random grain)")
    g.add_argument("--mu", type=float, default=0.0, help="friction coefficient (default 0, frictionless)")
    g.add_argument("--f-max", type=float, default=None, help="cap on normal forces (default: none)")
    g.add_argument("--alpha", type=float, default=1.0, help="inverse angoricity alpha (default 1)")
    g.add_argument("--samples", type=int, default=100000, help="samples to draw (default 100000)")
    g.add_argument("--chains", type=int, default=1, help="independent chains (default 1)")
    g.add_argument("--seed", type=int, default=None, help="random seed (default: fresh entropy)")
    g.add_argument("--method", default="auto", choices=METHODS,
                   help="sampler (default auto: exact for small frictionless grains, factorised "
                        "otherwise, rounded with --f-max)")
    g.add_argument("--json", help="write the report with provenance to this JSON file (default: not written)")
    g.add_argument("--progress", action="store_true", help="show a progress bar (default: off)")
    g.set_defaults(func=cmd_grain)


# --------------------------------------------------------------------------- main
#: the library's own subcommands; an entry point of the same name is ignored
BUILTIN = ("grain",)


def build_parser(commands=None) -> argparse.ArgumentParser:
    commands = plugin_commands() if commands is None else commands
    parser = argparse.ArgumentParser(prog="granular-ensembles", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    _add_grain(sub)
    for name, ep in sorted(commands.items()):
        if name not in BUILTIN:
            sub.add_parser(name, help=_summary_line(ep), add_help=False)
    return parser


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    commands = plugin_commands()
    if argv and argv[0] in commands and argv[0] not in BUILTIN:
        return commands[argv[0]].load()(argv[1:])
    args = build_parser(commands).parse_args(argv)
    from .errors import EnsembleError
    try:
        return args.func(args)
    except EnsembleError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
