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

Values are clipped to the bounds (a NaN, which the step never lets through, would read 0).
With sensor noise on (scenario `field`/`hard`), y1, x1 and the header error carry RTK-GNSS
position noise, beta1 heading noise, the joint angles hitch-angle sensor noise (beta2..beta4
are derived from the noisy heading and joint angles, so the layout stays consistent), the
rates gyro noise, y1_rate and speed velocity noise, the steering angle its sensor noise. The
previous command is exact.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env.envs.disturbances import DisturbanceParams
from hemp_env.physics.kinematics import forward_speed, header_point, joint_angles
from hemp_env.physics.params import AggregateParams

OBS_NAMES: tuple[str, ...] = (
    "y1", "beta1", "beta2", "beta3", "beta4", "joint1", "joint2", "joint3", "y1_rate",
    "beta1_rate", "beta2_rate", "beta3_rate", "beta4_rate", "speed", "steering_angle",
    "last_command", "header_error",
)
"""Observation components in order (x1 is appended with `include_x1=True`)."""
OBS_INDEX = {name: i for i, name in enumerate((*OBS_NAMES, "x1"))}
_BOUND = {"y1": 10.0, "y1_rate": 10.0, "speed": 10.0, "steering_angle": math.pi / 2,
          "last_command": 1.0, "header_error": 10.0, "x1": 1e5}


def observation_bounds(include_x1: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32 arrays of the observation Box."""
    names = (*OBS_NAMES, "x1") if include_x1 else OBS_NAMES
    high = np.array([_BOUND.get(n, math.pi if "rate" not in n else 10.0) for n in names],
                    dtype=np.float32)
    return -high, high


def observation_size(include_x1: bool = False) -> int:
    """Length of the observation vector."""
    return len(OBS_NAMES) + int(include_x1)


def header_error(p: AggregateParams, q: jax.Array, header_offset: jax.Array) -> jax.Array:
    """Lateral error (m, + = left) of the header from the crop strip centre y = -offset."""
    return header_point(p, q)[1] + header_offset


N_SENSOR_NOISE = 14
"""Standard normal draws per observation (one per sensor channel)."""


def observe(noise: jax.Array, d: DisturbanceParams, p: AggregateParams, physics: jax.Array,
            steering_angle: jax.Array, last_command: jax.Array, include_x1: bool) -> jax.Array:
    """Observation vector (17,) or (18,) float32.

    noise: (N_SENSOR_NOISE,) standard normal draws, scaled by the sensor noise stds in `d`;
    physics: (12,) or (17,) state (q, qd[, tyre slip]); steering_angle (rad); last_command (-).
    """
    q, qd = physics[:6], physics[6:12]
    return sensor_readings(noise, d, q[1], q[2], joint_angles(q), qd[1], qd[2:6],
                           forward_speed(qd, q), steering_angle, last_command,
                           header_error(p, q, p.header_offset),
                           q[0] if include_x1 else None)


def sensor_readings(noise: jax.Array, d: DisturbanceParams, lateral_offset: jax.Array,
                    heading: jax.Array, joints: jax.Array, lateral_rate: jax.Array,
                    yaw_rates: jax.Array, speed: jax.Array, steering_angle: jax.Array,
                    last_command: jax.Array, header_err: jax.Array,
                    along: jax.Array | None) -> jax.Array:
    """The `OBS_NAMES` layout (+ `along` as `x1` if given) from true values in a row frame,
    with the sensor noise of `d` and the bounds applied: lateral offset of C1 (m), tractor
    heading to the row (rad), joint angles (3,) rad, lateral velocity (m/s), yaw rates (4,)
    rad/s, forward speed (m/s), steering angle (rad), last command, header error (m)."""
    # noise channels: heading, 3 hitch angles, 4 gyros, y1, header, x1, lateral velocity,
    # speed, steering angle
    beta1 = heading + d.noise_heading * noise[0]
    joints = joints + d.noise_joint * noise[1:4]
    betas = jnp.stack([beta1, beta1 - joints[0], beta1 - joints[0] - joints[1],
                       beta1 - joints[0] - joints[1] - joints[2]])
    parts = [
        lateral_offset + d.noise_position * noise[8],
        betas,
        joints,
        lateral_rate + d.noise_velocity * noise[11],
        yaw_rates + d.noise_rate * noise[4:8],
        speed + d.noise_velocity * noise[12],
        steering_angle + d.noise_steering * noise[13],
        last_command,
        header_err + d.noise_position * noise[9],
    ]
    if along is not None:
        parts.append(along + d.noise_position * noise[10])
    obs = jnp.concatenate([jnp.reshape(x, (-1,)) for x in parts]).astype(jnp.float32)
    low, high = observation_bounds(along is not None)
    # last line of defence (the step already falls back to the last finite state): NaN -> 0
    return jnp.clip(jnp.where(jnp.isnan(obs), 0.0, obs), low, high)
