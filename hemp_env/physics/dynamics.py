"""Equations of motion `M(q) qdd = Q(q, qd, alpha) - h(q, qd)` of the aggregate.

Pipeline: kinematics (force points and their velocities) -> force elements -> generalised
forces by virtual work (`Q = sum_k J_k^T F_k + sum_i M_i e_beta_i`, the paper's eq. 6-10 done
exactly) -> accelerations from the Lagrangian terms. `mass_matrix` and `bias_forces` are the
autodiff derivation from T (`lagrangian`); the right-hand side evaluates the same terms in the
closed form of `chain` (checked against them to round-off; benchmarks/rhs_speed.py: 2.5x
faster at 1024 states, 3x quicker to compile).
Layout: coordinates first, batch last (a state of shape (12,) or (12, *batch)); see
`kinematics`. The public physics names are
re-exported here: `mass_centres`, `joints`, `kinetic_energy`, `mass_matrix`, `accelerations`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from hemp_env.physics.chain import Chain, chain_model, point_velocities, virtual_work
from hemp_env.physics.chain import accelerations as chain_accelerations
from hemp_env.physics.forces import FieldConditions, ForceConstants, force_constants, point_forces
from hemp_env.physics.kinematics import joints, mass_centres
from hemp_env.physics.lagrangian import bias_forces, kinetic_energy, linear_momentum, mass_matrix
from hemp_env.physics.params import AggregateParams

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
    "step_constants",
]


class StepConstants(NamedTuple):
    """Everything of the right-hand side that is constant over an integration step: the
    `Chain` of the parameters and the `ForceConstants` under the field conditions."""

    chain: Chain
    forces: ForceConstants


def step_constants(p: AggregateParams, conditions: FieldConditions,
                   like: jax.Array | None = None) -> StepConstants:
    """`StepConstants` (compute once, pass to every `state_derivative` of a step); `like`: a
    configuration batch (6, *batch) to align unbatched per-item values with."""
    return StepConstants(chain_model(p), force_constants(p, conditions, like))


def generalized_forces(p: AggregateParams, q: jax.Array, qd: jax.Array, alpha: jax.Array,
                       conditions: FieldConditions, constants: StepConstants | None = None
                       ) -> jax.Array:
    """Generalised forces Q (6, *batch) [N, N, N m x4] of all force elements by virtual work.

    Q = J(q)^T F + the moments on the beta rows, with the point velocities J(q) qd and the
    pullback J^T F in the closed form of `chain`.
    """
    constants = step_constants(p, conditions, q) if constants is None else constants
    chain = constants.chain
    velocity = point_velocities(chain, q, qd)  # (10, 2, *batch)
    forces, moments = point_forces(p, q, qd, velocity, alpha, conditions, constants.forces)
    q_forces = virtual_work(chain, q, forces)
    return q_forces + jnp.concatenate([jnp.zeros_like(q_forces[:2]), moments])


def accelerations(p: AggregateParams, q: jax.Array, qd: jax.Array, Q: jax.Array,
                  chain: Chain | None = None) -> jax.Array:
    """Generalised accelerations qdd (6, *batch) solving M(q) qdd = Q - h(q, qd).

    Solved in the closed form of `chain` (equal to the autodiff `mass_matrix` and
    `bias_forces` of `lagrangian` to round-off; see tests/test_chain.py).
    """
    chain = chain_model(p) if chain is None else chain
    return chain_accelerations(chain, q, qd, Q)


def state_derivative(p: AggregateParams, state: jax.Array, alpha: jax.Array,
                     conditions: FieldConditions, external_forces: bool = True,
                     constants: StepConstants | None = None) -> jax.Array:
    """d/dt of the state (q, qd) stacked as (12, *batch); `external_forces=False`: free motion.

    `constants`: `step_constants(p, conditions, state[:6])`, computed here if not given (pass
    it to share it between the stages of an integration step).
    """
    q, qd = state[:6], state[6:]
    constants = step_constants(p, conditions, q) if constants is None else constants
    if external_forces:
        Q = generalized_forces(p, q, qd, alpha, conditions, constants)
    else:
        Q = jnp.zeros_like(q)
    return jnp.concatenate([qd, accelerations(p, q, qd, Q, constants.chain)])
