"""The package's one RK4 and one RKC2 against analytic results (float64)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from hemp_env.physics.integrators import (
    INTEGRATORS,
    REAL_STABILITY,
    amplification,
    integrate_substeps,
    rk4_step,
    rkc2_coefficients,
    rkc2_step,
)

A = np.array([[-1.0, 2.0, 0.0], [-2.0, -1.0, 0.5], [0.0, 0.3, -7.0]])


def _pendulum(s: jax.Array) -> jax.Array:
    return jnp.stack([s[1], -jnp.sin(s[0]) - 0.3 * s[1]])


def _solve(step, f, x0, duration: float, n: int) -> np.ndarray:
    dt = duration / n
    run = jax.jit(lambda x: jax.lax.fori_loop(0, n, lambda _, y: step(f, y, dt), x))
    return np.asarray(run(x0))


def test_rk4_step_on_a_linear_system_is_the_fourth_order_taylor_polynomial():
    h = 0.1
    x = jnp.asarray([1.0, -0.5, 2.0])
    ha = h * A
    taylor = sum(np.linalg.matrix_power(ha, k) / math.factorial(k) for k in range(5))
    got = np.asarray(rk4_step(lambda y: jnp.asarray(A) @ y, x, h))
    np.testing.assert_allclose(got, taylor @ np.asarray(x), rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize(("name", "order"), [("rk4", 4), ("rkc2", 2)])
def test_convergence_order_on_a_nonlinear_pendulum(name, order):
    step = INTEGRATORS[name]
    x0 = jnp.asarray([1.2, 0.0])
    exact = scipy.integrate.solve_ivp(lambda _, s: np.asarray(_pendulum(jnp.asarray(s))),
                                      (0.0, 5.0), np.asarray(x0), method="DOP853",
                                      rtol=1e-13, atol=1e-14).y[:, -1]
    errors = [np.max(np.abs(_solve(step, _pendulum, x0, 5.0, n) - exact)) for n in (50, 100)]
    observed = math.log2(errors[0] / errors[1])
    assert observed == pytest.approx(order, abs=0.25)


def _rkc2_amplification(z: float) -> float:
    """R(z): one RKC2 step of y' = lambda y with lambda dt = z, from y = 1."""
    return float(rkc2_step(lambda y: z * y, jnp.ones(1), 1.0)[0])


def test_rkc2_stability_interval_and_second_order_amplification():
    # stable along the negative real axis up to 9.85 for 4 stages (the bound that
    # envs.env_params.MAX_SIM_DT relies on), damped inside; RK4 stops at 2.78
    assert all(abs(_rkc2_amplification(-z)) < 0.99 for z in np.linspace(0.5, 9.84, 40))
    assert abs(_rkc2_amplification(-9.86)) > 1.0
    # R(z) = 1 + z + z^2/2 + O(z^3): the error against exp(z) falls eightfold per halving
    errors = [abs(_rkc2_amplification(z) - math.exp(z)) for z in (0.1, 0.05)]
    assert errors[0] / errors[1] == pytest.approx(8.0, rel=0.05)


def test_rkc2_coefficients_reject_too_few_stages():
    with pytest.raises(ValueError, match="at least 2 stages"):
        rkc2_coefficients(1)


def test_integrate_substeps_is_repeated_steps():
    """n substeps of integrate_substeps equal n calls of the method's step."""
    f = lambda y: jnp.asarray(A) @ y  # noqa: E731
    x0 = jnp.asarray([1.0, 0.0, -1.0])
    for name, step in INTEGRATORS.items():
        expected = x0
        for _ in range(3):
            expected = step(f, expected, 0.1)
        got = integrate_substeps(name, f, x0, 0.1, 3)
        np.testing.assert_allclose(np.asarray(got), np.asarray(expected), rtol=1e-14)
        np.testing.assert_allclose(np.asarray(integrate_substeps(name, f, x0, 0.1, 1)),
                                   np.asarray(step(f, x0, 0.1)), rtol=1e-15)


def test_amplification_matches_one_step_on_the_test_equation():
    """`amplification` (host) equals |one step| of y' = z y from y = 1 (complex z), and
    REAL_STABILITY bounds each method's real interval."""
    for name, step in INTEGRATORS.items():
        for z in (-1.0, -2.5 + 1.5j, 0.3j, -8.0):
            y = complex(step(lambda y, z=z: z * y, jnp.ones(1, jnp.complex128), 1.0)[0])
            assert amplification(name, z) == pytest.approx(abs(y), rel=1e-12)
        edge = REAL_STABILITY[name]
        assert amplification(name, -0.999 * edge) <= 1.0 < amplification(name, -1.01 * edge)


def test_rk4_matches_the_matrix_exponential_over_many_steps():
    x0 = np.array([1.0, 0.0, -1.0])
    got = _solve(rk4_step, lambda y: jnp.asarray(A) @ y, jnp.asarray(x0), 2.0, 400)
    np.testing.assert_allclose(got, scipy.linalg.expm(2.0 * A) @ x0, rtol=1e-9, atol=1e-11)
