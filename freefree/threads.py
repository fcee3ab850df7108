"""The thread pools freefree's solvers run under.

Two BLAS libraries share the process: OpenBLAS (numpy's and scipy's dense products, ARPACK's) and MKL
(PARDISO's factorizations and solves). ARPACK's dense products are small, fastest on one thread, but
limiting every BLAS to one thread would also put PARDISO's solves on one thread; and OpenBLAS's worker
threads busy-wait after each call, taking the core that MKL's solve wants next. Measured on the 100k-DOF
hex block (2 cores, a 640 MB factor): a PARDISO solve takes 50 ms on its own, 110 ms right after an
OpenBLAS product, and 100 ms when every BLAS is limited to one thread.
"""
from __future__ import annotations

from threadpoolctl import ThreadpoolController


def sequential_openblas():
    """A context in which OpenBLAS runs on one thread and MKL (PARDISO) on the threads it has.

    >>> import numpy as np
    >>> with sequential_openblas():
    ...     float(np.ones(3) @ np.ones(3))
    3.0
    """
    return ThreadpoolController().select(internal_api="openblas").limit(limits=1)
