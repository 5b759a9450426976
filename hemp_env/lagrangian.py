"""Kinetic energy (seed paper eq. 2/5) and the terms of Lagrange's equations derived from it.

With `T(q, qd) = 1/2 qd^T M(q) qd`, Lagrange's equations of the 2nd kind (eq. 1) read
`M(q) qdd + h(q, qd) = Q`, where `M = d^2T/dqd^2` and
`h = (d/dq dT/dqd) qd - dT/dq` (Coriolis and centrifugal terms). Both come from `T` by JAX
autodiff, so no hand transcription of the paper's eq. (11) is involved.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from hemp_env.kinematics import mass_centres
from hemp_env.params import AggregateParams


def kinetic_energy(p: AggregateParams, q: jax.Array, qd: jax.Array) -> jax.Array:
    """T = 1/2 sum_i (m_i |v_Ci|^2 + I_i beta_i_dot^2) in J (scalar); q, qd of shape (6,)."""
    _, centre_velocity = jax.jvp(lambda qq: mass_centres(p, qq), (q,), (qd,))
    translational = jnp.sum(p.m * jnp.sum(centre_velocity**2, axis=-1))
    rotational = jnp.sum(p.I * qd[2:6] ** 2)
    return 0.5 * (translational + rotational)


def mass_matrix(p: AggregateParams, q: jax.Array) -> jax.Array:
    """Generalised mass matrix M(q) = d^2 T / d qd^2, (6, 6), symmetric positive definite."""
    zeros = jnp.zeros_like(q)
    return jax.hessian(kinetic_energy, argnums=2)(p, q, zeros)


def bias_forces(p: AggregateParams, q: jax.Array, qd: jax.Array) -> jax.Array:
    """h(q, qd) = (d/dq dT/dqd) qd - dT/dq: Coriolis and centrifugal terms, (6,)."""
    def momentum(qq):
        return jax.grad(kinetic_energy, argnums=2)(p, qq, qd)

    _, momentum_rate = jax.jvp(momentum, (q,), (qd,))
    return momentum_rate - jax.grad(kinetic_energy, argnums=1)(p, q, qd)


def linear_momentum(p: AggregateParams, q: jax.Array, qd: jax.Array) -> jax.Array:
    """Total linear momentum sum_i m_i v_Ci of the aggregate, (2,) kg m/s."""
    _, centre_velocity = jax.jvp(lambda qq: mass_centres(p, qq), (q,), (qd,))
    return jnp.sum(p.m[:, None] * centre_velocity, axis=0)
