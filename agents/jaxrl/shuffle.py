"""Random permutations in O(n) inside jit, for shuffling PPO's minibatches.

`jax.random.permutation` sorts random keys, and XLA's CPU sort is slow for the 8192 entries
of a PPO rollout. `permutation` instead applies a keyed bijective
integer mix to the indices of the power-of-two domain 2^b >= n (`ROUNDS` rounds of xor with a
random key, multiplication by a random odd number mod 2^b, and xor-shifts by b/2 and b/3,
each a bijection of [0, 2^b)) and keeps the images below n in index order (`jnp.nonzero`,
linear): a permutation of [0, n) for any key, drawn from a keyed family rather than uniformly
from all n! orders (tests/test_jax_ppo.py checks its position and co-occurrence statistics).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

ROUNDS = 4


def _mix(x: jax.Array, keys: jax.Array, multipliers: jax.Array, bits: int) -> jax.Array:
    mask = jnp.uint32((1 << bits) - 1)
    first, second = max(bits // 2, 1), max(bits // 3, 1)
    for r in range(ROUNDS):
        x = (x ^ keys[r]) & mask
        x = (x * multipliers[r]) & mask
        x = x ^ (x >> first)
        x = (x + keys[r + ROUNDS]) & mask
        x = x ^ (x >> second)
    return x


def permutation(key: jax.Array, n: int) -> jax.Array:
    """A random permutation of arange(n) (int32), linear in n."""
    if n < 1:
        raise ValueError(f"permutation needs n >= 1, got {n}")
    bits = max(int(n - 1).bit_length(), 1)
    words = jax.random.bits(key, (3 * ROUNDS,), jnp.uint32)
    keys = words[:2 * ROUNDS]
    multipliers = words[2 * ROUNDS:] | jnp.uint32(1)  # odd: invertible mod 2^bits
    images = _mix(jnp.arange(1 << bits, dtype=jnp.uint32), keys, multipliers, bits)
    if (1 << bits) == n:
        return images.astype(jnp.int32)
    (where,) = jnp.nonzero(images < n, size=n)
    return images[where].astype(jnp.int32)
