"""ONNX export (`agents.export`, `agents.deployment`): onnxruntime's actions equal
the policy's own, for the shipped SB3 PPO residual and for JAX policies of every hidden
activation."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import onnx
import onnxruntime
import pytest

from agents import export
from agents.common import runs
from agents.deployment import controller, onnx_graph
from agents.evaluation.policies import PRETRAINED, load_trained_policy
from agents.jaxrl.config import PPOConfig
from agents.jaxrl.networks import init_params
from agents.jaxrl.normalization import RunningMoments
from agents.jaxrl.policy import JaxPolicy
from hemp_env.envs.common.observation import OBS_INDEX


def _observations(mean: np.ndarray, std: np.ndarray, n: int = 1000) -> np.ndarray:
    """Observations around the training distribution, some beyond the normaliser's clip."""
    rng = np.random.default_rng(0)
    return (mean + 3.0 * std * rng.standard_normal((n, mean.size))).astype(np.float32)


def _onnx_actions(path: Path, obs: np.ndarray) -> np.ndarray:
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return session.run(["steering_command"], {"observation": obs})[0]


@pytest.mark.parametrize("name", ["ppo_field", "ppo_hard", "ppo_curved"])
def test_the_shipped_sb3_residuals_export_with_their_lqi(tmp_path, name):
    """The shipped SB3 PPO agents (residuals on LQI) export as one stateful graph: the LQI law
    (on curved rows about the row's steady turn), SB3's network with its VecNormalize
    statistics and the clipped sum; fed its own `next_lqi_integral`, onnxruntime's commands
    over 80 steps of observations around the training distribution equal
    `ResidualPolicy.predict`'s within 1e-5."""
    from agents.control.lqi_residual import ResidualPolicy
    from agents.evaluation.policies import PRETRAINED_DIR
    from agents.sb3.policy import TrainedPolicy

    folder = PRETRAINED_DIR / name
    out = onnx_graph.export(folder, tmp_path / "ppo.onnx")
    policy = load_trained_policy(folder)
    assert isinstance(policy, ResidualPolicy) and isinstance(policy.network, TrainedPolicy)
    session = onnxruntime.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["observation", "lqi_integral"]
    rms = policy.network.normalizer.obs_rms
    n_obs = rms.mean.size - 2  # the network also sees LQI's integral and command
    rng = np.random.default_rng(2)
    obs = (rms.mean[:n_obs] + 0.5 * np.sqrt(rms.var[:n_obs])
           * rng.standard_normal((80, 2, n_obs))).astype(np.float32)
    state, integral = None, np.zeros((2, 1), np.float32)
    for t in range(80):
        want, state = policy.predict(obs[t], state, np.array([t == 0, t == 0]))
        got, integral = session.run(["steering_command", "next_lqi_integral"],
                                    {"observation": obs[t], "lqi_integral": integral})
        np.testing.assert_allclose(got, want, atol=1e-5)
        np.testing.assert_allclose(integral[:, 0], state, atol=1e-6)
    meta = {p.key: p.value for p in onnx.load(str(out)).metadata_props}
    assert meta["env_id"] == runs.read_config(folder)["env_id"]
    assert "header_error" in meta["observation"]


@pytest.mark.parametrize("activation", ["Tanh", "ReLU", "ELU", "LeakyReLU", "GELU", "SiLU"])
def test_jax_policy_exports(tmp_path, activation):
    config = PPOConfig.from_hyperparams({"n_envs": 4, "n_steps": 8, "batch_size": 8})
    params = init_params(jax.random.key(3), config, 17, 1)
    params["pi"][-1] = (params["pi"][-1][0] * 50.0, params["pi"][-1][1] + 0.1)  # not ~0
    rng = np.random.default_rng(1)
    moments = RunningMoments(jnp.asarray(rng.normal(size=17), jnp.float32),
                             jnp.asarray(rng.uniform(0.01, 2.0, 17), jnp.float32),
                             jnp.asarray(100.0))
    policy = JaxPolicy(params, moments, {"activation": activation, "norm_obs": True,
                                         "clip_obs": 10.0}, tmp_path)
    model = onnx_graph.onnx_model(controller.policy_controller(policy), {"source": "test"})
    path = tmp_path / "jax.onnx"
    onnx.save(model, str(path))
    obs = _observations(np.asarray(moments.mean), np.sqrt(np.asarray(moments.var)))
    want, _ = policy.predict(obs)
    assert np.abs(want).max() > 0.05
    np.testing.assert_allclose(_onnx_actions(path, obs), want, atol=1e-5)


def test_command_line(tmp_path, capsys):
    assert export.main([str(PRETRAINED / "best_model.zip"), "--out",
                        str(tmp_path / "best.onnx")]) == 0
    assert (tmp_path / "best.onnx").stat().st_size > 1000
    said = capsys.readouterr().out
    assert "(ppo_field/best_model.zip, HempHarvesterStraight-v2" in said
    assert "inputs: observation float32[batch, 17], lqi_integral float32[batch, 1]" in said
    assert "outputs: steering_command float32[batch, 1]" in said
    # the metadata names the model, not a path of this machine
    meta = {p.key: p.value for p in onnx.load(str(tmp_path / "best.onnx")).metadata_props}
    assert meta["source"] == "ppo_field/best_model.zip"
    assert export.main([str(tmp_path / "nowhere"), "--out", str(tmp_path / "x.onnx")]) == 2
    assert "error" in capsys.readouterr().err
    with pytest.raises(ValueError, match="cannot export"):
        controller.torch_layers([object()])


def _switching_fix(obs: np.ndarray, rng: np.random.Generator, column: int = -1) -> np.ndarray:
    """Set `column` of `obs` (T, N, D) (the fix quality: the last, on the field task the third
    from last) to a fix quality switching every 5 steps between RTK fixed, float and lost
    (fixed at the start); the dead reckoning's state at the start of a row (N, 4 + D)."""
    from agents.control.fix_aware import RECOVERY_STEPS

    steps, n = obs.shape[:2]
    quality = np.repeat(rng.choice([4.0, 4.0, 5.0, 0.0], size=(-(-steps // 5), n)), 5, axis=0)
    quality[0] = 4.0
    obs[:, :, column] = quality[:steps]
    i = OBS_INDEX
    return np.concatenate([obs[0][:, [i["y1"], i["header_error"]]],
                           np.full((n, 1), RECOVERY_STEPS, np.float32),
                           np.zeros((n, 1), np.float32), obs[0]], axis=1)


def test_a_memoryless_apg_residual_exports_as_a_stateful_controller(tmp_path):
    """An APG residual without memory of its own (a 64x64 MLP, its output layer made non-zero,
    on the fix-aware LQI of the shipped `apg_hard`'s run: every shipped agent has memory)
    exports with its LQI and its dead reckoning inside: fed its own `next_lqi_integral` and
    `next_dead_reckoning`, onnxruntime's commands over 80 steps of observations around the
    training distribution (two envs, the fix quality switching between RTK fixed, float and
    lost) equal `ResidualPolicy.predict`'s within 1e-5 and its integral the policy's."""
    import shutil

    from agents.evaluation.policies import PRETRAINED_DIR
    from agents.jaxrl.apg import APGConfig, init_network
    from agents.jaxrl.policy import load_policy_arrays, save_policy

    shipped = PRETRAINED_DIR / "apg_hard"
    folder = tmp_path / "mlp_run"
    folder.mkdir()
    for name in ("config.json", "env_params.json"):
        shutil.copy(shipped / name, folder / name)
    _, moments = load_policy_arrays(shipped / "model.npz")
    n_obs = len(runs.read_config(shipped)["env"]["observation"])
    network = init_network(jax.random.key(4), n_obs + 2,  # + LQI's integral and command
                           APGConfig(layers=(64, 64), gru_size=0))
    weight, bias = network["pi"][-1]
    network["pi"][-1] = (0.05 * jax.random.normal(jax.random.key(5), weight.shape), bias + 0.02)
    save_policy(folder / "model.npz", network, moments)
    out = onnx_graph.export(folder, tmp_path / "apg.onnx")
    policy = load_trained_policy(folder)
    assert policy.hidden_size == 0 and policy.history == 0
    session = onnxruntime.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["observation", "lqi_integral",
                                                      "dead_reckoning"]
    moments = policy.network.obs_moments
    rng = np.random.default_rng(1)
    obs = (np.asarray(moments.mean[:n_obs]) + 0.5 * np.sqrt(np.asarray(moments.var[:n_obs]))
           * rng.standard_normal((80, 2, n_obs))).astype(np.float32)
    reckoning = _switching_fix(obs, rng)
    state, integral = None, np.zeros((2, 1), np.float32)
    for t in range(80):
        want, state = policy.predict(obs[t], state, np.array([t == 0, t == 0]))
        got, integral, reckoning = session.run(
            ["steering_command", "next_lqi_integral", "next_dead_reckoning"],
            {"observation": obs[t], "lqi_integral": integral, "dead_reckoning": reckoning})
        np.testing.assert_allclose(got, want, atol=1e-5)
        np.testing.assert_allclose(integral[:, 0], state[1], atol=1e-6)
        np.testing.assert_allclose(reckoning[:, :2], state[0].position, atol=1e-6)
    assert np.ptp(state[1]) > 0  # the integral moved


@pytest.mark.parametrize("name", ["apg_field", "apg_hard", "apg_curved", "apg_whole_field"])
def test_shipped_agents_with_memory_export_with_it_and_the_dead_reckoning(tmp_path, name):
    """The straight-row agents of `field` and `hard` and the curved-row agent (GRUs) and the
    field agent (a 4-observation frame stack), with the dead reckoning and, on rows and fields,
    the steady-turn reference from the preview, export: fed its own integral, memory and dead
    reckoning, onnxruntime's commands over 60 steps of two envs (on rows of different,
    changing curvature; the fix quality switching) equal `ResidualPolicy.predict`'s within
    1e-5, and the memory the policy's."""
    from agents.evaluation.policies import PRETRAINED_DIR

    folder = PRETRAINED_DIR / name
    out = onnx_graph.export(folder, tmp_path / f"{name}.onnx")
    policy = load_trained_policy(folder)
    session = onnxruntime.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    memory = "gru_hidden" if policy.hidden_size else "past_observations"
    assert bool(policy.hidden_size) != bool(policy.history)
    names = [i.name for i in session.get_inputs()]
    assert names == ["observation", "lqi_integral", memory, "dead_reckoning"]
    d = session.get_inputs()[0].shape[1]
    moments = policy.network.obs_moments
    rng = np.random.default_rng(2)
    obs = (np.asarray(moments.mean[:d]) + 0.5 * np.sqrt(np.asarray(moments.var[:d]))
           * rng.standard_normal((60, 2, d))).astype(np.float32)
    if policy.lqi.preview is not None:
        start = policy.lqi.preview.start
        preview = slice(start, start + policy.lqi.preview.distances.size)
        # a tight left arc tightening and a tighter right one opening: the bend moves
        tightening = np.linspace(0.5, 1.0, 60, dtype=np.float32)[:, None]
        obs[:, 0, preview] = tightening / 40.0
        obs[:, 1, preview] = -tightening[::-1] / 15.0
    column = runs.read_config(folder)["env"]["observation"].index("fix_quality")
    reckoning = _switching_fix(obs, rng, column=column)
    state, integral = None, np.zeros((2, 1), np.float32)
    if policy.hidden_size:
        kept = np.zeros((2, policy.hidden_size), np.float32)
    else:
        kept = np.tile(obs[0], (1, policy.history))  # the first observation repeated
    start = onnx_graph.start_inputs(out, obs[0])  # the documented start, from the file alone
    assert list(start) == names
    for got, want in zip(start.values(), [obs[0], integral, kept, reckoning], strict=True):
        np.testing.assert_array_equal(got, want)
    with pytest.raises(ValueError, match=f"observations of {d} values"):
        onnx_graph.start_inputs(out, obs[0, :, :-1])
    for t in range(60):
        want, state = policy.predict(obs[t], state, np.array([t == 0, t == 0]))
        got, integral, kept, reckoning = session.run(
            ["steering_command", "next_lqi_integral", f"next_{memory}", "next_dead_reckoning"],
            {"observation": obs[t], "lqi_integral": integral, memory: kept,
             "dead_reckoning": reckoning})
        np.testing.assert_allclose(got, want, atol=1e-5)
        np.testing.assert_allclose(integral[:, 0], state[1], atol=1e-6)
        np.testing.assert_allclose(kept, state[2].reshape(2, -1), atol=1e-6)


@pytest.mark.parametrize("name", ["GELU", "SiLU", "LeakyReLU", "ELU"])
def test_torch_activations_export(tmp_path, name):
    """An SB3-style torch MLP with each activation gives onnxruntime's outputs = torch's."""
    import torch

    torch.manual_seed(0)
    layers = torch.nn.Sequential(torch.nn.Linear(17, 32), getattr(torch.nn, name)(),
                                 torch.nn.Linear(32, 1))
    weights, activation, squash = controller.torch_layers(layers)
    mlp = controller.TorchMLP(weights, activation, squash, None, None, None)
    path = tmp_path / f"{name}.onnx"
    onnx.save(onnx_graph.onnx_model(controller.policy_controller(mlp), {"source": "test"}),
              str(path))
    obs = _observations(np.zeros(17), np.ones(17), n=200)
    with torch.no_grad():
        want = np.clip(layers(torch.as_tensor(obs)).numpy(), -1.0, 1.0)
    np.testing.assert_allclose(_onnx_actions(path, obs), want, atol=1e-5)
