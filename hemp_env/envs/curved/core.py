"""Pure functional core of HempHarvesterCurved-v2: the straight row's physics steered along a
curved crop row.

    obs, state = reset(key, params)                 # params: RowEnvParams
    obs, state, reward, terminated, truncated, info = step(key, state, action, params)

Same signatures, key protocol and pipeline as `hemp_env.envs.straight.core` (whose stages it
reuses); what changes is the frame. The row (`RowEnvParams.rows`, the crop strip's centreline) lives
in the world frame of the physics; every step projects the header centre and the tractor's C1
onto it (`projection.project`: a local search from the last arc length inside jit), and the errors,
the reward, the termination and the observation are taken in the row's frame:

- header_error: signed distance (+ left) of the header centre from the row;
- lateral_offset: that of C1 from the row shifted left by `header_offset` (the line the
  tractor follows when the header is on the row);
- heading_error: beta1 minus the row's tangent heading at C1's projection;
- yaw-rate errors: the yaw rates minus the row's, speed * kappa / (1 - kappa * d) at C1.

The field's stalk density and cross slope are functions of the arc length (header's and
tractor's), as they are of x on the straight row; the slope's down-hill direction is the world
-y of the row's frame. On a straight row this is the straight task exactly, shifted by
`header_offset` in y.

Start: C1 at the row's start, `header_offset` plus the scenario's lateral perturbation left
of it, every body along the start tangent plus the scenario's angle perturbations. An episode
is truncated at `max_steps` or when the header's projection passes the row's end.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env._pytree import pytree_dataclass
from hemp_env.envs.common import gnss
from hemp_env.envs.common.batching import CoreFunctions
from hemp_env.envs.common.env_params import EnvParams
from hemp_env.envs.common.jitted import jitted
from hemp_env.envs.common.observation import (
    extra_bounds,
    fix_position,
    position_readings,
    sensor_readings,
    with_extras,
)
from hemp_env.envs.common.observation import observation_bounds as straight_observation_bounds
from hemp_env.envs.curved import projection
from hemp_env.envs.curved.params import RowEnvParams, params_axes
from hemp_env.envs.straight import core
from hemp_env.physics.kinematics import forward_speed, header_point, joint_angles

ROW_INFO_KEYS = (*core.INFO_KEYS, "heading_error", "row_s", "row_curvature", "header_x",
                 "header_y", "tractor_x", "tractor_y", "row_index")
"""Scalar entries of the curved row's step `info` besides `termination` and `reward_terms`: the
straight row's, then heading error (rad), the header's arc length row_s (m) and the row's curvature
there (1/m), header and C1 world positions (m) and the episode's row (index into the row set)."""
ROW_DRAW = 0x726F77
"""`fold_in` tag of the reset key that draws the episode's row from the row set."""
PREVIEW_BOUND = 1.0
"""Bound (1/m) of the curvature preview entries of the observation."""


@pytree_dataclass()
class RowState:
    """State of one curved-row environment: env, the straight row's `EnvState` (physics in the world
    frame); row: index of the episode's row in the row set (int32); s_header, s_tractor: arc lengths
    (m) of the header's and C1's last projections (the next search starts there)."""

    env: core.EnvState
    row: jax.Array
    s_header: jax.Array
    s_tractor: jax.Array


def wrap_angle(angle: jax.Array) -> jax.Array:
    """`angle` (rad) in [-pi, pi] (unchanged, bit for bit, when already inside)."""
    return angle - 2.0 * math.pi * jnp.round(angle / (2.0 * math.pi))


def measure(params: RowEnvParams, row: jax.Array, q: jax.Array, qd: jax.Array,
           s_header: jax.Array, s_tractor: jax.Array) -> dict[str, jax.Array]:
    """Row-frame measures of the configuration q (6,) with rates qd (6,) on row `row`, the
    projections searched from the arc lengths s_header and s_tractor (m): header point (2,),
    s_header, s_tractor, header_error, lateral_offset, heading_error, lateral_rate, yaw_rate
    (the row's), speed and row_curvature (at the header)."""
    base = params.env.aggregate
    header = header_point(base, q)
    on_header = projection.project(params.rows, header, s_header, params.window, row)
    on_tractor = projection.project(params.rows, q[:2], s_tractor, params.window, row)
    kappa, tangent = on_tractor.curvature, on_tractor.heading
    speed = forward_speed(qd, q)
    yaw_rate = speed * kappa / jnp.maximum(1.0 - kappa * on_tractor.lateral, 0.1)
    return {
        "header": header,
        "s_header": on_header.s,
        "s_tractor": on_tractor.s,
        "header_error": on_header.lateral,
        "lateral_offset": on_tractor.lateral - base.header_offset,
        "heading_error": wrap_angle(q[2] - tangent),
        "lateral_rate": -qd[0] * jnp.sin(tangent) + qd[1] * jnp.cos(tangent),
        "yaw_rate": yaw_rate,
        "speed": speed,
        "row_curvature": on_header.curvature,
    }


def _observe(key: jax.Array, params: RowEnvParams, noise: jax.Array, row: jax.Array,
             track: dict[str, Any], q: jax.Array, qd: jax.Array, steering_angle: jax.Array,
             last_command: jax.Array, gnss_state: gnss.GnssState | None,
             integral: jax.Array | None = None,
             header_reading: tuple[jax.Array, jax.Array] | None = None
             ) -> tuple[jax.Array, gnss.GnssState, jax.Array]:
    """The observation, the new GNSS state and header-error integral (`observation.observe` in
    the row frame: the GNSS position channels are the row-relative offset, the header error
    and the header's arc length; the preview starts at the arc length the guidance system
    knows; the integral and the fix quality follow the preview). header_reading (use, value):
    where `use`, the header-error channel reads `value` (m) instead of the GNSS's (another
    sensor's reading, its noise included: the field's edge sensor)."""
    env = params.env
    d = env.disturbance
    position = position_readings(noise, d, track["lateral_offset"], track["header_error"],
                                 track["s_header"])
    new_gnss, output = fix_position(key, env, gnss_state, position)
    if header_reading is not None:
        use, value = header_reading
        output = output.at[1].set(jnp.where(use, value.astype(output.dtype), output[1]))
    readings = sensor_readings(
        noise, d, output, track["heading_error"], joint_angles(q), track["lateral_rate"],
        qd[2:6], track["speed"], steering_angle, last_command, env.include_x1)
    # the fault's shift of the known arc length (0.0 without faults: the true one, exactly)
    shift = gnss.known_along(new_gnss, output) - position[2]
    ahead = track["s_header"] + shift + jnp.asarray(params.preview, q.dtype)
    preview = projection.curvature_at(params.rows, row, ahead).astype(jnp.float32)
    obs = jnp.concatenate([readings, jnp.clip(preview, -PREVIEW_BOUND, PREVIEW_BOUND)])
    obs, new_integral = with_extras(obs, env, new_gnss, integral)
    return obs, new_gnss, new_integral


def reset_env(key: jax.Array, params: RowEnvParams) -> tuple[jax.Array, RowState]:
    env = params.env
    row = jax.random.randint(jax.random.fold_in(key, ROW_DRAW), (), 0,
                             params.rows.length.shape[0], jnp.int32)
    # the straight row's reset with the same key (row frame: C1 on y = 0 of a straight row),
    # then placed on the row's start; the observation gets that reset's sensor noise
    state, noise = core.reset_state(key, env)
    q, qd = state.physics[:6], state.physics[6:12]
    start = params.rows.xy[row, 0]
    theta = params.rows.heading[row, 0]
    c, s = jnp.cos(theta), jnp.sin(theta)
    lateral = q[1] + env.aggregate.header_offset
    position = start + lateral * jnp.stack([-s, c])
    q = jnp.concatenate([position, q[2:] + theta])
    velocity = jnp.stack([c * qd[0] - s * qd[1], s * qd[0] + c * qd[1]])
    physics = state.physics.at[:6].set(q).at[6:8].set(velocity)
    state = state.replace(physics=physics)
    # the header starts behind the row's start, on the start tangent
    s_header = (header_point(env.aggregate, q) - start) @ jnp.stack([c, s])
    track = measure(params, row, q, physics[6:12], s_header, jnp.zeros_like(s_header))
    obs, fix, integral = _observe(key, params, noise, row, track, q, physics[6:12],
                                  state.steering_angle, state.last_command, None)
    state = state.replace(gnss=fix, header_integral=integral)
    return obs, RowState(state, row, track["s_header"], track["s_tractor"])


def step_env(key: jax.Array, state: RowState, action: jax.Array, params: RowEnvParams
             ) -> tuple[jax.Array, RowState, jax.Array, jax.Array, jax.Array, dict[str, Any]]:
    env = params.env
    step = core.advance(key, state.env, action, env, state.s_header, state.s_tractor)
    q, qd = step.physics[:6], step.physics[6:12]
    track = measure(params, state.row, q, qd, state.s_header, state.s_tractor)
    harvested = jnp.maximum(track["s_header"] - state.s_header, 0.0)
    new_env = core.next_state(state.env, step, env, harvested)
    result = core.outcome(env, state.env, new_env, step.finite, track["header_error"],
                          track["lateral_offset"], track["heading_error"],
                          qd[2:6] - track["yaw_rate"])
    row_end = track["s_header"] >= params.rows.length[state.row]
    truncated = result.truncated | (row_end & ~result.terminated)
    obs, fix, integral = _observe(key, params, step.sensor_noise, state.row, track, q, qd,
                                  step.steering_angle, step.command, state.env.gnss,
                                  state.env.header_integral)
    new_env = new_env.replace(gnss=fix, header_integral=integral)
    info = core.step_info(env, state.env, new_env, step, result, q[0], track["header_error"],
                          track["lateral_offset"])
    info.update(heading_error=track["heading_error"], row_s=track["s_header"],
                row_curvature=track["row_curvature"], header_x=track["header"][0],
                header_y=track["header"][1], tractor_x=q[0], tractor_y=q[1],
                row_index=state.row)
    new_state = RowState(new_env, state.row, track["s_header"], track["s_tractor"])
    return obs, new_state, result.reward, result.terminated, truncated, info


def observation_size(params: RowEnvParams) -> int:
    """Length of the curved row's observation: the straight row's layout (17, or 18 with
    `include_x1`: then the header's arc length) + one curvature per preview distance (+ the fix
    quality with `observe_fix_quality`)."""
    return (17 + int(params.env.include_x1) + len(params.preview)
            + int(params.env.observe_header_integral) + int(params.env.observe_fix_quality))


reset, step, autoreset_step, batched_reset = jitted(reset_env, step_env, params_axes)
"""The jitted `reset_env`, `step_env` and batched forms (`hemp_env.envs.common.jitted`; the
batched ones take `params_batched`: `params.env` stacked per env, the rows shared)."""


def observation_bounds(params: RowEnvParams) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 of the curved row's observation: the straight row's bounds, then the
    preview's (then the fix quality's)."""
    low, high = straight_observation_bounds(params.env.include_x1)
    bound = np.full(len(params.preview), PREVIEW_BOUND, np.float32)
    low_extra, high_extra = extra_bounds(params.env.observe_fix_quality,
                                         params.env.observe_header_integral)
    return (np.concatenate([low, -bound, low_extra]).astype(np.float32),
            np.concatenate([high, bound, high_extra]).astype(np.float32))


def env_state_of(state: RowState) -> core.EnvState:
    """The straight row's `EnvState` inside a curved-row state."""
    return state.env


def measure_state(params: RowEnvParams, state: RowState) -> dict[str, jax.Array]:
    """The `MEASURES` of a state in the row's frame (`hemp_env.envs.common.batching`; `measure`
    from the state's last projections): the header's arc length as the reports' distance,
    C1's last arc length, the episode's row and the curvature at the header."""
    q, qd = state.env.physics[:6], state.env.physics[6:12]
    track = measure(params, state.row, q, qd, state.s_header, state.s_tractor)
    return {"header_error": track["header_error"], "lateral_offset": track["lateral_offset"],
            "heading_error": track["heading_error"], "along": track["s_header"],
            "tractor_along": state.s_tractor, "row_index": state.row,
            "row_curvature": track["row_curvature"]}


def _per_env(params: RowEnvParams) -> EnvParams:
    return params.env


def _shared(params: RowEnvParams) -> RowEnvParams:
    return params.replace(env=None)


def _assemble(per_env: EnvParams, shared: RowEnvParams) -> RowEnvParams:
    return shared.replace(env=per_env)


CURVED_CORE = CoreFunctions("HempHarvesterCurved-v2", reset_env, step_env, autoreset_step,
                            batched_reset, ROW_INFO_KEYS, observation_bounds, _per_env,
                            _shared, _assemble, params_axes, env_state_of, measure_state,
                            core.no_records)
"""HempHarvesterCurved-v2's functions for the front ends."""
