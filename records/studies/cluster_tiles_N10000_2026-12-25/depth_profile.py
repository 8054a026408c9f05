"""The whole-interior cluster of validate.py by depth below its free boundary, to 8+ contact steps.

    OPENBLAS_NUM_THREADS=1 python records/studies/cluster_tiles_N10000_2026-12-25/depth_profile.py --out results/tiles_validate

Reads the whole interior's samples back from validate.py's checkpoint (same --out; nothing is
resampled) and prints, per depth 1..8+ (contact steps to the nearest grain with a contact leaving
the cluster), the sampled k over the DEM's whole-interior k per class z = 3..6 and their
inverse-variance mean (Birge-scaled), i.e. ``studies.cluster_fne.by_depth`` with 8 bins.
"""
import argparse

import numpy as np

import dem_reference
from ensembles.stats import fit_by_class, fit_moments
from studies import data
from studies.cluster_fne import DEM_ALL_MIN, boundary_depth, by_depth, inner_nonrattlers, sample_cluster

ap = argparse.ArgumentParser()
ap.add_argument("--out", default="results/tiles_validate")
args = ap.parse_args()
pk, table = data.analysed(dem_reference.reference(55.5))
interior = table.select(interior=True, rattler=False)
alpha = 1.0 / fit_moments(interior.pressure, 0.0).theta
cl, s, _ = sample_cluster(pk, interior.id, "free", alpha, 1200, 1, 2, "billiard", 100, args.out, None,
                          tag="interior")
ok, trow = inner_nonrattlers(cl, table)
z_in, depth = table.contacts[trow][ok], boundary_depth(cl)[ok]
dem_all = fit_by_class(interior.pressure, interior.contacts, methods=("moments",), min_count=DEM_ALL_MIN)
keep = np.isin(z_in, [3, 4, 5, 6])
rows = by_depth(s.grain_pressure[:, ok][:, keep], z_in[keep], depth[keep], 2,
                dem_all.fits["moments"], deepest=8)
print("depth | grains (z = 3..6) | k sampled / DEM, z = 3 4 5 6 | mean [chi2/dof]")
for d, r in rows.items():
    ratios = " ".join(f"{r['k_over_dem'][c]['ratio']:.2f}" if c in r["k_over_dem"] else "-"
                      for c in (3, 4, 5, 6))
    m = r.get("mean_k_over_dem")
    print(f"{d} | {r['grains']} | {ratios} | " +
          (f"{m['value']:.3f}({m['error']:.3f}) [{m['chi2']:.1f}/{m['dof']}]" if m else "-"))
