"""Fixed-step integrators for `state' = f(state)` (pure, jit- and scan-friendly)."""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

Derivative = Callable[[jax.Array], jax.Array]


def rk4_step(f: Derivative, state: jax.Array, dt: float | jax.Array) -> jax.Array:
    """One classical 4th-order Runge-Kutta step of size dt (s)."""
    k1 = f(state)
    k2 = f(state + 0.5 * dt * k1)
    k3 = f(state + 0.5 * dt * k2)
    k4 = f(state + dt * k3)
    return state + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def _chebyshev(s: int, x: float) -> tuple[list[float], list[float], list[float]]:
    """T_j(x), T_j'(x), T_j''(x) for j = 0..s (Chebyshev polynomials of the first kind)."""
    t, dt_, ddt = [1.0, x], [0.0, 1.0], [0.0, 0.0]
    for j in range(2, s + 1):
        t.append(2 * x * t[j - 1] - t[j - 2])
        dt_.append(2 * t[j - 1] + 2 * x * dt_[j - 1] - dt_[j - 2])
        ddt.append(4 * dt_[j - 1] + 2 * x * ddt[j - 1] - ddt[j - 2])
    return t, dt_, ddt


def rkc2_coefficients(stages: int, damping: float = 2.0 / 13.0) -> dict[str, list[float]]:
    """Coefficients of the damped second-order Runge-Kutta-Chebyshev method.

    Sommeijer, Shampine and Verwer (1998), "RKC: an explicit solver for parabolic PDEs",
    J. Comput. Appl. Math. 88, 315-326, eq. (2.6)-(2.8). The real stability interval is about
    0.65 * stages^2 (|lambda dt| <= 10.2 for 4 stages, against 2.78 for RK4).
    """
    s = stages
    if s < 2:
        raise ValueError(f"RKC2 needs at least 2 stages, got {s}")
    w0 = 1.0 + damping / s**2
    t, d1, d2 = _chebyshev(s, w0)
    w1 = d1[s] / d2[s]
    b = [0.0] * (s + 1)
    for j in range(2, s + 1):
        b[j] = d2[j] / d1[j] ** 2
    b[0] = b[1] = b[2]
    a = [1.0 - b[j] * t[j] for j in range(s + 1)]
    mu, nu, mu_t, gamma_t = [0.0] * (s + 1), [0.0] * (s + 1), [0.0] * (s + 1), [0.0] * (s + 1)
    mu_t[1] = b[1] * w1
    for j in range(2, s + 1):
        mu[j] = 2 * b[j] * w0 / b[j - 1]
        nu[j] = -b[j] / b[j - 2]
        mu_t[j] = 2 * b[j] * w1 / b[j - 1]
        gamma_t[j] = -a[j - 1] * mu_t[j]
    return {"mu": mu, "nu": nu, "mu_t": mu_t, "gamma_t": gamma_t}


def rkc2_step(f: Derivative, state: jax.Array, dt: float | jax.Array, stages: int = 4) -> jax.Array:
    """One damped 2nd-order Runge-Kutta-Chebyshev step (`stages` evaluations of f).

    Explicit, with a long stability interval along the negative real axis, which suits the
    stiff but real tyre-damping modes of the aggregate: one step per control interval. The
    stages run in `lax.scan`, so `f` is traced twice (first stage and the loop body) whatever
    the number of stages.
    """
    c = rkc2_coefficients(stages)
    dtype = state.dtype
    f0 = f(state)
    first = state + c["mu_t"][1] * dt * f0
    coefficients = jnp.asarray([[c[name][j] for name in ("mu", "nu", "mu_t", "gamma_t")]
                                for j in range(2, stages + 1)], dtype)

    def stage(carry, coefficient):
        y_prev, y_prev2 = carry
        mu, nu, mu_t, gamma_t = coefficient[0], coefficient[1], coefficient[2], coefficient[3]
        y = ((1.0 - mu - nu) * state + mu * y_prev + nu * y_prev2
             + mu_t * dt * f(y_prev) + gamma_t * dt * f0)
        return (y, y_prev), None

    (final, _), _ = jax.lax.scan(stage, (first, state), coefficients)
    return final


INTEGRATORS: dict[str, Callable[[Derivative, jax.Array, float | jax.Array], jax.Array]] = {
    "rk4": rk4_step,
    "rkc2": rkc2_step,
}
"""Fixed-step methods by name (`simulate(..., integrator=name)`)."""
