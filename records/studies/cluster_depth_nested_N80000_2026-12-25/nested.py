"""The same grains in two nested clusters: does a grain's sampled k depend on its depth below the
free boundary? The 9-shell and 13-shell clusters of data/packings/P55.5_N80000_tilt around the
same centre grain (records cluster_fne_tilt_N80000_shells{9,13}_2026-12-25), their stored samples
read back from the study's checkpoints (run the two study commands of records/README.md first,
with those --out folders). For the 9-shell cluster's inner non-rattler grains, per class z = 3..6
and per depth in the 9-shell cluster (contact steps to its boundary, 1, 2, 3, 4+): the sampled k
in the 9-shell cluster and in the 13-shell one, over the DEM's whole-packing k. The grains are
the same; only their distance from the free boundary differs (about 4 steps more in the larger).
The checkpoints hold the billiard's points on the slice c . x = 1; the study's samples are those
times a total pressure drawn from a Gamma law of shape dof (``to_force_units``), whose spread
lowers a pooled k by ~1/dof relative: hence the 0.1-0.4% between the first two lines printed and
the records' k. The ratios below use the slice's points in both clusters.

Run from the repository root:
    python records/studies/cluster_depth_nested_N80000_2026-12-25/nested.py
"""
import numpy as np

from ensembles.forces import Cluster
from ensembles.forces.contact_network import select_shells
from ensembles.stats import fit_by_class, weighted_mean
from studies import cluster_fne as cf, data

FOLDER = "data/packings/P55.5_N80000_tilt"
RUNS = {9: "results/cluster_tilt80k", 13: "results/cluster_tilt80k_s13"}
CLASSES = (3, 4, 5, 6)

pk, table = data.analysed(FOLDER)
interior = table.select(interior=True, rattler=False)
dem = fit_by_class(interior.pressure, interior.contacts, methods=("moments",), min_count=100).fits["moments"]
c0 = cf.centre_grain(pk, table)
got = {}
for shells, out in RUNS.items():
    cl = Cluster.from_packing(pk, grains=select_shells(pk, c0, shells), mu=pk.mu, boundary="free", basis="sparse")
    x = np.load(f"{out}/checkpoint_P55.5_free_{shells}_billiard_n1000_seed1.npz")["stored"]
    f, _ = cl.cone.split(x)
    p = cl.grain_pressures(f)                       # (samples, grains), the stored units
    ok, trow = cf.inner_nonrattlers(cl, table)
    got[shells] = {"ids": np.asarray(cl.grain_ids)[ok], "p": p[:, ok], "z": table.contacts[trow][ok],
                   "depth": cf.boundary_depth(cl)[ok]}
    fits = cf.pooled_class_fits(p[:, ok], table.contacts[trow][ok], chains=2)
    print(f"{shells} shells: {ok.sum()} inner grains; pooled k per z (check against the record):",
          " ".join(f"{c}:{fits[c]['k']:.2f}" for c in CLASSES))

small, big = got[9], got[13]
col = {int(i): k for k, i in enumerate(big["ids"])}
same = np.array([col[int(i)] for i in small["ids"]])
assert np.array_equal(big["z"][same], small["z"])
print("depth in 9 shells -> depth of the same grains in 13 shells (median):")
for lo, hi in ((1, 1), (2, 2), (3, 3), (4, 99)):
    m = (small["depth"] >= lo) & (small["depth"] <= hi)
    print(f"  depth {lo}{'+' if hi == 99 else ''}: {m.sum()} grains, 13-shell depth median {np.median(big['depth'][same][m]):.0f}")
    res = {}
    for name, pp in (("9 shells", small["p"][:, m]), ("13 shells", big["p"][:, same][:, m])):
        fits = cf.pooled_class_fits(pp, small["z"][m], chains=2)
        r = [(fits[c]["k"] / dem[c].k, fits[c]["k"] / dem[c].k * np.hypot(fits[c]["k_err"] / fits[c]["k"], dem[c].k_err / dem[c].k))
             for c in CLASSES if c in fits]
        w = weighted_mean([a for a, _ in r], [b for _, b in r])
        res[name] = w
        print(f"    {name}: k/k_DEM per z " + " ".join(f"{a:.2f}" for a, _ in r)
              + f"; mean {w.value:.3f}({w.err:.3f}) [chi2/dof {w.chi2:.0f}/{w.dof}]")
