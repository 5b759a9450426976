"""Random draws for the environment: a key's 64 bits expanded by a counter-based hash.

A reset needs about 130 random numbers (the random fields, patches, parameter factors, initial
perturbation, sensor noise), a step about 20. Drawing them with threefry costs more than the
rest of the environment pipeline in a batched step on CPU (each threefry call is an XLA loop),
and every `jax.random` sampler inlines its own copy of the hash (about 0.3 s of XLA compile time
each). So a draw reads the key's data words as a 64-bit seed (no threefry call: the env's keys
come out of `jax.random.split`, whose outputs are already threefry-random) and expands them with
a counter-based 32-bit integer hash (two rounds of Wellons' "lowbias32", keyed by the two seed
words) into uniforms and Box-Muller standard normals. Streams stay reproducible and independent
per key; the numbers are for disturbances and noise, not for cryptography. Pass keys derived
with `jax.random.split` (as JAX recommends anyway), not consecutive raw seeds.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

_GOLDEN = 0x9E3779B9


def _lowbias32(x: jax.Array) -> jax.Array:
    """Wellons' lowbias32 integer hash of uint32 values."""
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x846CA68B)
    return x ^ (x >> 16)


def random_bits(key: jax.Array, n: int, offset: int = 0) -> jax.Array:
    """(n,) uint32 random words from a PRNG key: its data words expanded by the hash of the
    counters offset .. offset + n - 1 (disjoint counter ranges give independent draws)."""
    words = jax.random.key_data(key).reshape(-1).astype(jnp.uint32)
    seed0 = words[0]
    seed1 = words[1] if words.shape[0] > 1 else _lowbias32(words[0] ^ jnp.uint32(_GOLDEN))
    for i in range(2, words.shape[0]):  # key types with more than 64 bits of data
        seed1 = _lowbias32(seed1 ^ words[i])
    counter = jnp.arange(n, dtype=jnp.uint32)
    if offset:
        counter = counter + jnp.uint32(offset)
    counter = counter * jnp.uint32(_GOLDEN)
    return _lowbias32(_lowbias32(counter ^ seed0) ^ seed1)


def uniform_normal(key: jax.Array, n_uniform: int, n_normal: int, offset: int = 0
                   ) -> tuple[jax.Array, jax.Array]:
    """(n_uniform,) uniforms in [0, 1) and (n_normal,) standard normals from one key (from the
    hash counters at `offset`: a caller drawing from a key that others use takes a range of
    its own).

    Uniforms have 23 random mantissa bits; normals come from the Box-Muller transform of pairs
    of them (|z| < 5.7).
    """
    pairs = (n_normal + 1) // 2
    bits = random_bits(key, n_uniform + 2 * pairs, offset)
    mantissa = jnp.right_shift(bits, jnp.uint32(9)) | jnp.uint32(0x3F800000)
    unit = jax.lax.bitcast_convert_type(mantissa, jnp.float32) - 1.0
    dtype = jnp.result_type(float)
    unit = unit.astype(dtype)
    radius = jnp.sqrt(-2.0 * jnp.log1p(-unit[n_uniform:n_uniform + pairs]))
    angle = 2.0 * jnp.pi * unit[n_uniform + pairs:]
    normal = jnp.concatenate([radius * jnp.cos(angle), radius * jnp.sin(angle)])[:n_normal]
    return unit[:n_uniform], normal
