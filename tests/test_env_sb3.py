"""SB3 VecEnv adapter over the jitted batched core."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor

from hemp_env.wrappers.sb3_vec import HempHarvesterSB3VecEnv

N_ENVS = 4  # as in test_env_gym: the jitted batched step is compiled once for both
SHORT = 4

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def venv():
    environment = HempHarvesterSB3VecEnv(num_envs=N_ENVS, max_episode_steps=SHORT, seed=3)
    yield environment
    environment.close()


def test_infos_follow_sb3_conventions(venv):
    obs = venv.reset()
    assert obs.shape == (N_ENVS, 17) and obs.dtype == np.float32
    for step in range(SHORT):
        venv.step_async(np.zeros((N_ENVS, 1), np.float32))
        obs, rewards, dones, infos = venv.step_wait()
        assert rewards.shape == (N_ENVS,) and dones.dtype == np.bool_
        assert len(infos) == N_ENVS and all("TimeLimit.truncated" in i for i in infos)
        if step < SHORT - 1:
            assert not dones.any() and not any("terminal_observation" in i for i in infos)
    assert dones.all()
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        assert info["terminal_observation"].shape == (17,)
        assert not np.allclose(info["terminal_observation"], obs[i])
        assert info["termination"] == "none" and info["x1"] > 0.3
    assert venv.get_attr("render_mode") == [None] * N_ENVS
    assert venv.env_is_wrapped(VecMonitor) == [False] * N_ENVS


def test_seed_makes_resets_reproducible(venv):
    venv.seed(7)
    first = venv.reset()
    venv.seed(7)
    np.testing.assert_array_equal(venv.reset(), first)
    venv.seed(8)
    assert not np.allclose(venv.reset(), first)


def test_ppo_runs_a_few_updates(venv):
    monitored = VecMonitor(venv)
    model = PPO("MlpPolicy", monitored, n_steps=8, batch_size=16, n_epochs=2, seed=0,
                device="cpu")
    before = [p.detach().clone() for p in model.policy.parameters()]
    model.learn(total_timesteps=3 * 8 * N_ENVS)
    assert model.num_timesteps >= 3 * 8 * N_ENVS
    changed = any(not torch.equal(a, b) for a, b in zip(before, model.policy.parameters(),
                                                         strict=True))
    assert changed
    assert len(model.ep_info_buffer) > 0  # episodes of SHORT steps finished and were logged
