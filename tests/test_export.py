"""ONNX export (`agents.export`): onnxruntime's actions equal the policy's own on 1000
observations, for the shipped SB3 PPO and for a JAX PPO policy."""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import onnx
import onnxruntime
import pytest

from agents import export
from agents.evaluate import PRETRAINED
from agents.jaxrl.config import PPOConfig
from agents.jaxrl.networks import init_params
from agents.jaxrl.normalization import RunningMoments
from agents.jaxrl.policy import JaxPolicy
from agents.runs import load_trained_policy


def _observations(mean: np.ndarray, std: np.ndarray, n: int = 1000) -> np.ndarray:
    """Observations around the training distribution, some beyond the normaliser's clip."""
    rng = np.random.default_rng(0)
    return (mean + 3.0 * std * rng.standard_normal((n, mean.size))).astype(np.float32)


def _onnx_actions(path: Path, obs: np.ndarray) -> np.ndarray:
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return session.run(["steering_command"], {"observation": obs})[0]


def test_shipped_ppo_exports_with_its_normalisation(tmp_path):
    out = export.export(PRETRAINED, tmp_path / "ppo.onnx")
    policy = load_trained_policy(PRETRAINED)
    rms = policy.normalizer.obs_rms
    obs = _observations(rms.mean, np.sqrt(rms.var))
    want, _ = policy.predict(obs)
    got = _onnx_actions(out, obs)
    assert got.shape == (1000, 1)
    np.testing.assert_allclose(got, want, atol=1e-5)
    meta = {p.key: p.value for p in onnx.load(str(out)).metadata_props}
    assert meta["env_id"] == "HempHarvester-v0" and "header_error" in meta["observation"]


def test_jax_policy_exports(tmp_path):
    config = PPOConfig.from_hyperparams({"n_envs": 4, "n_steps": 8, "batch_size": 8})
    params = init_params(jax.random.key(3), config, 17, 1)
    params["pi"][-1] = (params["pi"][-1][0] * 50.0, params["pi"][-1][1] + 0.1)  # not ~0
    rng = np.random.default_rng(1)
    moments = RunningMoments(jnp.asarray(rng.normal(size=17), jnp.float32),
                             jnp.asarray(rng.uniform(0.01, 2.0, 17), jnp.float32),
                             jnp.asarray(100.0))
    policy = JaxPolicy(params, moments, {"activation": "Tanh", "norm_obs": True,
                                         "clip_obs": 10.0}, tmp_path)
    model = export.onnx_model(export.jax_arrays(policy), {"source": "test"})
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
    assert export.main([str(tmp_path / "nowhere"), "--out", str(tmp_path / "x.onnx")]) == 2
    assert "error" in capsys.readouterr().err
    with pytest.raises(ValueError, match="cannot export"):
        export._torch_layers([object()])
