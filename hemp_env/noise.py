"""Random draws for the environment from one PRNG call per reset or step.

Every `jax.random` sampler inlines its own hash of the key, and each inlined hash costs about
0.3 s of XLA compile time on CPU. The environment therefore draws all the random bits a reset or
step needs with a single `jax.random.bits` call and shapes them into uniforms and (Box-Muller)
standard normals here.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def uniform_normal(key: jax.Array, n_uniform: int, n_normal: int
                   ) -> tuple[jax.Array, jax.Array]:
    """(n_uniform,) uniforms in [0, 1) and (n_normal,) standard normals from one key.

    Uniforms have 23 random mantissa bits; normals come from the Box-Muller transform of pairs
    of them (|z| < 5.7).
    """
    pairs = (n_normal + 1) // 2
    bits = jax.random.bits(key, (n_uniform + 2 * pairs,), jnp.uint32)
    mantissa = jnp.right_shift(bits, jnp.uint32(9)) | jnp.uint32(0x3F800000)
    unit = jax.lax.bitcast_convert_type(mantissa, jnp.float32) - 1.0
    dtype = jnp.result_type(float)
    unit = unit.astype(dtype)
    radius = jnp.sqrt(-2.0 * jnp.log1p(-unit[n_uniform:n_uniform + pairs]))
    angle = 2.0 * jnp.pi * unit[n_uniform + pairs:]
    normal = jnp.concatenate([radius * jnp.cos(angle), radius * jnp.sin(angle)])[:n_normal]
    return unit[:n_uniform], normal
