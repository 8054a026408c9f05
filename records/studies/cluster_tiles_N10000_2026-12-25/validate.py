"""Buffered tiles against one whole-interior cluster, on the same grains (issue #21 goal 2/3).

    OPENBLAS_NUM_THREADS=1 python records/studies/cluster_tiles_N10000_2026-12-25/validate.py \
        --out results/tiles_validate [--buffers 1 2 3 4] [--core-grains 125]

Packing: the walled 10000-grain reference at 55.5 Pa (dem_reference/packings/P55.5). The whole
interior (3389 grains) is sampled once (billiard, 2 chains x (100 burn-in + 600) paths, as
records/studies/cluster_fne_interior_shared_2026-12-22), then ``studies.cluster_tiles`` with each
buffer. On the grains both keep (inner non-rattlers of both): per contact class the pooled k of
the tiles' samples against the whole cluster's (errors: batch means of each, combined), and per
grain the mean and the variance of p (tile over whole; their scatter against the Monte Carlo
noise); and the sampling seconds of each. Resumable: rerun the same command.
"""
import argparse
import json
import os
import re
import sys
import time

import numpy as np

import dem_reference
from ensembles.provenance import provenance, write_json_atomic
from ensembles.stats import fit_moments
from studies import data
from studies.cluster_fne import inner_nonrattlers, pooled_class_fits, sample_cluster
from studies.cluster_tiles import run_tiles

ap = argparse.ArgumentParser()
ap.add_argument("--out", default="results/tiles_validate")
ap.add_argument("--buffers", type=int, nargs="+", default=[1, 2, 3, 4])
ap.add_argument("--core-grains", type=int, default=125)
ap.add_argument("--samples", type=int, default=1200)
ap.add_argument("--burn", type=int, default=100)
args = ap.parse_args()
os.makedirs(args.out, exist_ok=True)

folder = dem_reference.reference(55.5)
pk, table = data.analysed(folder)
interior = table.select(interior=True, rattler=False)
alpha = 1.0 / fit_moments(interior.pressure, 0.0).theta

t0 = time.perf_counter()
cl, s, _ = sample_cluster(pk, interior.id, "free", alpha, args.samples, 1, 2, "billiard", args.burn,
                          args.out, None, tag="interior")
ok, _ = inner_nonrattlers(cl, table)
whole_ids = np.asarray(cl.grain_ids)[ok]
whole_p = s.grain_pressure[:, ok]
whole = {"grains": cl.n_grains, "dof": cl.dof, "setup_s": cl.setup_seconds, "sample_s": s.seconds,
         "wall_s": time.perf_counter() - t0}
print("whole interior:", whole, flush=True)


def per_grain(p):
    """Per grain: mean, variance, and the standard error of the mean from 10 batches a chain."""
    b = p.reshape(20, -1, p.shape[1]).mean(axis=1)
    return p.mean(axis=0), p.var(axis=0, ddof=1), b.std(axis=0, ddof=1) / np.sqrt(20)


def tile_parts(out):
    """Per kept grain of a tiles run: its tile's index, grains and dof (from the tile files)."""
    tdir = os.path.join(out, "tiles")
    idx, grains, dof = [], [], []
    names = sorted(f for f in os.listdir(tdir) if re.fullmatch(r"tile_\d{5}\.npz", f))
    for k, name in enumerate(names):
        with np.load(os.path.join(tdir, name)) as z:
            if not z["ids"].size:        # pooled() leaves tiles without kept grains out
                continue
            n = z["ids"].size
            idx += [k] * n
            grains += [int(z["grains"])] * n
            dof += [int(z["dof"])] * n
    return np.array(idx), np.array(grains), np.array(dof)


rows = []
whole_dof_per_grain = whole["dof"] / whole["grains"]
for buf in args.buffers:
    t1 = time.perf_counter()
    r = run_tiles(folder, os.path.join(args.out, f"buffer{buf}"), args.core_grains, buf,
                  args.samples, args.burn, seed=1, progress=False)
    ids = r["_ids"]
    common, it, iw = np.intersect1d(ids, whole_ids, return_indices=True)
    pt, pw = r["_p"][:, it], whole_p[:, iw]
    z = table.contacts[pk.rows(common)]
    ft, fw = pooled_class_fits(pt, z, 2), pooled_class_fits(pw, z, 2)
    classes = {}
    for c in sorted(set(ft) & set(fw)):
        a, b = ft[c], fw[c]
        err = np.hypot(a["k_err"], b["k_err"])
        classes[c] = {"grains": a["grains"], "k_tiles": a["k"], "k_tiles_err": a["k_err"],
                      "k_whole": b["k"], "k_whole_err": b["k_err"], "ratio": a["k"] / b["k"],
                      "sigma": (a["k"] - b["k"]) / err}
    # the scale: each tile's kept grains' mean p over the whole cluster's mean on the same
    # grains, against the tile's dof per grain over the whole cluster's; then both sides with
    # that scale divided out, tile by tile (per-class k of the shapes alone)
    tix, tgr, tdof = (a[it] for a in tile_parts(os.path.join(args.out, f"buffer{buf}")))
    scale, dofr = [], []
    pt_n, pw_n = pt.copy(), pw.copy()
    for k in np.unique(tix):
        sel = tix == k
        mt_k, mw_k = pt[:, sel].mean(), pw[:, sel].mean()
        scale.append(mt_k / mw_k)
        dofr.append(tdof[sel][0] / tgr[sel][0] / whole_dof_per_grain)
        pt_n[:, sel] /= mt_k
        pw_n[:, sel] /= mw_k
    fn_t, fn_w = pooled_class_fits(pt_n, z, 2), pooled_class_fits(pw_n, z, 2)
    normalised = {c: {"k_tiles": fn_t[c]["k"], "k_whole": fn_w[c]["k"],
                      "ratio": fn_t[c]["k"] / fn_w[c]["k"],
                      "sigma": (fn_t[c]["k"] - fn_w[c]["k"]) / np.hypot(fn_t[c]["k_err"], fn_w[c]["k_err"])}
                  for c in sorted(set(fn_t) & set(fn_w))}
    mt, vt, st = per_grain(pt)
    mw, vw, sw = per_grain(pw)
    zscore = (mt - mw) / np.hypot(st, sw)
    row = {"buffer": buf, "tiles": r["tiles"], "tile_grains": r["tile_grains"],
           "tile_dof_median": r["tile_dof_median"], "kept": int(ids.size), "common": int(common.size),
           "setup_s": r["setup_s"], "sample_s": r["sample_s"], "wall_s": time.perf_counter() - t1,
           "ess_worst": r["ess_worst"], "ess_median": r["ess_median"], "rhat_max": r["rhat_max"],
           "classes": classes,
           "mean_p_ratio_median": float(np.median(mt / mw)),
           "mean_p_log_ratio_rms": float(np.sqrt(np.mean(np.log(mt / mw) ** 2))),
           "mean_p_zscore_rms": float(np.sqrt(np.mean(zscore ** 2))),
           "var_p_ratio_median": float(np.median(vt / vw)),
           "corr_mean_p": float(np.corrcoef(mt, mw)[0, 1]),
           "relative_var_ratio_median": float(np.median((vt / mt ** 2) / (vw / mw ** 2))),
           "tile_scale": {"median": float(np.median(scale)), "min": float(np.min(scale)),
                          "max": float(np.max(scale)),
                          "corr_with_dof_per_grain": float(np.corrcoef(scale, dofr)[0, 1]),
                          "dof_per_grain_ratio_median": float(np.median(dofr))},
           "classes_scale_removed": normalised}
    rows.append(row)
    print(json.dumps({k: v for k, v in row.items() if not k.startswith("classes")}), flush=True)
    for c, v in classes.items():
        print(f"  z={c} grains {v['grains']} k tiles {v['k_tiles']:.3f}({v['k_tiles_err']:.3f}) "
              f"whole {v['k_whole']:.3f}({v['k_whole_err']:.3f}) ratio {v['ratio']:.3f} "
              f"({v['sigma']:+.1f} sigma); tile scale removed: ratio "
              f"{normalised[c]['ratio']:.3f} ({normalised[c]['sigma']:+.1f} sigma)", flush=True)
    write_json_atomic(os.path.join(args.out, "validate.json"),
                      {"packing": data.label(folder), "alpha": alpha, "whole": whole, "tiles": rows,
                       "command": " ".join(sys.argv), "provenance": provenance(**vars(args))})
