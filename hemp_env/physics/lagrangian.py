"""Kinetic energy (seed paper eq. 2/5) and the terms of Lagrange's equations derived from it.

With `T(q, qd) = 1/2 qd^T M(q) qd`, Lagrange's equations of the 2nd kind (eq. 1) read
`M(q) qdd + h(q, qd) = Q`, where `M = d^2T/dqd^2` and
`h = (d/dq dT/dqd) qd - dT/dq` (Coriolis and centrifugal terms). Both come from `T` by JAX
autodiff, so no hand transcription of the paper's eq. (11) is involved.

Layout as in `kinematics`: q, qd of shape (6, *batch); T has shape (*batch,), M (6, 6, *batch).
Configurations of a batch are independent, so the gradient of the summed energy is the
per-configuration gradient.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from hemp_env.physics.kinematics import body_first, coordinate_jacobian, mass_centres
from hemp_env.physics.params import AggregateParams


def _centre_velocities(p: AggregateParams, q: jax.Array, qd: jax.Array) -> jax.Array:
    _, velocity = jax.jvp(lambda qq: mass_centres(p, qq), (q,), (qd,))
    return velocity  # (4, 2, *batch)


def kinetic_energy(p: AggregateParams, q: jax.Array, qd: jax.Array) -> jax.Array:
    """T = 1/2 sum_i (m_i |v_Ci|^2 + I_i beta_i_dot^2) in J, shape (*batch,)."""
    velocity = _centre_velocities(p, q, qd)
    translational = jnp.sum(body_first(p.m, q) * jnp.sum(velocity**2, axis=1), axis=0)
    rotational = jnp.sum(body_first(p.I, q) * qd[2:6] ** 2, axis=0)
    return 0.5 * (translational + rotational)


def _momentum(p: AggregateParams, q: jax.Array, qd: jax.Array) -> jax.Array:
    """Generalised momentum dT/dqd, (6, *batch)."""
    return jax.grad(lambda v: jnp.sum(kinetic_energy(p, q, v)))(qd)


def mass_matrix(p: AggregateParams, q: jax.Array) -> jax.Array:
    """Generalised mass matrix M(q) = d^2 T / d qd^2, (6, 6, *batch), symmetric positive definite.

    Forward-over-reverse: column j is the derivative of dT/dqd along the j-th unit velocity.
    """
    zeros = jnp.zeros_like(q)
    columns = coordinate_jacobian(lambda v: _momentum(p, q, v), zeros)  # (6_j, 6_i, *batch)
    return jnp.swapaxes(columns, 0, 1)


def bias_forces(p: AggregateParams, q: jax.Array, qd: jax.Array) -> jax.Array:
    """h(q, qd) = (d/dq dT/dqd) qd - dT/dq: Coriolis and centrifugal terms, (6, *batch)."""
    _, momentum_rate = jax.jvp(lambda qq: _momentum(p, qq, qd), (q,), (qd,))
    potential_like = jax.grad(lambda qq: jnp.sum(kinetic_energy(p, qq, qd)))(q)
    return momentum_rate - potential_like


def linear_momentum(p: AggregateParams, q: jax.Array, qd: jax.Array) -> jax.Array:
    """Total linear momentum sum_i m_i v_Ci of the aggregate, (2, *batch) kg m/s."""
    velocity = _centre_velocities(p, q, qd)
    m = body_first(p.m, q)
    return jnp.sum(m.reshape(m.shape[:1] + (1,) + m.shape[1:]) * velocity, axis=0)
