"""Equations of motion `M(q) qdd = Q(q, qd, alpha) - h(q, qd)` of the aggregate.

Pipeline: kinematics (force points and their velocities) -> force elements -> generalised
forces by virtual work (`Q = sum_k J_k^T F_k + sum_i M_i e_beta_i`, the paper's eq. 6-10 done
exactly) -> accelerations from the Lagrangian terms. `mass_matrix` and `bias_forces` are the
autodiff derivation from T (`lagrangian`); the right-hand side evaluates the same terms in the
closed form of `chain` (checked against them to round-off; benchmarks/rhs_speed.py: 2.5x
faster at 1024 states, 3x quicker to compile).
Layout: coordinates first, batch last; see `kinematics`. A state is (q, qd), shape (12, *batch),
for tyres without lag, or (q, qd, tyre_slip), shape (17, *batch), with the transient slip
angles of the 5 axles' relaxed tyres (`AggregateParams.relaxation_length`): `with_tyre_states`
extends a 12-state with the steady slip, `tyre_states_needed` says whether the parameters need
them. The public physics names are
re-exported here: `mass_centres`, `joints`, `kinetic_energy`, `mass_matrix`, `accelerations`.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env.physics.chain import Chain, chain_model, point_velocities, virtual_work
from hemp_env.physics.chain import accelerations as chain_accelerations
from hemp_env.physics.forces import (
    AppliedForces,
    FieldConditions,
    ForceConstants,
    applied_forces,
    axle_velocities,
    force_constants,
    kinematic_slip,
)
from hemp_env.physics.kinematics import joints, mass_centres
from hemp_env.physics.lagrangian import bias_forces, kinetic_energy, linear_momentum, mass_matrix
from hemp_env.physics.params import N_AXLES, AggregateParams

N_MECHANICAL = 12
"""Length of the mechanical state (q, qd)."""
N_WITH_TYRES = N_MECHANICAL + N_AXLES
"""Length of a state with the transient slip angles of the 5 axles."""

__all__ = [
    "N_MECHANICAL",
    "N_WITH_TYRES",
    "accelerations",
    "bias_forces",
    "derivative_and_power",
    "drive_power",
    "forces_and_slip_rates",
    "generalized_forces",
    "joints",
    "kinetic_energy",
    "linear_momentum",
    "mass_centres",
    "mass_matrix",
    "model_state",
    "split_state",
    "state_derivative",
    "steady_slip",
    "step_constants",
    "tyre_states_needed",
    "with_tyre_states",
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


def _applied(p: AggregateParams, q: jax.Array, qd: jax.Array, alpha: jax.Array,
             conditions: FieldConditions, constants: StepConstants,
             tyre_slip: jax.Array | None) -> AppliedForces:
    velocity = point_velocities(constants.chain, q, qd)  # (10, 2, *batch)
    return applied_forces(p, q, qd, velocity, alpha, conditions, constants.forces, tyre_slip)


def _generalized(constants: StepConstants, q: jax.Array, applied: AppliedForces) -> jax.Array:
    q_forces = virtual_work(constants.chain, q, applied.forces)
    return q_forces + jnp.concatenate([jnp.zeros_like(q_forces[:2]), applied.moments])


def generalized_forces(p: AggregateParams, q: jax.Array, qd: jax.Array, alpha: jax.Array,
                       conditions: FieldConditions, constants: StepConstants | None = None,
                       tyre_slip: jax.Array | None = None) -> jax.Array:
    """Generalised forces Q (6, *batch) [N, N, N m x4] of all force elements by virtual work.

    Q = J(q)^T F + the moments on the beta rows, with the point velocities J(q) qd and the
    pullback J^T F in the closed form of `chain`. tyre_slip (5, *batch): transient slip angles
    (rad) of relaxed tyres, or None (side forces at the kinematic slip).
    """
    return forces_and_slip_rates(p, q, qd, alpha, conditions, tyre_slip, constants)[0]


def forces_and_slip_rates(p: AggregateParams, q: jax.Array, qd: jax.Array, alpha: jax.Array,
                          conditions: FieldConditions, tyre_slip: jax.Array | None = None,
                          constants: StepConstants | None = None
                          ) -> tuple[jax.Array, jax.Array]:
    """(Q (6, *batch) as `generalized_forces`, d/dt of the tyre slip states (5, *batch) rad/s;
    zeros when `tyre_slip` is None)."""
    constants = step_constants(p, conditions, q) if constants is None else constants
    applied = _applied(p, q, qd, alpha, conditions, constants, tyre_slip)
    return _generalized(constants, q, applied), applied.slip_rate


def accelerations(p: AggregateParams, q: jax.Array, qd: jax.Array, Q: jax.Array,
                  chain: Chain | None = None) -> jax.Array:
    """Generalised accelerations qdd (6, *batch) solving M(q) qdd = Q - h(q, qd).

    Solved in the closed form of `chain` (equal to the autodiff `mass_matrix` and
    `bias_forces` of `lagrangian` to round-off; see tests/test_chain.py).
    """
    chain = chain_model(p) if chain is None else chain
    return chain_accelerations(chain, q, qd, Q)


def split_state(state: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array | None]:
    """(q (6,), qd (6,), tyre_slip (5,) or None) of a 12- or 17-state (batch last)."""
    if state.shape[0] not in (N_MECHANICAL, N_WITH_TYRES):
        raise ValueError(f"a state has {N_MECHANICAL} or {N_WITH_TYRES} entries, "
                         f"got shape {state.shape}")
    tyre = state[N_MECHANICAL:] if state.shape[0] == N_WITH_TYRES else None
    return state[:6], state[6:N_MECHANICAL], tyre


def state_derivative(p: AggregateParams, state: jax.Array, alpha: jax.Array,
                     conditions: FieldConditions, external_forces: bool = True,
                     constants: StepConstants | None = None) -> jax.Array:
    """d/dt of the state (12, *batch) or (17, *batch) (see the module docstring).

    `external_forces=False`: free motion (the tyre states, if any, then stay constant).
    `constants`: `step_constants(p, conditions, state[:6])`, computed here if not given (pass
    it to share it between the stages of an integration step).
    """
    if external_forces:
        return derivative_and_power(p, state, alpha, conditions, constants)[0]
    q, qd, tyre = split_state(state)
    constants = step_constants(p, conditions, q) if constants is None else constants
    parts = [qd, accelerations(p, q, qd, jnp.zeros_like(q), constants.chain)]
    return jnp.concatenate(parts if tyre is None else parts + [jnp.zeros_like(tyre)])


def derivative_and_power(p: AggregateParams, state: jax.Array, alpha: jax.Array,
                         conditions: FieldConditions, constants: StepConstants | None = None
                         ) -> tuple[jax.Array, jax.Array]:
    """(d/dt of the state as `state_derivative`, the `drive_power` (W) (*batch,)) from one
    evaluation of the applied forces: the right-hand side of the env's traction-work
    quadrature state."""
    q, qd, tyre = split_state(state)
    constants = step_constants(p, conditions, q) if constants is None else constants
    applied = _applied(p, q, qd, alpha, conditions, constants, tyre)
    Q = _generalized(constants, q, applied)
    parts = [qd, accelerations(p, q, qd, Q, constants.chain)]
    rate = jnp.concatenate(parts if tyre is None else parts + [applied.slip_rate])
    return rate, applied.drive * applied.rear_speed


def steady_slip(p: AggregateParams, state: jax.Array, alpha: jax.Array) -> jax.Array:
    """Kinematic slip angles (5, *batch) rad of the axles in `state`, front wheels at alpha
    (rad): where relaxed tyres settle in steady motion."""
    q, qd, _ = split_state(state)
    v_long, v_lat = axle_velocities(q, alpha, point_velocities(chain_model(p), q, qd))
    return kinematic_slip(v_long, v_lat, p.speed_eps)


def with_tyre_states(p: AggregateParams, state: jax.Array, alpha: jax.Array) -> jax.Array:
    """A 12-state (q, qd) extended to 17 entries by its `steady_slip` (a 17-state unchanged)."""
    if state.shape[0] == N_WITH_TYRES:
        return state
    return jnp.concatenate([state, steady_slip(p, state, alpha)])


def model_state(p: AggregateParams, state: jax.Array, alpha: jax.Array,
                relaxed: bool | None = None) -> jax.Array:
    """The state the model of `p` integrates from a 12-state (q, qd): extended by its
    `steady_slip` where the tyres are relaxed (`relaxed`, by default `tyre_states_needed(p)`),
    else unchanged."""
    needed = tyre_states_needed(p) if relaxed is None else relaxed
    return with_tyre_states(p, state, alpha) if needed else state


def tyre_states_needed(p: AggregateParams) -> bool:
    """True unless every relaxation length of `p` (concrete) is zero: a state of `p` then
    needs the 5 transient slip entries. A traced `p` always needs them (True)."""
    sigma = p.relaxation_length
    if isinstance(sigma, jax.core.Tracer):
        return True
    return bool(np.any(np.asarray(sigma) > 0))


def drive_power(p: AggregateParams, state: jax.Array, alpha: jax.Array,
                conditions: FieldConditions, constants: StepConstants | None = None
                ) -> jax.Array:
    """Power (W) delivered by the driven rear axle in `state`: draft force F'_k1 times the
    axle's forward speed, with its normal load including the drawbar transfer, (*batch,)."""
    q, qd, tyre = split_state(state)
    constants = step_constants(p, conditions, q) if constants is None else constants
    applied = _applied(p, q, qd, alpha, conditions, constants, tyre)
    return applied.drive * applied.rear_speed
