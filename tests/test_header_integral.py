"""The header-error integral in the observation (`observe_header_integral=True`): what a
memory-less learner needs to reject a constant disturbance; its layout on every task, and the
adapter that plays a policy trained with it on an env without it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hemp_env
from agents.common import runs
from agents.evaluation.policies import WithHeaderIntegral
from hemp_env.envs.common.observation import HEADER_INTEGRAL_BOUND, HEADER_INTEGRAL_NAME, OBS_INDEX


@pytest.mark.parametrize("env_id, options, after", [
    (hemp_env.ENV_ID, {}, 0),
    (hemp_env.ROW_ENV_ID, {"row": "arc:60", "gnss_faults": True, "observe_fix_quality": True}, 1),
    pytest.param(hemp_env.FIELD_ENV_ID, {}, 2, marks=pytest.mark.slow),  # the same observation
])
def test_the_integral_sums_the_observed_header_error(env_id, options, after):
    """The element is ctrl_dt x the sum of the observed header errors since the reset, before
    the fix quality and the field's phase elements; the layout names it and the Box bounds it;
    without the option the observation is the same less that element."""
    env = gym.make(env_id, observe_header_integral=True, max_steps=200, **options)
    plain = gym.make(env_id, max_steps=200, **options)
    params = env.unwrapped.params
    layout = runs.observation_layout(params)
    index = len(layout) - 1 - after
    assert layout[index] == HEADER_INTEGRAL_NAME
    assert env.observation_space.shape[0] == plain.observation_space.shape[0] + 1
    assert env.observation_space.high[index] == HEADER_INTEGRAL_BOUND
    obs, _ = env.reset(seed=3)
    other, _ = plain.reset(seed=3)
    total = 0.0
    for t in range(200):
        total = np.clip(total + 0.1 * float(obs[OBS_INDEX["header_error"]]),
                        -HEADER_INTEGRAL_BOUND, HEADER_INTEGRAL_BOUND)
        assert obs[index] == pytest.approx(total, abs=1e-5)
        np.testing.assert_array_equal(np.delete(obs, index), other)
        action = np.array([0.3 * np.sin(0.05 * t)], np.float32)
        obs, _, terminated, truncated, _ = env.step(action)
        other = plain.step(action)[0]
        if terminated or truncated:
            break
    assert t > 50


class _Echo:
    """A policy whose action is its observation's `index`-th element (and counts its calls)."""

    def __init__(self, index: int) -> None:
        self.index = index

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return obs[:, self.index:self.index + 1], state


def test_a_policy_trained_with_the_integral_plays_on_an_env_without_it():
    """`WithHeaderIntegral` computes the integral from the observations as the env does and
    restarts it where an episode starts."""
    with_integral = gym.make(hemp_env.ENV_ID, observe_header_integral=True, gnss_faults=True,
                             observe_fix_quality=True)
    without = gym.make(hemp_env.ENV_ID, gnss_faults=True, observe_fix_quality=True)
    index = runs.observation_layout(with_integral.unwrapped.params).index(HEADER_INTEGRAL_NAME)
    adapter = WithHeaderIntegral(_Echo(index), without.unwrapped.params)
    mine, _ = with_integral.reset(seed=8)
    theirs, _ = without.reset(seed=8)
    state, start = None, np.ones(1, bool)
    for _ in range(100):
        action, state = adapter.predict(theirs[None], state, start)
        assert action[0, 0] == pytest.approx(mine[index], abs=1e-5)
        start = np.zeros(1, bool)
        mine = with_integral.step(np.zeros(1, np.float32))[0]
        theirs = without.step(np.zeros(1, np.float32))[0]
    action, _ = adapter.predict(theirs[None], state, np.ones(1, bool))
    assert action[0, 0] == pytest.approx(0.1 * theirs[OBS_INDEX["header_error"]], abs=1e-6)
