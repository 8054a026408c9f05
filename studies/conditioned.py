"""How much of a force network a partial measurement determines: the FNE conditioned on the DEM.

    python -m studies.conditioned --out results/conditioned [--packing DIR] [--shells 2]
                                  [--fractions 0.1 0.3 0.5] [--samples 4000] [--seed 1]

A cluster around the packing's centre grain (``--shells`` contact shells, free boundaries) is
sampled at the DEM's alpha (1 / theta of the interior grains' pressures), first unconditioned,
then conditioned on the DEM forces (normal and tangential) of a random fraction of its inner
contacts, as a photoelastic measurement would give them (cvxpy equalities on
``cluster.force_variables()``, ``ensembles.forces.conditioning``). The measured values are those
of the balanced network nearest the DEM's (the DEM balances to ~1e-4; the ensemble balances
exactly), and only contacts inside their cones (|t| < 0.98 mu f) are measured. For the
contacts not measured it reports how the ensemble predicts the DEM force: the correlation of
the predicted mean <f_c> with the DEM's f_c, and the calibration of the predicted spread, the
z-scores (f_dem - <f_c>) / sd(f_c): their rms (1 if calibrated) and the shares within 1 and 2
sd (0.68, 0.95 for a Gaussian). Writes conditioned.{json,md} and conditioned.png.

Two shells (15 grains, dof 41) by default: the conditioned sampler is hit-and-run, whose mixing
falls off on larger clusters (37 grains, dof 105: smallest ESS of f_c / p ~2 of 2000 samples;
``ensembles.forces.samplers.conditioned``).
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np
from scipy import sparse

import dem_reference
from ensembles.errors import EnsembleError
from ensembles.forces import Cluster
from ensembles.forces.contact_network import dem_variables, select_shells
from ensembles.forces.null_projector import NullProjector
from ensembles.provenance import provenance, write_json_atomic
from ensembles.stats import fit_moments

from . import data, plots

#: Measured contacts are taken among those with |t| below this share of mu f (the DEM's
#: sliding contacts sit on their cones: fixing one there leaves the ensemble no interior).
INSIDE = 0.98


def _dem_point(cl):
    """The balanced network nearest the DEM's, in the cluster's variables, and which contacts
    lie strictly inside their cones there."""
    cc = cl.contacts
    x = dem_variables(cc, cl.cone.tangents, cl.mu)
    x = NullProjector(sparse.csr_matrix(cl.cone.A), np.ones(cl.cone.m)).restore(x.copy())
    f = x[:cl.cone.z]
    t = np.linalg.norm(x[cl.cone.z:].reshape(cl.cone.z, -1), axis=1) if cl.mu > 0 else 0 * f
    return x, (f > 0) & (t < INSIDE * cl.mu * f if cl.mu > 0 else True)


def _measure(cl, x_dem, chosen):
    """cvxpy equalities fixing the chosen contacts' normal and tangential variables."""
    v = cl.force_variables()
    z = cl.cone.z
    idx = np.concatenate([chosen] + ([z + 2 * chosen, z + 2 * chosen + 1] if cl.mu > 0 else []))
    return [v.x[idx] == x_dem[idx]] if len(idx) else []


#: A contact whose predicted spread is below this share of its mean is determined by the
#: measurement (local isostaticity): scored by its relative error, not by a z-score.
DETERMINED = 1e-6


def _predict(s, f_dem, rest):
    mean, sd = s.normal[:, rest].mean(0), s.normal[:, rest].std(0, ddof=1)
    det = sd <= DETERMINED * np.maximum(np.abs(mean), 1e-300)
    zs = (f_dem[rest] - mean)[~det] / sd[~det]
    rel = np.abs(f_dem[rest] - mean)[det] / np.maximum(np.abs(f_dem[rest][det]), 1e-300)
    nan = float("nan")
    return {"contacts_predicted": int(len(rest)), "determined": int(det.sum()),
            "determined_max_rel_error": float(rel.max()) if rel.size else nan,
            "corr_mean_vs_dem": float(np.corrcoef(mean, f_dem[rest])[0, 1]),
            "z_rms": float(np.sqrt(np.mean(zs ** 2))) if zs.size else nan,
            "within_1sd": float(np.mean(np.abs(zs) <= 1)) if zs.size else nan,
            "within_2sd": float(np.mean(np.abs(zs) <= 2)) if zs.size else nan,
            "rel_sd_mean": float(np.mean(sd[~det] / np.maximum(mean[~det], 1e-300))) if zs.size else nan,
            "min_ess_f_over_p": float(s.ess["min_f_over_p"]), "seconds": float(s.seconds),
            "setup_seconds": float(s.setup_seconds)}, mean, sd


def run(folder, shells, fractions, samples, seed):
    """Per fraction measured: the prediction scores of the contacts not measured."""
    pk, table = data.analysed(folder)
    from .cluster_fne import centre_grain
    alpha = 1.0 / fit_moments(table.select(interior=True, rattler=False).pressure, 0.0).theta
    ids = select_shells(pk, centre_grain(pk, table), shells)
    cl = Cluster.from_packing(pk, grains=ids, mu=pk.mu, boundary="free", basis="dense")
    x_dem, inside = _dem_point(cl)
    inner = np.flatnonzero(~cl.contacts.boundary)
    candidates = inner[inside[inner]]
    rng = np.random.default_rng(seed)
    order = rng.permutation(candidates)
    f_dem = x_dem[:cl.cone.z]
    rows, scatter = [], {}
    for frac in [0.0, *fractions]:
        chosen = np.sort(order[:int(round(frac * len(inner)))])
        cons = _measure(cl, x_dem, chosen)
        s = cl.sample(alpha, samples, seed=seed, chains=2, constraints=cons or None)
        rest = np.setdiff1d(inner, chosen)
        score, mean, sd = _predict(s, f_dem, rest)
        rows.append({"fraction": frac, "measured": int(len(chosen)), "method": s.method, **score})
        scatter[frac] = (f_dem[rest], mean, sd)
    meta = {"folder": data.label(folder), "grains": int(cl.n_grains), "contacts": int(cl.cone.z),
            "inner_contacts": int(len(inner)), "dof": int(cl.dof), "alpha": float(alpha),
            "dem_shift": float(np.linalg.norm(x_dem - dem_variables(cl.contacts, cl.cone.tangents, cl.mu))
                               / np.linalg.norm(x_dem))}
    return meta, rows, scatter


CAPTION = ("Predicted mean normal force <f_c> of the contacts not measured against the DEM's f_c "
           "(points, one colour per measured fraction; bars: the ensemble's sd); the dashed line "
           "is f = <f>.")


def figure(scatter, path):
    fig, ax = plots.figure(ncols=1, size=(5.5, 4.6))
    for frac, (dem, mean, sd) in scatter.items():
        ax.errorbar(dem, mean, yerr=sd, fmt="o", ms=3, lw=0.6, alpha=0.7,
                    label=f"{frac:.0%} measured")
    top = max(float(np.max(d)) for d, _, _ in scatter.values())
    ax.plot([0, top], [0, top], "k--", lw=0.8, label="prediction = DEM")
    ax.set_xlabel("DEM normal force f_c (N)")
    ax.set_ylabel("ensemble mean <f_c> (N)")
    ax.legend(fontsize=8)
    plots.save(fig, path)


def table_lines(meta, rows):
    lines = [f"# FNE conditioned on measured DEM forces ({meta['folder']})", "",
             f"{meta['grains']} grains, {meta['contacts']} contacts ({meta['inner_contacts']} "
             f"inner), dof {meta['dof']}, alpha {meta['alpha']:.4g} 1/N; measured values from the "
             f"balanced network nearest the DEM's (relative shift {meta['dem_shift']:.2g}).", "",
             "| measured | contacts measured | predicted | of them determined (max rel. error) | "
             "sampler | corr(<f>, f_DEM) | z rms | within 1 sd | within 2 sd | mean sd/<f> | "
             "min ESS f/p |", "|" + "---|" * 11]
    for r in rows:
        lines.append(f"| {r['fraction']:.0%} | {r['measured']} | {r['contacts_predicted']} | "
                     f"{r['determined']} ({r['determined_max_rel_error']:.1g}) | {r['method']} | "
                     f"{r['corr_mean_vs_dem']:.3f} | {r['z_rms']:.2f} | {r['within_1sd']:.2f} | "
                     f"{r['within_2sd']:.2f} | {r['rel_sd_mean']:.2f} | {r['min_ess_f_over_p']:.0f} |")
    return lines + ["", "z-scores, the 1 and 2 sd shares and sd/<f> are over the contacts not "
                    "determined; if the DEM network were a typical draw of the ensemble (Gaussian "
                    f"scores) they would give z rms 1 and shares 0.68 and 0.95. Determined: sd < {DETERMINED:g} "
                    "of the mean (fixed by the measured contacts and balance)."] + \
        plots.caption_lines("conditioned", CAPTION)


def parser():
    ap = argparse.ArgumentParser(prog="granular-ensembles conditioned", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="results/conditioned", help="output folder (default: %(default)s)")
    ap.add_argument("--packing", default=None,
                    help="packing folder (default: the shipped 55.5 Pa packing)")
    ap.add_argument("--shells", type=int, default=2, help="contact shells around the centre grain "
                    "(default: %(default)s)")
    ap.add_argument("--fractions", type=float, nargs="+", default=[0.1, 0.3, 0.5],
                    help="fractions of the inner contacts measured (default: %(default)s)")
    ap.add_argument("--samples", type=int, default=4000, help="samples per run (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=1, help="seed of the choice and the chains "
                    "(default: %(default)s)")
    return ap


def main(argv=None) -> int:
    ap = parser()
    args = ap.parse_args(argv)
    if not all(0 < f < 1 for f in args.fractions):
        ap.error("--fractions must lie strictly between 0 and 1")
    if args.shells < 1 or args.samples < 100 or args.samples % 2:
        ap.error("--shells must be >= 1 and --samples an even number >= 100")
    folder = args.packing or dem_reference.reference(55.5)
    if not os.path.isdir(folder):
        print(f"error: {folder} is not a packing folder", file=sys.stderr)
        return 2
    try:
        meta, rows, scatter = run(folder, args.shells, args.fractions, args.samples, args.seed)
    except EnsembleError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    os.makedirs(args.out, exist_ok=True)
    lines = table_lines(meta, rows)
    print("\n".join(lines))
    with open(os.path.join(args.out, "conditioned.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    write_json_atomic(os.path.join(args.out, "conditioned.json"),
                      {**meta, "rows": rows, "provenance": provenance(**vars(args))})
    figure(scatter, os.path.join(args.out, "conditioned"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
