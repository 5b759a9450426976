"""Fixed-step integrators for `state' = f(state)` (pure, jit- and scan-friendly).

The one RK4 and the one RKC2 of the package: `simulate`, the environment's control step and
the analysis responses all call these. The stages of each method run in one `lax.scan`, so `f`
is traced once per method whatever the number of stages (a smaller graph and a shorter XLA
compile than an unrolled step, at equal run time).
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

Derivative = Callable[[jax.Array], jax.Array]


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
    (2/3)(stages^2 - 1)(1 - 2 damping / 15): |lambda dt| <= 9.85 for 4 stages, against 2.78
    for RK4 (tests/test_integrators.py).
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


def rk4_step(f: Derivative, state: jax.Array, dt: float | jax.Array) -> jax.Array:
    """One classical 4th-order Runge-Kutta step of size dt (s), stages looped in `lax.scan`.

    `state + dt/6 (k1 + 2 k2 + 2 k3 + k4)` accumulated stage by stage.
    """
    dtype = state.dtype
    stage_shift = jnp.asarray([0.0, 0.5, 0.5, 1.0], dtype) * dt
    stage_weight = jnp.asarray([1.0, 2.0, 2.0, 1.0], dtype) * (dt / 6.0)

    def stage(carry, coefficients):
        increment, slope = carry
        shift, weight = coefficients
        slope = f(state + shift * slope)
        return (increment + weight * slope, slope), None

    zero = jnp.zeros_like(state)
    (increment, _), _ = jax.lax.scan(stage, (zero, zero), (stage_shift, stage_weight))
    return state + increment


def rkc2_step(f: Derivative, state: jax.Array, dt: float | jax.Array, stages: int = 4
              ) -> jax.Array:
    """One damped 2nd-order Runge-Kutta-Chebyshev step of size dt (s), `stages` evaluations.

    Explicit, with a long stability interval along the negative real axis, which suits the
    stiff but real tyre-damping modes of the aggregate: one step per control interval
    (Sommeijer, Shampine and Verwer 1998). The first stage is written as a general one
    (mu = 1, nu = 0, gamma~ = 0, which adds exact zeros) so all stages share one scan body.
    """
    c = rkc2_coefficients(stages)
    dtype = state.dtype
    rows = [[1.0, 0.0, c["mu_t"][1], 0.0]]
    rows += [[c[name][j] for name in ("mu", "nu", "mu_t", "gamma_t")]
             for j in range(2, stages + 1)]
    coefficients = jnp.asarray(rows, dtype)
    first = jnp.arange(stages) == 0

    def stage(carry, inputs):
        y_prev, y_prev2, f0 = carry
        (mu, nu, mu_t, gamma_t), is_first = inputs[0], inputs[1]
        slope = f(y_prev)
        f0 = jnp.where(is_first, slope, f0)
        y = ((1.0 - mu - nu) * state + mu * y_prev + nu * y_prev2
             + mu_t * dt * slope + gamma_t * dt * f0)
        return (y, y_prev, f0), None

    (final, _, _), _ = jax.lax.scan(stage, (state, state, jnp.zeros_like(state)),
                                    (tuple(coefficients.T), first))
    return final


INTEGRATORS: dict[str, Callable[[Derivative, jax.Array, float | jax.Array], jax.Array]] = {
    "rk4": rk4_step,
    "rkc2": rkc2_step,
}
"""One integration step `(f, state, dt) -> state` by name (`simulate(..., integrator=name)`,
`EnvParams.integrator`)."""


REAL_STABILITY = {"rk4": 2.785, "rkc2": 9.85}
"""Length of each method's stability interval on the negative real axis, |lambda dt| (RK4:
2.7853; 4-stage RKC2: 9.85, tests/test_integrators.py)."""


def amplification(integrator: str, z: np.ndarray) -> np.ndarray:
    """|R(z)|: growth factor per step of `integrator` on y' = lambda y at z = lambda dt
    (complex array, any shape); the step is stable where it is <= 1. Evaluated on the host by
    the method's own step on the scalar test equation (numpy, complex)."""
    z = np.asarray(z, np.complex128)
    if integrator == "rk4":
        return np.abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)
    c = rkc2_coefficients(4)
    y_prev = np.ones_like(z)  # y_(j-2), y_(j-1) = y of the stage recursion of `rkc2_step`
    f0 = z * y_prev
    y = 1.0 + c["mu_t"][1] * f0
    for j in range(2, 5):
        y, y_prev = ((1.0 - c["mu"][j] - c["nu"][j]) + c["mu"][j] * y + c["nu"][j] * y_prev
                     + c["mu_t"][j] * z * y + c["gamma_t"][j] * f0), y
    return np.abs(y)


def integrate_substeps(integrator: str, f: Derivative, state: jax.Array, dt: float,
                       n_substeps: int) -> jax.Array:
    """`n_substeps` steps of size dt (s) of the autonomous `state' = f(state)` in `lax.scan`.

    Everything that varies within the steps belongs in `state` (the env carries its steering
    actuator and the traction work as states, so all of them converge at the method's order);
    `f` closes over what is held constant over them.
    """
    stepper = INTEGRATORS[integrator]
    if n_substeps == 1:
        return stepper(f, state, dt)

    def substep(x, _):
        return stepper(f, x, dt), None

    return jax.lax.scan(substep, state, None, length=n_substeps)[0]
