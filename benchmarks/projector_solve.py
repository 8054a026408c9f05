"""Solve time of the null-space projector's normal matrix: SuperLU (LU, as used for the rank)
against CHOLMOD (cvxopt; simplicial and supernodal), one process, same right-hand side.

    python benchmarks/projector_solve.py 1000        # a 1184-grain cluster of the 55.5 Pa packing
    python benchmarks/projector_solve.py interior    # its whole interior (minutes of set-up)
"""
import os, sys, time

import numpy as np

import dem_reference
sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from scipy import sparse
from scipy.sparse.linalg import splu
from ensembles.forces import Cluster
from benchmarks.cluster import grains_near
packing = dem_reference.load(os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "dem_reference", "packings", "P55.5"))
seed, shells, ids = grains_near(packing, sys.argv[1])
cl = Cluster.from_packing(packing, grains=ids, mu=0.5, boundary="free", basis="sparse")
pr = cl.projector
M = (pr._b @ pr._b.T).tocsc() + 1e-14 * sparse.identity(pr._b.shape[0], format="csc")
lu = splu(M, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
r = pr._b @ np.random.default_rng(0).standard_normal(pr.m)
def tm(f, k=30):
    f(); t = time.perf_counter()
    for _ in range(k): f()
    return (time.perf_counter() - t) / k * 1e3
print("rows", M.shape[0], "superlu L nnz", lu.L.nnz, "solve ms", tm(lambda: lu.solve(r)))
import cvxopt, cvxopt.cholmod as cm
Mc = M.tocoo()
A = cvxopt.spmatrix(Mc.data, Mc.row.astype(int), Mc.col.astype(int), M.shape)
for sup in (0, 2):
    cm.options["supernodal"] = sup
    t = time.perf_counter(); F = cm.symbolic(A); cm.numeric(A, F); tf = time.perf_counter() - t
    B = cvxopt.matrix(r)
    def sol():
        X = cvxopt.matrix(B); cm.solve(F, X)
        return X
    x = np.array(sol()).ravel()
    print("cholmod supernodal", sup, "factor s", round(tf, 3), "solve ms", tm(sol), "err", np.abs(M @ x - r).max() / np.abs(r).max())
# block of 8 rhs
R8 = np.ascontiguousarray(np.random.default_rng(1).standard_normal((M.shape[0], 8)))
print("superlu 8 rhs ms", tm(lambda: lu.solve(R8)))
