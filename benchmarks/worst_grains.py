"""Which grains mix worst in the billiard, and why (issue #21): per-grain share ESS against the
grain's contact number, its contacts to grains outside the cluster ("boundary" contacts, free
forces with free boundaries), its mean share and its coefficient of variation; and, for the
worst grains, the correlation of their contacts' normal forces (f_j / P) across samples, which
a per-contact block metric cannot round.

    python benchmarks/worst_grains.py --packing dem_reference/packings/P55.5 --size 100 --samples 2000
    python benchmarks/worst_grains.py --packing dem_reference/packings/P55.5 --size 1000 --samples 1000 --burn 300
    python benchmarks/worst_grains.py --packing dem_reference/packings/P55.5 --size interior --samples 400 --workers 2
"""
from __future__ import annotations

import numpy as np

from cluster import cluster_parser, free_cluster
from ensembles.forces.samplers.billiard import BilliardOptions
from ensembles.provenance import provenance, write_json_atomic
from ensembles.stats import ess


def grain_table(cl, s):
    """Per grain: share ESS, contacts inside, boundary contacts, mean share, CV."""
    v = cl.mixing_values(s)
    e = np.array([ess(s.per_chain(v[:, i])) for i in range(cl.n_grains)])
    c = cl.contacts
    a, b, bd = np.asarray(c.a), np.asarray(c.b), np.asarray(c.boundary, dtype=float)
    z, nb = np.zeros(cl.n_grains), np.zeros(cl.n_grains)
    for g in (a, b):
        ok = (g >= 0) & (g < cl.n_grains)
        np.add.at(z, g[ok], 1)
        np.add.at(nb, g[ok], bd[ok])
    return e, z, nb, v.mean(axis=0), v.std(axis=0) / v.mean(axis=0)


def contact_correlations(cl, s, grain):
    """Mean and largest off-diagonal correlation of grain's contact normal forces / P, and the
    ESS of each of those contacts' f_j / P."""
    c = cl.contacts
    js = np.flatnonzero((np.asarray(c.a) == grain) | (np.asarray(c.b) == grain))
    f = s.normal[:, js] / s.pressure[:, None]
    off = np.corrcoef(f.T)[np.triu_indices(len(js), 1)] if len(js) > 1 else np.zeros(1)
    return {"contacts": len(js), "boundary": np.asarray(c.boundary)[js].astype(int).tolist(),
            "corr_mean": float(off.mean()), "corr_max": float(off.max()),
            "contact_ess": [float(ess(s.per_chain(f[:, k]))) for k in range(len(js))]}


def main(argv=None):
    ap = cluster_parser(__doc__, size="100")
    ap.add_argument("--samples", type=int, default=2000)
    ap.add_argument("--burn", type=int, default=100)
    ap.add_argument("--worst", type=int, default=5)
    ap.add_argument("--workers", type=int, default=1,
                    help="chains in processes (BilliardOptions.workers): 2 for the whole interior")
    args = ap.parse_args(argv)
    cl, _ = free_cluster(args)
    s = cl.sample(1.0, args.samples, seed=1, chains=2, method="billiard", burn=args.burn,
                  options=BilliardOptions(workers=args.workers))
    e, z, nb, mean, cv = grain_table(cl, s)
    lo = e <= np.quantile(e, 0.1)
    out = {"grains": cl.n_grains, "dof": cl.dof, "sample_s": s.seconds,
           "ess_worst": float(e.min()), "ess_median": float(np.median(e)),
           "corr_ess_boundary_contacts": float(np.corrcoef(e, nb)[0, 1]),
           "corr_ess_z": float(np.corrcoef(e, z)[0, 1]),
           "worst_decile": {"z": float(z[lo].mean()), "boundary_contacts": float(nb[lo].mean()),
                            "cv": float(cv[lo].mean())},
           "rest": {"z": float(z[~lo].mean()), "boundary_contacts": float(nb[~lo].mean()),
                    "cv": float(cv[~lo].mean())},
           "worst": [], "best": []}
    order = np.argsort(e)
    for key, picks in (("worst", order[:args.worst]), ("best", order[-2:])):
        for g in picks:
            out[key].append({"grain": int(g), "ess": float(e[g]), "z": int(z[g]),
                             "boundary_contacts": int(nb[g]), "share": float(mean[g]),
                             "cv": float(cv[g]), **contact_correlations(cl, s, int(g))})
    print(f"{cl.n_grains} grains, dof {cl.dof}, {s.seconds:.0f} s: share ESS worst {e.min():.0f}, "
          f"median {np.median(e):.0f}; corr(ESS, boundary contacts) "
          f"{out['corr_ess_boundary_contacts']:+.2f}")
    print(f"worst decile: boundary contacts {out['worst_decile']['boundary_contacts']:.2f}, z "
          f"{out['worst_decile']['z']:.2f}; the rest {out['rest']['boundary_contacts']:.2f}, "
          f"{out['rest']['z']:.2f}")
    for row in out["worst"] + out["best"]:
        print(f"  grain {row['grain']}: ESS {row['ess']:.0f}, z {row['z']}, boundary "
              f"{row['boundary_contacts']}, share {row['share']:.3g}, cv {row['cv']:.2f}, contact "
              f"f/P corr mean {row['corr_mean']:+.2f} max {row['corr_max']:+.2f}, contact ESS "
              + " ".join(f"{x:.0f}" for x in row["contact_ess"]))
    if args.json:
        write_json_atomic(args.json, {**out, "provenance": provenance(**vars(args))})


if __name__ == "__main__":
    main()
