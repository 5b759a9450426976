"""Export a trained steering policy to ONNX, for a tractor's guidance computer.

    python -m agents.export RUN_DIR --out policy.onnx            # the run's model
    python -m agents.export RUN_DIR/best_model.zip --out best.onnx

The ONNX graph is the deterministic policy with its observation normalisation inside: input
`observation` float32 (N, D) in the env's raw observation layout (the run's `config.json`
lists it; also in the model's metadata `observation`), output `steering_command` float32 (N, 1)
in [-1, 1] (times the max steering angle, 30 deg, is the target front-wheel angle, + left).
Nodes: (obs - mean) / sqrt(var + eps) clipped to +-clip_obs (VecNormalize's statistics, or the
JAX normaliser's), the actor's MLP (MatMul, Add, Tanh/Relu/Elu), SAC's tanh squash, a clip to
[-1, 1]. Any ONNX runtime runs it (`onnxruntime.InferenceSession(path).run(None,
{"observation": obs})`), at the env's control rate `ctrl_dt` (0.1 s). Memory-free policies only:
a policy that keeps a recurrent state is refused. Needs `onnx` (`pip install "hemp_env[export]"`).

Supported: SB3 PPO/A2C (`MlpPolicy`), SAC and TD3 runs, and JAX PPO runs (`--backend jax`).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

OPSET = 17
"""ONNX opset of the exported graph."""
ACTIVATIONS = {"Tanh": "Tanh", "ReLU": "Relu", "ELU": "Elu"}
"""Activation names (torch class / JAX backend) -> ONNX operator."""


class PolicyArrays(NamedTuple):
    """A deterministic MLP policy as arrays: layers [(W (in, out), b (out,))], hidden
    activation (ONNX op name), squash (tanh on the output, SAC/TD3), the normaliser's mean,
    std = sqrt(var + eps) (D,) and clip (None: no normalisation)."""

    layers: list[tuple[np.ndarray, np.ndarray]]
    activation: str
    squash: bool
    mean: np.ndarray | None
    std: np.ndarray | None
    clip: float | None


def _torch_layers(modules: Any) -> tuple[list[tuple[np.ndarray, np.ndarray]], str | None, bool]:
    """(layers, activation, ends with tanh) of a sequence of torch Linear/activation modules."""
    import torch

    layers, activation, squash = [], None, False
    items = list(modules)
    for i, module in enumerate(items):
        if isinstance(module, torch.nn.Linear):
            layers.append((module.weight.detach().cpu().numpy().T.astype(np.float32),
                           module.bias.detach().cpu().numpy().astype(np.float32)))
        elif type(module).__name__ in ACTIVATIONS:
            if i == len(items) - 1 and type(module).__name__ == "Tanh":
                squash = True
            else:
                activation = ACTIVATIONS[type(module).__name__]
        else:
            raise ValueError(f"cannot export a {type(module).__name__} layer")
    return layers, activation, squash


def sb3_arrays(policy: Any) -> PolicyArrays:
    """`PolicyArrays` of an `agents.runs.TrainedPolicy` (SB3 PPO/A2C, SAC, TD3)."""
    import torch

    model = policy.model
    net = model.policy
    if getattr(net, "features_extractor", None) is not None and type(
            net.features_extractor).__name__ != "FlattenExtractor":
        raise ValueError(f"cannot export the {type(net.features_extractor).__name__} features")
    if hasattr(net, "mlp_extractor"):  # on-policy actor-critic: action_net(policy_net(obs))
        if getattr(net, "use_sde", False):
            raise ValueError("cannot export a gSDE policy")
        hidden, activation, _ = _torch_layers(net.mlp_extractor.policy_net)
        head, _, _ = _torch_layers([net.action_net])
        layers, squash = hidden + head, False
    elif hasattr(net, "actor") and hasattr(net.actor, "latent_pi"):  # SAC: tanh(mu(latent))
        hidden, activation, _ = _torch_layers(net.actor.latent_pi)
        head, _, _ = _torch_layers([net.actor.mu])
        layers, squash = hidden + head, True
    elif hasattr(net, "actor") and isinstance(net.actor.mu, torch.nn.Sequential):  # TD3
        layers, activation, squash = _torch_layers(net.actor.mu)
    else:
        raise ValueError(f"cannot export the policy {type(net).__name__}")
    low, high = model.action_space.low, model.action_space.high
    if not (np.allclose(low, -1.0) and np.allclose(high, 1.0)):
        raise ValueError("only policies with the Box(-1, 1) action space can be exported")
    norm = policy.normalizer
    if norm is not None and norm.norm_obs:
        mean = norm.obs_rms.mean.astype(np.float32)
        std = np.sqrt(norm.obs_rms.var + norm.epsilon).astype(np.float32)
        clip = float(norm.clip_obs)
    else:
        mean = std = clip = None
    return PolicyArrays(layers, activation or "Tanh", squash, mean, std, clip)


def jax_arrays(policy: Any) -> PolicyArrays:
    """`PolicyArrays` of an `agents.jaxrl.policy.JaxPolicy` (EPSILON as its normaliser)."""
    from agents.jaxrl.normalization import EPSILON

    layers = [(np.asarray(w, np.float32), np.asarray(b, np.float32))
              for w, b in policy.params["pi"]]
    if policy.norm_obs:
        mean = np.asarray(policy.obs_moments.mean, np.float32)
        std = np.sqrt(np.asarray(policy.obs_moments.var) + EPSILON).astype(np.float32)
        clip = policy.clip_obs
    else:
        mean = std = clip = None
    return PolicyArrays(layers, ACTIVATIONS[policy.activation], False, mean, std, clip)


def onnx_model(arrays: PolicyArrays, metadata: dict[str, str]) -> Any:
    """The ONNX `ModelProto` of the policy (see the module docstring)."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    initializers, nodes = [], []

    def constant(name: str, value: Any) -> str:
        initializers.append(numpy_helper.from_array(np.asarray(value, np.float32), name))
        return name

    x = "observation"
    if arrays.mean is not None:
        nodes += [helper.make_node("Sub", [x, constant("obs_mean", arrays.mean)], ["centred"]),
                  helper.make_node("Div", ["centred", constant("obs_std", arrays.std)],
                                   ["scaled"]),
                  helper.make_node("Clip", ["scaled", constant("clip_low", -arrays.clip),
                                            constant("clip_high", arrays.clip)], ["normalised"])]
        x = "normalised"
    for i, (weight, bias) in enumerate(arrays.layers):
        nodes += [helper.make_node("MatMul", [x, constant(f"w{i}", weight)], [f"mm{i}"]),
                  helper.make_node("Add", [f"mm{i}", constant(f"b{i}", bias)], [f"z{i}"])]
        x = f"z{i}"
        if i < len(arrays.layers) - 1:
            nodes.append(helper.make_node(arrays.activation, [x], [f"h{i}"]))
            x = f"h{i}"
    if arrays.squash:
        nodes.append(helper.make_node("Tanh", [x], ["squashed"]))
        x = "squashed"
    nodes.append(helper.make_node("Clip", [x, constant("action_low", -1.0),
                                           constant("action_high", 1.0)], ["steering_command"]))
    n_obs, n_act = arrays.layers[0][0].shape[0], arrays.layers[-1][0].shape[1]
    graph = helper.make_graph(
        nodes, "hemp_env_steering_policy",
        [helper.make_tensor_value_info("observation", TensorProto.FLOAT, ["batch", n_obs])],
        [helper.make_tensor_value_info("steering_command", TensorProto.FLOAT,
                                       ["batch", n_act])], initializers)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                              producer_name="hemp_env")
    for key, value in metadata.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(model)
    return model


def export(path: str | Path, out: str | Path) -> Path:
    """Write the ONNX model of the policy at `path` (a run folder or a model file in one)."""
    import onnx

    from agents import runs
    from agents.jaxrl.policy import JaxPolicy

    policy = runs.load_trained_policy(path)
    arrays = jax_arrays(policy) if isinstance(policy, JaxPolicy) else sb3_arrays(policy)
    config = runs.read_config(runs.run_folder_of(Path(path)))
    env = config.get("env", {})
    metadata = {"env_id": str(env.get("env_id")), "hemp_env_version":
                str(env.get("hemp_env_version")), "observation": json.dumps(
                    env.get("observation", [])), "source": str(Path(path)),
                "ctrl_dt_s": str(runs.load_env_params(runs.run_folder_of(Path(path))).ctrl_dt),
                "action": "steering command in [-1, 1] x max_steering_angle (+ left)"}
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(onnx_model(arrays, metadata), str(out))
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.export",
                                     description="Export a trained policy to ONNX.")
    parser.add_argument("path", help="run folder or model file (.zip, .npz) inside one")
    parser.add_argument("--out", default="policy.onnx", help="ONNX file to write")
    args = parser.parse_args(argv)
    try:
        out = export(args.path, args.out)
    except (ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
