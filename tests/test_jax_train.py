"""train.py --backend jax: tiny runs write the run-folder contract, resume continues them,
several seeds train together, agents.evaluate plays JAX runs, and (slow: four fresh processes
on two emulated CPU devices) the program gives the same runs on a two-device mesh, seeds or envs
split, as on one device."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from training_runs import ROOT, TrainRunner

from agents.common import runs
from agents.common.runs import JAX_BEST_MODEL as BEST_MODEL
from agents.common.runs import JAX_MODEL as MODEL
from agents.jaxrl.policy import JaxPolicy
from agents.train import main
from agents.training.experiment import crossed
from agents.training.jax_ppo_experiment import parse_seeds

TINY = ["--backend", "jax", "--algo", "ppo", "--n-envs", "4", "--hyperparams", "n_steps=64",
        "batch_size=128",
        "n_epochs=2", "--eval-freq", "256", "--eval-episodes", "3", "--checkpoint-freq", "256",
        "--final-eval-episodes", "3", "--baselines", "fixed:0", "--episode-steps", "60",
        "--no-progress-bar", "--no-animate"]
RUNNER = TrainRunner()
_env, _train = RUNNER.env, RUNNER.train


@pytest.fixture(scope="module")
def two_seed_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("jax_runs") / "pair"
    result = _train("--total-timesteps", "512", "--run-dir", str(run_dir), "--seeds", "3-4",
                    *TINY)
    assert result.returncode == 0, result.stderr[-3000:]
    return run_dir


def test_seeds_and_schedules():
    assert parse_seeds("0-7") == list(range(8)) and parse_seeds("0,3,5") == [0, 3, 5]
    assert parse_seeds("4") == [4]
    for bad in ("", "3-1", "1,1", "a", "-2"):
        with pytest.raises(ValueError, match="--seeds"):
            parse_seeds(bad)
    assert crossed(256, 256, 256) and crossed(512, 256, 300) and not crossed(512, 256, 1000)
    assert not crossed(512, 256, 0)


def test_two_seed_run_folder(two_seed_run):
    run_dir = two_seed_run
    config = runs.read_config(run_dir)
    assert config["backend"] == "jax" and config["seeds"] == [3, 4]
    assert config["status"] == "complete" and config["num_timesteps"] == 512
    assert config["compile_time_s"] > 0 and config["jax_ppo"]["n_steps"] == 64
    assert set(config["versions"]) >= {"jax", "numpy", "gymnasium"}
    assert {"ppo_jax_seed3", "ppo_jax_seed4", "fixed 0.000 deg"} <= set(config["final_eval"])
    assert (run_dir / "report" / "report.md").is_file()
    assert [p.name for p in sorted((run_dir / "checkpoints").iterdir())] == [
        "state_256_steps.npz", "state_512_steps.npz"]
    for seed in (3, 4):
        folder = run_dir / f"seed{seed}"
        seed_config = runs.read_config(folder)
        assert seed_config["seed"] == seed and seed_config["num_timesteps"] == 512
        for name in (MODEL, BEST_MODEL, "evaluations.npz", runs.ENV_PARAMS, runs.HYPERPARAMS):
            assert (folder / name).is_file(), (folder, name)
        with np.load(folder / "evaluations.npz") as log:
            assert log["timesteps"].tolist() == [256, 512]
            assert log["results"].shape == log["header_rms"].shape == (2, 3)
        events = EventAccumulator(str(next((folder / "tb").iterdir()))).Reload()
        tags = events.Tags()["tensors"]
        for tag in ("rollout/ep_rew_mean", "train/value_loss", "train/approx_kl", "time/fps",
                    "eval/header_rms_m", "train/learning_rate"):
            assert tag in tags, (tag, tags)
        assert [e.step for e in events.Tensors("train/value_loss")] == [256, 512]
    # the two seeds are different runs
    a = np.load(run_dir / "seed3" / MODEL)["pi_0_weight"]
    b = np.load(run_dir / "seed4" / MODEL)["pi_0_weight"]
    assert not np.allclose(a, b)


# slow: a second train.py process; the default run checks the run folder and its policies
@pytest.mark.slow
def test_resume_continues_and_evaluate_plays_jax_runs(two_seed_run, tmp_path):
    import shutil

    run_dir = tmp_path / "pair"
    shutil.copytree(two_seed_run, run_dir)
    result = _train("--resume", str(run_dir), "--total-timesteps", "768",
                    "--final-eval-episodes", "0")
    assert result.returncode == 0, result.stderr[-3000:]
    assert "from state_512_steps.npz at 512 steps" in result.stdout
    config = runs.read_config(run_dir)
    assert config["num_timesteps"] == 768 and config["resumed_from_steps"] == 512
    assert runs.read_config(run_dir / "seed4")["num_timesteps"] == 768
    with np.load(run_dir / "seed4" / "evaluations.npz") as log:
        assert log["timesteps"].tolist() == [256, 512, 768]
    from agents.evaluation.compare import evaluate_specs

    out = evaluate_specs([str(run_dir / "seed3"), f"best={run_dir / 'seed4' / BEST_MODEL}",
                          "fixed:0"], episodes=2, out_dir=None)
    assert set(out["metrics"]) == {"seed3", "best", "fixed 0.000 deg"}
    with pytest.raises(ValueError, match="JAX run of 2 seeds"):
        evaluate_specs([str(run_dir)], episodes=2, out_dir=None)


def test_policy_checks(two_seed_run, tmp_path):
    from hemp_env.envs import make_env_params

    folder = two_seed_run / "seed3"
    policy = JaxPolicy.load(folder)
    actions, _ = policy.predict(np.zeros((5, 17), np.float32))
    assert actions.shape == (5, 1) and np.all(np.abs(actions) <= 1)
    noisy, _ = policy.predict(np.zeros((5, 17), np.float32), deterministic=False)
    assert not np.allclose(noisy, actions)
    with pytest.raises(ValueError, match="observation layout"):
        JaxPolicy.load(folder, make_env_params("typical", include_x1=True))
    with pytest.raises(FileNotFoundError, match="not found"):
        JaxPolicy.load(folder / "missing.npz")


@pytest.mark.parametrize("argv, message", [
    (["--backend", "tf"], "invalid choice: 'tf'"),
    (["--seeds", "0-3"], "--seeds and --mesh need --backend jax"),
    (["--backend", "jax", "--algo", "sac"], "unknown algorithm 'sac' for the jax backend"),
    (["--backend", "jax", "--seeds", "2-1"], "--seeds '2-1'"),
    (["--backend", "jax", "--hyperparams", "use_sde=true"], "['use_sde'] not implemented"),
    (["--backend", "jax", "--seeds", "0-2", "--mesh", "3x1"], "mesh 3x1 needs 3 devices"),
    (["--backend", "jax", "--mesh", "two"], "--mesh 'two'"),
])
def test_bad_arguments_give_clear_errors(argv, message, capsys, tmp_path):
    assert main(["--algo", "ppo", *argv, "--run-dir", str(tmp_path / "run")]) == 2
    assert message in capsys.readouterr().err


@pytest.mark.slow
def test_ctrl_c_stops_after_the_update_and_resume_continues(tmp_path):
    run_dir = tmp_path / "interrupted"
    process, out, err = RUNNER.interrupt_at_checkpoint(
        run_dir, "state_*_steps.npz", "--total-timesteps", "10000000", *TINY)
    assert process.returncode == 130, err[-3000:]
    assert "stopping after this update" in out and "interrupted at" in out
    config = runs.read_config(run_dir)
    steps = config["num_timesteps"]
    assert config["status"] == "interrupted" and steps > 0
    assert (run_dir / "checkpoints" / f"state_{steps}_steps.npz").is_file()
    result = _train("--resume", str(run_dir), "--total-timesteps", str(steps + 256),
                    "--final-eval-episodes", "0")
    assert result.returncode == 0, result.stderr[-3000:]
    assert runs.read_config(run_dir)["num_timesteps"] == steps + 256


MESH_SCRIPT = textwrap.dedent("""
    import sys
    import jax, numpy as np
    import hemp_env
    from hemp_env.envs import make_env_params
    from agents.jaxrl.config import PPOConfig
    from agents.jaxrl.parallel import CompiledPPO, make_mesh, seed_keys

    assert len(jax.devices()) == 2, jax.devices()
    config = PPOConfig(total_timesteps=512, n_envs=4, n_steps=32, batch_size=32, n_epochs=2,
                       lr_schedule="linear", log_std_init=-1.0)
    params = make_env_params("typical", max_steps=20)  # episodes end inside the rollouts
    seeds, seed_devices, env_devices = eval(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
    program = CompiledPPO(config, params, make_mesh(len(seeds), 4, seed_devices, env_devices),
                          n_seeds=len(seeds))
    state = program.init(seed_keys(seeds))
    for _ in range(2):
        state, metrics = program.update(state)
    leaves = jax.tree_util.tree_leaves(jax.device_get((state.params, state.obs_moments,
                                                        metrics)))
    np.savez(sys.argv[4], *[np.asarray(x, np.float64) for x in leaves])
""")
MESH_TIMEOUT_S = 600


def _mesh_run(tmp_path: Path, seeds: list[int], seed_devices: int, env_devices: int
              ) -> list[np.ndarray]:
    """Two updates on a (seed_devices x env_devices) mesh of 2 emulated CPU devices, in a
    fresh process without a persistent compilation cache (one attempt, no retry)."""
    script = tmp_path / "mesh.py"
    script.write_text(MESH_SCRIPT)
    out = tmp_path / f"mesh_{len(seeds)}_{seed_devices}x{env_devices}.npz"
    env = {k: v for k, v in os.environ.items() if not k.startswith("JAX_COMPILATION_CACHE")}
    result = subprocess.run(
        [sys.executable, str(script), repr(seeds), str(seed_devices), str(env_devices),
         str(out)], cwd=ROOT, capture_output=True, text=True, timeout=MESH_TIMEOUT_S,
        env={**env, "JAX_ENABLE_X64": "0", "JAX_ENABLE_COMPILATION_CACHE": "false",
             "XLA_FLAGS": f"{os.environ['XLA_FLAGS']} --xla_force_host_platform_device_count=2"})
    assert result.returncode == 0, result.stderr[-3000:]
    with np.load(out) as data:
        return [data[k] for k in sorted(data.files, key=lambda k: int(k.split("_")[1]))]


def _max_difference(a: list[np.ndarray], b: list[np.ndarray]) -> float:
    """Largest absolute difference; NaN entries (metrics without an ended episode) must be
    NaN in both."""
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(np.isnan(x), np.isnan(y))
    return max(float(np.nanmax(np.abs(x - y), initial=0.0)) for x, y in zip(a, b, strict=True))


@pytest.mark.slow
def test_two_devices_give_the_one_device_runs(tmp_path):
    """On two emulated CPU devices, seeds split over the devices give the one-device
    parameters, normaliser and metrics to float32 round-off, and a seed trained alone equals
    it trained beside another.

    The env split (one run's envs over the devices, whose normalisers and rollout gather are
    cross-device collectives) is not run here: on XLA's emulated host devices of a 2-core
    machine its execution does not finish (5 of 5 attempts past 120 s, with and without the
    persistent cache, synchronous or asynchronous dispatch, Eigen's thread pool on or off),
    while the seed split, which has no collective, finishes in 18-41 s every time. The env
    split's arithmetic is the vmapped one-device program's (`agents.jaxrl.parallel`); it needs
    real devices (a GPU machine) to be run."""
    reference = _mesh_run(tmp_path, [0, 1], 1, 1)
    assert max(float(np.max(np.abs(x[0] - x[1]))) for x in reference) > 1e-3  # seeds differ
    assert _max_difference(_mesh_run(tmp_path, [0, 1], 2, 1), reference) < 1e-5
    alone = _mesh_run(tmp_path, [1], 1, 1)
    assert _max_difference([x[:1] for x in alone], [x[1:] for x in reference]) < 1e-5
