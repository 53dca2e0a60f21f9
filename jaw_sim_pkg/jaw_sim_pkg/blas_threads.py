"""
One BLAS thread for the numerics whose answers must not depend on the machine's core count.

OpenBLAS splits a matrix product over its threads, and the split changes the rounding: J^T J
of a 20 000 x 25 Jacobian differs in its last bits between 1 and 2 threads (measured
2026-12-21), and the finder's optimizer can carry such bits onto another path (some fits'
outcome hangs on floating-point noise, README).  Dask's nanny starts every worker with
``OPENBLAS_NUM_THREADS=1`` (``distributed.nanny.pre-spawn-environ``); the finder and every
sweep task hold BLAS to the same one thread here, so a sweep gives the serial run's results
and ``diagnose DIR`` gives what a sweep's worker gives, on any number of cores.  The finder's
matrices have tens of columns, so one thread costs little; the model kernels are numba's and
keep their threads.
"""

from __future__ import annotations

from threadpoolctl import threadpool_limits


def one_blas_thread():
    """Return a context manager that holds every loaded BLAS library to one thread."""
    return threadpool_limits(limits=1, user_api='blas')
