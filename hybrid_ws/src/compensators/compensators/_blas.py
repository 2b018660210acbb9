"""
One BLAS thread per process, set before numpy loads OpenBLAS (imported first by the package).

The workspace's matrices are small (a loop matrix has a few dozen rows, an identification's
Hankel matrix about a hundred) and its processes run side by side: a run's nodes, the points
of a sweep, the atlas's workers.  OpenBLAS's own threads then only compete for the same
cores and spin while they wait: on the 2-core machine one economy SVD of a 120 x 170 Hankel
matrix took 13.5 ms of wall time and 17.8 ms of CPU with OpenBLAS's default threads, 2.4 ms
with one.  A value the user set is kept; the variable is inherited by every process a tool
starts, so the loop's nodes and a local cluster's workers get it too.  It acts only if it is
set before numpy is first imported: ``scripts/hybrid-worker`` sets it itself, because Dask
imports numpy before any of this package.
"""

import os

os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
