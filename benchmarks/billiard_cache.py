"""The billiard's reflections with and without the projector's cached columns, side by side.

    python benchmarks/billiard_cache.py --packing dem_reference/packings/P55.5 --size 1000 --paths 30
    python benchmarks/billiard_cache.py --packing data/packings/mechanisms/P55.5_N20000_overlap --size interior \
        --modes cache --repeat 1 --paths 20 --seconds 2400     # cost per path where the cache is short
    python benchmarks/billiard_cache.py --packing dem_reference/packings/P55.5 --size 1000 \
        --modes --fractions 0.25 0.35 0.5 1 --repeat 1 --paths 60   # cost against cache size

One cluster (contact shells around the grain nearest the packing's centre, as in
benchmarks/cluster.py), one start and metric (the Dikin metric at the analytic centre), the same
seed: ``BilliardOptions(cache_bytes=0)`` (every reflection projects its normal: one pair of triangular
solves, what the sampler did before the cache and does for contacts beyond the cap) against the
default cache (columns P E_j computed at a contact's first reflection, then a pass over them),
twice each, alternating. Prints seconds, reflections, microseconds per reflection (fills
included), and how far the two modes' points drift apart path by path (round-off, amplified by
the billiard's chaos). One process, one core; read the ratio.
"""
from __future__ import annotations

import resource
import time

import numpy as np

from cluster import cluster_parser, free_cluster
from ensembles.provenance import provenance, write_json_atomic
from ensembles.forces.samplers import billiard
from ensembles.forces.barrier import block_indices
from ensembles.forces.barrier_metric import constraint_rows


def max_rss_mb():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def run(cone, start, blocks, length, paths, cache_bytes, seed=5, budget=np.inf):
    """``paths`` paths (fewer if ``budget`` seconds run out: the path that crosses it is the
    last); prints each path's seconds, reflections and direct ones (contacts beyond the cap)."""
    options = billiard.BilliardOptions(cache_bytes=cache_bytes)
    chain = billiard.BilliardChain(cone, start, blocks, length, burn=0, options=options)
    direct = [0]
    per_contact = np.zeros(cone.z, dtype=np.int64)
    reflect = chain._reflect_here

    def counted(x, u, j):
        direct[0] += 1
        per_contact[j] += 1
        return reflect(x, u, j)
    chain._reflect_here = counted
    rng = np.random.default_rng(seed)
    points, times = [], []
    t0 = time.perf_counter()
    for p in range(paths):
        before, t_path, k_path = direct[0], time.perf_counter(), chain.reflections
        chain.step(rng)
        points.append(chain.x.copy())
        times.append(time.perf_counter() - t_path)
        print(f"  path {p + 1}: {time.perf_counter() - t_path:.1f} s, {chain.reflections - k_path} "
              f"reflections, {direct[0] - before} direct, {chain.cache.used} contacts cached", flush=True)
        if time.perf_counter() - t0 > budget:
            break
    seconds = time.perf_counter() - t0
    if direct[0]:          # how concentrated the direct reflections are on a few contacts
        top = np.cumsum(np.sort(per_contact)[::-1]) / direct[0]
        print(f"  {np.count_nonzero(per_contact)} of {cone.z} contacts reflected directly; the most "
              "hit " + ", ".join(f"{f:.0%}: {top[int(f * cone.z) - 1]:.2f}"
                                  for f in (0.1, 0.18, 0.3, 0.41, 0.6)) + " of those reflections")
    return seconds, chain.reflections, chain.rejected, chain.cache.used, np.array(points), direct[0], times


def main(argv=None):
    ap = cluster_parser(__doc__)
    ap.add_argument("--paths", type=int, default=30)
    ap.add_argument("--modes", nargs="*", default=["no cache", "cache"], choices=["no cache", "cache"])
    ap.add_argument("--fractions", nargs="*", type=float, default=[],
                    help="also runs with a cache of these fractions of all contacts' columns")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=np.inf, help="time budget per run")
    args = ap.parse_args(argv)
    if not all(0 < f <= 1 for f in args.fractions):      # before the (minutes-long) set-up
        ap.error("--fractions must lie in (0, 1]")
    cl, setup = free_cluster(args)
    print(f"cluster set-up {setup:.0f} s")
    cone = cl.cone
    start = constraint_rows(cl)[3][0]
    blocks = billiard.dikin_blocks(cone, start)
    length = 5.0 * np.sqrt(cl.dof)                # BilliardOptions' default length
    width = block_indices(cone).shape[1]
    print(f"{cl.n_grains} grains, {cone.z} contacts, m = {cone.m}, dof = {cl.dof}, {args.paths} "
          f"paths; all columns {8 * cone.m * width * cone.z / 1e9:.2f} GB, cache cap "
          f"{billiard.BilliardOptions().cache_limit() / 1e9:.2f} GB")
    out = {}
    modes = {"no cache": 0, "cache": None}
    full = 8 * cone.m * width * cone.z
    for f in args.fractions:
        modes[f"{f:.0%} cache"] = int(f * full) + 1
    for label in (args.modes + [f"{f:.0%} cache" for f in args.fractions]) * args.repeat:
        s, k, rej, used, pts, direct, times = run(cone, start, blocks, length, args.paths,
                                           modes[label], budget=args.seconds)
        out.setdefault(label, []).append((s, k, pts))
        half = np.mean(times[len(times) // 2:])
        print(f"{label:9s}: {s:7.2f} s, {len(pts)} paths (second half {half:.2f} s each), {k} reflections ({rej} paths "
              f"refused, {direct} direct), {1e6 * s / max(k, 1):7.1f} us per reflection, "
              f"{used} contacts cached; max RSS {max_rss_mb():.0f} MB", flush=True)
    if args.json:
        write_json_atomic(args.json, {
            "grains": cl.n_grains, "contacts": cone.z, "dof": cl.dof,
            "runs": {k: [{"seconds": s, "reflections": r, "paths": len(p)} for s, r, p in v]
                     for k, v in out.items()}, "provenance": provenance(**vars(args))})
    if "no cache" not in out or "cache" not in out:
        return
    a, b = out["no cache"][0][2], out["cache"][0][2]
    drift = np.abs(a - b).max(axis=1) / np.abs(a).max(axis=1)
    print("relative difference of the two modes' points, path by path:",
          " ".join(f"{d:.0e}" for d in drift))
    per = {k: min(s / r for s, r, _ in v) for k, v in out.items()}
    print(f"time per reflection, no cache / cache (best of 2): {per['no cache'] / per['cache']:.1f}")


if __name__ == "__main__":
    main()
