"""Baselines: fixed and calibrated steering angle, Stanley, pure pursuit; batched rollouts."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import hemp_env  # noqa: F401  (registers the env)
from agents.control import baselines
from agents.evaluation.rollout import run_episodes
from hemp_env.envs.common.env_params import make_env_params
from hemp_env.envs.common.observation import OBS_INDEX

SEEDS = [910_000, 910_001, 910_002, 910_003]  # tuning/test seeds, not the evaluation ones


@pytest.fixture(scope="module")
def field():
    return make_env_params("typical")


@pytest.fixture(scope="module")
def calibrated(field):
    return baselines.calibrated_alpha(field)


def test_calibrated_alpha_holds_the_nominal_aggregate_straight(field, calibrated):
    trim = baselines.cached_trim(field.aggregate)
    # it balances the draft of the header offset to the right: the wheels steer right, by
    # 0.72 deg (measured)
    assert -math.radians(0.8) < calibrated < -math.radians(0.65)
    assert abs(calibrated - trim.alpha) < math.radians(0.05)
    nominal = baselines.nominal_params(field)
    batch = run_episodes(baselines.FixedAlpha(calibrated), nominal, SEEDS)  # all alike
    x1 = batch.x1[0]
    assert x1[-1] - x1[0] > 80.0
    for lateral in (batch.header_error[0], batch.lateral_offset[0]):
        assert abs(baselines.drift(x1, lateral)) < 0.03  # m per 50 m
    # the straight wheels drift by metres over the same distance (measured 12.1 m per 50 m):
    # the calibration matters
    assert abs(baselines.nominal_drift(field, 0.0)) > 10.0


def test_calibration_is_cached_and_checks_the_window(field, calibrated):
    assert baselines.calibrated_alpha(field) == calibrated
    with pytest.raises(ValueError, match="drift window"):
        baselines.drift(np.linspace(0.0, 10.0, 11), np.zeros(11))


def test_fixed_alpha_is_constant_and_checked():
    policy = baselines.FixedAlpha(math.radians(-3.0))
    actions, state = policy.predict(np.zeros((3, 17), np.float32))
    assert actions.shape == (3, 1) and actions.dtype == np.float32 and state is None
    np.testing.assert_allclose(actions, -0.1, rtol=1e-6)
    assert policy.predict(np.zeros(17))[0].shape == (1, 1)
    for bad in (math.radians(40.0), float("nan")):
        with pytest.raises(ValueError, match="fixed steering angle"):
            baselines.FixedAlpha(bad)
    with pytest.raises(ValueError, match="observations must have shape"):
        policy.predict(np.zeros((2, 3)))


def test_rollout_replays_the_gymnasium_episode_of_a_seed(field):
    policy = baselines.FixedAlpha(math.radians(2.0))
    batch = run_episodes(policy, field, SEEDS)
    env = gym.make("hemp_env:HempHarvesterStraight-v2", env_params=field)
    env.reset(seed=SEEDS[0])
    command = np.array([2.0 / 30.0], np.float32)
    for t in range(1, 40):
        _, _, terminated, _, info = env.step(command)
        assert not terminated
        assert info["header_error"] == pytest.approx(batch.header_error[0, t], abs=1e-6)
        assert info["x1"] == pytest.approx(batch.x1[0, t], abs=1e-6)
    env.close()


@pytest.mark.parametrize("cls", [baselines.Stanley, baselines.PurePursuit])
@pytest.mark.parametrize("target", ["tractor", "header"])
def test_path_trackers_keep_the_field_aggregate_on_the_row(field, cls, target):
    """Header RMS on these seeds, measured: Stanley 0.0415 m (tractor) and 0.0399 m (header),
    pure pursuit 0.0464 m and 0.0394 m."""
    policy = cls(field, target)
    batch = run_episodes(policy, field, SEEDS)
    assert not batch.terminated.any()
    steps = batch.valid.copy()
    steps[:, 0] = False
    assert np.sqrt(np.mean(batch.header_error[steps] ** 2)) < (0.052 if target == "tractor"
                                                               else 0.045)


@pytest.mark.parametrize("cls", [baselines.Stanley, baselines.PurePursuit])
def test_path_trackers_steer_towards_the_line(field, cls):
    trim = baselines.cached_trim(field.aggregate)
    obs = np.zeros((2, 17))
    obs[:, OBS_INDEX["beta1"]] = trim.beta[0]
    obs[:, OBS_INDEX["speed"]] = 1.5
    obs[0, OBS_INDEX["y1"]] = 0.3  # left of the line: steer right
    obs[1, OBS_INDEX["y1"]] = -0.3
    actions, _ = cls(field, "tractor").predict(obs)
    assert actions[0, 0] < trim.alpha / field.aggregate.max_steering_angle < actions[1, 0]
    on_line = obs[:1].copy()
    on_line[0, OBS_INDEX["y1"]] = 0.0
    if cls is baselines.Stanley:  # front-axle offset zero at the trim heading: trim angle
        on_line[0, OBS_INDEX["y1"]] = -float(field.aggregate.a[0]) * math.sin(trim.beta[0])
    else:
        rear = float(field.aggregate.tractor_wheelbase - field.aggregate.a[0])
        on_line[0, OBS_INDEX["y1"]] = rear * math.sin(trim.beta[0])
    action, _ = cls(field, "tractor").predict(on_line)
    assert action[0, 0] == pytest.approx(trim.alpha / float(field.aggregate.max_steering_angle),
                                         abs=1e-5)


def test_integral_state_is_per_env_and_reset_at_episode_start(field):
    policy = baselines.Stanley(field, "header", k_integral=0.05)
    obs = np.zeros((2, 17))
    obs[:, OBS_INDEX["speed"]] = 1.5
    obs[:, OBS_INDEX["header_error"]] = [0.2, -0.2]
    _, state = policy.predict(obs, None, np.array([True, True]))
    np.testing.assert_allclose(state, [0.02, -0.02])
    _, state = policy.predict(obs, state, np.array([False, True]))
    np.testing.assert_allclose(state, [0.04, -0.02])


def test_bad_baseline_arguments_raise(field):
    with pytest.raises(ValueError, match="unknown target"):
        baselines.Stanley(field, "trailer")
    with pytest.raises(ValueError, match="k_cross"):
        baselines.Stanley(field, k_cross=0.0)
    with pytest.raises(ValueError, match="lookahead_min"):
        baselines.PurePursuit(field, lookahead_min=-1.0)
