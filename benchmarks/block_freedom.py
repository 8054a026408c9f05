"""How much freedom a block of grains keeps when the forces around it are held (issue #21): the
measurement behind dropping block-Gibbs (domain-decomposition) billiards for large clusters.

    python benchmarks/block_freedom.py --packing dem_reference/packings/P55.5 --size 1000 --blocks 60 200 600

A Gibbs sweep over blocks would move one block's forces with the rest held: the block's contacts
(both grains in the block, or one grain in it and the other outside the cluster) live on
{A_B x_J = -A_B,rest x_rest, c_J x_J = const} inside their cones, a polytope of the block's own.
Its projector's columns at a contact (``NullProjector.unit_columns``, normal-force variable)
vanish when the held forces pin that contact: a block grain with few contacts inside the block
has its six balance equations filled by its held contacts, and the pinning spreads inwards
(rigidity, as the fixed-boundary clusters of ``benchmarks/stress_feasibility.py`` have no
interior at all below 111 Pa). Blocks are graph-Voronoi regions of the contact graph grown from
random seeds. Per block size: the share of the blocks' contacts that are pinned (column norm
< 1e-6 of a unit column), the blocks whose projector could not be built (more dependent rows
than ``null_projector.MAX_DEMOTED``), and the blocks' dof against the cluster's.
"""
from __future__ import annotations

import numpy as np

from cluster import cluster_parser, free_cluster
from ensembles.errors import SamplerError
from ensembles.forces.null_projector import NullProjector
from ensembles.provenance import provenance, write_json_atomic

PINNED = 1e-6


def graph_regions(a, b, n_grains, size, rng):
    """Labels (n_grains,) of ~n_grains / size regions of the contact graph (multi-source BFS)."""
    nb = [[] for _ in range(n_grains)]
    for i, j in zip(a, b):
        if j >= 0:
            nb[i].append(j)
            nb[j].append(i)
    k = max(1, round(n_grains / size))
    seeds = rng.choice(n_grains, k, replace=False)
    lab = np.full(n_grains, -1)
    lab[seeds] = np.arange(k)
    front = list(seeds)
    while front:
        nxt = []
        for g in front:
            for h in nb[g]:
                if lab[h] < 0:
                    lab[h] = lab[g]
                    nxt.append(h)
        front = nxt
    return lab


def block_freedom(cl, labels):
    """(contacts in blocks, pinned ones, failed blocks, sum of the blocks' slice dof)."""
    cone, (a, b) = cl.cone, cl.contact_ends
    k = cone.d - 1
    A = cone.A.tocsr()
    inside = pinned = failed = dof = 0
    for r in range(labels.max() + 1):
        inb = labels == r
        J = np.flatnonzero(inb[a] & ((b < 0) | inb[np.maximum(b, 0)]))
        if not len(J):
            continue
        cols = np.concatenate([J, (cone.z + k * J[:, None] + np.arange(k)).ravel()]) \
            if cone.frictional else J
        sub = A[:, cols]
        sub = sub[np.flatnonzero(np.diff(sub.indptr) > 0)]
        try:
            proj = NullProjector(sub, np.ones(len(cols)), slice_row=cone.c[cols])
        except SamplerError:
            failed += 1
            continue
        norms = np.linalg.norm(proj.unit_columns(np.arange(len(J))), axis=0)
        inside += len(J)
        pinned += int(np.count_nonzero(norms < PINNED))
        dof += proj.dim - 1
    return inside, pinned, failed, dof


def main(argv=None):
    ap = cluster_parser(__doc__)
    ap.add_argument("--blocks", type=int, nargs="+", default=[60, 200, 600])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    cl, _ = free_cluster(args)
    print(cl)
    rows = []
    for size in args.blocks:
        lab = graph_regions(*cl.contact_ends, cl.n_grains, size, np.random.default_rng(args.seed))
        inside, pinned, failed, dof = block_freedom(cl, lab)
        rows.append({"block_grains": size, "blocks": int(lab.max() + 1), "failed": failed,
                     "contacts_in_blocks": inside, "pinned": pinned, "block_dof": dof})
        print(f"blocks of ~{size} grains: {lab.max() + 1} blocks ({failed} without a projector), "
              f"{inside} of {cl.cone.z} contacts inside blocks, {pinned} pinned "
              f"({pinned / max(inside, 1):.2f}); blocks' dof {dof} of the cluster's {cl.dof}")
    if args.json:
        write_json_atomic(args.json, {"grains": cl.n_grains, "contacts": cl.cone.z, "dof": cl.dof,
                                      "rows": rows, "provenance": provenance(**vars(args))})


if __name__ == "__main__":
    main()
