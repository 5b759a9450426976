"""train.py and agents.training.sb3_experiment: a tiny run writes a complete run folder, resume
continues it, bad input is clear."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest
import yaml
from training_runs import ROOT, TrainRunner

from agents.common import runs
from agents.sb3.checkpoints import latest_checkpoint, normalizer_path, replay_buffer_path
from agents.sb3.policy import TrainedPolicy
from agents.train import TrainArgs, build_parser, main, parse_args
from agents.training.sb3_experiment import SB3Experiment as Experiment

TINY = ["--algo", "ppo", "--animate", "--n-envs", "4", "--hyperparams", "n_steps=64",
        "batch_size=128", "n_epochs=1",
        "--eval-freq", "256", "--eval-episodes", "4", "--checkpoint-freq", "256",
        "--final-eval-episodes", "4", "--baselines", "fixed:0", "--episode-steps", "60",
        "--no-progress-bar"]


RUNNER = TrainRunner()
_env, _train = RUNNER.env, RUNNER.train


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("runs") / "tiny"
    result = _train("--total-timesteps", "512", "--run-dir", str(run_dir), "--seed", "3", *TINY)
    assert result.returncode == 0, result.stderr[-3000:]
    return run_dir, result


def test_tiny_run_writes_a_complete_run_folder(tiny_run):
    run_dir, result = tiny_run
    for name in (runs.CONFIG, runs.ENV_PARAMS, runs.HYPERPARAMS, runs.MODEL, runs.VECNORMALIZE,
                 runs.BEST_MODEL, "best_vecnormalize.pkl", "evaluations.npz"):
        assert (run_dir / name).is_file(), name
    assert list((run_dir / "checkpoints").glob("ckpt_*_steps.zip"))
    assert list((run_dir / "tb").rglob("events.out.tfevents.*"))
    config = runs.read_config(run_dir)
    assert config["status"] == "complete" and config["num_timesteps"] == 512
    assert config["algo"] == "ppo" and config["seed"] == 3
    assert config["hyperparams"]["n_steps"] == 64 and config["hyperparams"]["n_envs"] == 4
    assert config["env"]["observation"][-1] == "header_error"
    assert {"jax", "torch", "stable_baselines3", "hemp_env"} <= set(config["versions"])
    assert config["peak_memory_mb"] > 0 and config["train_wall_time_s"] > 0
    stored = yaml.safe_load((run_dir / runs.HYPERPARAMS).read_text())
    assert stored["HempHarvesterStraight-v2"]["batch_size"] == 128
    params = runs.load_env_params(run_dir)
    assert int(params.max_steps) == 60
    report = run_dir / runs.REPORT
    for name in ("report.md", "metrics.json", "metrics.csv", "lateral_error.png",
                 "trajectories.png", "episode_ppo.gif"):
        assert (report / name).stat().st_size > 100, name
    assert "| ppo |" in result.stdout and "| fixed 0.000 deg |" in result.stdout


def test_resume_continues_the_step_count(tiny_run, tmp_path):
    run_dir, _ = tiny_run
    copy = tmp_path / "resumed"
    shutil.copytree(run_dir, copy)
    result = _train("--resume", str(copy), "--total-timesteps", "1024", "--no-progress-bar",
                    "--final-eval-episodes", "0")
    assert result.returncode == 0, result.stderr[-3000:]
    assert "resuming" in result.stdout and "at 512 steps" in result.stdout
    config = runs.read_config(copy)
    assert config["num_timesteps"] == 1024 and config["resumed_from_steps"] == 512
    assert config["seed"] == 3 and config["hyperparams"]["n_steps"] == 64
    assert (copy / "checkpoints" / "ckpt_1024_steps.zip").is_file()


def test_resume_takes_the_stored_settings_and_the_new_flags(tiny_run):
    run_dir, _ = tiny_run
    experiment = Experiment(TrainArgs(resume=str(run_dir), total_timesteps=2048, verbose=1,
                                      seed=9, n_envs=8, final_eval_episodes=0))
    args = experiment.args
    assert args.seed == 3 and args.n_envs == 4 and args.episode_steps == 60  # the run's own
    assert args.total_timesteps == 2048 and args.verbose == 1 and args.final_eval_episodes == 0
    assert args.run_dir == args.resume == str(run_dir)
    assert experiment.total_timesteps == 2048 and experiment.n_envs == 4
    assert experiment.hyperparams == runs.read_config(run_dir)["hyperparams"]


def test_latest_checkpoint_and_its_files(tiny_run, tmp_path):
    run_dir, _ = tiny_run
    assert latest_checkpoint(run_dir) == (run_dir / runs.MODEL, 512)  # the final model wins
    assert normalizer_path(run_dir / runs.MODEL) == run_dir / runs.VECNORMALIZE
    checkpoint = run_dir / "checkpoints" / "ckpt_256_steps.zip"
    assert normalizer_path(checkpoint).name == "ckpt_vecnormalize_256_steps.pkl"
    assert normalizer_path(checkpoint).is_file()
    assert replay_buffer_path(checkpoint).name == "ckpt_replay_buffer_256_steps.pkl"
    assert replay_buffer_path(run_dir / runs.MODEL) == run_dir / "replay_buffer.pkl"
    empty = tmp_path / "empty"
    empty.mkdir()
    shutil.copy(run_dir / runs.CONFIG, empty / runs.CONFIG)
    assert latest_checkpoint(empty) is None
    assert main(["--resume", str(empty)]) == 2


def test_trained_model_loads_and_mismatches_are_refused(tiny_run, tmp_path):
    run_dir, _ = tiny_run
    policy = TrainedPolicy.load(run_dir)
    import numpy as np

    actions, _ = policy.predict(np.zeros((3, 17), np.float32))
    assert actions.shape == (3, 1) and np.all(np.abs(actions) <= 1)
    best = TrainedPolicy.load(run_dir / runs.BEST_MODEL)
    assert best.predict(np.zeros((1, 17), np.float32))[0].shape == (1, 1)

    changed = tmp_path / "layout"
    shutil.copytree(run_dir, changed)
    config = json.loads((changed / runs.CONFIG).read_text())
    config["env"]["observation"] = config["env"]["observation"][::-1]
    runs.write_json(changed / runs.CONFIG, config)
    with pytest.raises(ValueError, match="observation layout"):
        TrainedPolicy.load(changed)
    config["env"]["observation"] = runs.read_config(run_dir)["env"]["observation"]
    config["env"]["env_id"] = "HempHarvesterCurved-v2"
    runs.write_json(changed / runs.CONFIG, config)
    with pytest.raises(ValueError, match="different task"):
        TrainedPolicy.load(changed)
    from hemp_env.envs.common.env_params import make_env_params

    with pytest.raises(ValueError, match="observation layout"):
        TrainedPolicy.load(run_dir, make_env_params("typical", include_x1=True))
    with pytest.raises(FileNotFoundError, match="not a run folder"):
        TrainedPolicy.load(tmp_path)
    with pytest.raises(FileNotFoundError, match="missing.zip' does not exist"):
        TrainedPolicy.load(run_dir / "missing.zip")


def test_existing_run_folder_is_not_overwritten(tiny_run, capsys):
    run_dir, _ = tiny_run
    assert main(["--algo", "ppo", "--out", str(run_dir), "--total-timesteps", "64"]) == 2
    assert "exists and is not empty" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["--algo", "dqn"], "invalid choice: 'dqn'"),
    (["--scenario", "swamp"], "invalid choice: 'swamp'"),
    (["--resume", "/nonexistent/run"], "does not exist"),
    (["--hyperparams-file", "/nonexistent/ppo.yml"], "not found"),
    (["--hyperparams", "learning_rat=1e-3"], "unknown hyperparameter(s) ['learning_rat']"),
    (["--hyperparams", "learning_rate"], "must be KEY=VALUE"),
    (["--n-envs", "0"], "--n-envs must be >= 1"),
    (["--initial-perturbation", "1.5"], "--initial-perturbation must lie in [0, 1]"),
    (["--hyperparams", "policy_kwargs=dict(activation_fn=os.system)"],
     "unknown activation_fn 'os.system'"),
    (["--hyperparams", "policy_kwargs=dict(net_arch=__import__('os'))"],
     "call \"__import__('os')\" is not allowed"),
])
def test_bad_arguments_give_clear_errors(argv, message, capsys, tmp_path):
    assert main(["--algo", "ppo", *argv, "--run-dir", str(tmp_path / "run")]) == 2
    assert message in capsys.readouterr().err


def test_help_explains_every_flag():
    text = build_parser().format_help()
    for flag in ("--algo", "--total-timesteps", "--hyperparams", "--resume", "--seed",
                 "--eval-freq", "--checkpoint-freq", "--final-eval-episodes", "--baselines"):
        assert flag in text
    assert "ppo, sac or td3" in text
    result = subprocess.run([sys.executable, "-m", "agents.train", "--help"], cwd=ROOT,
                            env=_env(), capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.startswith("usage: python train.py") and "--resume" in result.stdout


def test_initial_perturbation_scales_the_training_start_only():
    """--initial-perturbation scales the scenario's initial offset, heading and speed stds of
    the training params; the other disturbances stay the scenario's."""
    from agents.training.settings import make_params
    from hemp_env.envs.common.disturbances import SCENARIOS

    field = SCENARIOS["typical"]
    params = make_params(parse_args(["--initial-perturbation", "0.25"]))
    d, default = params.disturbance, make_params(parse_args([])).disturbance
    for name in ("init_lateral", "init_angle", "init_speed"):
        assert float(getattr(d, name)) == pytest.approx(0.25 * field[name])
        assert float(getattr(default, name)) == pytest.approx(field[name])
    assert float(d.noise_position) == float(default.noise_position) == field["noise_position"]


def test_parse_args():
    assert parse_args([]) == TrainArgs()
    args = parse_args(["--algo", "sac", "--hyperparams", "a=1", "b=2", "--no-animate"])
    assert isinstance(args, TrainArgs) and args.hyperparams == ["a=1", "b=2"]
    assert args.animate is False and args.algo == "sac"


@pytest.mark.slow
def test_ctrl_c_saves_a_checkpoint_that_resume_continues(tmp_path):
    run_dir = tmp_path / "interrupted"
    process, out, err = RUNNER.interrupt_at_checkpoint(
        run_dir, "ckpt_*_steps.zip", "--total-timesteps", "10000000", *TINY)
    assert process.returncode == 130, err[-3000:]
    assert "interrupted at" in out
    config = runs.read_config(run_dir)
    assert config["status"] == "interrupted"
    steps = config["num_timesteps"]
    assert (run_dir / "checkpoints" / f"ckpt_{steps}_steps.zip").is_file()
    result = _train("--resume", str(run_dir), "--total-timesteps", str(steps + 256),
                    "--final-eval-episodes", "0")
    assert result.returncode == 0, result.stderr[-3000:]
    assert runs.read_config(run_dir)["num_timesteps"] == steps + 256
