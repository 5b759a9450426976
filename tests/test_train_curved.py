"""Training on curved rows (`train.py --env-id HempHarvesterCurved-v2`): the run folder stores the
rows it trained on, evaluation finds the run's env, and curved-row params survive the JSON round
trip."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_field_env import FIELD
from training_runs import TrainRunner

from agents.common import runs
from agents.common.episodes import HELD_OUT_ROW_SEED
from agents.common.tasks import held_out, task_params
from agents.evaluation.policies import load_trained_policy
from hemp_env.envs.curved.params import RowEnvParams, make_row_env_params


def test_row_params_survive_the_run_folder_json():
    params = make_row_env_params("random", "hard", row_seed=3, pool_size=4)
    again = runs.env_params_from_dict(json.loads(json.dumps(runs.env_params_to_dict(params))))
    assert isinstance(again, RowEnvParams) and again.source == ("random", 3, 4)
    np.testing.assert_array_equal(np.asarray(again.rows.xy), np.asarray(params.rows.xy))
    evaluated = held_out(params)
    assert evaluated.source[1] == HELD_OUT_ROW_SEED
    assert not np.allclose(np.asarray(evaluated.rows.xy), np.asarray(params.rows.xy))
    with pytest.raises(ValueError, match="cannot be stored"):
        runs.env_params_to_dict(make_row_env_params([[0.0, 0.0], [30.0, 1.0]]))


@pytest.mark.slow
def test_jax_training_on_an_arc(tmp_path):
    run = tmp_path / "curved"
    result = TrainRunner().train(
        "--backend", "jax", "--algo", "ppo", "--env-id", "HempHarvesterCurved-v2",
        "--row", "arc:60",
        "--total-timesteps", "4096", "--n-envs", "8", "--eval-freq", "0",
        "--checkpoint-freq", "0", "--final-eval-episodes", "1", "--baselines", "lqi",
        "--no-animate", "--no-progress-bar", "--run-dir", str(run))
    assert result.returncode == 0, result.stderr
    config = runs.read_config(run)
    assert config["env"]["env_id"] == "HempHarvesterCurved-v2"
    assert config["env"]["observation"][-1] == "curvature_20m"
    params = runs.load_env_params(run)
    assert params.source == ("arc:60", 0, 256) and set(config["final_eval"]) == {"ppo_jax",
                                                                                "lqi"}
    policy = load_trained_policy(run, task_params(
        "HempHarvesterCurved-v2", "typical", "s_curve"))
    assert policy.predict(np.zeros((3, 24), np.float32))[0].shape == (3, 1)
    with pytest.raises(ValueError, match="HempHarvesterCurved-v2"):
        load_trained_policy(run, task_params("HempHarvesterStraight-v2"))


@pytest.mark.slow
def test_apg_training_on_a_field(tmp_path):
    """`train.py --env-id HempHarvesterField-v2 --field FILE`: the run stores the field and
    the passes, its env params come back with the same plan, the final comparison reports the
    field metrics, and the agent plays the field task (and no other)."""
    field = tmp_path / "small.csv"
    field.write_text("x,y\n" + "".join(f"{x:g},{y:g}\n" for x, y in FIELD))
    run = tmp_path / "field"
    result = TrainRunner().train(
        "--algo", "apg", "--env-id", "HempHarvesterField-v2", "--field", str(field),
        "--passes", "1", "--episode-steps", "300", "--hyperparams", "n_envs=2", "n_updates=1",
        "--eval-episodes", "1", "--final-eval-episodes", "1", "--baselines", "lqi",
        "--no-animate", "--no-progress-bar", "--run-dir", str(run))
    assert result.returncode == 0, result.stderr[-2000:]
    config = runs.read_config(run)
    assert config["env"]["env_id"] == "HempHarvesterField-v2"
    assert config["env"]["observation"][-2:] == ["phase", "phase_distance"]
    assert config["args"]["field"] == str(field) and config["args"]["passes"] == 1
    params = runs.load_env_params(run)
    trained = task_params("HempHarvesterField-v2", "typical", field=str(field), passes=1,
                          max_steps=300)
    np.testing.assert_allclose(np.asarray(params.field.header_start),
                               np.asarray(trained.field.header_start), atol=1e-4)
    assert params.field.passes == 1 and int(params.env.max_steps) == 300
    assert "missed" in (run / "report" / "report.md").read_text()
    policy = load_trained_policy(run, trained)
    obs = np.zeros((3, len(config["env"]["observation"])), np.float32)
    assert policy.predict(obs)[0].shape == (3, 1)
    with pytest.raises(ValueError, match="HempHarvesterField-v2"):
        load_trained_policy(run, task_params("HempHarvesterCurved-v2", "typical", "s_curve"))
