"""The gymnax 1.x environment: the functional core's episodes for the same keys and actions,
gymnax's auto-reset and time limit, and gymnax's own wrappers running on it unchanged."""

from __future__ import annotations

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from gymnax.wrappers import FlattenObservationWrapper, GymnaxToGymWrapper, LogWrapper

from hemp_env.envs import make_env_params
from hemp_env.envs.straight import core
from hemp_env.wrappers.gymnax_env import GymnaxParams, HempHarvesterGymnax


@pytest.fixture(scope="module")
def env():
    return HempHarvesterGymnax.from_scenario("typical")


def test_default_params_and_spaces(env):
    params = env.default_params
    assert isinstance(params, GymnaxParams) and params.max_steps_in_episode == 600
    assert env.num_actions == 1 and env.name == "HempHarvesterStraight-v2"
    assert env.action_space(params).shape == (1,)
    obs, _ = env.reset(jax.random.PRNGKey(0), params)
    space = env.observation_space(params)
    assert space.shape == obs.shape == (17,) and bool(space.contains(obs))
    wide = HempHarvesterGymnax(make_env_params("typical", include_x1=True))
    assert wide.observation_space(wide.default_params).shape == (18,)


def test_step_env_is_the_functional_core(env):
    """reset_env/step_env with the same keys and actions give the core's episode (to
    round-off: the action is (1,) here, a scalar there, so XLA fuses differently)."""
    params = env.default_params
    key = jax.random.PRNGKey(3)
    obs, state = env.reset_env(key, params)
    core_obs, core_state = core.reset(key, params.env)
    np.testing.assert_array_equal(obs, core_obs)
    step_env = jax.jit(env.step_env)
    actions = np.sin(np.arange(25) / 4.0)
    for t, action in enumerate(actions):
        key = jax.random.fold_in(key, t)
        obs, state, reward, terminated, info = step_env(key, state, jnp.asarray([action]),
                                                        params)
        core_obs, core_state, core_reward, core_term, _, core_info = core.step(
            key, core_state, jnp.asarray(action), params.env)
        np.testing.assert_allclose(obs, core_obs, rtol=1e-6, atol=1e-7)  # float32
        assert reward.dtype == np.float32
        assert float(reward) == pytest.approx(float(core_reward), rel=1e-6, abs=1e-7)
        assert bool(terminated) == bool(core_term)
        assert float(info["header_error"]) == pytest.approx(float(core_info["header_error"]),
                                                            rel=1e-10, abs=1e-14)
        assert int(state.time) == t + 1
    np.testing.assert_allclose(state.env_state.physics, core_state.physics, rtol=1e-10,
                               atol=1e-12)


def test_auto_reset_and_time_limit_as_gymnax_does(env):
    """`step` splits its key into a transition and a reset key; at max_steps_in_episode the
    step is truncated (not terminated), the returned observation and state are the reset's
    and `final_observation` is the last one of the finished episode."""
    params = env.default_params.replace(max_steps_in_episode=4)
    obs, state = env.reset(jax.random.PRNGKey(1), params)
    for t in range(4):
        key = jax.random.PRNGKey(100 + t)
        obs, state, reward, terminated, truncated, info = env.step(key, state,
                                                                   jnp.zeros(1), params)
        assert not bool(terminated)
        assert bool(truncated) == (t == 3)
    step_key, reset_key = jax.random.split(key)
    reset_obs, reset_state = env.reset_env(reset_key, params)
    # the same reset, compiled inside `step` there: equal to round-off
    np.testing.assert_allclose(obs, reset_obs, rtol=1e-6, atol=1e-7)
    assert int(state.time) == 0
    np.testing.assert_allclose(state.env_state.physics, reset_state.env_state.physics,
                               rtol=1e-10, atol=1e-15)
    assert not np.array_equal(info["final_observation"], obs)
    assert bool(info["truncated"]) and not bool(info["terminated"])


def test_termination_ends_the_episode(env):
    base = env.default_params
    tight = base.replace(env=base.env.replace(corridor_half_width=0.02))
    _, state = env.reset(jax.random.PRNGKey(5), tight)
    ended = []
    for t in range(30):
        _, state, _, terminated, truncated, info = env.step(jax.random.PRNGKey(t), state,
                                                            jnp.ones(1), tight)
        ended.append(bool(terminated))
        if terminated:
            assert int(info["termination"]) == core.TERMINATION_CAUSES.index("corridor")
            assert int(state.time) == 0
            break
    assert any(ended)


def test_gymnax_wrappers_and_purejaxrl_style_rollout(env):
    """LogWrapper over FlattenObservationWrapper, vmapped over 3 envs inside lax.scan (the
    PureJaxRL pattern): episodes of 5 steps are reported with their length and return."""
    wrapped = LogWrapper(FlattenObservationWrapper(env))
    params = env.default_params.replace(max_steps_in_episode=5)
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    obs, state = jax.vmap(wrapped.reset, in_axes=(0, None))(keys, params)

    def body(carry, key):
        state = carry
        step_keys = jax.random.split(key, 3)
        obs, state, reward, terminated, truncated, info = jax.vmap(
            wrapped.step, in_axes=(0, 0, 0, None))(step_keys, state, jnp.zeros((3, 1)), params)
        return state, (reward, info["returned_episode"], info["returned_episode_lengths"],
                       info["returned_episode_returns"])

    _, (reward, returned, lengths, returns) = jax.lax.scan(
        jax.jit(body), state, jax.random.split(jax.random.PRNGKey(9), 11))
    returned, lengths = np.asarray(returned), np.asarray(lengths)
    assert returned[:, 0].tolist() == [t in (4, 9) for t in range(11)]
    assert np.all(lengths[4:] == 5)
    np.testing.assert_allclose(returns[4], np.asarray(reward[:5]).sum(axis=0), rtol=1e-5)


def test_gymnasium_adapter_of_gymnax(env):
    gym_env = GymnaxToGymWrapper(env, env.default_params, seed=4)
    assert isinstance(gym_env.observation_space, gymnasium.spaces.Box)
    assert gym_env.action_space.shape == (1,)
    obs, _ = gym_env.reset(seed=4)
    obs, reward, terminated, truncated, info = gym_env.step(np.zeros(1, np.float32))
    assert np.shape(obs) == (17,) and np.isfinite(float(reward)) and not bool(truncated)
