"""Gymnasium front ends: registration, checkers, seeding, bad input, vector env agreement."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import hemp_env
from hemp_env.wrappers.gym_env import HempHarvesterEnv
from hemp_env.wrappers.vector import HempHarvesterVectorEnv

ENV_ID = "hemp_env:HempHarvesterStraight-v2"
N_ENVS = 4
SHORT = 4  # episode length (steps) for the autoreset tests


@pytest.fixture(scope="module")
def env():
    environment = gym.make(ENV_ID)
    yield environment
    environment.close()


def _rollout(environment, seed: int, actions) -> list[np.ndarray]:
    obs, _ = environment.reset(seed=seed)
    out = [obs]
    for a in actions:
        obs, *_ = environment.step(np.array([a], np.float32))
        out.append(obs)
    return out


def test_registered_on_import(env):
    assert hemp_env.ENV_ID in gym.registry
    assert gym.spec(hemp_env.ENV_ID).max_episode_steps is None  # the env's own length rules
    assert env.spec.max_episode_steps == 600
    assert isinstance(env.unwrapped, HempHarvesterEnv)
    assert env.unwrapped.scenario == "typical"
    assert env.observation_space.shape == (17,) and env.observation_space.dtype == np.float32
    assert env.action_space.shape == (1,) and env.action_space.dtype == np.float32
    assert np.all(np.isfinite(env.observation_space.low))
    assert env.metadata["render_fps"] == 10


def test_checkers_give_zero_warnings(env):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gym_check_env(env.unwrapped)
        sb3_check_env(env.unwrapped, warn=True)
        # the passive checker of gym.make and the wrappers: one short episode piece
        obs, info = env.reset(seed=0)
        for _ in range(3):
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert isinstance(reward, float) and isinstance(terminated, bool)
    assert obs.dtype == np.float32 and obs in env.observation_space
    assert info["termination"] == "none" and set(info["reward_terms"]) >= {"header", "steering"}


def test_seeding_reproducible(env):
    actions = [0.3, -0.2, 0.5]
    first = _rollout(env, 42, actions)
    second = _rollout(env, 42, actions)
    other = _rollout(env, 43, actions)
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.allclose(first[0], other[0])


def test_np_random_is_honoured(env):
    other = gym.make(ENV_ID)
    env.unwrapped.np_random = np.random.default_rng(5)
    other.unwrapped.np_random = np.random.default_rng(5)
    env.reset()
    other.reset()
    obs_a, _ = env.reset()
    obs_b, _ = other.reset()
    np.testing.assert_array_equal(obs_a, obs_b)
    other.close()


def test_bad_input(env):
    env.reset(seed=0)
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.nan], np.float32))
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.inf], np.float32))
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(2, np.float32))
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"start": 1})
    with pytest.raises(ValueError, match="valid scenarios"):
        gym.make(ENV_ID, scenario="swamp")
    with pytest.raises(ValueError, match="render_mode"):
        HempHarvesterEnv(render_mode="ascii")
    with pytest.raises(gym.error.ResetNeeded):
        HempHarvesterEnv().step(np.zeros(1, np.float32))
    # out-of-range actions are clipped, not refused
    env.reset(seed=9)
    big = env.step(np.array([4.0], np.float32))
    env.reset(seed=9)
    one = env.step(np.array([1.0], np.float32))
    np.testing.assert_array_equal(big[0], one[0])


def test_episode_semantics_drift_and_feedback():
    """Without steering the header drag pulls the aggregate out of the corridor; a simple
    feedback on header error and heading keeps it on the strip for the whole 60 s."""
    from hemp_env.envs.common.observation import OBS_INDEX

    environment = gym.make(ENV_ID, scenario="nominal")
    environment.reset(seed=0)
    steps, terminated, truncated = 0, False, False
    while not (terminated or truncated):
        _, _, terminated, truncated, info = environment.step(np.zeros(1, np.float32))
        steps += 1
    assert terminated and info["termination"] == "corridor" and steps < 600
    obs, _ = environment.reset(seed=0)
    rewards, errors = [], []
    for _ in range(600):
        command = -(obs[OBS_INDEX["header_error"]] + 3.0 * obs[OBS_INDEX["beta1"]]
                    + 0.5 * obs[OBS_INDEX["beta1_rate"]])
        obs, reward, terminated, truncated, info = environment.step(
            np.array([np.clip(command, -1.0, 1.0)], np.float32))
        rewards.append(reward)
        errors.append(info["header_error"])
        if terminated or truncated:
            break
    assert truncated and not terminated and len(rewards) == 600
    assert np.mean(rewards) > 0.9 and np.max(np.abs(errors[100:])) < 0.05
    # issue 4 reports the traction energy per metre of row: about 10 kJ/m here
    assert 2.0 < info["traction_energy"] / info["x1"] / 1000.0 < 30.0
    environment.close()


@pytest.mark.slow  # compiles the RK4 step with many substeps (core tests cover non_finite)
def test_absurdly_stiff_tyres_are_substepped_or_refused():
    """Absurdly stiff tyres (1e6 cornering coefficient): an explicit RK4 step of 0.1 s, beyond
    the derived stable step, is refused with one clear line; left to itself the env substeps
    below it and the run stays finite (no overflow, no non-finite termination)."""
    stiff = {"cornering_coeff": (1e6,) * 5, "lateral_friction": 1e4}
    with pytest.raises(ValueError, match="unstable for this model"):
        gym.make(ENV_ID, scenario="nominal", integrator="rk4", sim_dt=0.1, aggregate=stiff)
    environment = gym.make(ENV_ID, scenario="nominal", integrator="rk4", aggregate=stiff)
    assert environment.unwrapped.params.n_substeps > 100
    environment.reset(seed=0)
    for _ in range(20):
        obs, reward, terminated, truncated, info = environment.step(np.array([0.5], np.float32))
        assert np.all(np.isfinite(obs)) and obs in environment.observation_space
        assert info["termination"] != "non_finite"
        if terminated or truncated:
            break
    environment.close()


def test_include_x1_observation():
    environment = gym.make(ENV_ID, scenario="nominal", include_x1=True)
    obs, info = environment.reset(seed=0)
    assert obs.shape == (18,) == environment.observation_space.shape
    assert obs[17] == info["x1"] == 0.0
    obs, _, _, _, info = environment.step(np.zeros(1, np.float32))
    assert obs[17] == pytest.approx(info["x1"]) and info["x1"] > 0.1  # exact without noise
    environment.close()


def test_make_vec_same_step_autoreset():
    venv = gym.make_vec(ENV_ID, num_envs=N_ENVS, vectorization_mode="vector_entry_point",
                        max_episode_steps=SHORT)
    assert isinstance(venv, HempHarvesterVectorEnv)
    assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
    obs, _ = venv.reset(seed=1)
    assert obs.shape == (N_ENVS, 17) and obs.dtype == np.float32
    assert obs in venv.observation_space
    for step in range(SHORT):
        obs, reward, terminated, truncated, infos = venv.step(venv.action_space.sample())
        assert reward.shape == (N_ENVS,) and terminated.dtype == np.bool_
        assert infos["x1"].shape == (N_ENVS,)
        if step < SHORT - 1:
            assert "final_obs" not in infos
    assert np.all(truncated) and not np.any(terminated)
    assert np.all(infos["_final_obs"])
    assert infos["final_obs"].shape == (N_ENVS, 17)
    assert np.all(infos["final_info"]["x1"] > 0.3)  # the finished episodes travelled
    assert not np.allclose(obs, infos["final_obs"])  # a fresh random reset, not a cached one
    with pytest.raises(ValueError, match="NaN"):
        venv.step(np.full((N_ENVS, 1), np.nan, np.float32))
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((N_ENVS + 1, 1), np.float32))
    venv.close()


def test_single_and_vector_envs_agree():
    """Env i of the vector env seeded s is the single env seeded s + i, across an autoreset."""
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(SHORT + 2, N_ENVS)).astype(np.float32)
    venv = gym.make_vec(ENV_ID, num_envs=N_ENVS, vectorization_mode="vector_entry_point",
                        max_episode_steps=SHORT)
    vec_obs = [venv.reset(seed=10)[0]]
    for a in actions:
        vec_obs.append(venv.step(a[:, None])[0])
    venv.close()
    single = gym.make(ENV_ID, max_episode_steps=SHORT)  # TimeLimit ends its episodes
    for i in range(N_ENVS):
        obs, _ = single.reset(seed=10 + i)
        np.testing.assert_allclose(obs, vec_obs[0][i], atol=1e-5)
        for t, a in enumerate(actions):
            obs, _, terminated, truncated, _ = single.step(a[i:i + 1])
            assert truncated == (t == SHORT - 1)
            if terminated or truncated:
                obs, _ = single.reset()  # the next episode, as the vector env autoresets
            np.testing.assert_allclose(obs, vec_obs[t + 1][i], atol=1e-5)
    single.close()


FLOAT32_CHECK = """
import warnings
warnings.simplefilter("error")
import gymnasium as gym, jax, numpy as np
from gymnasium.utils.env_checker import check_env
import hemp_env
assert not jax.config.jax_enable_x64
env = gym.make("hemp_env:HempHarvesterStraight-v2")
check_env(env.unwrapped)
obs, _ = env.reset(seed=0)
for _ in range(5):
    obs, reward, terminated, truncated, info = env.step(np.array([0.1], np.float32))
assert obs.dtype == np.float32 and all(c.dtype == np.float32 for c in env.unwrapped._state_flat)
print("ok", info["x1"])
"""


def test_default_float32_mode_in_a_fresh_process():
    """The tests run in float64; users get JAX's default float32: check that path too."""
    result = subprocess.run([sys.executable, "-c", FLOAT32_CHECK], capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.startswith("ok")
