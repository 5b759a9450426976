"""Parameter pytrees under JAX transformations: grad, tree.map, vmap with an `in_axes` tree.

The gradients of a 6 s simulation's end state with respect to the paper's masses, inertias and
lengths, the cornering stiffness and the header offset equal central finite differences
(float64, rtol 1e-4), and a gradient flows through the environment's step.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hemp_env
from hemp_env import AggregateParams
from hemp_env.envs.common.env_params import EnvParams, make_env_params
from hemp_env.envs.straight import core

FIELDS = ("m", "I", "a", "l", "cornering_coeff", "header_offset")
DURATION = 6.0
ALPHA = 0.03


def end_state(p: AggregateParams) -> jax.Array:
    """(y1, beta1, beta4) after 6 s from rest with alpha = 0.03 rad (the README's example)."""
    q = hemp_env.simulate(p, alpha=ALPHA, duration=DURATION).q[-1]
    return jnp.stack([q[1], q[2], q[5]])


@pytest.mark.slow  # 17 s; the env-step gradient test stays in the default run
def test_simulate_gradients_equal_central_differences():
    p = AggregateParams.default()
    jacobian = jax.jit(jax.jacrev(end_state))(p)  # no validation fires on the cotangent trees
    assert isinstance(jacobian, AggregateParams)
    # every perturbed parameter set of the central differences in one vmapped simulation
    cases, steps = [], []
    for name in FIELDS:
        value = np.asarray(getattr(p, name), np.float64)
        for k in np.ndindex(value.shape):
            h = 1e-5 * max(abs(float(value[k])), 1e-2)
            for sign in (1.0, -1.0):
                moved = value.copy()
                moved[k] += sign * h
                cases.append(dataclasses.replace(p, **{name: jnp.asarray(moved)}))
            steps.append((name, k, h))
    stacked = jax.tree.map(lambda *leaves: jnp.stack(leaves), *cases)
    values = np.asarray(jax.jit(jax.vmap(end_state))(stacked))
    for i, (name, k, h) in enumerate(steps):
        difference = (values[2 * i] - values[2 * i + 1]) / (2 * h)
        gradient = np.asarray(getattr(jacobian, name))[(slice(None), *k)]
        scale = np.max(np.abs(np.asarray(getattr(jacobian, name)).reshape(3, -1)), axis=1)
        tolerance = 1e-4 * np.abs(difference) + 1e-6 * scale
        assert np.all(np.abs(gradient - difference) <= tolerance), (
            f"{name}{list(k)}: autodiff {gradient}, central differences {difference}")
    assert float(jnp.abs(jacobian.header_offset[0])) > 0  # the offset header steers the path


def test_tree_map_builds_in_axes_trees_and_vmap_takes_them():
    p = AggregateParams.default()
    zeros = jax.tree.map(lambda _: 0, p)  # would fail a value check (mass 0)
    assert isinstance(zeros, AggregateParams) and zeros.m == 0
    axes = dataclasses.replace(jax.tree.map(lambda _: None, p), m=0)
    masses = jnp.stack([p.m, p.m * 1.5])
    batched = dataclasses.replace(p, m=masses)

    q = jnp.asarray([0.0, 0.0, 0.1, 0.05, -0.02, 0.03])

    def mass(params):
        return hemp_env.dynamics.mass_matrix(params, q)

    got = jax.vmap(mass, in_axes=(axes,))(batched)
    want = [mass(p), mass(p.replace(m=p.m * 1.5))]
    np.testing.assert_allclose(np.asarray(got), np.asarray(want), rtol=1e-12)
    env_axes = jax.tree.map(lambda _: None, make_env_params("nominal"))
    assert isinstance(env_axes, EnvParams)


@pytest.fixture(scope="module")
def nominal():
    return make_env_params("nominal")


def test_gradient_through_the_env_step(nominal):
    """d(next lateral velocity)/d(tractor mass) through `envs.step_env`, against central
    differences; the whole `EnvParams` is differentiable with `allow_int` (max_steps is an
    integer leaf)."""
    key = jax.random.key(3)
    _, state = core.reset(key, nominal)

    def lateral_rate(params: EnvParams) -> jax.Array:
        _, new, *_ = core.step_env(key, state, jnp.asarray(0.4), params)
        return new.physics[7]

    grad = jax.jit(jax.grad(lateral_rate, allow_int=True))(nominal)
    assert isinstance(grad, EnvParams)
    d_mass = float(grad.aggregate.m[0])
    h = 1e-3 * float(nominal.aggregate.m[0])
    step = jnp.zeros(4).at[0].set(h)

    def moved(sign: float) -> float:
        aggregate = dataclasses.replace(nominal.aggregate, m=nominal.aggregate.m + sign * step)
        return float(jax.jit(lateral_rate)(dataclasses.replace(nominal, aggregate=aggregate)))

    assert d_mass == pytest.approx((moved(1.0) - moved(-1.0)) / (2 * h), rel=1e-4)
    assert d_mass != 0.0
