"""Steering actuator of the tractor: first-order lag towards the commanded angle, rate-limited."""

from __future__ import annotations

import jax
import jax.numpy as jnp


def steering_update(alpha: jax.Array, target: jax.Array, dt: float, rate_limit: jax.Array,
                    time_constant: jax.Array) -> jax.Array:
    """Steering angle (rad) after `dt` s: first-order lag towards `target`, rate-limited."""
    lag = 1.0 - jnp.exp(-dt / jnp.maximum(time_constant, 1e-6))
    change = jnp.clip((target - alpha) * lag, -rate_limit * dt, rate_limit * dt)
    return alpha + change
