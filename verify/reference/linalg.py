"""Dense solves in any numpy precision (np.linalg stops at double)."""

from __future__ import annotations

import numpy as np


def solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x with A x = b: A (..., n, n), b (..., n) -> (..., n), in the precision of A and b.

    Double and below go to LAPACK; wider types (np.longdouble) to Gaussian elimination
    with partial pivoting, batched over the leading axes.
    """
    dtype = np.result_type(A, b)
    if np.finfo(dtype).eps >= np.finfo(np.float64).eps:
        return np.linalg.solve(A, np.asarray(b)[..., None])[..., 0]
    lead = np.broadcast_shapes(A.shape[:-2], b.shape[:-1])
    n = A.shape[-1]
    M = np.array(np.broadcast_to(A, (*lead, n, n)), dtype).reshape(-1, n, n)
    x = np.array(np.broadcast_to(b, (*lead, n)), dtype).reshape(-1, n)
    rows = np.arange(M.shape[0])
    for k in range(n):
        p = k + np.argmax(np.abs(M[:, k:, k]), axis=1)
        M[rows, k], M[rows, p] = M[rows, p].copy(), M[rows, k].copy()
        x[rows, k], x[rows, p] = x[rows, p].copy(), x[rows, k].copy()
        f = M[:, k + 1 :, k] / M[:, k, k][:, None]
        M[:, k + 1 :, :] -= f[:, :, None] * M[:, k, :][:, None, :]
        x[:, k + 1 :] -= f * x[:, k][:, None]
    for k in reversed(range(n)):
        x[:, k] = (x[:, k] - np.einsum("nj,nj->n", M[:, k, k + 1 :], x[:, k + 1 :])) / M[:, k, k]
    return x.reshape(*lead, n)
