"""Pure functional core of HempHarvesterStraight-v2 (gymnax style): `reset` and `step`.

    obs, state = reset(key, params)
    obs, state, reward, terminated, truncated, info = step(key, state, action, params)

Both are jitted and can be `jax.vmap`-ed over keys, states, actions and stacked `EnvParams`;
`reset_env` and `step_env` are the same functions unjitted, for use inside a caller's own
transformations. `autoreset_step` is the batched form with same-step autoreset inside jit
(`hemp_env.envs.common.jitted`, the key protocol of `hemp_env.envs.common.batching`). One
control step (`ctrl_dt`) is a pipeline: steering actuator -> field conditions -> `n_substeps`
integration steps of the physics core (`sim_dt`; one RKC2 step by default, or RK4 substeps) ->
non-finite guard -> disturbance updates -> termination -> reward -> observation. Semantics (action,
observation, reward, termination, scenarios) are documented in
`hemp_env.wrappers.gym_env.HempHarvesterEnv` and docs/straight.md.

The stages (`reset_state`, `advance`, `next_state`, `outcome`, `step_info`) and `EnvState` are
the straight row's; the curved-row and field cores reuse them in their own frames.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from hemp_env._pytree import pytree_dataclass
from hemp_env.envs.common import gnss as gnss_lib
from hemp_env.envs.common.actuator import steering_rate
from hemp_env.envs.common.batching import CoreFunctions, fresh_episodes
from hemp_env.envs.common.disturbances import (
    FIELD_NORMALS,
    FIELD_UNIFORMS,
    FieldSample,
    episode_aggregate,
    field_conditions,
    sample_field,
    soil_force_update,
)
from hemp_env.envs.common.env_params import EnvParams
from hemp_env.envs.common.jitted import jitted
from hemp_env.envs.common.noise import uniform_normal
from hemp_env.envs.common.observation import (
    N_SENSOR_NOISE,
    header_error,
    observation_bounds,
    observe,
    position_readings,
)
from hemp_env.envs.common.rewards import step_reward
from hemp_env.physics.dynamics import derivative_and_power, step_constants, with_tyre_states
from hemp_env.physics.integrators import integrate_substeps
from hemp_env.physics.kinematics import header_point, joint_angles
from hemp_env.physics.linalg import copied_once_if_batched, materialised, sum_items
from hemp_env.physics.params import N_AXLES

TERMINATION_CAUSES = ("none", "corridor", "jackknife", "non_finite", "boundary")
"""`info["termination"]` codes: index in this tuple (front ends report the name); `boundary`
(a body leaving the field boundary) only on HempHarvesterField-v2."""
INFO_KEYS = ("x1", "time", "traction_energy", "traction_power", "stalk_density", "slope",
             "trailer_load", "steering_angle", "header_error", "lateral_offset", "fix_quality")
"""Scalar entries of the step `info` besides `termination` and `reward_terms`."""


@pytree_dataclass()
class EnvState:
    """State of one environment.

    physics (17,): q = (x1, y1, beta1..beta4) in m, rad, their rates, and the transient slip
    angles (rad) of the 5 axles' relaxed tyres (`hemp_env.physics.dynamics`; an axle without
    relaxation length keeps its entry unused); steering_angle: actual
    front-wheel angle alpha (rad); last_command: previous action in [-1, 1]; step_count: control
    steps taken (int32); soil_z (5,): unit-variance soil-force process; trailer_load: harvested
    mass added to the trailer (kg); traction_energy: work of the driven axle since reset (J);
    field: the episode's random field draws; gnss: the fix-quality process
    (`hemp_env.envs.common.gnss.GnssState`); header_integral: the observed header error's integral
    (m s, `hemp_env.envs.common.observation.with_extras`; in the observation with
    `observe_header_integral`).
    """

    physics: jax.Array
    steering_angle: jax.Array
    last_command: jax.Array
    step_count: jax.Array
    soil_z: jax.Array
    trailer_load: jax.Array
    traction_energy: jax.Array
    field: FieldSample
    gnss: gnss_lib.GnssState
    header_integral: jax.Array

    def replace(self, **changes: Any) -> EnvState:
        """A new state with `changes` applied (e.g. to set up a test case)."""
        return dataclasses.replace(self, **changes)


def reset_state(key: jax.Array, params: EnvParams) -> tuple[EnvState, jax.Array]:
    """The reset's `EnvState` and the sensor-noise draws (N_SENSOR_NOISE,) of its observation."""
    d = params.disturbance
    dtype = jnp.result_type(float)
    uniform, normal = uniform_normal(key, FIELD_UNIFORMS,
                                     FIELD_NORMALS + 6 + N_AXLES + N_SENSOR_NOISE)
    uniform, normal = materialised(uniform), materialised(normal)  # each draw hashed once
    field = sample_field(uniform, normal[:FIELD_NORMALS], d.row_length)
    z = normal[FIELD_NORMALS:]
    betas = d.init_angle * z[1:5]
    speed = params.initial_speed + d.init_speed * z[5]
    q = jnp.concatenate([jnp.zeros(1, dtype), (d.init_lateral * z[0])[None], betas])
    qd = jnp.concatenate([speed * jnp.stack([jnp.cos(betas[0]), jnp.sin(betas[0])]),
                          jnp.zeros(4, dtype)])
    zero = jnp.zeros((), dtype)
    # relaxed tyres start in equilibrium with the initial motion of this episode's aggregate
    episode = episode_aggregate(params.aggregate, d, field, zero)
    physics = with_tyre_states(episode, jnp.concatenate([q, qd]), zero)
    noise = z[6 + N_AXLES:]
    readings = position_readings(noise, d, q[1], header_error(params.aggregate, q,
                                                              params.aggregate.header_offset),
                                 q[0])
    state = EnvState(physics=physics, steering_angle=zero, last_command=zero,
                     step_count=jnp.zeros((), jnp.int32), soil_z=z[6:6 + N_AXLES],
                     trailer_load=zero, traction_energy=zero, field=field,
                     gnss=gnss_lib.start(key, readings), header_integral=zero)
    return state, noise


def reset_env(key: jax.Array, params: EnvParams) -> tuple[jax.Array, EnvState]:
    state, noise = reset_state(key, params)
    obs, _, integral = observe(key, noise, params, state.physics, state.steering_angle,
                               state.last_command, None)
    return obs, state.replace(header_integral=integral)


class Advance(NamedTuple):
    """Stages 1-4 of a control step, shared by every row frame: the new physics (17,), steering
    angle alpha (rad), traction energy (J), whether the integration stayed finite, the clipped
    command, the step's field conditions and the sensor noise draws (N_SENSOR_NOISE,)."""

    physics: jax.Array
    steering_angle: jax.Array
    traction_energy: jax.Array
    finite: jax.Array
    command: jax.Array
    conditions: Any
    sensor_noise: jax.Array
    soil_z: jax.Array


def advance(key: jax.Array, state: EnvState, action: jax.Array, params: EnvParams,
            header_along: jax.Array, tractor_along: jax.Array) -> Advance:
    """Actuator, field conditions at the header's and tractor's along-row positions (m),
    integration substeps, non-finite guard and the soil-force update of one control step."""
    d, base = params.disturbance, params.aggregate
    dtype = state.physics.dtype
    _, noise = uniform_normal(key, 0, N_AXLES + N_SENSOR_NOISE)
    noise = copied_once_if_batched(noise)
    command = jnp.clip(jnp.reshape(jnp.asarray(action, dtype), ()), -1.0, 1.0)

    # stage 1: this step's aggregate and field conditions (inputs held over the control step)
    p = episode_aggregate(base, d, state.field, state.trailer_load)
    conditions = field_conditions(d, state.field, header_along, tractor_along, state.soil_z)
    target = command * base.max_steering_angle
    constants = step_constants(p, conditions)
    n = state.physics.shape[0]

    # stage 2: integration substeps of (physics, steering angle, traction work): the actuator
    # and the work of the driven axle are states of the same ODE, integrated in the same stages
    def derivative(x: jax.Array) -> jax.Array:
        rate, power = derivative_and_power(p, x[:n], x[n], conditions, constants)
        steer = steering_rate(x[n], target, params.steering_rate_limit,
                              params.steering_time_constant)
        return jnp.concatenate([rate, steer[None], power[None]])

    start = jnp.concatenate([state.physics, state.steering_angle[None], jnp.zeros(1, dtype)])
    end = integrate_substeps(params.integrator, derivative, start, params.sim_dt,
                             params.n_substeps)
    physics, alpha = end[:n], end[n]
    energy = state.traction_energy + end[n + 1]

    # stage 3: a non-finite result never leaks out: keep the last finite state and terminate
    finite = jnp.isfinite(sum_items(physics) + alpha + energy)  # NaN and inf propagate
    physics = jnp.where(finite, physics, state.physics)
    alpha = jnp.where(finite, alpha, state.steering_angle)
    energy = jnp.where(finite, energy, state.traction_energy)
    soil_z = soil_force_update(d, noise[:N_AXLES], state.soil_z, params.ctrl_dt)
    return Advance(physics, alpha, energy, finite, command, conditions, noise[N_AXLES:], soil_z)


def next_state(state: EnvState, step: Advance, params: EnvParams, harvested: jax.Array
               ) -> EnvState:
    """Stage 4: the new `EnvState`, the trailer `harvested` (m of row cut this step) fuller."""
    trailer_load = state.trailer_load + (params.disturbance.trailer_fill
                                         * step.conditions.stalk_density * harvested)
    return EnvState(physics=step.physics, steering_angle=step.steering_angle,
                    last_command=step.command, step_count=state.step_count + 1,
                    soil_z=step.soil_z, trailer_load=trailer_load,
                    traction_energy=step.traction_energy, field=state.field, gnss=state.gnss,
                    header_integral=state.header_integral)


class Outcome(NamedTuple):
    """Stage 5: termination (bool), its cause code, truncation by `max_steps`, reward and its
    terms."""

    terminated: jax.Array
    cause: jax.Array
    truncated: jax.Array
    reward: jax.Array
    terms: dict[str, jax.Array]


def outcome(params: EnvParams, state: EnvState, new_state: EnvState, finite: jax.Array,
            header_error: jax.Array, lateral_offset: jax.Array, heading_error: jax.Array,
            yaw_rate_errors: jax.Array) -> Outcome:
    """Termination (corridor on the lateral offset and header error, jackknife, non-finite),
    truncation at `max_steps` and the reward, from the row-frame errors of the new state (m,
    rad, rad/s (4,))."""
    joints = joint_angles(new_state.physics[:6])
    exceeded = jnp.abs(joints) > params.jackknife_angle
    jackknife = exceeded[0] | exceeded[1] | exceeded[2]
    corridor = (jnp.abs(lateral_offset) > params.corridor_half_width) | (
        jnp.abs(header_error) > params.corridor_half_width)
    non_finite = ~finite
    terminated = non_finite | jackknife | corridor
    cause = jnp.where(non_finite, 3, jnp.where(jackknife, 2, jnp.where(corridor, 1, 0)))
    truncated = (new_state.step_count >= params.max_steps) & ~terminated
    reward, terms = step_reward(params.reward, header_error, lateral_offset, heading_error,
                                joints, yaw_rate_errors,
                                new_state.last_command - state.last_command,
                                steering_rate_over(params, state, new_state),
                                params.jackknife_angle, params.corridor_half_width, terminated)
    return Outcome(terminated, cause, truncated, reward, terms)


def steering_rate_over(params: EnvParams, state: EnvState, new_state: EnvState) -> jax.Array:
    """The actual front-wheel angle's mean rate over the step (rad/s)."""
    return (new_state.steering_angle - state.steering_angle) / params.ctrl_dt


def step_info(params: EnvParams, state: EnvState, new_state: EnvState, step: Advance,
              result: Outcome, along: jax.Array, header_error: jax.Array,
              lateral_offset: jax.Array) -> dict[str, Any]:
    """The step `info` of `INFO_KEYS` (`x1` is `along`, the tractor's along-row position;
    `fix_quality` the GGA code of `new_state.gnss`)."""
    dtype = new_state.physics.dtype
    return {
        "termination": result.cause.astype(jnp.int32),
        "x1": along,
        "time": new_state.step_count.astype(dtype) * params.ctrl_dt,
        "traction_energy": new_state.traction_energy,
        "traction_power": (new_state.traction_energy - state.traction_energy) / params.ctrl_dt,
        "stalk_density": step.conditions.stalk_density,
        "slope": step.conditions.slope,
        "trailer_load": new_state.trailer_load,
        "steering_angle": new_state.steering_angle,
        "header_error": header_error,
        "lateral_offset": lateral_offset,
        "fix_quality": gnss_lib.fix_quality(new_state.gnss),
        "reward_terms": result.terms,
    }


def step_env(key: jax.Array, state: EnvState, action: jax.Array, params: EnvParams
          ) -> tuple[jax.Array, EnvState, jax.Array, jax.Array, jax.Array, dict[str, Any]]:
    base = params.aggregate
    q = state.physics[:6]
    header_x = header_point(base, q)[0]
    step = advance(key, state, action, params, header_x, q[0])
    q, qd = step.physics[:6], step.physics[6:12]
    harvested = jnp.maximum(header_point(base, q)[0] - header_x, 0.0)
    new_state = next_state(state, step, params, harvested)
    error = header_error(base, q, base.header_offset)
    result = outcome(params, state, new_state, step.finite, error, q[1], q[2], qd[2:6])
    obs, gnss, integral = observe(key, step.sensor_noise, params, step.physics,
                                  step.steering_angle, step.command, state.gnss,
                                  state.header_integral)
    new_state = new_state.replace(gnss=gnss, header_integral=integral)
    info = step_info(params, state, new_state, step, result, q[0], error, q[1])
    return obs, new_state, result.reward, result.terminated, result.truncated, info


def _fresh_episodes(done: jax.Array, reset_keys: jax.Array, obs: jax.Array, state: EnvState,
                    params: EnvParams, params_batched: bool) -> tuple[jax.Array, EnvState]:
    return fresh_episodes(reset_env, done, reset_keys, obs, state, params,
                          0 if params_batched else None)


def env_state_of(state: EnvState) -> EnvState:
    """The `EnvState` of a straight-row state: the state itself."""
    return state


def measure_state(params: EnvParams, state: EnvState) -> dict[str, jax.Array]:
    """The `MEASURES` of a state on the straight row (`hemp_env.envs.common.batching`): the
    header error, y1, beta1, x1 (twice: the reports' distance and C1's), row 0, curvature 0."""
    p = params.aggregate
    q = state.physics[:6]
    return {"header_error": header_error(p, q, p.header_offset), "lateral_offset": q[1],
            "heading_error": q[2], "along": q[0], "tractor_along": q[0],
            "row_index": jnp.zeros((), jnp.int32), "row_curvature": jnp.zeros((), q.dtype)}


def no_records(params: Any, state: Any) -> dict[str, jax.Array]:
    """No records beyond the `MEASURES` (the straight and curved rows)."""
    return {}


def _straight_bounds(params: EnvParams) -> Any:
    return observation_bounds(params.include_x1, params.observe_fix_quality,
                              params.observe_header_integral)


def _itself(params: Any) -> Any:
    return params


def _nothing(params: Any) -> None:
    return None


def _straight_assemble(per_env: EnvParams, shared: None) -> EnvParams:
    return per_env


def _straight_axes(params: EnvParams, batched: bool) -> int | None:
    return 0 if batched else None


reset, step, autoreset_step, batched_reset = jitted(reset_env, step_env, _straight_axes)
"""The jitted `reset_env`, `step_env` and batched forms (`hemp_env.envs.common.jitted`)."""


STRAIGHT_CORE = CoreFunctions("HempHarvesterStraight-v2", reset_env, step_env, autoreset_step,
                              batched_reset, INFO_KEYS, _straight_bounds, _itself, _nothing,
                              _straight_assemble, _straight_axes, env_state_of, measure_state,
                              no_records)
"""HempHarvesterStraight-v2's functions for the front ends."""
