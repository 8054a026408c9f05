"""The billiard's reflections with and without the projector's cached columns, side by side.

    python benchmarks/billiard_cache.py --packing dem_reference/packings/P55.5 --size 1000 --paths 30

One cluster (contact shells around the grain nearest the packing's centre, as in
benchmarks/cluster.py), one start and metric (the Dikin metric at the analytic centre), the same
seed: ``billiard.CACHE_BYTES = 0`` (every reflection projects its normal: one pair of triangular
solves, what the sampler did before the cache and does for contacts beyond the cap) against the
default cache (columns P E_j computed at a contact's first reflection, then a pass over them),
twice each, alternating. Prints seconds, reflections, microseconds per reflection (fills
included), and how far the two modes' points drift apart path by path (round-off, amplified by
the billiard's chaos). One process, one core; read the ratio.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

import dem_reference
from cluster import grains_near
from ensembles.forces import Cluster, billiard
from ensembles.forces.barrier_metric import constraint_rows


def run(cone, start, blocks, length, paths, cache_bytes, seed=5):
    billiard.CACHE_BYTES = cache_bytes
    chain = billiard.BilliardChain(cone, start, blocks, length, burn=0)
    rng = np.random.default_rng(seed)
    points = []
    t0 = time.perf_counter()
    for _ in range(paths):
        chain.step(rng)
        points.append(chain.x.copy())
    seconds = time.perf_counter() - t0
    return seconds, chain.reflections, chain.rejected, chain._used, np.array(points)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--packing", required=True)
    ap.add_argument("--size", default="1000")
    ap.add_argument("--paths", type=int, default=30)
    ap.add_argument("--mu", type=float, default=0.5)
    args = ap.parse_args(argv)
    pk = dem_reference.load(args.packing)
    _, _, ids = grains_near(pk, args.size)
    cl = Cluster.from_packing(pk, grains=ids, mu=args.mu, boundary="free", basis="sparse")
    cone = cl.cone
    start = constraint_rows(cl)[3][0]
    blocks = billiard.dikin_blocks(cone, start)
    length = billiard.LENGTH * np.sqrt(cl.dof)
    print(f"{cl.n_grains} grains, {cone.z} contacts, m = {cone.m}, dof = {cl.dof}, {args.paths} paths")
    saved = billiard.CACHE_BYTES
    out = {}
    try:
        for label, cache in (("no cache", 0), ("cache", None)) * 2:
            s, k, rej, used, pts = run(cone, start, blocks, length, args.paths, cache)
            out.setdefault(label, []).append((s, k, pts))
            print(f"{label:9s}: {s:7.2f} s, {k} reflections ({rej} paths refused), "
                  f"{1e6 * s / max(k, 1):7.1f} us per reflection, {used} contacts cached")
    finally:
        billiard.CACHE_BYTES = saved
    a, b = out["no cache"][0][2], out["cache"][0][2]
    drift = np.abs(a - b).max(axis=1) / np.abs(a).max(axis=1)
    print("relative difference of the two modes' points, path by path:",
          " ".join(f"{d:.0e}" for d in drift))
    per = {k: min(s / r for s, r, _ in v) for k, v in out.items()}
    print(f"time per reflection, no cache / cache (best of 2): {per['no cache'] / per['cache']:.1f}")


if __name__ == "__main__":
    main()
