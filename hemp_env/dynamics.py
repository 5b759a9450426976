"""Equations of motion `M(q) qdd = Q(q, qd, alpha) - h(q, qd)` of the aggregate.

Pipeline: kinematics (force points and their Jacobian) -> force elements -> generalised forces
by virtual work (`Q = sum_k J_k^T F_k + sum_i M_i e_beta_i`, the paper's eq. 6-10 done exactly)
-> accelerations from the Lagrangian terms. Layout: coordinates first, batch last (a state of
shape (12,) or (12, *batch)); see `kinematics`. The public names of DESIGN.md section 5 are
re-exported here: `mass_centres`, `joints`, `kinetic_energy`, `mass_matrix`, `accelerations`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from hemp_env.forces import FieldConditions, point_forces
from hemp_env.kinematics import force_points, joints, mass_centres
from hemp_env.lagrangian import bias_forces, kinetic_energy, linear_momentum, mass_matrix
from hemp_env.linalg import solve_spd
from hemp_env.params import AggregateParams

__all__ = [
    "accelerations",
    "bias_forces",
    "generalized_forces",
    "joints",
    "kinetic_energy",
    "linear_momentum",
    "mass_centres",
    "mass_matrix",
    "state_derivative",
]


def generalized_forces(p: AggregateParams, q: jax.Array, qd: jax.Array, alpha: jax.Array,
                       conditions: FieldConditions) -> jax.Array:
    """Generalised forces Q (6, *batch) [N, N, N m x4] of all force elements by virtual work.

    Q = J(q)^T F with J the Jacobian of the force points, formed as one reverse-mode pullback of
    the forces through `force_points` (the virtual work sum_k F_k . delta r_k); the point
    velocities J(q) qd come from one forward-mode pass.
    """
    def points(qq):
        return force_points(p, qq)

    _, velocity = jax.jvp(points, (q,), (qd,))  # (10, 2, *batch)
    forces, moments = point_forces(p, q, qd, velocity, alpha, conditions)
    _, pullback = jax.vjp(points, q)
    (q_forces,) = pullback(forces)
    return q_forces + jnp.concatenate([jnp.zeros_like(moments[:2]), moments])


def accelerations(p: AggregateParams, q: jax.Array, qd: jax.Array, Q: jax.Array) -> jax.Array:
    """Generalised accelerations qdd (6, *batch) solving M(q) qdd = Q - h(q, qd)."""
    return solve_spd(mass_matrix(p, q), Q - bias_forces(p, q, qd))


def state_derivative(p: AggregateParams, state: jax.Array, alpha: jax.Array,
                     conditions: FieldConditions, external_forces: bool = True) -> jax.Array:
    """d/dt of the state (q, qd) stacked as (12, *batch); `external_forces=False`: free motion."""
    q, qd = state[:6], state[6:]
    if external_forces:
        Q = generalized_forces(p, q, qd, alpha, conditions)
    else:
        Q = jnp.zeros_like(q)
    return jnp.concatenate([qd, accelerations(p, q, qd, Q)])
