"""The commands' shared flag vocabulary, docs/cli.md, the recipes of the shipped agents, policy
specs by shipped name and `module:Class`, and one-line errors before any work."""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from agents.common import runs
from agents.common.hyperparams import load_hyperparams
from agents.common.tasks import ENV_IDS, task_params
from agents.evaluation.policies import PRETRAINED_DIR, resolve_policies
from agents.train import parse_args, trainer
from agents.training.settings import NOT_RECIPE, RECIPES, recipe_args
from hemp_env import canonical_env_id
from hemp_env.envs.common.disturbances import scenario_name

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import cli_docs  # noqa: E402

COMMANDS = [module for _, _, module in cli_docs.COMMANDS]


def test_docs_cli_is_up_to_date():
    rendered = cli_docs.render()
    assert str(ROOT) not in rendered, "a flag's default names this checkout's path"
    assert (ROOT / "docs" / "cli.md").read_text() == rendered, (
        "run python scripts/cli_docs.py")


@pytest.mark.parametrize("module", COMMANDS)
def test_one_vocabulary(module):
    parser = importlib.import_module(module).build_parser()
    flags = {s: a for a in parser._actions for s in a.option_strings}
    assert "--out" in flags
    if module != "agents.export":
        assert "--progress" in flags and "--no-progress" in flags
    for flag in ("--scenario", "--env-id"):
        if flag in flags:
            assert flags[flag].choices, flag  # shown in the help
    if module in ("agents.evaluate", "agents.matrix", "agents.oracle", "agents.tune"):
        assert {"--episodes", "--episode-seed", "--aggregate"} <= set(flags)
    if module in ("agents.train", "agents.evaluate", "agents.oracle", "agents.tune"):
        assert {"--env-id", "--scenario", "--row", "--aggregate"} <= set(flags)
    if module in ("agents.train", "agents.evaluate"):
        assert "--initial-perturbation" in flags
    # one name per idea: an old name is still accepted, never shown (`--seed` is the training
    # seed where a command trains, else the old name of `--episode-seed`)
    trains = module in ("agents.train", "agents.tune", "agents.tune_lqi")
    for old in ("--start-scale", "--run-dir", "--progress-bar", "" if trains else "--seed"):
        if old in flags:
            assert flags[old].help == argparse.SUPPRESS, old


def test_pyproject_installs_every_command():
    text = (ROOT / "pyproject.toml").read_text()
    for installed, _, module in cli_docs.COMMANDS:
        assert f'{installed} = "{module}:main"' in text


@pytest.mark.parametrize("module, argv", [
    ("agents.evaluate", ["lqi", "--row", "arc"]),
    ("agents.oracle", ["--row", "no_such_row"]),
    ("agents.train", ["--row", "arc"]),
])
def test_row_on_the_straight_task_is_an_error(module, argv, capsys, tmp_path):
    assert importlib.import_module(module).main([*argv, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("error: --row") and ENV_IDS[1] in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("duration", ["0", "61"])
def test_oracle_duration_outside_the_episode_is_an_error(duration, capsys, tmp_path):
    from agents.oracle import main

    assert main(["--duration", duration, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("error: --duration must lie in (0, 60] s")
    assert not (tmp_path / "o").exists()


def test_old_seed_flag_of_evaluate_is_the_episode_seed(capsys):
    from agents.evaluate import build_parser

    args = build_parser().parse_args(["--seed", "7"])
    assert args.episode_seed == 7 and "use --episode-seed" in capsys.readouterr().err


def _training_settings(args: dict) -> dict:
    return {k: v for k, v in args.items() if k not in NOT_RECIPE and k != "hyperparams_file"}


@pytest.mark.parametrize("name", RECIPES)
def test_recipes_reproduce_the_shipped_settings(name):
    config = runs.read_config(PRETRAINED_DIR / name)
    args = parse_args(["--recipe", name])
    stored = {**config["args"], "backend": config.get("backend", "sb3"),
              "env_id": canonical_env_id(config["args"]["env_id"]),  # a former id
              "scenario": scenario_name(config["args"]["scenario"])}  # a former name
    if stored["env_id"] == ENV_IDS[0]:
        stored["row"] = None  # the straight task has no row
    mine = _training_settings(vars(args))
    assert {k: mine[k] for k in _training_settings(stored)} == _training_settings(stored)
    hyperparams = load_hyperparams(args.algo, args.env_id, args.hyperparams_file,
                                   args.hyperparams)
    assert hyperparams == config["hyperparams"]
    assert parse_args(["--recipe", name, "--seed", "5"]).seed == 5  # flags given win


def test_the_main_command_trains_the_recommended_agent():
    """The README's main command, `python train.py --recipe apg_field`, trains APG on the
    fix-aware LQI through GNSS faults on `typical` with apg_field's settings, compared with the
    fixed angle, LQI and the strongest classical designs; a plain `python train.py` is the
    same learner and objective without the faults."""
    args = parse_args(["--recipe", "apg_field"])
    config = runs.read_config(PRETRAINED_DIR / "apg_field")
    config["args"]["scenario"] = scenario_name(config["args"]["scenario"])  # a former name
    for key in ("algo", "scenario", "seed", "eval_freq", "eval_episodes",
                "total_timesteps", "residual_scale", "final_eval_episodes", "gnss_faults",
                "observe_fix_quality", "steering_rate_weight", "baselines"):
        assert getattr(args, key) == config["args"][key], key
    # the recipe trains on the task's current version (its reward), whatever id it shipped on
    assert args.env_id == canonical_env_id(config["args"]["env_id"])
    assert args.reward_form == "task"
    assert args.gnss_faults and args.observe_fix_quality
    assert trainer(args).__name__ == "APGExperiment" and args.backend == "jax"
    assert {"fixed:0", "lqi", "lqi_tuned", "mpc_of"} <= set(args.baselines)
    plain = parse_args([])
    assert load_hyperparams(plain.algo, plain.env_id) == config["hyperparams"]
    assert (plain.algo, plain.scenario, plain.gnss_faults) == ("apg", "typical", False)
    assert plain.baselines == config["args"]["baselines"]
    sb3 = parse_args(["--algo", "ppo"])
    assert trainer(sb3).__name__ == "SB3Experiment" and sb3.backend == "sb3"


def test_recipe_errors():
    with pytest.raises(ValueError, match="did you mean 'apg_field'"):
        recipe_args("apg_feild")


class ConstantPolicy:
    """A `module:Class` policy: built with the env params, SB3's predict."""

    def __init__(self, params):
        self.params = params

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.zeros((np.shape(observation)[0], 1), np.float32), state


def test_policies_by_shipped_name_and_import_path():
    params = task_params(ENV_IDS[0])
    policies = resolve_policies(["apg_field", f"{__name__}:ConstantPolicy",
                                 "mine=agents.control.lqr:LQRPolicy"], params)
    assert list(policies) == ["apg_field", f"{__name__}:ConstantPolicy", "mine"]
    assert policies[f"{__name__}:ConstantPolicy"].params is params
    with pytest.raises(ValueError, match="no 'Missing'"):
        resolve_policies([f"{__name__}:Missing"], params)
    with pytest.raises(ValueError, match="cannot import"):
        resolve_policies(["no_such_module:Policy"], params)
    with pytest.raises(ValueError, match="has no predict"):
        resolve_policies([f"{__name__}:test_recipe_errors"], params)
    with pytest.raises(ValueError, match="did you mean 'apg_field'"):
        resolve_policies(["apg_fild"], params)


@pytest.mark.parametrize("argv, message", [
    (["--scenario", "hard", "--reward", "header_wieght=1"], "did you mean 'header_weight'"),
    (["--reward", "header_weight"], "must be NAME=NUMBER"),
    (["--storage", "redis://host/db"], "unknown URL scheme 'redis'"),
    (["--row", "arc"], "needs --env-id"),
    (["--aggregate", "missing.toml"], "missing.toml"),
])
def test_tune_checks_its_inputs_before_a_study_exists(argv, message, tmp_path, capsys,
                                                      monkeypatch):
    from agents import tune

    monkeypatch.chdir(tmp_path)
    assert tune.main([*argv, "--out", str(tmp_path / "study")]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and err.count("\n") == 0
    assert not (tmp_path / "study").exists()


def test_export_names_the_missing_path(tmp_path, capsys):
    from agents import export

    missing = tmp_path / "no_run" / "model.npz"
    assert export.main([str(missing), "--out", str(tmp_path / "x.onnx")]) == 2
    err = capsys.readouterr().err
    assert str(missing) in err and "'/config.json'" not in err
    with pytest.raises(FileNotFoundError, match="lies in no run folder"):
        runs.run_folder_of(Path(__file__))


def test_matrix_takes_a_machine_file(tmp_path):
    from agents import matrix

    machine = tmp_path / "my_machine.toml"
    machine.write_text("header_offset = 1.1\n")
    out = tmp_path / "matrix"
    assert matrix.main(["lqi", "--tasks", "--aggregate", str(machine), "--episodes", "1",
                        "--out", str(out), "--no-progress"]) == 0
    summary = json.loads((out / "matrix.json").read_text())
    assert list(summary["metrics"]) == ["straight_field_my_machine"]
    assert summary["tasks"]["straight_field_my_machine"]["aggregate"] == str(machine)
    assert matrix.main(["lqi", "--aggregate", str(tmp_path / "none.toml"), "--out",
                        str(out)]) == 2
