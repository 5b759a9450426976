"""Pure functional core of HempHarvesterStraight-v2 (gymnax style): `reset` and `step`.

    obs, state = reset(key, params)
    obs, state, reward, terminated, truncated, info = step(key, state, action, params)

Both are jitted and can be `jax.vmap`-ed over keys, states, actions and stacked `EnvParams`;
`reset_env` and `step_env` are the same functions unjitted, for use inside a caller's own
transformations. `autoreset_step` is the batched form with same-step autoreset inside jit. One
control step (`ctrl_dt`) is a pipeline: steering actuator -> field conditions -> `n_substeps`
integration steps of the physics core (`sim_dt`; one RKC2 step by default, or RK4 substeps) ->
non-finite guard -> disturbance updates -> termination -> reward -> observation. Semantics (action,
observation, reward, termination, scenarios) are documented in
`hemp_env.wrappers.gym_env.HempHarvesterEnv` and docs/environment.md.

Key protocol (shared by every front end, so single and batched envs agree for a seed): each env
owns a key stream `k`; every step and every reset advances it with
`k, step_key, reset_key = split_keys(k)`. A step uses `step_key`; the reset that follows an
episode end (inside `autoreset_step`, or the next unseeded `reset()` of a single env) uses that
step's `reset_key`; a seeded reset, a reset of the vector env and an unseeded single-env reset
with no step since the last reset use the `reset_key` of a split of their own.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from hemp_env._compile import jit
from hemp_env._pytree import pytree_dataclass
from hemp_env.envs import gnss as gnss_lib
from hemp_env.envs.actuator import steering_rate
from hemp_env.envs.disturbances import (
    FIELD_NORMALS,
    FIELD_UNIFORMS,
    FieldSample,
    episode_aggregate,
    field_conditions,
    sample_field,
    soil_force_update,
)
from hemp_env.envs.env_params import EnvParams
from hemp_env.envs.noise import uniform_normal
from hemp_env.envs.observation import (
    N_SENSOR_NOISE,
    header_error,
    observation_bounds,
    observe,
    position_readings,
)
from hemp_env.envs.rewards import step_reward
from hemp_env.physics.dynamics import derivative_and_power, step_constants, with_tyre_states
from hemp_env.physics.integrators import integrate_substeps
from hemp_env.physics.kinematics import header_point, joint_angles
from hemp_env.physics.linalg import (
    batched_tracing,
    copied_once_if_batched,
    materialised,
    sum_items,
)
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
    (`hemp_env.envs.gnss.GnssState`); header_integral: the observed header error's integral
    (m s, `hemp_env.envs.observation.with_extras`; in the observation with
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


class BatchedStep(NamedTuple):
    """Result of `autoreset_step` for N envs: keys (N,) the advanced key streams; obs (N, d) is
    the first observation of the new episode where one ended, final_obs (N, d) the last
    observation of the step either way."""

    keys: jax.Array
    obs: jax.Array
    state: EnvState
    reward: jax.Array
    terminated: jax.Array
    truncated: jax.Array
    final_obs: jax.Array
    info: dict[str, Any]


def split_keys(key: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(next stream key, step key, reset key) from an env's stream key (one PRNG call)."""
    keys = jax.random.split(key, 3)
    return keys[0], keys[1], keys[2]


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


def reset_slots(num_envs: int) -> int:
    """Resets computed per batched step when few envs finish: an eighth of the batch.

    Episodes end at different steps, so in a typical step a few percent of the envs finish;
    when more than this many do (e.g. all truncate together), that step resets every env.
    """
    return max(1, -(-num_envs // 8))


def take_envs(params: Any, rows: jax.Array, params_axes: Any) -> Any:
    """The `rows` of batched params: leaves whose `params_axes` entry (a vmap `in_axes`
    prefix: 0 = one entry per env, None = shared) is 0 are indexed, shared ones kept."""
    if params_axes is None:
        return params
    if params_axes == 0:
        return jax.tree_util.tree_map(lambda x: x[rows], params)
    return jax.tree_util.tree_map(lambda axis, sub: take_envs(sub, rows, axis), params_axes,
                                  params, is_leaf=lambda x: x is None or isinstance(x, int))


def fresh_episodes(reset_fn: Any, done: jax.Array, reset_keys: jax.Array, obs: jax.Array,
                   state: Any, params: Any, params_axes: Any) -> tuple[jax.Array, Any]:
    """obs (N, d) and state with the envs where `done` restarted from `reset_fn(reset_key)`.

    Only the finished envs are reset: up to `reset_slots(N)` of them are gathered, reset and
    scattered back; if more finished, every env is reset and the finished ones selected; if
    none finished, nothing is computed.
    """
    num_envs = done.shape[0]
    slots = reset_slots(num_envs)

    def select(new, old):
        return jnp.where(done.reshape(done.shape + (1,) * (old.ndim - 1)), new, old)

    def reset_all(_):
        fresh_obs, fresh_state = jax.vmap(reset_fn, in_axes=(0, params_axes))(reset_keys, params)
        return select(fresh_obs, obs), jax.tree_util.tree_map(select, fresh_state, state)

    def reset_few(_):
        (rows,) = jnp.nonzero(done, size=slots, fill_value=num_envs)  # padding: out of range
        fresh_obs, fresh_state = jax.vmap(reset_fn, in_axes=(0, params_axes))(
            reset_keys[rows], take_envs(params, rows, params_axes))

        def scatter(old, new):
            return old.at[rows].set(new, mode="drop")  # padding rows are dropped

        return scatter(obs, fresh_obs), jax.tree_util.tree_map(scatter, state, fresh_state)

    def reset_some(_):
        if slots >= num_envs:
            return reset_all(None)
        return jax.lax.cond(jnp.sum(done) <= slots, reset_few, reset_all, None)

    # most steps end no episode: then no reset is computed at all
    return jax.lax.cond(jnp.any(done), reset_some, lambda _: (obs, state), None)


def batched_autoreset(step_fn: Any, reset_fn: Any, keys: jax.Array, state: Any,
                      action: jax.Array, params: Any, params_axes: Any) -> BatchedStep:
    """`autoreset_step` for any core with this module's `reset_env`/`step_env` signatures and
    key protocol; `params_axes` is the vmap `in_axes` prefix of its params."""
    def advance_env(key, env_state, env_action, env_params):
        key, step_key, reset_key = split_keys(key)
        return key, reset_key, step_fn(step_key, env_state, env_action, env_params)

    keys, reset_keys, (obs, new_state, reward, terminated, truncated, info) = jax.vmap(
        advance_env, in_axes=(0, 0, 0, params_axes))(keys, state, action, params)
    new_obs, new_state = fresh_episodes(reset_fn, terminated | truncated, reset_keys, obs,
                                        new_state, params, params_axes)
    return BatchedStep(keys, new_obs, new_state, reward, terminated, truncated, obs, info)


def batched_reset_with(reset_fn: Any, keys: jax.Array, params: Any, params_axes: Any
                       ) -> tuple[jax.Array, jax.Array, Any]:
    """`batched_reset` for any core (see `batched_autoreset`)."""
    def one(key, env_params):
        key, _, reset_key = split_keys(key)
        obs, state = reset_fn(reset_key, env_params)
        return key, obs, state

    return jax.vmap(one, in_axes=(0, params_axes))(keys, params)


def _fresh_episodes(done: jax.Array, reset_keys: jax.Array, obs: jax.Array, state: EnvState,
                    params: EnvParams, params_batched: bool) -> tuple[jax.Array, EnvState]:
    return fresh_episodes(reset_env, done, reset_keys, obs, state, params,
                          0 if params_batched else None)


def _autoreset_step(keys: jax.Array, state: EnvState, action: jax.Array, params: EnvParams,
                    params_batched: bool = False) -> BatchedStep:
    with batched_tracing():
        return batched_autoreset(step_env, reset_env, keys, state, action, params,
                                 0 if params_batched else None)


def _batched_reset(keys: jax.Array, params: EnvParams, params_batched: bool = False
                   ) -> tuple[jax.Array, jax.Array, EnvState]:
    return batched_reset_with(reset_env, keys, params, 0 if params_batched else None)


@jit
def reset(key: jax.Array, params: EnvParams) -> tuple[jax.Array, EnvState]:
    """Start an episode: (obs (d,) float32, EnvState) from a PRNG key and `EnvParams`."""
    return reset_env(key, params)


@jit
def step(key: jax.Array, state: EnvState, action: jax.Array, params: EnvParams
         ) -> tuple[jax.Array, EnvState, jax.Array, jax.Array, jax.Array, dict[str, Any]]:
    """One control step of `ctrl_dt` s.

    Args: key (PRNG key: soil-force update and sensor noise), state, action (scalar or (1,):
    steering command, clipped to [-1, 1]; NaN ends the episode as non-finite), params.
    Returns: obs (d,) float32, next state, reward (scalar in [-1, 1]), terminated, truncated
    (bools), info (dict of scalars: `termination` code (see `TERMINATION_CAUSES`), the
    `INFO_KEYS` and `reward_terms`).
    """
    return step_env(key, state, action, params)


@jit(static_argnames=("params_batched",))
def autoreset_step(keys: jax.Array, state: EnvState, action: jax.Array, params: EnvParams,
                   params_batched: bool = False) -> BatchedStep:
    """Batched step of N envs with same-step autoreset inside jit.

    Args: keys (N,) per-env key streams (see the module docstring), state (batched EnvState),
    action (N,) or (N, 1), params (shared, or stacked with `params_batched=True`).
    Returns a `BatchedStep`: finished envs restart from a fresh random reset drawn with their
    step's reset key; their last observation is kept in `final_obs`.
    """
    return _autoreset_step(keys, state, action, params, params_batched)


@jit(static_argnames=("params_batched",))
def batched_reset(keys: jax.Array, params: EnvParams, params_batched: bool = False
                  ) -> tuple[jax.Array, jax.Array, EnvState]:
    """Reset N envs: key streams (N,) -> (advanced keys (N,), obs (N, d), batched EnvState)."""
    return _batched_reset(keys, params, params_batched)


class CoreFunctions(NamedTuple):
    """What a front end needs of a functional core (hashable: a static jit argument).

    name: the Gymnasium id; reset_env, step_env, autoreset_step, batched_reset: as in this
    module; info_keys: the step info's scalars; bounds(params): (low, high) float32 arrays of
    the observation; per_env(params): the part of the params a batched front end stacks per
    env (an `EnvParams`); shared(params): the rest (passed to jitted calls as is, never
    flattened or stacked; None for v0); assemble(per_env, shared): the params again;
    params_axes(params, batched): vmap `in_axes` prefix of the params.
    """

    name: str
    reset_env: Any
    step_env: Any
    autoreset_step: Any
    batched_reset: Any
    info_keys: tuple[str, ...]
    bounds: Any
    per_env: Any
    shared: Any
    assemble: Any
    params_axes: Any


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


STRAIGHT_CORE = CoreFunctions("HempHarvesterStraight-v2", reset_env, step_env, autoreset_step,
                              batched_reset, INFO_KEYS, _straight_bounds, _itself, _nothing,
                              _straight_assemble, _straight_axes)
"""HempHarvesterStraight-v2's functions for the front ends."""
