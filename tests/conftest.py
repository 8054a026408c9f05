"""Fixtures shared by the test modules, and one BLAS thread per test process.

Seeded tests must give the same numbers on every machine: with several BLAS threads the set-up of
some clusters (stress boundaries: interior points, rounding) differs in the last bits between
thread counts, and their chains then diverge (benchmarks/seeded_outputs.py: 'cluster stress
rounded' and 'cluster stress rhmc' DIFF with 2 threads, SAME with 1). One thread also keeps the
``-n 2`` workers from oversubscribing 2 cores.
"""
import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"      # BLAS libraries loaded from here on (in xdist workers too)

import pytest  # noqa: E402
import scipy.linalg  # noqa: E402,F401  (load scipy's own BLAS now, so that the limit reaches it)
from threadpoolctl import threadpool_limits  # noqa: E402

import dem_reference  # noqa: E402

threadpool_limits(limits=1, user_api="blas")   # those already loaded (numpy's, scipy's)


@pytest.fixture(scope="module")
def p55():
    """The shipped 55.5 Pa reference packing."""
    return dem_reference.load(dem_reference.reference(55.5))
