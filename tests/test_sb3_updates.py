"""SB3 runs say what they will do: one that would make no gradient step is refused with one
line, and PPO's rounding of the step count to whole rollouts is computed (and printed)."""

from __future__ import annotations

import pytest

from agents.common.hyperparams import load_hyperparams
from agents.sb3.algorithms import algorithm_kwargs, check_updates, rollout_steps
from hemp_env import ENV_ID


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_an_off_policy_run_shorter_than_learning_starts_is_refused(algo):
    kwargs = algorithm_kwargs(algo, load_hyperparams(algo, ENV_ID))
    starts = kwargs["learning_starts"]
    with pytest.raises(ValueError, match=f"makes no update: its learning_starts is {starts}"):
        check_updates(algo, starts, kwargs)
    check_updates(algo, starts + 1, kwargs)
    with pytest.raises(ValueError, match="learning_starts is 100"):  # SB3's own default
        check_updates(algo, 50, {})
    check_updates("ppo", 1, {})  # PPO updates after every rollout


def test_ppo_rounds_up_to_whole_rollouts():
    kwargs = {"n_steps": 256}
    assert rollout_steps("ppo", 2048, 32, kwargs) == 8192
    assert rollout_steps("ppo", 8192, 32, kwargs) == 8192
    assert rollout_steps("ppo", 8193, 32, kwargs) == 16384
    assert rollout_steps("sac", 1001, 8, {}) == 1008


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_a_residual_model_starts_with_a_zero_correction(algo):
    """`zero_last_layer` makes the deterministic action 0 everywhere (an SB3 residual starts as
    LQI); the critics are untouched."""
    import gymnasium as gym
    import numpy as np

    from agents.sb3.algorithms import algorithm_class, zero_last_layer

    env = gym.make("Pendulum-v1")
    model = algorithm_class(algo)("MlpPolicy", env, seed=0, device="cpu")
    zero_last_layer(model)
    obs = np.stack([env.observation_space.sample() for _ in range(16)])
    action, _ = model.predict(obs, deterministic=True)
    np.testing.assert_array_equal(action, 0.0)
