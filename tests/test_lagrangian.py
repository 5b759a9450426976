"""Mass matrix, Coriolis terms and generalised forces against an independent derivation."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import reference_mechanics as ref

from hemp_env import AggregateParams, dynamics
from hemp_env.physics.forces import FieldConditions, point_forces
from hemp_env.physics.kinematics import force_points, point_velocities

RNG = np.random.default_rng(20261213)
CONFIGS = [
    (np.concatenate([RNG.normal(0, 20, 2), RNG.uniform(-np.pi, np.pi, 4)]),
     np.concatenate([RNG.normal(0, 2, 2), RNG.normal(0, 0.5, 4)]))
    for _ in range(12)
]


REFERENCE_AGREEMENT = 1e-9
"""README: M and h "agree to 1e-9 relative" with the hand-written derivation (and Q with the
paper's force sums); measured 1.9e-16 (M), 1.1e-15 (h) and 1.3e-15 (Q) on these configurations."""


def assert_relative(got, want, rel: float = REFERENCE_AGREEMENT) -> None:
    """max |got - want| / max |want| below `rel`."""
    got, want = np.asarray(got), np.asarray(want)
    error = float(np.max(np.abs(got - want))) / float(np.max(np.abs(want)))
    assert error < rel, f"relative error {error:.2e} >= {rel:.0e}"


@pytest.fixture(scope="module")
def p():
    return AggregateParams.default()


@pytest.fixture(scope="module")
def jitted(p):
    return {
        "M": jax.jit(lambda q: dynamics.mass_matrix(p, q)),
        "h": jax.jit(lambda q, qd: dynamics.bias_forces(p, q, qd)),
        "T": jax.jit(lambda q, qd: dynamics.kinetic_energy(p, q, qd)),
    }


@pytest.mark.parametrize(("q", "qd"), CONFIGS)
def test_mass_matrix_spd_and_matches_independent_derivation(p, jitted, q, qd):
    M = np.asarray(jitted["M"](q))
    np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-9 * np.abs(M).max())
    assert np.linalg.eigvalsh(M).min() > 0
    assert_relative(M, ref.mass_matrix(p, q))


@pytest.mark.parametrize(("q", "qd"), CONFIGS[:4])
def test_mass_matrix_is_hessian_of_kinetic_energy(p, jitted, q, qd):
    """Central finite differences of T (quadratic in qd, so exact up to rounding)."""
    M = np.asarray(jitted["M"](q))
    step = 1.0
    hessian = np.zeros((6, 6))
    eye = np.eye(6)
    for j in range(6):
        for k in range(6):
            plus_plus = jitted["T"](q, qd + step * (eye[j] + eye[k]))
            plus_minus = jitted["T"](q, qd + step * (eye[j] - eye[k]))
            minus_plus = jitted["T"](q, qd - step * (eye[j] - eye[k]))
            minus_minus = jitted["T"](q, qd - step * (eye[j] + eye[k]))
            hessian[j, k] = (plus_plus - plus_minus - minus_plus + minus_minus) / (4 * step**2)
    np.testing.assert_allclose(M, hessian, rtol=1e-7, atol=1e-7 * np.abs(M).max())
    energy = float(jitted["T"](q, qd))
    assert energy == pytest.approx(0.5 * qd @ M @ qd, rel=1e-12)


@pytest.mark.parametrize(("q", "qd"), CONFIGS)
def test_coriolis_matches_independent_derivation(p, jitted, q, qd):
    assert_relative(jitted["h"](q, qd), ref.bias_forces(p, q, qd))


def test_bias_vanishes_for_translation(p, jitted):
    q = np.array([3.0, -1.0, 0.3, -0.2, 0.1, 0.4])
    qd = np.array([1.5, -0.4, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_allclose(jitted["h"](q, qd), 0.0, atol=1e-9)


@pytest.mark.parametrize("alpha", [0.0, 0.3])
@pytest.mark.parametrize(("q", "qd"), CONFIGS[:6])
def test_generalized_forces_match_paper_eq_6_7_10(p, q, qd, alpha):
    conditions = FieldConditions(jnp.asarray(1.3), jnp.asarray(0.05),
                                 jnp.asarray([100.0, -200.0, 50.0, 0.0, 300.0]))
    Q = np.asarray(dynamics.generalized_forces(p, q, qd, alpha, conditions))
    velocity = point_velocities(p, q, qd)
    forces, moments = point_forces(p, q, qd, velocity, alpha, conditions)
    body = np.array([0, 0, 1, 2, 3, 1, 0, 1, 2, 3])  # axles, header, C1..C4
    Q_ref = ref.generalized_forces_eq10(np.asarray(force_points(p, q)), np.asarray(forces),
                                        np.asarray(moments), body, q[:2],
                                        np.asarray(dynamics.joints(p, q)))
    assert_relative(Q, Q_ref)


def test_accelerations_solve_lagrange_equations(p):
    q, qd = CONFIGS[0]
    Q = RNG.normal(0, 1000, 6)
    qdd = np.asarray(dynamics.accelerations(p, q, qd, Q))
    residual = ref.mass_matrix(p, q) @ qdd + ref.bias_forces(p, q, qd) - Q
    np.testing.assert_allclose(residual, 0.0, atol=1e-8 * np.abs(Q).max())


def test_batched_layout_equals_per_configuration(p):
    """Coordinates-first batches (12, N), also with per-configuration parameters (N, ...)."""
    derivative = jax.jit(dynamics.state_derivative)
    states = np.stack([np.concatenate([q, qd]) for q, qd in CONFIGS[:5]], axis=1)  # (12, 5)
    alphas = np.linspace(-0.2, 0.2, 5)
    conditions = FieldConditions.nominal()
    batched = np.asarray(derivative(p, states, alphas, conditions))
    single = np.stack([np.asarray(derivative(p, states[:, k], alphas[k], conditions))
                       for k in range(5)], axis=1)
    np.testing.assert_allclose(batched, single, rtol=1e-10, atol=1e-8)
    sets = [p.replace(m=p.m * s, cornering_coeff=p.cornering_coeff * s) for s in (0.8, 1, 1.2)]
    stacked = jax.tree.map(lambda *xs: jnp.stack(xs), *sets)
    soil = jnp.asarray(RNG.normal(0, 300, (3, 5)))
    per_env = FieldConditions(jnp.asarray([0.5, 1.0, 1.5]), jnp.asarray([0.0, 0.05, -0.05]),
                              soil)
    batched = np.asarray(derivative(stacked, states[:, :3], alphas[:3], per_env))
    for k in range(3):
        one = FieldConditions(per_env.stalk_density[k], per_env.slope[k], soil[k])
        expected = derivative(sets[k], states[:, k], alphas[k], one)
        np.testing.assert_allclose(batched[:, k], expected, rtol=1e-10, atol=1e-8)
