"""Steering actuator of the tractor: a first-order lag towards the commanded angle whose rate
saturates smoothly at the rate limit.

    alpha' = r tanh((target - alpha) / (tau r))

with r the rate limit (rad/s) and tau the time constant (s). For small errors it is the lag
`alpha' = (target - alpha) / tau`; for large ones the rate tends to +-r and never exceeds it.
The law is smooth (analytic) in alpha, so the steering angle is a state the integrator carries
through its stages with the physics (`hemp_env.envs.straight.core.advance`) and converges at the
integrator's order. Its linearisation has the single real eigenvalue `-sech^2(.) / tau`, at
most `1 / tau` in magnitude (the stability bound `hemp_env.envs.common.env_params.max_sim_dt`
checks). With the target held, the law has the closed form `steering_update` (sinh(e / (tau r))
decays as exp(-t / tau) for the error e = target - alpha).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def steering_rate(alpha: jax.Array, target: jax.Array, rate_limit: jax.Array,
                  time_constant: jax.Array) -> jax.Array:
    """d(alpha)/dt (rad/s) at steering angle alpha towards `target` (rad): the saturating lag
    of the module docstring; time_constant (s) > 0, rate_limit (rad/s) > 0."""
    return rate_limit * jnp.tanh((target - alpha) / (time_constant * rate_limit))


def steering_update(alpha: jax.Array, target: jax.Array, dt: float | jax.Array,
                    rate_limit: jax.Array, time_constant: jax.Array) -> jax.Array:
    """Steering angle (rad) after `dt` s of `steering_rate` with `target` held: the exact
    solution `target - tau r asinh(sinh(e0 / (tau r)) exp(-dt / tau))`, e0 = target - alpha.
    (The scaled error is clipped to +-40 before sinh, i.e. errors up to 40 tau r: beyond any
    steering range for the default actuator.)"""
    scale = time_constant * rate_limit
    u0 = jnp.clip((target - alpha) / scale, -40.0, 40.0)
    return target - scale * jnp.arcsinh(jnp.sinh(u0) * jnp.exp(-dt / time_constant))
