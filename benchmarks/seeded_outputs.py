"""Seeded outputs of the samplers, to show that a refactor moved nothing (issue #17).

    OPENBLAS_NUM_THREADS=1 python benchmarks/seeded_outputs.py OUT.json [--compare BEFORE.json]

(one BLAS thread: with several, the set-up of the stress-boundary clusters differs in the last
bits from run to run, and their chains then diverge: 2026-12-17, the committed code gave DIFF
for 'cluster stress rounded' and 'cluster stress rhmc' with the default threads, first rhmc
sample equal to 1e-12, and all 12 SAME with OPENBLAS_NUM_THREADS=1.)

Runs six single-grain cases (exact, factorised, plain, rounded with a cap, auto; mu = 0 and 0.5)
and six one-shell clusters of the 55.5 Pa packing (billiard, local, rounded with free, stress
and fixed boundaries, rhmc with stress) at fixed seeds, and writes per case the mean p, the mean
f_j/p, the first three f_0 and the ESS summary. ``--compare`` prints SAME or DIFF per case
against an earlier file (bitwise: run both on the same machine and libraries). An intended
change of an algorithm makes its cases DIFF; the law tests then say whether it is still right.
Record: records/benchmarks/seeded_outputs_2026-12-16.json (code of commit d250ec6, before the
restructuring; every case SAME after it).
"""
from __future__ import annotations

import argparse
import json
import sys
import warnings

import numpy as np

import dem_reference
from ensembles import SingleGrain, random_grain
from ensembles.forces import Cluster

GRAINS = [(6, 0.0, None, "exact"), (8, 0.0, None, "factorised"), (8, 0.5, None, "factorised"),
          (6, 0.5, None, "plain"), (6, 0.5, 2.0, "rounded"), (12, 0.0, None, "auto")]
CLUSTERS = [("free", "billiard"), ("free", "local"), ("free", "rounded"), ("stress", "rounded"),
            ("fixed", "rounded"), ("stress", "rhmc")]


def summary(s) -> dict:
    r = s.normal / s.pressure[:, None]
    out = {"p_mean": float(s.pressure.mean()), "f_over_p_mean": r.mean(0).tolist(),
           "f0_first": s.normal[:3, 0].tolist(),
           "ess": {k: v for k, v in s.ess.items() if isinstance(v, float)}}
    if s.grain_pressure is not None:
        out["gp_mean"] = s.grain_pressure.mean(0)[:10].tolist()
    return out


def outputs() -> dict:
    out = {}
    for z, mu, fmax, method in GRAINS:
        g = SingleGrain(random_grain(z, 3, mu=mu, rng=np.random.default_rng(1)), mu=mu, f_max=fmax)
        out[f"grain z{z} mu{mu} fmax{fmax} {method}"] = summary(
            g.sample(2.0, 4000, seed=3, chains=2, method=method))
    pk = dem_reference.load(dem_reference.reference(55.5))
    for boundary, method in CLUSTERS:
        key = f"cluster {boundary} {method}"
        try:
            cl = Cluster.from_packing(pk, seed_grain=1234, shells=1, mu=0.5, boundary=boundary)
            out[key] = summary(cl.sample(1 / 4.8e-3, 400, seed=1, chains=2, method=method))
        except Exception as err:  # noqa: BLE001 - the error text is part of the record
            out[key] = f"{type(err).__name__}: {err}"
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("out", help="JSON file to write")
    ap.add_argument("--compare", help="an earlier output of this script (default: none)")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore")
    res = outputs()
    with open(args.out, "w") as fh:
        json.dump(res, fh, indent=1)
    if args.compare:
        before = json.load(open(args.compare))
        for k in before:
            print(k, "SAME" if before[k] == res.get(k) else "DIFF")
    return 0


if __name__ == "__main__":
    sys.exit(main())
