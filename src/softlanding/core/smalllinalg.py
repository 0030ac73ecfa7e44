"""Small dense linear algebra written out in plain array operations.

For n up to about 12, an unrolled Cholesky factorisation fuses into a few XLA kernels, whereas
``jnp.linalg.solve`` dispatches LAPACK calls whose fixed cost dominates a 1 kHz control step
(and, being a custom call, keeps XLA CPU from compiling a small loop around it into one
function). Only for symmetric positive-definite systems (innovation covariances, Woodbury
cores, P, the G-MPSP ``A_lambda``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def cholesky(A: jax.Array) -> jax.Array:
    """Lower Cholesky factor of an SPD matrix ``A`` (n, n), unrolled over the static ``n``."""
    n = A.shape[0]
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s = s - L[j][k] * L[j][k]
        d = jnp.sqrt(s)
        L[j][j] = d
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s = s - L[i][k] * L[j][k]
            L[i][j] = s / d
    zero = jnp.zeros((), A.dtype)
    return jnp.stack([jnp.stack([L[i][j] if j <= i else zero for j in range(n)]) for i in range(n)])


def cholesky_solve(L: jax.Array, B: jax.Array) -> jax.Array:
    """Solve ``L L^T X = B`` given the lower factor ``L`` (n, n); ``B`` (n,) or (n, k)."""
    n = L.shape[0]
    vec = B.ndim == 1
    Bm = B[:, None] if vec else B
    y = []
    for i in range(n):
        s = Bm[i]
        for k in range(i):
            s = s - L[i, k] * y[k]
        y.append(s / L[i, i])
    x = [None] * n
    for i in reversed(range(n)):
        s = y[i]
        for k in range(i + 1, n):
            s = s - L[k, i] * x[k]
        x[i] = s / L[i, i]
    X = jnp.stack(x)
    return X[:, 0] if vec else X


def spd_solve(A: jax.Array, B: jax.Array) -> jax.Array:
    """Solve ``A X = B`` for SPD ``A`` (n, n), ``B`` (n,) or (n, k) (Cholesky, substitution)."""
    return cholesky_solve(cholesky(A), B)


def mm(A: jax.Array, B: jax.Array) -> jax.Array:
    """Matrix product ``A @ B`` as multiply-and-reduce (fuses; avoids a dot kernel per call)."""
    return jnp.sum(A[:, :, None] * B[None, :, :], axis=1)


def mv(A: jax.Array, x: jax.Array) -> jax.Array:
    """Matrix-vector product ``A @ x`` as multiply-and-reduce."""
    return jnp.sum(A * x[None, :], axis=1)
