"""LAPACK/BLAS on the calling thread.

Every matrix in quadcore is at most 12 × 12, so BLAS threads bring nothing; worse, OpenBLAS
threads woken by a LAPACK call spin for a while afterwards and take a core from the simulator
that runs next (measured: the 1,000-drone linear run went from 99 to 145 ms right after a
``scipy.linalg.expm``). Linear algebra in the core runs inside :func:`single_threaded_blas`.
"""

from __future__ import annotations

from threadpoolctl import ThreadpoolController

_BLAS = ThreadpoolController()


def single_threaded_blas():
    """A context (≈ 30 µs to enter) in which BLAS and LAPACK use one thread."""
    return _BLAS.limit(limits=1, user_api="blas")
