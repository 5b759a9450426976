"""Residual steering on LQI (`agents.jaxrl.residual`): the JAX law equals the `lqi` baseline,
a zero correction is LQI, and the policy wrapper keeps LQI's integral."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from agents.jaxrl.residual import LQILaw, ResidualPolicy, base_lqi, residual_core
from agents.training.settings import TrainArgs
from hemp_env.envs import core
from hemp_env.envs.env_params import make_env_params


@pytest.fixture(scope="module")
def field():
    return make_env_params("field")


def _observations(n: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    obs = (0.02 * rng.standard_normal((n, 17))).astype(np.float32)
    obs[:, 13] = 1.54
    return obs


def test_jax_law_is_the_lqi_baseline(field):
    obs = _observations(32)
    integral = np.linspace(-0.05, 0.05, 32)
    want, next_integral = base_lqi(field).predict(obs, integral.copy())
    law = LQILaw(field)
    got = jax.vmap(law.command)(jnp.asarray(obs), jnp.asarray(integral))
    np.testing.assert_allclose(np.asarray(got), want[:, 0], atol=1e-5)
    np.testing.assert_allclose(np.asarray(jax.vmap(law.next_integral)(
        jnp.asarray(obs), jnp.asarray(integral))), next_integral, atol=1e-7)


class _Zero:
    def predict(self, obs, deterministic=True):
        return np.zeros((obs.shape[0], 1), np.float32), None


@pytest.mark.slow
def test_zero_correction_is_lqi_in_the_core_and_the_wrapper(field):
    """The residual core stepped with action 0 applies LQI's commands (the env's steering
    command equals the baseline's on the raw observation, its integral carried), and the
    policy wrapper around a zero network returns LQI's actions."""
    kind = residual_core(field, 0.3)
    obs, state = kind.reset_env(jax.random.key(0), field)
    assert obs.shape == (19,) and kind.bounds(field)[0].shape == (19,)
    lqi, integral = base_lqi(field), None
    wrapper, wrapper_state = ResidualPolicy(_Zero(), field, 0.3), None
    step = jax.jit(kind.step_env)
    for t in range(20):
        raw = np.asarray(state.obs)[None]
        want, integral = lqi.predict(raw, integral, np.array([t == 0]))
        got, wrapper_state = wrapper.predict(raw, wrapper_state, np.array([t == 0]))
        np.testing.assert_allclose(got, want, atol=1e-6)
        obs, state, *_ = step(jax.random.key(t + 1), state, jnp.zeros(1), field)
        np.testing.assert_allclose(float(state.env.last_command), want[0, 0], atol=1e-5)
    np.testing.assert_allclose(float(state.integral), integral[0], atol=1e-6)


def test_residual_needs_the_jax_backend_and_a_valid_scale(field):
    with pytest.raises(ValueError, match="as does --residual-scale"):
        TrainArgs(algo="ppo", residual_scale=0.3).validate()
    with pytest.raises(ValueError, match="residual-scale"):
        TrainArgs(backend="jax", residual_scale=3.0).validate()
    with pytest.raises(ValueError, match="residual scale"):
        residual_core(field, 0.0)
    assert core.V0.name in residual_core(field, 0.5).name


def test_zero_correction_is_lqi_on_a_curved_row():
    """On HempHarvesterCurved-v1 the residual core's JAX LQI (about the row's steady turn, from the
    preview) applies the numpy `lqi` baseline's commands, step for step on a 40 m arc."""
    from hemp_env.envs.row_params import make_row_env_params

    params = make_row_env_params("arc:40", "field")
    kind = residual_core(params, 0.3)
    obs, state = kind.reset_env(jax.random.key(3), params)
    assert obs.shape == (26,) and kind.bounds(params)[0].shape == (26,)
    lqi, integral = base_lqi(params), None
    step = jax.jit(kind.step_env)
    curvatures = []
    for t in range(60):
        raw = np.asarray(state.obs)[None]
        curvatures.append(raw[0, 17:24])
        want, integral = lqi.predict(raw, integral, np.array([t == 0]))
        obs, state, *_ = step(jax.random.key(t + 1), state, jnp.zeros(1), params)
        np.testing.assert_allclose(float(state.env.env.last_command), want[0, 0], atol=1e-5)
    assert np.max(np.abs(curvatures)) > 1e-3  # the preview saw the curve


class _Recorder:
    """A zero network that records what it is given."""

    def __init__(self):
        self.inputs = []

    def predict(self, obs, deterministic=True):
        self.inputs.append(np.array(obs))
        return np.zeros((obs.shape[0], 1), np.float32), None


def test_history_frame_stack_is_the_same_in_the_core_and_the_wrapper(field):
    """With history 3 the core's observation holds the three previous raw observations
    (the first one repeated at the reset), and `ResidualPolicy` hands its network the same
    inputs across an episode start; with a zero network its commands are LQI's, and the core
    applies them."""
    kind = residual_core(field, 0.3, history=3)
    assert kind.bounds(field)[0].shape == (19 + 3 * 17,)
    recorder = _Recorder()
    wrapper, wrapper_state = ResidualPolicy(recorder, field, 0.3, history=3), None
    lqi, integral = base_lqi(field), None
    step, reset = jax.jit(kind.step_env), jax.jit(kind.reset_env)
    raws = []
    obs, state = reset(jax.random.key(0), field)
    for t in range(8):
        if t == 5:  # a new episode
            obs, state = reset(jax.random.key(9), field)
        raw = np.asarray(state.obs)
        raws.append(raw)
        start = np.array([t in (0, 5)])
        command, wrapper_state = wrapper.predict(raw[None], wrapper_state, start)
        lqi_command, integral = lqi.predict(raw[None], integral, start)
        np.testing.assert_allclose(command, lqi_command, atol=1e-6)
        np.testing.assert_allclose(recorder.inputs[-1][0], np.asarray(obs), atol=1e-5)
        first = 0 if t < 5 else 5
        want = [raws[max(t - k, first)] for k in (1, 2, 3)]
        np.testing.assert_array_equal(np.asarray(obs)[19:], np.concatenate(want))
        obs, state, *_ = step(jax.random.key(t + 1), state, jnp.zeros(1), field)
        np.testing.assert_allclose(float(state.env.last_command), lqi_command[0, 0], atol=1e-5)
    with pytest.raises(ValueError, match="history"):
        residual_core(field, 0.3, history=-1)
