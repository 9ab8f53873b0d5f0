"""Thread settings of the project's processes, made before numpy loads its BLAS.

The matrices here are small (state spaces of tens to a few hundred states, blocks of
tens to thousands of samples). On them OpenBLAS's worker threads cost more than they
give: they spin between calls, so a process uses up to three times the CPU for no
gain in wall time, and on a shared 2-CPU machine the graph's nine processes compete
with each other's spinning threads. Measured on 2 CPUs: ``replay`` of the shipped
30 s bag 6.97 s CPU / 4.06 s wall with the default threads, 2.29 s CPU / 2.25 s wall
with one; ``rank`` of the demo cabin 2.2 s CPU / 1.35 s wall against 0.94 s / 0.95 s.
"""

from __future__ import annotations

import os

#: thread-count variables of the BLAS builds numpy and scipy ship (OpenBLAS) and of
#: the OpenMP / MKL builds a user may have instead
BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def limit_blas_threads(threads: int = 1) -> None:
    """One BLAS thread (``threads``) for this process and its children, unless the user set one.

    Only effective before numpy is first imported (BLAS reads the variables when it
    loads); a value already in the environment is kept, so ``OPENBLAS_NUM_THREADS=2
    hems-vibration ...`` still chooses.
    """
    for var in BLAS_THREAD_VARS:
        os.environ.setdefault(var, str(int(threads)))
