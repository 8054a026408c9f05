"""Variants of the billiard's paths side by side on one cluster: seconds per reflection and
bitwise equality of the paths (issue #21).

    python benchmarks/cluster_kernels.py --packing dem_reference/packings/P55.5 --size 1000
    python benchmarks/cluster_kernels.py --packing dem_reference/packings/P55.5 --size interior --paths 6

One cluster (as in benchmarks/cluster.py), one chain per variant (``VARIANTS``: BilliardOptions) at
the Dikin metric, each with every projector column cached in its own layout; ``--warm`` paths
fill the caches. Then each of ``--paths`` paths runs once per kernel from the same point with
the same generator state, in alternating order, and the chains go on from the first's end. Prints per kernel the seconds
(column fills left out: the same for all) and reflections and, per path, whether the kernels' end points are bitwise equal. One process,
one core; read the ratio.
"""
from __future__ import annotations

import copy
import time

import numpy as np

from cluster import cluster_parser, free_cluster
from ensembles.forces.samplers import billiard
from ensembles.forces.barrier_metric import constraint_rows
from ensembles.provenance import provenance, write_json_atomic


VARIANTS = {"huge": billiard.BilliardOptions(huge_pages=True),
            "nohuge": billiard.BilliardOptions(huge_pages=False),
            "f64": billiard.BilliardOptions(cache_dtype="float64"),
            "f32": billiard.BilliardOptions(cache_dtype="float32")}


def variant(spec):
    return VARIANTS[spec]


def timed(fill, spent):
    def run(j, slot):
        t = time.perf_counter()
        fill(j, slot)
        spent[0] += time.perf_counter() - t
    return run


def main(argv=None):
    ap = cluster_parser(__doc__)
    ap.add_argument("--warm", type=int, default=20)
    ap.add_argument("--paths", type=int, default=10)
    ap.add_argument("--kernels", nargs="+", default=["nohuge", "huge"], choices=sorted(VARIANTS),
                    help="variants (BilliardOptions): the cache in huge pages or not, its "
                         "columns in float64 or float32 (f32's paths are not bitwise f64's)")
    args = ap.parse_args(argv)
    cl, _ = free_cluster(args)
    cone = cl.cone
    start = constraint_rows(cl)[3][0]
    blocks = billiard.dikin_blocks(cone, start)
    chains = {k: billiard.BilliardChain(cone, start, blocks, 5.0 * np.sqrt(cl.dof), burn=0,
                                        options=variant(k)) for k in args.kernels}
    fills = {k: [0.0] for k in args.kernels}
    for k, chain in chains.items():
        chain.cache.fill = timed(chain.cache.fill, fills[k])
    print(f"{cl.n_grains} grains, {cone.z} contacts, m = {cone.m}, dof = {cl.dof}", flush=True)
    rng = np.random.default_rng(5)
    ref = args.kernels[0]
    for _ in range(args.warm):          # each chain fills its own cache along the same paths
        state = copy.deepcopy(rng.bit_generator.state)
        for k, chain in chains.items():
            rng.bit_generator.state = copy.deepcopy(state)
            chain.x = chains[ref].x.copy()
            chain.step(rng)
    print(f"warm: {chains[ref].cache.used} of {cone.z} contacts cached", flush=True)
    seconds = {k: 0.0 for k in args.kernels}
    for spent in fills.values():
        spent[0] = 0.0
    reflections = {k: 0 for k in args.kernels}
    same = []
    for p in range(args.paths):
        x0, state = chains[ref].x.copy(), copy.deepcopy(rng.bit_generator.state)
        ends = {}
        order = args.kernels if p % 2 == 0 else args.kernels[::-1]
        for kern in order:
            chain = chains[kern]
            chain.x = x0.copy()
            r0 = chain.reflections
            rng.bit_generator.state = copy.deepcopy(state)
            t = time.perf_counter()
            chain.step(rng)
            seconds[kern] += time.perf_counter() - t - fills[kern][0]
            fills[kern][0] = 0.0
            reflections[kern] += chain.reflections - r0
            ends[kern] = (chain.x.copy(), chain.reflections - r0)
        eq = all(np.array_equal(ends[ref][0], e[0]) for e in ends.values())
        same.append(bool(eq))
        print(f"  path {p + 1}: {ends[ref][1]} reflections, " + ", ".join(
            f"{k} {1e6 * seconds[k] / max(reflections[k], 1):.1f} us" for k in args.kernels)
              + f" per reflection so far; end points {'bitwise equal' if eq else 'DIFFER'}", flush=True)
    per = {k: seconds[k] / max(reflections[k], 1) for k in args.kernels}
    print(" | ".join(f"{k}: {1e6 * per[k]:.1f} us/reflection ({per[ref] / per[k]:.2f}x {ref})"
                     for k in args.kernels), "| all paths bitwise equal:", all(same))
    if args.json:
        write_json_atomic(args.json, {
            "grains": cl.n_grains, "contacts": cone.z, "m": cone.m, "dof": cl.dof,
            "seconds": seconds, "reflections": reflections,
            "us_per_reflection": {k: 1e6 * v for k, v in per.items()},
            "speedup_vs_" + ref: {k: per[ref] / per[k] for k in args.kernels},
            "bitwise_equal_paths": same, "provenance": provenance(**vars(args))})


if __name__ == "__main__":
    main()
