"""Residual steering on LQI (`agents.control.lqi_residual`): the JAX law equals the `lqi` baseline,
a zero correction is LQI, and the policy wrapper keeps LQI's integral."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hemp_env
from agents.control.lqi_residual import LQILaw, ResidualPolicy, base_lqi, residual_core
from agents.training.settings import TrainArgs
from hemp_env.envs.common.env_params import make_env_params
from hemp_env.envs.straight import core


@pytest.fixture(scope="module")
def field():
    return make_env_params("typical")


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


def test_residual_needs_a_valid_scale(field):
    TrainArgs(algo="ppo", residual_scale=0.3).validate()  # SB3 learns residuals too
    with pytest.raises(ValueError, match="residual-scale"):
        TrainArgs(backend="jax", residual_scale=3.0).validate()
    with pytest.raises(ValueError, match="residual scale"):
        residual_core(field, 0.0)
    assert core.STRAIGHT_CORE.name in residual_core(field, 0.5).name


def test_zero_correction_is_lqi_on_a_curved_row():
    """On HempHarvesterCurved-v2 the residual core's JAX LQI (about the row's steady turn, from the
    preview) applies the numpy `lqi` baseline's commands, step for step on a 40 m arc."""
    from hemp_env.envs.curved.params import make_row_env_params

    params = make_row_env_params("arc:40", "typical")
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


@pytest.mark.parametrize("faults", [False, True])
def test_the_gymnasium_wrapper_plays_the_cores_episodes(faults):
    """`LQIResidual` on one `gym.make` env (numpy LQI, dead reckoning through GNSS faults) and
    the jitted residual core in SB3's batched VecEnv give the same observations and rewards
    for the same seed and corrections; a zero correction applies LQI's command."""
    import gymnasium as gym

    from agents.control.lqi_residual import LQIResidual, jitted_core
    from hemp_env.wrappers.sb3_vec import HempHarvesterSB3VecEnv

    options = {"gnss_faults": True, "observe_fix_quality": True} if faults else {}
    env = LQIResidual(gym.make(hemp_env.ENV_ID, max_steps=120, **options), 0.3)
    params = env.unwrapped.params
    venv = HempHarvesterSB3VecEnv(num_envs=1, env_params=params, seed=5,
                                  kind=jitted_core(residual_core(params, 0.3)))
    assert env.observation_space == venv.observation_space
    mine, _ = env.reset(seed=5)
    theirs = venv.reset()
    rng = np.random.default_rng(0)
    for t in range(120):
        np.testing.assert_allclose(mine, theirs[0], atol=2e-5)
        action = rng.uniform(-1.0, 1.0, 1).astype(np.float32) * (t % 2)
        mine, reward, terminated, truncated, info = env.step(action)
        theirs, rewards, dones, _ = venv.step(action[None])
        assert reward == pytest.approx(float(rewards[0]), abs=1e-5)
        if t % 2 == 0:
            assert info["command"] == pytest.approx(info["lqi_command"])
        assert not terminated and truncated == (t == 119) == bool(dones[0])
    with pytest.raises(ValueError, match="residual scale"):
        LQIResidual(gym.make(hemp_env.ENV_ID), 0.0)
