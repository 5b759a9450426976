"""Results that reproduce: the same seed and settings give the same trained policy, and a run
stopped (Ctrl-C's request, honoured between updates) and resumed from its checkpoint ends at
the policy of the uninterrupted run.

JAX backends (PPO and APG): both hold exactly on one machine (the checkpoint is the whole
training state: parameters, optimiser, normaliser, env states and keys). SB3: the same seed
gives the same policy (torch on the CPU with one thread); a resumed SB3 run continues from the
checkpoint's model, optimiser and VecNormalize statistics but not from the VecEnv's episodes or
its random streams, which SB3 does not save, so it ends at a different policy (documented in
docs/train.md, not asserted here).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from training_runs import ROOT, TrainRunner

RUNNER = TrainRunner()
PPO = ["--backend", "jax", "--algo", "ppo", "--n-envs", "4", "--hyperparams", "n_steps=64",
       "batch_size=128", "n_epochs=2", "--eval-freq", "256", "--eval-episodes", "2",
       "--checkpoint-freq", "256", "--final-eval-episodes", "0", "--episode-steps", "60",
       "--no-progress-bar", "--total-timesteps", "1024", "--seed", "5"]
APG = ["--backend", "jax", "--algo", "apg", "--hyperparams", "n_envs=2", "n_updates=4",
       "--episode-steps", "30", "--eval-freq", "60", "--eval-episodes", "2",
       "--checkpoint-freq", "60", "--final-eval-episodes", "0", "--no-progress-bar",
       "--seed", "5"]
SB3 = ["--algo", "ppo", "--n-envs", "4", "--hyperparams", "n_steps=64", "batch_size=128",
       "n_epochs=2", "--eval-freq", "0", "--final-eval-episodes", "0", "--episode-steps", "60",
       "--no-progress-bar", "--total-timesteps", "512", "--seed", "5", "--torch-threads", "1"]

STOPPED = """
import sys
import agents.training.apg_experiment as apg
import agents.training.experiment as experiment
import agents.training.jax_ppo_experiment as jax_ppo

class StopAfter(experiment.StopRequest):
    '''Ctrl-C's request, made after the loop's first CHECKS checks (between updates).'''
    checks = 0

    @property
    def requested(self):
        StopAfter.checks += 1
        return StopAfter.checks > CHECKS

    @requested.setter
    def requested(self, value):
        pass

jax_ppo.StopRequest = apg.StopRequest = StopAfter
from agents.train import main
sys.exit(main(sys.argv[1:]))
"""


def _train(run_dir: Path, *args: str) -> None:
    result = RUNNER.train("--run-dir", str(run_dir), *args)
    assert result.returncode == 0, result.stderr[-3000:]


def _stopped(run_dir: Path, checks: int, *args: str) -> None:
    """The run of `args`, stopped as Ctrl-C stops it after `checks` loop checks."""
    code = STOPPED.replace("CHECKS", str(checks))
    result = subprocess.run([sys.executable, "-c", code, "--run-dir", str(run_dir), *args],
                            cwd=ROOT, env=RUNNER.env(), capture_output=True, text=True,
                            timeout=600)
    assert result.returncode == 130, result.stderr[-3000:]
    assert "interrupted at" in result.stdout


def _policy(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def _assert_same_policy(a: Path, b: Path) -> None:
    first, second = _policy(a), _policy(b)
    assert first.keys() == second.keys()
    for key in first:
        np.testing.assert_array_equal(first[key], second[key], err_msg=key)


@pytest.mark.slow
@pytest.mark.parametrize(("name", "args", "checks"), [("ppo", PPO, 2), ("apg", APG, 2)])
def test_jax_runs_reproduce_and_resume_where_they_stopped(tmp_path, name, args, checks):
    """Two runs of one seed give one policy; a run stopped after its second update and
    resumed ends at that policy too."""
    _train(tmp_path / "first", *args)
    _train(tmp_path / "second", *args)
    _assert_same_policy(tmp_path / "first" / "model.npz", tmp_path / "second" / "model.npz")
    stopped = tmp_path / "stopped"
    _stopped(stopped, checks, *args)
    resumed = RUNNER.train("--resume", str(stopped))
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    _assert_same_policy(tmp_path / "first" / "model.npz", stopped / "model.npz")


@pytest.mark.slow
def test_sb3_runs_of_one_seed_give_one_policy(tmp_path):
    import torch
    from stable_baselines3 import PPO as SB3PPO

    for run in ("first", "second"):
        _train(tmp_path / run, *SB3)
    first = SB3PPO.load(tmp_path / "first" / "model.zip", device="cpu").policy.state_dict()
    second = SB3PPO.load(tmp_path / "second" / "model.zip", device="cpu").policy.state_dict()
    assert first.keys() == second.keys()
    for key in first:
        assert torch.equal(first[key], second[key]), key
