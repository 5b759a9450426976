"""The gradient-tuned LQI (`agents.tuning.lqi`, `agents.control.lqi_tuned`): its rollout is
the evaluation's, tuning lowers its objective on the training and the validation episodes, and
the `lqi_tuned` baseline plays the shipped factors of the right task."""

from __future__ import annotations

import json

import numpy as np
import pytest

from agents.common.episodes import VALIDATION_SEED
from agents.control.fix_aware import FixAwarePolicy
from agents.control.lqi_tuned import GAIN_TASKS, TUNED_GAINS, gain_task, load_tuned, tuned_lqi
from agents.control.lqr import LQI_WEIGHT, LQRPolicy
from agents.evaluation.rollout import run_episodes
from agents.tuning.lqi import LQITuner, LQITuningConfig
from hemp_env.envs.common.env_params import make_env_params
from hemp_env.envs.curved.params import make_row_env_params

HORIZON = 40
"""Control steps per tuning episode in these tests (4 s)."""


@pytest.fixture(scope="module")
def field():
    return make_env_params("typical")


@pytest.fixture(scope="module")
def tuner(field):
    config = LQITuningConfig(n_envs=4, n_updates=4, learning_rate=0.05, steering_weight=0.01,
                             eval_every=1)
    return LQITuner(field, config, range(4), range(VALIDATION_SEED, VALIDATION_SEED + 4),
                    horizon=HORIZON)


def test_tuning_rollout_is_the_evaluated_lqi(field, tuner):
    """Factors 1: the JAX rollout's header MSE and steering-rate mean square are those of
    `LQRPolicy` played by the evaluation's rollout on the same episodes."""
    scores = tuner.scores(np.zeros(14))["training"]
    batch = run_episodes(LQRPolicy(field, integral_weight=LQI_WEIGHT), field, range(4))
    steps = slice(1, HORIZON + 1)
    header_ms = np.mean(batch.header_error[:, steps] ** 2)
    rate = np.diff(batch.steering_angle[:, :HORIZON + 1], axis=1)[:, 1:] / 0.1
    assert not batch.terminated.any()
    assert scores["header_rms"] == pytest.approx(np.sqrt(header_ms), rel=1e-6)
    assert scores["rate_rms"] == pytest.approx(np.sqrt(np.mean(np.mean(rate**2, axis=1))),
                                               rel=1e-6)


def test_tuning_rollout_through_faults_is_the_fix_aware_lqi():
    """Through frequent GNSS faults (a float or an outage within the 4 s of each episode) the
    tuning's rollout steers on dead reckoning: its scores are those of the fix-aware `lqi`
    baseline (`FixAwarePolicy`) in the evaluation's rollout, and differ from the law's on the
    raw readings."""
    faults = make_env_params("typical", gnss_faults={"float_rate": 1.0, "outage_rate": 1.0},
                             observe_fix_quality=True)
    config = LQITuningConfig(n_envs=4, n_updates=1, eval_every=1)
    tuner = LQITuner(faults, config, range(4), range(VALIDATION_SEED, VALIDATION_SEED + 1),
                     horizon=HORIZON)
    scores = tuner.scores(np.zeros(14))["training"]
    law = LQRPolicy(faults, integral_weight=LQI_WEIGHT)
    steps = slice(1, HORIZON + 1)
    for policy, equal in ((FixAwarePolicy(law, faults), True), (law, False)):
        batch = run_episodes(policy, faults, range(4))
        header_rms = np.sqrt(np.mean(batch.header_error[:, steps] ** 2))
        assert bool(scores["header_rms"] == pytest.approx(header_rms, rel=1e-6)) is equal


# slow: an optimisation run; the default run checks the tuning's rollout is the evaluated LQI
@pytest.mark.slow
def test_tuning_lowers_the_objective_on_training_and_validation(tuner):
    result = tuner.run(seed=0)
    for split in ("training", "validation"):
        assert result["tuned"][split]["objective"] < result["lqi"][split]["objective"]
        assert result["tuned"][split]["terminated"] == 0
    factors = np.asarray(result["gain_factors"])
    assert factors.shape == (14,) and np.all(factors > 0) and np.any(factors != 1.0)


def test_tuned_baseline_plays_the_shipped_factors_of_its_task(field, tmp_path):
    tasks = load_tuned()
    assert set(tasks) == set(GAIN_TASKS)
    assert gain_task(field) == "straight_field"
    assert gain_task(make_env_params("hard")) == "straight_hard"
    curved = make_row_env_params("arc:40", "typical")
    assert gain_task(curved) == "curved"
    lqi = LQRPolicy(field, integral_weight=LQI_WEIGHT)
    policy = tuned_lqi(field)
    factors = np.asarray(tasks["straight_field"]["gain_factors"])
    np.testing.assert_allclose(policy.K, lqi.K * factors, rtol=1e-12)
    assert policy.integral_limit == pytest.approx(1.0 / abs(policy.K[-1]))
    assert tuned_lqi(curved).preview is not None
    # factors 1 are LQI itself; malformed files and factors are refused
    path = tmp_path / "gains.json"
    path.write_text(json.dumps({"tasks": {"straight_field": {"gain_factors": [1.0] * 14}}}))
    obs = np.zeros((3, 17))
    obs[:, 13], obs[:, 16] = 1.54, [0.1, -0.05, 0.0]
    np.testing.assert_allclose(tuned_lqi(field, path).predict(obs)[0], lqi.predict(obs)[0])
    with pytest.raises(ValueError, match="no tuned LQI gains for task 'curved'"):
        tuned_lqi(curved, path)
    with pytest.raises(ValueError, match="gain_factors must be 14"):
        LQRPolicy(field, integral_weight=LQI_WEIGHT, gain_factors=[1.0, 2.0])
    with pytest.raises(ValueError, match="no tuned LQI gains at"):
        tuned_lqi(field, tmp_path / "none.json")
    assert TUNED_GAINS.is_file()
