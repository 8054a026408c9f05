"""How much of a packing's force freedom is local? (issue #21, goals 2-3)

An event-driven billiard whose reflections cost O(1) instead of O(contacts) needs move
directions of bounded support that span the null space of the balance rows: the local
self-stresses of regions of radius r (every contact touching the grains within r contact steps
of a grain, every grain those contacts touch balanced; ``ensembles.forces.local_moves.regions``).
This script counts them on the non-rattlers of a packing (the whole box for a periodic one) and
measures how much of the null space they span: random null-space vectors are fitted by least
squares (LSQR) on the local vectors; the mean unexplained fraction of |y|^2 estimates the
missing dimension / dof.

    python benchmarks/local_span.py --packing data/packings/P55.5_N5000_tilt --radii 1 2 3 \
        --json records/benchmarks/local_span_N5000_tilt_2026-12-25.json
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.linalg
from scipy import sparse
from scipy.sparse.linalg import lsqr

import dem_reference
from ensembles.forces.contact_network import balance_matrix, cluster_contacts, select_shells
from ensembles.forces.geometry import tangent_basis
from ensembles.forces.local_moves import regions
from ensembles.forces.null_projector import NullProjector
from studies.cluster_fne import centre_grain
from ensembles.provenance import provenance, write_json_atomic


def region_variables(contacts: np.ndarray, n_contacts: int) -> np.ndarray:
    """Columns of the region's contacts in ``balance_matrix``'s frictional layout (f, then the
    tangential pairs at n_contacts + 2 c + k)."""
    tau = n_contacts + 2 * contacts[:, None] + np.arange(2)[None, :]
    return np.concatenate([contacts, tau.ravel()])


def mean_support(w) -> float:
    """Mean number of contacts a column of w (``local_vectors``) touches."""
    n_contacts = w.shape[0] // 3
    if w.shape[1] == 0:
        return 0.0
    rows = np.where(w.indices < n_contacts, w.indices, (w.indices - n_contacts) // 2)
    return float(np.mean([np.unique(rows[w.indptr[k]:w.indptr[k + 1]]).size
                          for k in range(w.shape[1])]))


def region_grains(ends_a, ends_b, n_grains, radius, every=7):
    """Mean number of grains within ``radius`` contact steps of a grain, and of grains the
    region's contacts touch (those plus their outside neighbours), over every ``every``-th grain."""
    nbr = [[] for _ in range(n_grains)]
    for a, b in zip(ends_a, ends_b):
        if b >= 0:
            nbr[a].append(b)
            nbr[b].append(a)
    inside, touched = [], []
    for g in range(0, n_grains, every):
        seen, frontier = {g}, {g}
        for _ in range(radius):
            frontier = {h for f in frontier for h in nbr[f]} - seen
            seen |= frontier
        inside.append(len(seen))
        touched.append(len(seen | {h for f in seen for h in nbr[f]}))
    return float(np.mean(inside)), float(np.mean(touched))


def local_vectors(a_csc, ends_a, ends_b, n_grains, radius):
    """The regions' null vectors as columns of a sparse matrix, and the null dimension of each
    distinct region."""
    n_contacts = a_csc.shape[1] // 3
    rows, cols, vals, dims, ncol = [], [], [], [], 0
    seen = set()
    for contacts in regions(ends_a, ends_b, n_grains, radius):
        key = contacts.tobytes()
        if contacts.size == 0 or contacts.size == n_contacts or key in seen:   # empty, all, a repeat
            continue
        seen.add(key)
        var = region_variables(contacts, n_contacts)
        sub = a_csc[:, var]
        sub = sub[np.unique(sub.indices)].toarray()       # csc: indices are the rows touched
        if not np.all(np.isfinite(sub)):
            raise ValueError("non-finite balance rows")
        # null space from a pivoted QR of the rows' transpose (several times cheaper than an SVD
        # on the ~1000-variable regions of radius 3): Q's columns past the rank span it
        q, r, _ = scipy.linalg.qr(sub.T, pivoting=True)
        diag = np.abs(np.diag(r))
        rank = int(np.sum(diag > 1e-10 * diag[0])) if diag.size else 0
        dims.append(len(var) - rank)
        for v in q[:, rank:].T:
            keep = np.abs(v) > 1e-14
            rows.append(var[keep])
            vals.append(v[keep])
            cols.append(np.full(int(keep.sum()), ncol))
            ncol += 1
    if ncol == 0:
        return sparse.csc_matrix((a_csc.shape[1], 0)), np.array(dims)
    w = sparse.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(a_csc.shape[1], ncol))
    return w, np.array(dims)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--packing", required=True)   # balance rows with friction (mu = 0.5)
    ap.add_argument("--radii", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--shells", type=int, default=None,
                    help="a free-boundary cluster of this many shells around the centre grain "
                         "instead of every interior non-rattler")
    ap.add_argument("--probes", type=int, default=3)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    pk = dem_reference.load(args.packing)
    table = dem_reference.analyse(pk)
    inner = table.select(interior=True, rattler=False)
    if args.shells is None:
        ids = inner.id
    else:
        ids = select_shells(pk, centre_grain(pk, table), args.shells)
    grain_rows, cc = cluster_contacts(pk, ids)
    a = balance_matrix(cc, len(grain_rows), 0.5, tangent_basis(cc.normal)).tocsc()
    proj = NullProjector(a, np.ones(a.shape[1]))
    dof = proj.dim
    rng = np.random.default_rng(1)
    probes = [proj.project(rng.standard_normal(a.shape[1])) for _ in range(args.probes)]
    out = dict(packing=args.packing, shells=args.shells, grains=int(len(grain_rows)),
               contacts=int(len(cc.a)), boundary_contacts=int(cc.boundary.sum()), dof=int(dof),
               radii=[], provenance=provenance(**vars(args)))
    print(f"{out['grains']} grains, {out['contacts']} contacts ({out['boundary_contacts']} leave "
          f"the set), dof {dof}", flush=True)
    for r in args.radii:
        t0 = time.perf_counter()
        w, dims = local_vectors(a, cc.a, cc.b, len(grain_rows), r)
        t1 = time.perf_counter()
        unexplained, stops = [], []
        for y in probes:
            if w.shape[1]:
                fit = lsqr(w, y, atol=1e-12, btol=1e-12, iter_lim=50000)
                res, stops = y - w @ fit[0], stops + [dict(istop=int(fit[1]), iterations=int(fit[2]))]
            else:
                res = y
            unexplained.append(float(res @ res / (y @ y)))
        inside, touched = region_grains(cc.a, cc.b, len(grain_rows), r)
        row = dict(radius=r, region_grains=inside, grains_touched=touched, regions=int(len(dims)), regions_with_freedom=int((dims > 0).sum()),
                   vectors=int(w.shape[1]),
                   mean_support_contacts=mean_support(w),
                   unexplained_fraction=unexplained, lsqr=stops,
                   missing_dims_estimate=float(np.mean(unexplained) * dof),
                   build_s=t1 - t0, lsqr_s=time.perf_counter() - t1)
        out["radii"].append(row)
        print(f"radius {r}: {row['regions']} regions of {inside:.0f} grains (contacts touching "
              f"{touched:.0f}), {row['regions_with_freedom']} with any freedom, "
              f"{row['vectors']} vectors (mean support {row['mean_support_contacts']:.0f} contacts); "
              f"unexplained {np.round(unexplained, 4)} of |y|^2 -> ~{row['missing_dims_estimate']:.0f} "
              f"of {dof} dims missing; {row['build_s']:.0f} s + {row['lsqr_s']:.0f} s", flush=True)
    if args.json:
        write_json_atomic(args.json, out)


if __name__ == "__main__":
    main()
