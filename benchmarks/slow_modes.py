"""Slow modes of the billiard on a free-boundary cluster (issue #21): TICA on the grains' shares.

    python benchmarks/slow_modes.py --packing dem_reference/packings/P55.5 --size 1000 --samples 1000 --lag 3

The shares p_i / P of two chains are standardised, whitened on their ``--components`` leading
principal components, and the lag-``--lag`` covariance of the whitened series is diagonalised:
its leading eigenvectors are the linear combinations of shares that decorrelate slowest. Per
slow mode: its ESS, its participation ratio (over how many grains its weight spreads) and its
weight on boundary grains (contacts to grains outside the cluster) and on the worst decile of
grains; per worst grain: the share of its variance the five slowest modes explain (R^2). A
dominant, localised slow mode would call for a metric that rounds it; none found (docs/results.md).
With n samples in k components the eigenvalues carry a noise floor of ~sqrt(k / n).
"""
from __future__ import annotations

import numpy as np

from cluster import cluster_parser, free_cluster
from ensembles.provenance import provenance, write_json_atomic
from ensembles.stats import ess


def boundary_contacts(cl):
    """Per grain, its contacts to grains outside the cluster."""
    a, b, bd = (np.asarray(v) for v in (cl.contacts.a, cl.contacts.b, cl.contacts.boundary))
    nb = np.zeros(cl.n_grains)
    for g in (a, b):
        ok = (g >= 0) & (g < cl.n_grains)
        np.add.at(nb, g[ok], bd[ok].astype(float))
    return nb


def slow_modes(shares, chains, components, lag):
    """(eigenvalues, mode loadings on the standardised shares (grains, k), whitened series)."""
    x = shares.reshape(chains, -1, shares.shape[1])
    x = (x - x.mean(axis=(0, 1))) / x.reshape(-1, x.shape[-1]).std(axis=0)
    flat = x.reshape(-1, x.shape[-1])
    _, sv, vt = np.linalg.svd(flat, full_matrices=False)
    k = min(components, vt.shape[0])
    whiten = vt[:k].T / (sv[:k] / np.sqrt(flat.shape[0]))
    y = x @ whiten
    n = y.shape[0] * (y.shape[1] - lag)
    ct = np.einsum("cti,ctj->ij", y[:, :-lag], y[:, lag:]) / n
    lam, vec = np.linalg.eigh(0.5 * (ct + ct.T))
    order = np.argsort(lam)[::-1]
    return lam[order], whiten @ vec[:, order], y @ vec[:, order]


def main(argv=None):
    ap = cluster_parser(__doc__)
    ap.add_argument("--samples", type=int, default=1000, help="per chain (2 chains)")
    ap.add_argument("--burn", type=int, default=100)
    ap.add_argument("--components", type=int, default=150)
    ap.add_argument("--lag", type=int, default=3)
    ap.add_argument("--modes", type=int, default=6)
    args = ap.parse_args(argv)
    cl, _ = free_cluster(args)
    s = cl.sample(1.0, args.samples, seed=1, chains=2, method="billiard", burn=args.burn)
    v = cl.mixing_values(s)
    e = np.array([ess(s.per_chain(v[:, i])) for i in range(cl.n_grains)])
    nb = boundary_contacts(cl)
    worst_decile = e <= np.quantile(e, 0.1)
    lam, load, proj = slow_modes(v, 2, args.components, args.lag)
    print(f"{cl.n_grains} grains, dof {cl.dof}, {s.seconds:.0f} s; share ESS worst {e.min():.0f} "
          f"median {np.median(e):.0f}; {int((nb > 0).sum())} boundary grains")
    rows = []
    for r in range(min(args.modes, len(lam))):
        w = load[:, r] ** 2 / np.sum(load[:, r] ** 2)
        rows.append({"eigenvalue": float(lam[r]), "ess": ess(proj[:, :, r]),
                     "participation": float(1.0 / np.sum(w ** 2)),
                     "weight_boundary": float(w[nb > 0].sum()),
                     "weight_worst_decile": float(w[worst_decile].sum())})
        print("mode " + " ".join(f"{k} {x:.3g}" for k, x in rows[-1].items()))
    slow = proj[:, :, :5].reshape(-1, 5)
    std = (v - v.mean(0)) / v.std(0)
    worst = []
    for g in np.argsort(e)[:5]:
        coef, *_ = np.linalg.lstsq(slow, std[:, g], rcond=None)
        r2 = 1 - np.var(std[:, g] - slow @ coef) / np.var(std[:, g])
        worst.append({"grain": int(g), "ess": float(e[g]), "boundary_contacts": int(nb[g]),
                      "r2_slowest5": float(r2)})
        print(f"worst grain {g}: ESS {e[g]:.0f}, boundary contacts {nb[g]:.0f}, R^2 {r2:.2f}")
    if args.json:
        write_json_atomic(args.json, {"grains": cl.n_grains, "dof": cl.dof, "modes": rows,
                                      "worst": worst, "provenance": provenance(**vars(args))})


if __name__ == "__main__":
    main()
