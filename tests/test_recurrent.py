"""The recurrent residual (`agents.jaxrl.recurrent`): the cell is PyTorch's `GRUCell`, its
gradient through time equals finite differences, the evaluation policy carries and resets its
hidden state, it saves and loads exactly, and the ONNX graph steps as the policy does; (slow)
APG's GRU episode through the simulator starts at LQI and its gradient equals finite
differences."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from agents.control.lqi_residual import ResidualPolicy
from agents.jaxrl.normalization import RunningMoments
from agents.jaxrl.policy import JaxPolicy, load_policy_arrays, save_policy
from agents.jaxrl.recurrent import (
    gru_cell,
    hidden_size,
    init_recurrent,
    input_size,
    is_recurrent,
    recurrent_action,
)
from hemp_env.envs.common.env_params import make_env_params

SETTINGS = {"activation": "Tanh", "norm_obs": True, "clip_obs": 10.0}


def _params(input_dim: int, layers: tuple[int, ...], hidden: int, seed: int = 0,
            dtype=jnp.float32):
    """Random recurrent parameters with a non-zero head and biases (a trained-like network)."""
    params = init_recurrent(jax.random.key(seed), input_dim, layers, hidden)
    leaves, tree = jax.tree_util.tree_flatten(params)
    keys = jax.random.split(jax.random.key(seed + 1), len(leaves))
    leaves = [(x + 0.3 * jax.random.normal(k, x.shape)).astype(dtype)
              for x, k in zip(leaves, keys, strict=True)]
    return jax.tree_util.tree_unflatten(tree, leaves)


def test_cell_is_pytorch_gru_cell():
    import torch

    params = _params(5, (), 4)
    cell = torch.nn.GRUCell(5, 4)
    gru = {k: np.asarray(v, np.float32) for k, v in params["gru"].items()}
    with torch.no_grad():
        cell.weight_ih.copy_(torch.tensor(gru["wx"].T.copy()))
        cell.weight_hh.copy_(torch.tensor(gru["wh"].T.copy()))
        cell.bias_ih.copy_(torch.tensor(gru["bx"]))
        cell.bias_hh.copy_(torch.tensor(gru["bh"]))
        rng = np.random.default_rng(0)
        x = rng.standard_normal((7, 5)).astype(np.float32)
        h = rng.uniform(-1, 1, (7, 4)).astype(np.float32)
        want = cell(torch.as_tensor(x), torch.as_tensor(h)).numpy()
    np.testing.assert_allclose(np.asarray(gru_cell(params["gru"], jnp.asarray(x),
                                                   jnp.asarray(h))), want, atol=1e-6)


def test_gradient_through_time_matches_finite_differences():
    """d/de of a loss over an 8-step sequence (actions and the final hidden state) at params +
    e v, v a random direction over every array, equals the central difference (float64)."""
    params = _params(3, (4,), 3, dtype=jnp.float64)
    xs = jax.random.normal(jax.random.key(5), (8, 3), jnp.float64)
    leaves, tree = jax.tree_util.tree_flatten(params)
    keys = jax.random.split(jax.random.key(6), len(leaves))
    direction = jax.tree_util.tree_unflatten(
        tree, [jax.random.normal(k, x.shape, x.dtype) for x, k in zip(leaves, keys,
                                                                      strict=True)])

    def loss(e):
        p = jax.tree_util.tree_map(lambda a, b: a + e * b, params, direction)

        def body(h, x):
            action, h = recurrent_action(p, x, h, "Tanh")
            return h, action[0]

        h, actions = jax.lax.scan(body, jnp.zeros(3, jnp.float64), xs)
        return jnp.sum(actions ** 2) + jnp.sum(jnp.sin(h))

    grad = float(jax.grad(loss)(0.0))
    h = 1e-5
    central = (float(loss(h)) - float(loss(-h))) / (2 * h)
    assert abs(grad) > 1e-3
    np.testing.assert_allclose(grad, central, rtol=1e-7)


def _moments(size: int) -> RunningMoments:
    rng = np.random.default_rng(3)
    return RunningMoments(jnp.asarray(0.01 * rng.standard_normal(size), jnp.float32),
                          jnp.asarray(rng.uniform(1e-4, 1e-2, size), jnp.float32),
                          jnp.asarray(100.0, jnp.float32))


def _observations(steps: int, n: int, size: int = 17) -> np.ndarray:
    rng = np.random.default_rng(4)
    obs = (0.05 * rng.standard_normal((steps, n, size))).astype(np.float32)
    obs[..., 13] = 1.54  # the speed
    return obs


def test_policy_carries_and_resets_its_hidden_state(tmp_path):
    """Two envs see the same observations; env 1 starts a new episode at step 4: from there its
    commands are those of a fresh policy on the rest of the sequence, env 0's differ (its
    memory of steps 0-3), and the state is (integral, hidden (N, H))."""
    field = make_env_params("typical")
    network = JaxPolicy(_params(19, (16,), 8), _moments(19), SETTINGS, tmp_path)
    policy = ResidualPolicy(network, field, 0.3)
    obs = np.repeat(_observations(10, 1), 2, axis=1)
    state, got = None, []
    for t in range(10):
        action, state = policy.predict(obs[t], state, np.array([t == 0, t in (0, 4)]))
        got.append(action)
    assert len(state) == 2 and state[1].shape == (2, 8) and np.abs(state[1]).max() > 0.01
    fresh, want = None, []
    for t in range(4, 10):
        action, fresh = policy.predict(obs[t, 1:], fresh, np.array([t == 4]))
        want.append(action)
    np.testing.assert_allclose(np.array(got[4:])[:, 1], np.array(want)[:, 0], atol=1e-6)
    assert np.abs(np.array(got[4:])[:, 0] - np.array(got[4:])[:, 1]).max() > 1e-4


def test_save_load_round_trip(tmp_path):
    params, moments = _params(19, (16,), 8), _moments(19)
    path = save_policy(tmp_path / "model.npz", params, moments)
    loaded, loaded_moments = load_policy_arrays(path)
    assert is_recurrent(loaded) and hidden_size(loaded) == 8 and input_size(loaded) == 19
    for a, b in zip(jax.tree_util.tree_leaves(params), jax.tree_util.tree_leaves(loaded),
                    strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_array_equal(np.asarray(loaded_moments.var), np.asarray(moments.var))
    obs = _observations(1, 5, 19)[0]
    hidden = np.full((5, 8), 0.2, np.float32)
    want = JaxPolicy(params, moments, SETTINGS, path).predict(obs, hidden)
    got = JaxPolicy(loaded, loaded_moments, SETTINGS, path).predict(obs, hidden)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])


@pytest.mark.parametrize("task", ["apg_field", "apg_curved"])
def test_onnx_graph_steps_as_the_policy(tmp_path, task):
    """Fed its own integral and hidden state, onnxruntime's commands over 40 steps of two envs
    equal `ResidualPolicy.predict`'s within 1e-5, its hidden state the policy's: on the
    straight task and on curved rows (the preview in the input, two arcs of different
    curvature; the env params of the shipped agents' runs)."""
    import onnxruntime

    from agents.common import runs
    from agents.control.fix_aware import observing_fix_quality
    from agents.deployment import onnx_graph
    from agents.deployment.controller import deployed_controller
    from agents.evaluation.policies import PRETRAINED_DIR

    # the shipped runs' env params without the fix quality (the GRU here, the dead reckoning's
    # graph in tests/test_export.py)
    params = observing_fix_quality(runs.load_env_params(PRETRAINED_DIR / task), False)
    size = len([name for name in runs.read_config(PRETRAINED_DIR / task)["env"]["observation"]
                if name != "fix_quality"])
    network = JaxPolicy(_params(size + 2, (16,), 8), _moments(size + 2), SETTINGS, tmp_path)
    policy = ResidualPolicy(network, params, 0.3)
    model = onnx_graph.onnx_model(deployed_controller(policy), {"source": "test"})
    session = onnxruntime.InferenceSession(model.SerializeToString(),
                                           providers=["CPUExecutionProvider"])
    assert [i.name for i in session.get_inputs()] == ["observation", "lqi_integral",
                                                      "gru_hidden"]
    obs = _observations(40, 2, size)
    if policy.lqi.preview is not None:
        preview = slice(policy.lqi.preview.start, size)
        obs[:, 0, preview], obs[:, 1, preview] = 1 / 40.0, -1 / 15.0
    state, integral, hidden = None, np.zeros((2, 1), np.float32), np.zeros((2, 8), np.float32)
    for t in range(40):
        want, state = policy.predict(obs[t], state, np.array([t == 0, t == 0]))
        got, integral, hidden = session.run(
            ["steering_command", "next_lqi_integral", "next_gru_hidden"],
            {"observation": obs[t], "lqi_integral": integral, "gru_hidden": hidden})
        np.testing.assert_allclose(got, want, atol=1e-5)
        np.testing.assert_allclose(hidden, state[1], atol=1e-5)
    assert np.ptp(hidden) > 0.01


@pytest.mark.slow
def test_apg_gru_episode_starts_at_lqi_and_its_gradient_matches_finite_differences():
    """Through the simulator (40 steps of episode 7): the GRU residual with its zero head plays
    LQI (the header MSE of `run_episodes`' lqi baseline); with a non-zero network, the
    derivative of the header MSE along a random direction over all the network's arrays
    (backpropagation through the GRU and the simulator over the episode) equals a
    Richardson-extrapolated central difference."""
    from agents.control.lqi_residual import base_lqi, residual_core
    from agents.evaluation.rollout import run_episodes
    from agents.jaxrl.apg import APGConfig, episode, init_network
    from hemp_env.wrappers.vector import keys_from_seeds

    steps = 40
    short = make_env_params("typical", max_steps=steps)
    config = APGConfig(n_envs=1, n_updates=1, layers=(16,), gru_size=8)
    kind = residual_core(short, config.residual_scale)
    size = kind.bounds(short)[0].shape[0]
    moments = RunningMoments(jnp.zeros(size), jnp.ones(size), jnp.asarray(1.0))
    key_data = jnp.asarray(keys_from_seeds([7], np.random.default_rng(0), None)[0])
    zero = jax.tree_util.tree_map(lambda x: x.astype(jnp.float64),
                                  init_network(jax.random.key(0), size, config))
    trained = jax.tree_util.tree_map(lambda a, b: 0.1 * b.astype(jnp.float64),
                                     zero, _params(size, (16,), 8, seed=2))
    leaves, tree = jax.tree_util.tree_flatten(zero)
    keys = jax.random.split(jax.random.key(9), len(leaves))
    direction = jax.tree_util.tree_unflatten(
        tree, [jax.random.normal(k, x.shape, jnp.float64) for x, k in zip(leaves, keys,
                                                                          strict=True)])

    def mse(params, e):
        p = jax.tree_util.tree_map(lambda a, b: a + e * b, params, direction)
        return episode(kind, short, config, p, moments, key_data, steps)["header_mse"]

    value_and_grad = jax.jit(jax.value_and_grad(mse, argnums=1))
    lqi = run_episodes(base_lqi(short), short, [7])
    np.testing.assert_allclose(float(value_and_grad(zero, 0.0)[0]),
                               np.mean(lqi.header_error[0, 1:] ** 2), rtol=1e-6)
    value, grad = value_and_grad(trained, 0.0)

    def central(h: float) -> float:
        return (float(value_and_grad(trained, h)[0])
                - float(value_and_grad(trained, -h)[0])) / (2 * h)

    h = 1e-4
    estimate = (4.0 * central(h / 2) - central(h)) / 3.0
    assert abs(float(grad)) > 1e-8
    np.testing.assert_allclose(float(grad), estimate, rtol=1e-4)
