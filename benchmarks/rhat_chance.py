"""The largest split R-hat over many grains that chance alone gives (issue #21 goal 1's R-hat).

    python benchmarks/rhat_chance.py --grains 3389 --ess 100 200 667 1250 2500 --reps 200

A cluster run reports split R-hat (``ensembles.stats.split_rhat``, 2 chains cut in halves) of
every grain's share and its maximum. For chains that have mixed, each grain's R-hat still
scatters: its half-chain means differ by their Monte Carlo error, of relative size ~ 1 /
sqrt(ESS). Here each of ``--grains`` independent quantities is drawn as 2 chains of iid normal
draws, ESS / 2 each (an effective sample per draw), and the maximum R-hat over the grains is
recorded, ``--reps`` times per ESS: its median and 5-95% range, and how often it stays <= 1.01.
Independent grains give the largest maximum (correlated shares have fewer independent chances).
"""
from __future__ import annotations

import argparse

import numpy as np

from ensembles.provenance import provenance, write_json_atomic
from ensembles.stats import split_rhat


def max_rhat(grains, ess, rng):
    n = max(4, int(round(ess / 2)))
    draws = rng.standard_normal((grains, 2, n))
    return max(split_rhat(d) for d in draws)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grains", type=int, default=3389)
    ap.add_argument("--ess", type=float, nargs="+", default=[100, 200, 667, 1250, 2500])
    ap.add_argument("--reps", type=int, default=200)
    ap.add_argument("--threshold", type=float, default=1.01)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    rows = []
    print(f"| ESS per grain | max R-hat median | 5-95% | P(max <= {args.threshold:g}) |")
    print("|---|---|---|---|")
    for e in args.ess:
        m = np.array([max_rhat(args.grains, e, rng) for _ in range(args.reps)])
        row = {"ess": e, "max_rhat_median": float(np.median(m)),
               "max_rhat_5": float(np.quantile(m, 0.05)), "max_rhat_95": float(np.quantile(m, 0.95)),
               "p_below_threshold": float(np.mean(m <= args.threshold))}
        rows.append(row)
        print(f"| {e:g} | {row['max_rhat_median']:.4f} | {row['max_rhat_5']:.4f}-{row['max_rhat_95']:.4f} | "
              f"{row['p_below_threshold']:.2f} |", flush=True)
    if args.json:
        write_json_atomic(args.json, {"rows": rows, "provenance": provenance(**vars(args))})


if __name__ == "__main__":
    main()
