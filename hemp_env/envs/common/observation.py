"""Observation layout and the (noisy) sensor model.

The target row is the line y = 0 for the tractor's mass centre C1; the crop strip the header must
pull is centred at y = -header_offset (the header runs that far right of the harvester axis in
straight motion), so the header lateral error is `header_y + header_offset`.

| index | name | meaning | unit | bounds |
|---|---|---|---|---|
| 0 | `y1` | lateral offset of the tractor mass centre from the target row | m | +-10 |
| 1 | `beta1` | tractor heading (angle with the row) | rad | +-pi |
| 2 | `beta2` | harvester heading | rad | +-pi |
| 3 | `beta3` | hitch mechanism heading | rad | +-pi |
| 4 | `beta4` | trailer heading | rad | +-pi |
| 5 | `joint1` | articulation angle beta1 - beta2 (tractor hitch) | rad | +-pi |
| 6 | `joint2` | articulation angle beta2 - beta3 (harvester rear hitch) | rad | +-pi |
| 7 | `joint3` | articulation angle beta3 - beta4 (king pin) | rad | +-pi |
| 8 | `y1_rate` | lateral velocity of C1 | m/s | +-10 |
| 9-12 | `beta1_rate`..`beta4_rate` | yaw rates of the four bodies | rad/s | +-10 |
| 13 | `speed` | tractor forward speed along its axis | m/s | +-10 |
| 14 | `steering_angle` | actual front-wheel steering angle alpha | rad | +-pi/2 |
| 15 | `last_command` | previous steering command (action) | - | +-1 |
| 16 | `header_error` | header lateral error from the crop strip centre (+ = left) | m | +-10 |
| 17 | `x1` | along-row position of C1 (only with `include_x1=True`) | m | +-1e5 |
| next | `header_error_integral` | header error integral (`observe_header_integral`) | m s | +-5 |
| last | `fix_quality` | NMEA GGA fix quality (only with `observe_fix_quality=True`) | - | 0..9 |

Values are clipped to the bounds (a NaN, which the step never lets through, would read 0).
With sensor noise on (scenario `typical`/`hard`), y1, x1 and the header error carry RTK-GNSS
position noise, beta1 heading noise, the joint angles hitch-angle sensor noise (beta2..beta4
are derived from the noisy heading and joint angles, so the layout stays consistent), the
rates gyro noise, y1_rate and speed velocity noise, the steering angle its sensor noise. The
previous command is exact. GNSS faults (`gnss_faults`, `hemp_env.envs.common.gnss`) act on y1, the
header error and x1 only.

The header-error integral is what a memory-less policy needs to reject a constant disturbance
(a cross-slope, the offset header's draft) as LQI does: ctrl_dt x the sum of the observed header
errors since the reset (this step's included), clamped to +-`HEADER_INTEGRAL_BOUND` (anti-windup,
about LQI's own clamp). On curved rows it follows the curvature preview, on every task it comes
before the fix quality.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env.envs.common import gnss
from hemp_env.envs.common.disturbances import DisturbanceParams
from hemp_env.physics.kinematics import forward_speed, header_point, joint_angles
from hemp_env.physics.params import AggregateParams

OBS_NAMES: tuple[str, ...] = (
    "y1", "beta1", "beta2", "beta3", "beta4", "joint1", "joint2", "joint3", "y1_rate",
    "beta1_rate", "beta2_rate", "beta3_rate", "beta4_rate", "speed", "steering_angle",
    "last_command", "header_error",
)
"""Observation components in order (x1 is appended with `include_x1=True`)."""
OBS_INDEX = {name: i for i, name in enumerate((*OBS_NAMES, "x1"))}
HEADER_INTEGRAL_NAME = "header_error_integral"
"""Name of the header-error integral element (`observe_header_integral=True`)."""
HEADER_INTEGRAL_BOUND = 5.0
"""Clamp (m s) of the observed header-error integral: about the anti-windup limit of the `lqi`
baseline's integral (5.1 m s for the default machine), so it saturates where LQI's does."""
FIX_QUALITY_NAME = "fix_quality"
"""Name of the fix-quality element (`observe_fix_quality=True`): always the observation's last
element (index -1), after x1 and, on curved rows, after the curvature preview."""
_BOUND = {"y1": 10.0, "y1_rate": 10.0, "speed": 10.0, "steering_angle": math.pi / 2,
          "last_command": 1.0, "header_error": 10.0, "x1": 1e5}


def observation_names(include_x1: bool = False, fix_quality: bool = False,
                      header_integral: bool = False) -> tuple[str, ...]:
    """Names of the observation components in order (`x1`, the header-error integral, then
    `fix_quality`, when on)."""
    return (*OBS_NAMES, *(("x1",) if include_x1 else ()),
            *((HEADER_INTEGRAL_NAME,) if header_integral else ()),
            *((FIX_QUALITY_NAME,) if fix_quality else ()))


def extra_bounds(fix_quality: bool, header_integral: bool) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 of the elements after a task's own observation: the header-error
    integral, then the fix quality, each when on."""
    low = [-HEADER_INTEGRAL_BOUND] if header_integral else []
    high = [HEADER_INTEGRAL_BOUND] if header_integral else []
    if fix_quality:
        low.append(gnss.FIX_QUALITY_BOUNDS[0])
        high.append(gnss.FIX_QUALITY_BOUNDS[1])
    return np.asarray(low, np.float32), np.asarray(high, np.float32)


def observation_bounds(include_x1: bool = False, fix_quality: bool = False,
                       header_integral: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 arrays of the observation Box."""
    names = (*OBS_NAMES, "x1") if include_x1 else OBS_NAMES
    high = np.array([_BOUND.get(n, math.pi if "rate" not in n else 10.0) for n in names],
                    dtype=np.float32)
    low_extra, high_extra = extra_bounds(fix_quality, header_integral)
    return np.concatenate([-high, low_extra]), np.concatenate([high, high_extra])


def observation_size(include_x1: bool = False, fix_quality: bool = False,
                     header_integral: bool = False) -> int:
    """Length of the observation vector."""
    return len(OBS_NAMES) + int(include_x1) + int(header_integral) + int(fix_quality)


def header_error(p: AggregateParams, q: jax.Array, header_offset: jax.Array) -> jax.Array:
    """Lateral error (m, + = left) of the header from the crop strip centre y = -offset."""
    return header_point(p, q)[1] + header_offset


N_SENSOR_NOISE = 14
"""Standard normal draws per observation (one per sensor channel)."""


def position_readings(noise: jax.Array, d: DisturbanceParams, lateral_offset: jax.Array,
                      header_err: jax.Array, along: jax.Array) -> jax.Array:
    """(3,) the GNSS-derived readings before faults (m): lateral offset, header error and
    along-row position, each with the white position noise of `d` (noise channels 8-10)."""
    return jnp.stack([lateral_offset + d.noise_position * noise[8],
                      header_err + d.noise_position * noise[9],
                      along + d.noise_position * noise[10]])


def fix_position(key: jax.Array, params: Any, gnss_state: gnss.GnssState | None,
                 readings: jax.Array) -> tuple[gnss.GnssState, jax.Array]:
    """(GNSS state, position output (3,)) of a step from its `readings` (`position_readings`)
    and the step `key` (`gnss.advance` with `params.gnss`); `gnss_state` None: the reset's
    (`key` the reset key, the output the readings)."""
    if gnss_state is None:
        return gnss.start(key, readings), readings
    return gnss.advance(key, gnss_state, params.gnss, params.ctrl_dt, readings)


def observe(key: jax.Array, noise: jax.Array, params: Any, physics: jax.Array,
            steering_angle: jax.Array, last_command: jax.Array,
            gnss_state: gnss.GnssState | None, integral: jax.Array | None = None
            ) -> tuple[jax.Array, gnss.GnssState, jax.Array]:
    """The straight row's observation (17,), (18,) with `include_x1`, + 1 with
    `observe_header_integral`, + 1 with `observe_fix_quality`, float32, the new GNSS state and
    the new header-error integral (m s).

    key: the step's (or reset's) key (GNSS draws); noise: (N_SENSOR_NOISE,) standard normal
    draws, scaled by the sensor noise stds of `params.disturbance`; params: `EnvParams`;
    physics: (12,) or (17,) state (q, qd[, tyre slip]); steering_angle (rad); last_command (-);
    gnss_state: the last step's GNSS state, None at reset; integral: the last step's
    header-error integral (m s), None at reset.
    """
    p, d = params.aggregate, params.disturbance
    q, qd = physics[:6], physics[6:12]
    readings = position_readings(noise, d, q[1], header_error(p, q, p.header_offset), q[0])
    new_gnss, position = fix_position(key, params, gnss_state, readings)
    obs = sensor_readings(noise, d, position, q[2], joint_angles(q), qd[1], qd[2:6],
                          forward_speed(qd, q), steering_angle, last_command,
                          params.include_x1)
    obs, new_integral = with_extras(obs, params, new_gnss, integral)
    return obs, new_gnss, new_integral


def with_extras(obs: jax.Array, params: Any, gnss_state: gnss.GnssState,
                integral: jax.Array | None) -> tuple[jax.Array, jax.Array]:
    """(`obs` with the header-error integral and the fix quality of `gnss_state` appended where
    `params` (the `EnvParams`) observe them, the new integral): the integral adds ctrl_dt x
    this observation's header error to `integral` (0 at the reset: None), clamped to
    +-`HEADER_INTEGRAL_BOUND`."""
    error = obs[OBS_INDEX["header_error"]]
    last = jnp.zeros((), error.dtype) if integral is None else integral.astype(error.dtype)
    new_integral = jnp.clip(last + params.ctrl_dt * error, -HEADER_INTEGRAL_BOUND,
                            HEADER_INTEGRAL_BOUND)
    if params.observe_header_integral:
        obs = jnp.append(obs, new_integral.astype(jnp.float32))
    if params.observe_fix_quality:
        obs = jnp.append(obs, gnss.fix_quality(gnss_state).astype(jnp.float32))
    return obs, new_integral


def sensor_readings(noise: jax.Array, d: DisturbanceParams, position: jax.Array,
                    heading: jax.Array, joints: jax.Array, lateral_rate: jax.Array,
                    yaw_rates: jax.Array, speed: jax.Array, steering_angle: jax.Array,
                    last_command: jax.Array, include_x1: bool) -> jax.Array:
    """The `OBS_NAMES` layout (+ `x1` with `include_x1`) from values in a row frame, with the
    sensor noise of `d` and the bounds applied: position (3,) the GNSS position output
    (lateral offset of C1, header error, along-row position; m, noise and faults applied),
    tractor heading to the row (rad), joint angles (3,) rad, lateral velocity (m/s), yaw rates
    (4,) rad/s, forward speed (m/s), steering angle (rad), last command."""
    # noise channels: heading, 3 hitch angles, 4 gyros, y1, header, x1 (in `position`),
    # lateral velocity, speed, steering angle
    beta1 = heading + d.noise_heading * noise[0]
    joints = joints + d.noise_joint * noise[1:4]
    betas = jnp.stack([beta1, beta1 - joints[0], beta1 - joints[0] - joints[1],
                       beta1 - joints[0] - joints[1] - joints[2]])
    parts = [
        position[0],
        betas,
        joints,
        lateral_rate + d.noise_velocity * noise[11],
        yaw_rates + d.noise_rate * noise[4:8],
        speed + d.noise_velocity * noise[12],
        steering_angle + d.noise_steering * noise[13],
        last_command,
        position[1],
    ]
    if include_x1:
        parts.append(position[2])
    obs = jnp.concatenate([jnp.reshape(x, (-1,)) for x in parts]).astype(jnp.float32)
    low, high = observation_bounds(include_x1)
    # last line of defence (the step already falls back to the last finite state): NaN -> 0
    return jnp.clip(jnp.where(jnp.isnan(obs), 0.0, obs), low, high)
