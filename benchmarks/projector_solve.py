"""Solve time of the null-space projector's normal matrix, one process, same right-hand sides:
SuperLU (the LU that gives the rank) against the CHOLMOD factor the projector solves with
(cholespy), per column for blocks of G = 1, 3, 30 and 300 right-hand sides (a billiard fill
projects 3 columns per contact on demand, FILL_BATCH x 3 when it fills every contact at once);
cvxopt's CHOLMOD (the projector's solver before 2026-12-16) too where cvxopt is installed.

    python benchmarks/projector_solve.py 1000        # a 1184-grain cluster of the 55.5 Pa packing
    python benchmarks/projector_solve.py interior    # its whole interior (a minute of set-up)
"""
import os, sys, time

import numpy as np

import dem_reference
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from scipy.sparse.linalg import splu
from ensembles.forces import Cluster
from benchmarks.cluster import grains_near

packing = dem_reference.load(os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                          "dem_reference", "packings", "P55.5"))
seed, shells, ids = grains_near(packing, sys.argv[1])
cl = Cluster.from_packing(packing, grains=ids, mu=0.5, boundary="free", basis="sparse")
pr = cl.projector
M = (pr._bi @ pr._bit).tocsc()            # the independent rows' normal matrix
n = M.shape[0]


def per_column_ms(f, cols, k=3):
    f()
    t = time.perf_counter()
    for _ in range(k):
        f()
    return (time.perf_counter() - t) / k / cols * 1e3


lu = splu(M, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
chol = pr._chol                           # null_projector._Cholesky (cholespy)
try:
    import cvxopt
    import cvxopt.cholmod as cm
    Mc = M.tocoo()
    cm.options["supernodal"] = 2
    F = cm.symbolic(cvxopt.spmatrix(Mc.data, Mc.row.astype(int), Mc.col.astype(int), M.shape))
    cm.numeric(cvxopt.spmatrix(Mc.data, Mc.row.astype(int), Mc.col.astype(int), M.shape), F)
except ImportError:
    F = None
print(f"rows {n}, m {pr.m}, SuperLU L nnz {lu.L.nnz}")
for G in (1, 3, 30, 300):
    R = np.random.default_rng(1).standard_normal((n, G)) if G > 1 else np.random.default_rng(1).standard_normal(n)
    err = np.abs(M @ chol.solve(R) - R).max() / np.abs(R).max()
    line = (f"G = {G:3d}: ms per column: SuperLU {per_column_ms(lambda: lu.solve(R), G):.3f}, "
            f"cholespy {per_column_ms(lambda: chol.solve(R), G):.3f}")
    if F is not None:
        def cvx():
            X = cvxopt.matrix(R)
            cm.solve(F, X)
        line += f", cvxopt {per_column_ms(cvx, G):.3f}"
    print(line + f" (cholespy residual {err:.0e})", flush=True)
