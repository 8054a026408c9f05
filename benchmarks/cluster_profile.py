"""Where a billiard path's time goes on a large cluster (issue #21): kernel parts, fills, Python.

    python benchmarks/cluster_profile.py --packing dem_reference/packings/P55.5 --size 1000
    python benchmarks/cluster_profile.py --packing dem_reference/packings/P55.5 --size interior

One cluster (as in benchmarks/cluster.py), one chain at the Dikin metric with every projector
column cached (the default cap). First ``--warm`` paths, timing the column fills (one sparse solve
with w right-hand sides per contact) apart from the rest; then ``--paths`` paths with a warm cache
(reflections per path, seconds per reflection), and micro-timings of the kernel's parts on the
chain's own states: ``first_exit`` (one sweep over the contacts' cone quadratics), the reflection
(u -= coef S P E_j h: a pass over one contact's cached columns, w x m numbers), the flight
x += s u, one projection (the path's direction), and a read of the cache's memory (bytes per
second of one core, for the bandwidth a reflection needs). One process, one core.
"""
from __future__ import annotations

import resource
import time

import numpy as np
from numba import njit

from cluster import cluster_parser, free_cluster
from ensembles.forces.samplers import billiard
from ensembles.forces.barrier_metric import constraint_rows
from ensembles.kernels.billiard import _reflect, first_exit, flight
from ensembles.provenance import provenance, write_json_atomic


@njit(cache=True)
def _read(cache, order):
    t = 0.0
    for k in order:
        c = cache[k]
        for i in range(c.shape[0]):
            for b in range(c.shape[1]):
                t += c[i, b]
    return t


def best_of(fn, repeat=5, number=20):
    out = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        out = min(out, (time.perf_counter() - t0) / number)
    return out


def main(argv=None):
    ap = cluster_parser(__doc__)
    ap.add_argument("--warm", type=int, default=20, help="paths that fill the cache")
    ap.add_argument("--paths", type=int, default=10, help="paths timed with a warm cache")
    args = ap.parse_args(argv)
    cl, setup = free_cluster(args)
    cone = cl.cone
    start = constraint_rows(cl)[3][0]
    blocks = billiard.dikin_blocks(cone, start)
    length = 5.0 * np.sqrt(cl.dof)
    chain = billiard.BilliardChain(cone, start, blocks, length, burn=0)
    width = chain._idx.shape[1]
    print(f"{cl.n_grains} grains, {cone.z} contacts, m = {cone.m}, dof = {cl.dof}; set-up {setup:.0f} s; "
          f"all columns {8 * cone.m * width * cone.z / 1e9:.2f} GB, {chain.cache.slots} slots", flush=True)
    fill = [0, 0.0]
    unit = chain.cache.unit_columns

    def timed_unit(j):
        t = time.perf_counter()
        out = unit(j)
        fill[0] += 1
        fill[1] += time.perf_counter() - t
        return out
    chain.cache.unit_columns = timed_unit
    rng = np.random.default_rng(5)
    rows = {}
    for phase, n in (("warm", args.warm), ("timed", args.paths)):
        fill[:] = [0, 0.0]
        k0, t = chain.reflections, time.perf_counter()
        direction = 0.0
        for _ in range(n):
            td = time.perf_counter()
            chain.proj.project(rng.standard_normal(cone.m))
            direction += time.perf_counter() - td
            chain.step(rng)
        sec = time.perf_counter() - t
        k = chain.reflections - k0
        rows[phase] = {"paths": n, "seconds": sec, "reflections": k, "reflections_per_path": k / n,
                       "fills": fill[0], "fill_s": fill[1], "us_per_fill": 1e6 * fill[1] / max(fill[0], 1),
                       "us_per_reflection_excl_fills": 1e6 * (sec - fill[1] - direction) / max(k, 1),
                       "direction_s_per_path": direction / n, "cached_contacts": chain.cache.used}
        print(phase, {a: round(b, 4) if isinstance(b, float) else b for a, b in rows[phase].items()},
              flush=True)
    # kernel parts on the chain's own state (a point inside, a direction from the sampler)
    x = chain.x[chain._perm]                         # the kernel's component-major layout
    w = chain.proj.project(rng.standard_normal(cone.m))
    u = (chain._s @ (w / np.linalg.norm(w)))[chain._perm]
    width, out = chain._kidx.shape[1], np.empty(cone.z)
    s, j = first_exit(x, u, cone.z, width, cone.mu, -1, out)
    flight(x, u, s)
    cached = np.flatnonzero(chain.cache.slot_of >= 0)
    jj = int(j) if chain.cache.slot_of[j] >= 0 else int(cached[0])
    sl = chain.cache.slot_of[jj]
    uu = u.copy()
    parts = {
        "first_hit_us": 1e6 * best_of(lambda: first_exit(x, u, cone.z, width, cone.mu, jj, out)),
        "reflect_us": 1e6 * best_of(lambda: _reflect(x, uu, jj, chain.cache.columns[sl], chain.cache.pjj[sl],
                                                    chain._kidx, chain.blocks, chain._inverse, cone.mu)),
        "flight_us": 1e6 * best_of(lambda: flight(uu, u, 0.0)),
        "projection_us": 1e6 * best_of(lambda: chain.proj.project(rng.standard_normal(cone.m)), 3, 5),
    }
    # reflections move from contact to contact: the reflection's column is read from memory
    order = rng.integers(0, chain.cache.used, 200)
    _read(chain.cache.columns, order[:2])
    t = time.perf_counter()
    _read(chain.cache.columns, order)
    read = (time.perf_counter() - t) / len(order)
    col_bytes = 8 * cone.m * width
    parts.update({"column_read_us": 1e6 * read, "column_bytes": col_bytes,
                  "read_gb_per_s": col_bytes / read / 1e9,
                  "reflect_random_column_us": 0.0})
    t = time.perf_counter()
    for k in order[:50]:
        _reflect(x, uu, jj, chain.cache.columns[k], chain.cache.pjj[k], chain._kidx, chain.blocks,
                 chain._inverse, cone.mu)
    parts["reflect_random_column_us"] = 1e6 * (time.perf_counter() - t) / 50
    kern = parts["first_hit_us"] + parts["reflect_random_column_us"] + 2 * parts["flight_us"]
    parts["parts_sum_us"] = kern
    print({a: round(b, 2) for a, b in parts.items()}, flush=True)
    out = {"grains": cl.n_grains, "contacts": cone.z, "m": cone.m, "dof": cl.dof, "setup_s": setup,
           "phases": rows, "parts": parts,
           "max_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
    if args.json:
        write_json_atomic(args.json, {**out, "provenance": provenance(**vars(args))})


if __name__ == "__main__":
    main()
