"""Whole-interior clusters with fixed boundary stress: does the feasible set have an interior?

`OPENBLAS_NUM_THREADS=1 python benchmarks/stress_feasibility.py 13.9 27.8 55.5 111.1 222.2 --json
records/benchmarks/results_stress_feasibility.json`: per shipped packing (wall pressure in Pa), the
interior non-rattler grains as one cluster with `boundary='stress'`; prints and writes dof and the
interior point's margin t*, or the InfeasibleContactsError's t* (reported, not sampled).
"""
import argparse
import time

import dem_reference
from ensembles.errors import InfeasibleContactsError
from ensembles.forces import Cluster
from ensembles.provenance import provenance, write_json_atomic


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("pressures", nargs="+", type=float, help="shipped packings' wall pressures (Pa)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    out = {}
    for P in args.pressures:
        pk = dem_reference.load(dem_reference.reference(P))
        ids = dem_reference.analyse(pk).select(interior=True, rattler=False).id
        t0 = time.perf_counter()
        try:
            cl = Cluster.from_packing(pk, grains=ids, mu=pk.mu,
                                      boundary="stress", basis="sparse")
            row = {"interior": True, "grains": cl.n_grains, "dof": cl.dof, "t_star": cl.interior.t_star,
                   "dem_residual": cl.dem_residual, "dem_cone_excess": cl.dem_cone_excess,
                   "dem_outside": cl.dem_outside}
        except InfeasibleContactsError as err:
            row = {"interior": False, "t_star": err.t_star, "error": str(err)}
        row["seconds"] = time.perf_counter() - t0
        out[str(P)] = row
        print(P, {k: v for k, v in row.items() if k != "error"}, flush=True)
        if args.json:
            write_json_atomic(args.json, {"packings": out, "provenance": provenance(**vars(args))})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
