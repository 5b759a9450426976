"""Env ids by Gymnasium's convention: one name per task, the version a revision of it; former
ids read as the tasks they name now, for run folders, the shipped agents and command lines."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest

import hemp_env
from agents.common import runs
from agents.common.hyperparams import load_hyperparams
from agents.common.tasks import task_params
from agents.evaluate import build_parser
from agents.evaluation.policies import PRETRAINED_DIR
from agents.training.settings import TrainArgs
from hemp_env.envs.curved.params import RowEnvParams

ROOT = Path(__file__).resolve().parents[1]


def test_each_task_has_its_own_name_and_no_id_warns():
    """The current ids and their former versions (`FORMER_VERSIONS`) are registered, one name
    per task; making each current row task with warnings as errors (Gymnasium's "out of date"
    deprecation included) raises nothing (the field task's make plans a field:
    tests/test_field_env.py)."""
    registered = sorted(k for k in gym.registry if "Hemp" in k)
    assert registered == sorted([*hemp_env.CURRENT_ENV_IDS, *hemp_env.FORMER_VERSIONS])
    names = {gym.envs.registration.parse_env_id(k)[1] for k in registered}
    assert len(names) == len(hemp_env.CURRENT_ENV_IDS)
    for former, current in hemp_env.FORMER_VERSIONS.items():
        assert gym.envs.registration.parse_env_id(former)[1] == (
            gym.envs.registration.parse_env_id(current)[1])
    code = ("import gymnasium as gym, hemp_env\n"
            "for i in (hemp_env.ENV_ID, hemp_env.ROW_ENV_ID):\n"
            "    gym.make(i).reset(seed=0)\n"
            "    gym.make('hemp_env:' + i).close()\n")
    result = subprocess.run([sys.executable, "-W", "error", "-c", code], cwd=ROOT,
                            capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr[-2000:]


def test_former_ids_name_the_current_tasks():
    assert set(hemp_env.LEGACY_ENV_IDS) == {"HempHarvester-v0", "HempHarvester-v1"}
    assert not any(k in gym.registry for k in hemp_env.LEGACY_ENV_IDS)
    assert hemp_env.canonical_env_id("HempHarvester-v0") == hemp_env.ENV_ID
    assert hemp_env.canonical_env_id(hemp_env.ROW_ENV_ID) == hemp_env.ROW_ENV_ID
    assert isinstance(task_params("HempHarvester-v1", row="arc"), RowEnvParams)
    assert load_hyperparams("apg", "HempHarvester-v0") == load_hyperparams("apg", hemp_env.ENV_ID)
    args = TrainArgs(env_id="HempHarvester-v1")
    args.validate()
    assert args.env_id == hemp_env.ROW_ENV_ID
    assert build_parser().parse_args(["--env-id", "HempHarvester-v0"]).env_id == hemp_env.ENV_ID


def test_run_folders_of_the_former_ids_load():
    """A shipped run folder recorded under a former id passes the identity check on the task's
    current id (and a different task is still refused)."""
    shipped = runs.read_config(PRETRAINED_DIR / "apg_field")["env"]
    assert shipped["env_id"] == "HempHarvesterStraight-v1"
    for former in ("HempHarvesterStraight-v1", "HempHarvester-v0"):
        stored = {**shipped, "env_id": former,  # as trained without the fix quality
                  "observation": [n for n in shipped["observation"] if n != "fix_quality"]}
        runs.check_identity(stored, task_params(hemp_env.ENV_ID), "apg_field")
        with pytest.raises(ValueError, match=hemp_env.ROW_ENV_ID):
            runs.check_identity(stored, task_params(hemp_env.ROW_ENV_ID, row="arc"),
                                "apg_field")
