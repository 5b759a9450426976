"""Fixed-step integrators for `state' = f(state)` (pure, jit- and scan-friendly)."""

from __future__ import annotations

from collections.abc import Callable

import jax

Derivative = Callable[[jax.Array], jax.Array]


def rk4_step(f: Derivative, state: jax.Array, dt: float | jax.Array) -> jax.Array:
    """One classical 4th-order Runge-Kutta step of size dt (s)."""
    k1 = f(state)
    k2 = f(state + 0.5 * dt * k1)
    k3 = f(state + 0.5 * dt * k2)
    k4 = f(state + dt * k3)
    return state + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
