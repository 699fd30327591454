"""The radiosity's sparse products, ``A @ X`` for a CSR matrix and a dense block.

Apart from the ray queries (:mod:`sim.render.kernel`): the product runs in the same
compiled library (one built file, one trust record) where it is loaded, else in scipy.
"""

from __future__ import annotations

import numpy as np

from sim.render.kernel import load_kernel


def csr_times_dense(A, X: np.ndarray) -> np.ndarray:
    """``A @ X`` for a scipy CSR matrix ``A`` and a dense ``X`` (n, k): in the kernel (GIL
    released, float32 sums in the same order as scipy's) when both are float32 and the
    kernel is loaded, else scipy's product."""
    kernel = load_kernel()
    if kernel is None or A.dtype != np.float32 or X.dtype != np.float32 or X.ndim != 2:
        return A @ X
    X = np.ascontiguousarray(X)
    out = np.empty((A.shape[0], X.shape[1]), np.float32)
    kernel.csr_dense(np.ascontiguousarray(A.indptr, np.int64),
                     np.ascontiguousarray(A.indices, np.int32), np.ascontiguousarray(A.data), X,
                     out)
    return out
