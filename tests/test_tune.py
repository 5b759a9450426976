"""Hyperparameter tuning (`agents.tune`): the search space, the objective, the stored study,
and (slow) two worker processes sharing one study."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import optuna
import pytest

from agents import tune
from agents.common.hyperparams import apply_override, load_hyperparams
from agents.common.tasks import ENV_IDS
from agents.jaxrl.config import PPOConfig


def test_every_sampled_trial_is_a_valid_ppo_config():
    """Random trials of the search space give hyperparameters the JAX backend accepts (batch
    sizes divide the rollout) and a reward scale when asked."""
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    for _ in range(25):
        trial = study.ask()
        overrides, scale = tune.sample_ppo(trial, 32, tune_reward=True)
        hyperparams = load_hyperparams("ppo", ENV_IDS[0])
        for text in overrides:
            apply_override(hyperparams, text)
        config = PPOConfig.from_hyperparams(hyperparams)
        assert (config.n_envs * config.n_steps) % config.batch_size == 0
        assert scale in (0.02, 0.03, 0.05, 0.1)
        study.tell(trial, 1.0)


def test_objective_and_results(tmp_path):
    assert tune.objective_value(np.array([0.02, 0.04]), np.array([False, False])) == \
        pytest.approx(0.03)
    assert tune.objective_value(np.array([0.02, 0.04]), np.array([True, False])) > 0.5
    study = tune.open_study(str(tmp_path / "journal.log"), "s", seed=0)
    for value in (0.5, 0.2, 0.3):
        trial = study.ask()
        trial.suggest_float("x", 0, 1)
        trial.set_user_attr("overrides", [f"ent_coef={value}"])
        study.tell(trial, value)
    tune.write_results(study, tmp_path / "run")
    best = json.loads((tmp_path / "run" / "best.json").read_text())
    assert best["number"] == 1 and best["hyperparams"] == ["ent_coef=0.2"]
    assert len((tmp_path / "run" / "trials.csv").read_text().splitlines()) == 4
    assert tune.main(["--trials", "0"]) == 2


@pytest.mark.slow
def test_two_workers_share_one_study(tmp_path):
    """Two processes on one journal file, two tiny trials each: the study holds exactly four
    finished trials, numbered 0-3, none lost or run twice."""
    journal = tmp_path / "study.log"
    command = [sys.executable, "-m", "agents.tune", "--trials", "2", "--steps", "512",
               "--n-envs", "4", "--evals", "1", "--episodes", "1", "--storage", str(journal),
               "--study", "shared"]
    env = {**os.environ, "JAX_ENABLE_X64": "0"}
    workers = [subprocess.Popen([*command, "--sampler-seed", str(k), "--run-dir",
                                 str(tmp_path / f"worker{k}")], env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
               for k in range(2)]
    for worker in workers:
        output, _ = worker.communicate(timeout=600)
        assert worker.returncode == 0, output
    study = optuna.load_study(study_name="shared", storage=optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(journal))))
    trials = study.get_trials()
    assert sorted(t.number for t in trials) == [0, 1, 2, 3]
    assert all(t.state.is_finished() for t in trials)
    assert len({json.dumps(t.params, sort_keys=True) for t in trials}) == 4
