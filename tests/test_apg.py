"""Analytic policy gradient (`agents.jaxrl.apg`): the zero-initialised policy is LQI, and
(slow tests) the gradient through the simulator equals finite differences, train.py runs,
saves, resumes and evaluates an APG run, and the foresight reference beats LQI."""

from __future__ import annotations

import dataclasses
import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from agents.control.lqi_residual import base_lqi, residual_core
from agents.evaluation.rollout import run_episodes
from agents.jaxrl.apg import APGConfig, episode, init_network, squared_error
from agents.jaxrl.normalization import RunningMoments
from agents.training.experiment import run_task_tag
from agents.training.settings import TrainArgs
from hemp_env.envs.common.env_params import make_env_params
from hemp_env.wrappers.vector import keys_from_seeds
from tests.test_field_env import FIELD, HEADLAND
from tests.training_runs import TrainRunner

STEPS = 40
runner = TrainRunner()


@pytest.fixture(scope="module")
def short_field():
    return make_env_params("typical", max_steps=STEPS)


def _moments(size: int) -> RunningMoments:
    return RunningMoments(jnp.zeros(size), jnp.ones(size), jnp.asarray(1.0))


def _episode_out(short_field):
    """(episode 7's outputs of `episode` as a function of the output bias, at a steering-rate
    weight 0.01, and the LQI baseline's episode recorded by `run_episodes`)."""
    config = APGConfig(n_envs=1, n_updates=1, steering_rate_weight=0.01)
    kind = residual_core(short_field, config.residual_scale)
    size = kind.bounds(short_field)[0].shape[0]
    params = init_network(jax.random.key(0), size, config)
    moments = _moments(size)
    key_data = jnp.asarray(keys_from_seeds([7], np.random.default_rng(0), None)[0])

    def out(bias: jax.Array) -> dict[str, jax.Array]:
        p = {**params, "pi": [*params["pi"][:-1], (params["pi"][-1][0], bias)]}
        return episode(kind, short_field, config, p, moments, key_data, STEPS)

    return out, run_episodes(base_lqi(short_field), short_field, [7])


def _episode_mse(short_field):
    """(header MSE of episode 7 as a function of the output bias, the LQI baseline's MSE on
    that episode)."""
    out, lqi = _episode_out(short_field)
    return (lambda bias: out(bias)["header_mse"]), float(np.mean(lqi.header_error[0, 1:] ** 2))


def test_zero_network_plays_lqi(short_field):
    """Episode 7 under the zero-initialised network is the `lqi` baseline's on the same
    episode: its header MSE and steering-rate MS (`policy_metrics`' steering-rate RMS,
    squared) to 1e-6, so training starts at LQI; the objective is header MSE + 0.01 x the
    steering-rate MS."""
    from agents.evaluation.metrics import policy_metrics

    out, lqi = _episode_out(short_field)
    got = jax.jit(out)(jnp.zeros(1))
    np.testing.assert_allclose(float(got["header_mse"]),
                               np.mean(lqi.header_error[0, 1:] ** 2), rtol=1e-6)
    rate = np.radians(policy_metrics(lqi)["steering_rate_rms_deg_s"])
    np.testing.assert_allclose(float(got["steering_rate_ms"]), rate ** 2, rtol=1e-6)
    np.testing.assert_allclose(float(got["objective"]), float(got["header_mse"])
                               + 0.01 * float(got["steering_rate_ms"]), rtol=1e-12)


@pytest.mark.slow
def test_gradient_through_the_episode_matches_finite_differences(short_field):
    """The derivative of the header MSE with respect to the output bias (the correction's
    constant part) through the whole episode equals a central difference (Richardson-
    extrapolated from steps h and h/2, so its truncation error is O(h^4): the saturating
    actuator makes the plain difference's O(h^2) error reach 1e-4 relative)."""
    mse, want = _episode_mse(short_field)
    value_and_grad = jax.jit(jax.value_and_grad(mse))  # one compile for all five points
    bias = jnp.zeros(1)
    value, grad = value_and_grad(bias)
    np.testing.assert_allclose(float(value), want, rtol=1e-6)
    grad = float(grad[0])
    def central(h: float) -> float:
        return (float(value_and_grad(bias + h)[0]) - float(value_and_grad(bias - h)[0])) / (2 * h)

    h = 1e-4
    central = (4.0 * central(h / 2) - central(h)) / 3.0
    assert abs(grad) > 1e-6
    np.testing.assert_allclose(grad, central, rtol=1e-4)


def test_the_field_objective_takes_the_header_on_passes_and_c1_on_turns():
    """On the field task (its info has the phase) a step's squared error is the header's on a
    pass (times 1 + double_cut_weight left of the line) and headland_weight x C1's squared
    offset in the headland; elsewhere the header's."""
    info = {"header_error": jnp.asarray([0.02, 0.5]), "lateral_offset": jnp.asarray([0.1, 0.3]),
            "phase": jnp.asarray([0.0, 1.0])}
    np.testing.assert_allclose(squared_error(info, 0.01), [0.02 ** 2, 0.01 * 0.3 ** 2])
    # left of the pass line (e > 0) the double-cut weight adds; right of it, nothing
    np.testing.assert_allclose(squared_error(info, 0.01, 1.0), [2 * 0.02 ** 2, 0.01 * 0.3 ** 2])
    right = {**info, "header_error": -info["header_error"]}
    np.testing.assert_allclose(squared_error(right, 0.01, 1.0), [0.02 ** 2, 0.01 * 0.3 ** 2])
    row = {k: v for k, v in info.items() if k != "phase"}
    np.testing.assert_allclose(squared_error(row, 0.01), [0.02 ** 2, 0.5 ** 2])
    with pytest.raises(ValueError, match="headland_weight must be >= 0"):
        APGConfig.from_dict({"headland_weight": -0.1})


def test_the_field_task_trains_with_apg_only():
    field = "HempHarvesterField-v2"
    with pytest.raises(ValueError, match="trains with --algo apg"):
        TrainArgs(algo="ppo", backend="jax", env_id=field).validate()
    with pytest.raises(ValueError, match="--field rectangle needs --env-id"):
        TrainArgs(field="rectangle").validate()
    with pytest.raises(ValueError, match="--passes must be >= 1"):
        TrainArgs(env_id=field, passes=0).validate()
    tag = run_task_tag(TrainArgs(env_id=field, field="random:7", gnss_faults=True))
    assert tag == "typical_gnss_random7"
    assert run_task_tag(TrainArgs(env_id=field, field="my/north.geojson")) == "typical_north"
    assert run_task_tag(TrainArgs()) == "typical"
    assert run_task_tag(TrainArgs(env_id=field, guidance="edge")) == "typical_rectangle_edge"
    with pytest.raises(ValueError, match="--guidance edge needs --env-id"):
        TrainArgs(guidance="edge").validate()
    from agents.training.settings import field_names

    assert field_names(TrainArgs(env_id=field, field="random:1, random:2")) == ["random:1",
                                                                              "random:2"]
    with pytest.raises(ValueError, match="empty field name"):
        field_names(TrainArgs(env_id=field, field="random:1,"))


@pytest.mark.slow
def test_a_field_episode_counts_until_its_last_pass_ends():
    """On the small field (one pass of 46 m) an episode's objective stops where the env
    truncates it, at the end of its last pass, though the scan runs on: the zero network's
    steps and path-error MSE are the `lqi` baseline's recorded episode (header error on the
    pass, C1's offset weighted in the headland)."""
    from hemp_env.envs.field.params import make_field_env_params

    params = make_field_env_params(FIELD, "typical", passes=1, start_pass=0,
                                   headland_width=HEADLAND, max_steps=600)
    config = APGConfig(n_envs=1, n_updates=1, headland_weight=0.01)
    kind = residual_core(params, config.residual_scale)
    size = kind.bounds(params)[0].shape[0]
    network = init_network(jax.random.key(0), size, config)
    key_data = jnp.asarray(keys_from_seeds([5], np.random.default_rng(0), None)[0])
    got = jax.jit(lambda k: episode(kind, params, config, network, _moments(size), k, 600))(
        key_data)
    lqi = run_episodes(base_lqi(params), params, [5])
    steps = int(lqi.length[0])
    assert not lqi.terminated[0] and steps < 600 and float(got["steps"]) == steps
    assert not bool(got["terminated"])
    phase = lqi.extra["phase"][0, 1:steps + 1]
    sq = np.where(phase > 0.5, 0.01 * lqi.lateral_offset[0, 1:steps + 1] ** 2,
                  lqi.header_error[0, 1:steps + 1] ** 2)
    assert 0 < np.mean(phase) < 1  # the entry in the headland, then the pass
    np.testing.assert_allclose(float(got["header_mse"]), np.mean(sq), rtol=1e-5)


def test_apg_settings_are_checked():
    with pytest.raises(ValueError, match="unknown APG setting"):
        APGConfig.from_dict({"n_env": 4})
    with pytest.raises(ValueError, match="residual_scale"):
        APGConfig.from_dict({"residual_scale": 0.0})
    with pytest.raises(ValueError, match="for the sb3 backend"):
        TrainArgs(algo="apg", backend="sb3").validate()
    with pytest.raises(ValueError, match="for the jax backend"):
        TrainArgs(algo="sac", backend="jax").validate()
    with pytest.raises(ValueError, match="batch_loss must be one of"):
        APGConfig.from_dict({"batch_loss": "median"})
    with pytest.raises(ValueError, match="steering_rate_weight must be >= 0"):
        APGConfig.from_dict({"steering_rate_weight": -1.0})
    with pytest.raises(ValueError, match="--steering-rate-weight needs --algo apg"):
        TrainArgs(algo="ppo", steering_rate_weight=0.01).validate()


@pytest.mark.slow
def test_a_fault_share_plays_part_of_the_batch_without_faults():
    """With `clean_params` the batch's first round(share x n_envs) episodes play through the
    GNSS faults and the rest on the fault-free env: the loss is the mean of the two episode
    sets' objectives, each as `episode` plays it; the share is checked."""
    from agents.jaxrl.apg import APGTrainer, make_episodes

    dense = {"float_rate": 1 / 4, "outage_rate": 1 / 2}
    faulty = make_env_params("typical", max_steps=STEPS, gnss_faults=dense,
                             observe_fix_quality=True)
    clean = make_env_params("typical", max_steps=STEPS, observe_fix_quality=True)
    config = APGConfig(n_envs=4, n_updates=1)
    kind = residual_core(faulty, config.residual_scale)
    size = kind.bounds(faulty)[0].shape[0]
    trainer = APGTrainer(config, kind, faulty, size, STEPS, [0], clean, fault_share=0.5)
    assert trainer.groups[0][1] == 2  # the faulty share of the batch
    params, moments = init_network(jax.random.key(0), size, config), _moments(size)
    from agents.common.episodes import episode_key_data

    keys = episode_key_data([3, 4, 5, 6])
    loss, out = jax.jit(trainer._loss)(params, moments, keys)
    one = jax.jit(make_episodes(kind, faulty, config, STEPS))(params, moments, keys)
    other = jax.jit(make_episodes(kind, clean, config, STEPS))(params, moments, keys)
    expected = np.concatenate([one["objective"][:2], other["objective"][2:]])
    np.testing.assert_allclose(out["objective"], expected, rtol=1e-6)
    np.testing.assert_allclose(float(loss), expected.mean(), rtol=1e-6)
    assert not np.allclose(one["objective"][2:], other["objective"][2:])  # the faults matter
    # the "log" batch loss: the mean of the episodes' log J
    logged = APGTrainer(dataclasses.replace(config, batch_loss="log"), kind, faulty, size,
                        STEPS, [0], clean, fault_share=0.5)
    np.testing.assert_allclose(float(jax.jit(logged._loss)(params, moments, keys)[0]),
                               np.mean(np.log(expected)), rtol=1e-6)
    with pytest.raises(ValueError, match="fault_share"):
        APGTrainer(config, kind, faulty, size, STEPS, [0], clean, fault_share=0.0)
    with pytest.raises(ValueError, match="--gnss-fault-share"):
        TrainArgs(gnss_fault_share=0.5).validate()


@pytest.mark.slow
def test_more_fields_share_the_batch():
    """With `more_fields` the batch is shared evenly among the tasks in order (3 episodes on 2
    tasks: 2 and 1), each part played as `episode` plays it on its own task and horizon; fewer
    episodes than tasks are refused."""
    from agents.common.episodes import episode_key_data
    from agents.jaxrl.apg import APGTrainer, make_episodes

    first = make_env_params("typical", max_steps=STEPS)
    second = make_env_params("hard", max_steps=STEPS + 10)
    config = APGConfig(n_envs=3, n_updates=1)
    kind = residual_core(first, config.residual_scale)
    size = kind.bounds(first)[0].shape[0]
    trainer = APGTrainer(config, kind, first, size, STEPS, [0],
                         more_fields=[(second, None, STEPS + 10)])
    assert [count for _, count in trainer.groups] == [2, 1]
    params, moments = init_network(jax.random.key(0), size, config), _moments(size)
    keys = episode_key_data([3, 4, 5])
    loss, out = jax.jit(trainer._loss)(params, moments, keys)
    one = jax.jit(make_episodes(kind, first, config, STEPS))(params, moments, keys[:2])
    other = jax.jit(make_episodes(kind, second, config, STEPS + 10))(params, moments, keys[2:])
    expected = np.concatenate([one["objective"], other["objective"]])
    np.testing.assert_allclose(out["objective"], expected, rtol=1e-6)
    np.testing.assert_allclose(float(loss), expected.mean(), rtol=1e-6)
    with pytest.raises(ValueError, match="fewer than the 2 fields"):
        APGTrainer(dataclasses.replace(config, n_envs=1), kind, first, size, STEPS, [0],
                   more_fields=[(second, None, STEPS)])


def test_candidate_recipes_add_their_memory_and_weight_to_the_shipped_recipe():
    from agents.common.hyperparams import load_hyperparams
    from agents.train import parse_args
    from agents.training.settings import STUDY_RECIPES

    for name, (base, weight, overrides) in STUDY_RECIPES.items():
        args, shipped = parse_args(["--recipe", name]), parse_args(["--recipe", base])
        assert args.steering_rate_weight == weight and args.env_id == shipped.env_id
        values = load_hyperparams("apg", args.env_id, args.hyperparams_file, args.hyperparams)
        config = APGConfig.from_dict(values)
        memory = (config.gru_size, config.history)
        assert memory == ((32, 0) if "gru_size=32" in overrides else (0, 4))
        assert config.n_updates == APGConfig.from_dict(load_hyperparams(
            "apg", shipped.env_id, shipped.hyperparams_file, shipped.hyperparams)).n_updates


@pytest.mark.slow
def test_apg_run_trains_saves_resumes_and_is_evaluated(tmp_path):
    run = tmp_path / "apg"
    common = ("--backend", "jax", "--algo", "apg", "--episode-steps", "30",
              "--eval-episodes", "2", "--final-eval-episodes", "2", "--baselines", "lqi",
              "--no-animate", "--no-progress-bar", "--eval-freq", "60")
    done = runner.train(*common, "--run-dir", str(run), "--hyperparams", "n_envs=2",
                        "n_updates=2")
    assert done.returncode == 0, done.stderr[-2000:]
    config = json.loads((run / "config.json").read_text())
    assert config["algo"] == "apg" and config["status"] == "complete"
    # the default learner (agents/hyperparams/apg.yml): the GRU residual of the shipped agent
    assert config["residual"] == {"base": "lqi", "scale": 0.3, "history": 0, "gru_size": 32}
    assert config["num_timesteps"] == 2 * 2 * 30 and "apg_residual" in config["final_eval"]
    assert (run / "model.npz").is_file() and list((run / "checkpoints").glob("state_*"))
    resumed = runner.train("--resume", str(run), "--total-timesteps", "240")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert "resuming" in resumed.stdout
    rows = (run / "progress.csv").read_text().strip().splitlines()
    assert [int(r.split(",")[0]) for r in rows[1:]] == [1, 2, 3, 4]
    assert json.loads((run / "config.json").read_text())["num_timesteps"] == 240


@pytest.mark.slow
def test_foresight_reference_improves_on_lqi_and_replays_exactly(short_field):
    """The foresight commands, replayed through `run_episodes`, give the optimised header RMS
    and no more than LQI's on the same episodes."""
    from agents.evaluation.metrics import policy_metrics
    from agents.oracle import foresight

    seeds = [3, 4]
    warm, best, result = foresight(short_field, seeds, iterations=5)
    assert result.history[-1] <= result.history[0]
    rms = policy_metrics(best)["header_rms_m"]
    np.testing.assert_allclose(rms, result.history[-1], rtol=1e-6)
    assert rms < policy_metrics(warm)["header_rms_m"]
    assert not best.terminated.any()


@pytest.mark.slow
def test_the_foresight_of_the_first_second_bounds_lqi_over_the_whole_episode(tmp_path):
    """`agents.oracle --duration 1`: the bound is the 1 s optimum's RMS x sqrt(1 / 60), and LQI's
    header RMS over the whole 60 s episodes of the same seeds is no lower."""
    from agents.common.tasks import task_params
    from agents.control.lqr import LQI_WEIGHT, LQRPolicy
    from agents.evaluation.metrics import policy_metrics
    from agents.oracle import main

    assert main(["--episodes", "2", "--episode-seed", "3", "--iterations", "5", "--duration",
                 "1", "--no-progress", "--out", str(tmp_path)]) == 0
    out = json.loads((tmp_path / "foresight.json").read_text())
    assert out["duration_s"] == 1.0 and out["episode_duration_s"] == 60.0
    assert out["foresight"]["header_rms_tracking_m"] is None  # no step after 10 s
    first_second = out["foresight"]["header_rms_m"]
    assert first_second <= out["lqi"]["header_rms_m"]
    np.testing.assert_allclose(out["whole_episode_bound_m"], first_second / np.sqrt(60.0))
    params = task_params()
    lqi = run_episodes(LQRPolicy(params, integral_weight=LQI_WEIGHT), params, [3, 4])
    assert policy_metrics(lqi)["header_rms_m"] >= out["whole_episode_bound_m"]
