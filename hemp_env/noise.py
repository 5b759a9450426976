"""Random draws for the environment: one threefry call per reset or step, expanded by a hash.

A reset needs about 130 random numbers (the random fields, patches, parameter factors, initial
perturbation, sensor noise), a step about 20. Drawing them all with threefry costs more than
the rest of the environment pipeline in a batched step on CPU, and every `jax.random` sampler
also inlines its own copy of the hash (about 0.3 s of XLA compile time each). So each draw takes
64 bits from the key with one `jax.random.bits` call and expands them with a counter-based
32-bit integer hash (two rounds of Wellons' "lowbias32", keyed by the two seed words) into
uniforms and Box-Muller standard normals. Streams stay reproducible and independent per key;
the numbers are for disturbances and noise, not for cryptography.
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


def random_bits(key: jax.Array, n: int) -> jax.Array:
    """(n,) uint32 random words from a PRNG key: 64 threefry bits expanded by the hash."""
    seed = jax.random.bits(key, (2,), jnp.uint32)
    counter = jnp.arange(n, dtype=jnp.uint32) * jnp.uint32(_GOLDEN)
    return _lowbias32(_lowbias32(counter ^ seed[0]) ^ seed[1])


def uniform_normal(key: jax.Array, n_uniform: int, n_normal: int
                   ) -> tuple[jax.Array, jax.Array]:
    """(n_uniform,) uniforms in [0, 1) and (n_normal,) standard normals from one key.

    Uniforms have 23 random mantissa bits; normals come from the Box-Muller transform of pairs
    of them (|z| < 5.7).
    """
    pairs = (n_normal + 1) // 2
    bits = random_bits(key, n_uniform + 2 * pairs)
    mantissa = jnp.right_shift(bits, jnp.uint32(9)) | jnp.uint32(0x3F800000)
    unit = jax.lax.bitcast_convert_type(mantissa, jnp.float32) - 1.0
    dtype = jnp.result_type(float)
    unit = unit.astype(dtype)
    radius = jnp.sqrt(-2.0 * jnp.log1p(-unit[n_uniform:n_uniform + pairs]))
    angle = 2.0 * jnp.pi * unit[n_uniform + pairs:]
    normal = jnp.concatenate([radius * jnp.cos(angle), radius * jnp.sin(angle)])[:n_normal]
    return unit[:n_uniform], normal
