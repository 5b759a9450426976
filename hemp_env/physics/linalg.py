"""Small dense linear algebra written out element by element.

For the 6 x 6 mass matrix, an unrolled Cholesky solve is a chain of scalar operations that XLA
fuses into a few loops; under `jax.vmap` this is far faster on CPU than a batched LAPACK call.
Sums over short axes are unrolled for the same reason: XLA's CPU backend turns a `reduce` over
an axis of length 4 into a library call per reduction; with those calls the batched environment
step at 1024 envs took 1.8x as long (11.5 against 6.5 ms, measured in one process).
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Iterator

import jax
import jax.numpy as jnp

_BATCHED: contextvars.ContextVar[bool] = contextvars.ContextVar("hemp_env_batched",
                                                                default=False)


@contextlib.contextmanager
def batched_tracing() -> Iterator[None]:
    """While tracing inside this context (this thread only), `copied_once_if_batched` copies:
    a batched caller, where the copy pays for itself (see `materialised`)."""
    token = _BATCHED.set(True)
    try:
        yield
    finally:
        _BATCHED.reset(token)


def copied_once_if_batched(x: jax.Array) -> jax.Array:
    """`materialised(x)` while tracing inside `batched_tracing`, else `x`."""
    return materialised(x) if _BATCHED.get() else x


def sum_items(x: jax.Array, axis: int = 0) -> jax.Array:
    """Sum over a short `axis` as unrolled additions (same value as `jnp.sum(x, axis)`)."""
    x = jnp.moveaxis(x, axis, 0)
    return sum((x[i] for i in range(1, x.shape[0])), start=x[0])


def solve_spd(M: jax.Array, b: jax.Array) -> jax.Array:
    """x (n, *batch) with M x = b for small SPD M (n, n, *batch) and b (n, *batch)."""
    n = M.shape[0]
    L: list[list[jax.Array | None]] = [[None] * n for _ in range(n)]
    for j in range(n):
        diagonal = M[j, j] - sum((L[j][k] ** 2 for k in range(j)), start=jnp.zeros((), M.dtype))
        L[j][j] = jnp.sqrt(diagonal)
        inverse = 1.0 / L[j][j]
        for i in range(j + 1, n):
            off = M[i, j] - sum((L[i][k] * L[j][k] for k in range(j)),
                                start=jnp.zeros((), M.dtype))
            L[i][j] = off * inverse
    y: list[jax.Array] = []
    for i in range(n):
        y.append((b[i] - sum((L[i][k] * y[k] for k in range(i)), start=jnp.zeros((), M.dtype)))
                 / L[i][i])
    x: list[jax.Array | None] = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)),
                           start=jnp.zeros((), M.dtype))) / L[i][i]
    return jnp.stack(x)


def materialised(x: jax.Array) -> jax.Array:
    """`x` (n, *batch) unchanged (exactly, for finite values), computed once for all its uses.

    XLA's CPU backend fuses an elementwise producer into each consumer loop and evaluates it
    again wherever it is read: a random draw of the env's reset feeds the drawn parameters,
    which the chain's mass moments read many times, so one reset evaluated its hash and
    Box-Muller transform about 7 times over (924 transcendentals where 136 suffice, XLA's
    `cost_analysis`). `lax.optimization_barrier` is expanded before fusion there and does
    not stop it; a product with the 4 x 4 identity (x padded to a multiple of 4 and multiplied
    in blocks) is a copy that no fusion passes through. Only for code that runs once in a
    while (the reset): in a single env's step each such product is a library call of its
    own, which costs more than the recomputation it saves."""
    n = x.shape[0]
    blocks = -(-n // 4)
    padded = jnp.concatenate([x, jnp.zeros((4 * blocks - n,) + x.shape[1:], x.dtype)])
    copy = jnp.tensordot(jnp.eye(4, dtype=x.dtype), padded.reshape((4, blocks) + x.shape[1:]),
                         axes=1)
    return copy.reshape((4 * blocks,) + x.shape[1:])[:n]
