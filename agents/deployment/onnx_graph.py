"""A trained steering policy as an ONNX graph, for a tractor's guidance computer.

The command is `python -m agents.export`. The graph is converted by jax2onnx from the
controller's own `jax.numpy` step (`agents.deployment.controller.deployed_controller`): the
deterministic policy with its observation normalisation, and for a residual policy the LQI law
(on curved rows about the steady turn, computed from the observation's preview), the frame
stack, the GRU cell and the dead reckoning, the same functions training and evaluation run.
Inputs and outputs are float32 (N, width) with a free batch axis N: `observation` in the env's
raw observation layout (the run's `config.json` lists it; also the model's metadata
`observation`) and `steering_command` in [-1, 1] (times the max steering angle, 30 deg, is the
target front-wheel angle, + left), and for a stateful controller the state inputs with their
`next_` outputs to feed back at the next step (their layouts and start values:
`agents.deployment.controller`). Any ONNX runtime runs it
(`onnxruntime.InferenceSession(path).run(None, {"observation": obs, ...})`), at the env's
control rate `ctrl_dt` (0.1 s). Needs `onnx` and `jax2onnx` (`pip install "hemp_env[export]"`).

Supported: SB3 PPO/A2C (`MlpPolicy`), SAC and TD3 runs, JAX PPO runs (`--backend jax`), and
residual-on-LQI runs (`--residual-scale`, `--algo apg`) on every task, with or without an
observation history, a GRU or the fix quality observed.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from agents.common import runs
from agents.deployment.controller import DeployedController, deployed_controller
from agents.evaluation.policies import load_trained_policy, trained_path
from hemp_env import canonical_env_id

OPSET = 17
"""ONNX opset of the exported graph."""
BATCH = "batch"
"""Name of the free batch axis of every input and output."""


def onnx_model(controller: DeployedController, metadata: dict[str, str]) -> Any:
    """The checked ONNX `ModelProto` of `controller` (jax2onnx), `metadata` in its
    `metadata_props`."""
    import jax
    import onnx
    from jax2onnx import to_onnx

    # onnx_ir reports untyped shape constants it leaves out of the file: not ours to act on
    logging.getLogger("onnx_ir").setLevel(logging.ERROR)

    (batch,) = jax.export.symbolic_shape(BATCH)  # one symbol for every input's batch axis
    specs = [jax.ShapeDtypeStruct((batch, width), np.float32) for _, width in controller.inputs]
    with jax.enable_x64(False):  # a float32 graph, whatever the caller's JAX precision
        model = to_onnx(controller.step, specs, model_name="hemp_env_steering_policy",
                        opset=OPSET, input_names=[name for name, _ in controller.inputs],
                        output_names=[name for name, _ in controller.outputs])
    model.producer_name = "hemp_env"
    del model.metadata_props[:]
    for key, value in metadata.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(model)
    return model


def start_inputs(path: str | Path, observation: Any) -> dict[str, np.ndarray]:
    """The state inputs of the exported controller at `path` at the start of a row, for the
    first observations (N, D) (or (D,)): `lqi_integral` 0, `past_observations` the first
    observation repeated, `gru_hidden` 0, `dead_reckoning` [y1, header error,
    `RECOVERY_STEPS`, 0, the observation] (`agents.deployment.controller`), each float32 (N, w),
    with `observation` itself, so `session.run(None, start_inputs(path, obs))` is the first
    step."""
    import onnx

    from agents.control.fix_aware import CHANNELS, RECOVERY_STEPS

    model = onnx.load(str(path), load_external_data=False)
    layout = json.loads({p.key: p.value for p in model.metadata_props}["observation"])
    obs = np.atleast_2d(np.asarray(observation, np.float32))
    if obs.shape[1] != len(layout):
        raise ValueError(f"the controller takes observations of {len(layout)} values "
                         f"({', '.join(layout)}), got {obs.shape[1]}")
    n, feeds = obs.shape[0], {"observation": obs}
    for value in model.graph.input[1:]:
        width = value.type.tensor_type.shape.dim[1].dim_value
        if value.name == "past_observations":
            feeds[value.name] = np.tile(obs, (1, width // obs.shape[1]))
        elif value.name == "dead_reckoning":
            position = obs[:, [layout.index(name) for name in CHANNELS]]
            feeds[value.name] = np.concatenate(
                [position, np.full((n, 1), RECOVERY_STEPS, np.float32),
                 np.zeros((n, 1), np.float32), obs], axis=1)
        else:  # lqi_integral, gru_hidden
            feeds[value.name] = np.zeros((n, width), np.float32)
    return feeds


def _ctrl_dt(params: Any) -> float:
    from hemp_env.wrappers.vector import core_of

    return float(core_of(params).per_env(params).ctrl_dt)


def export(path: str | Path, out: str | Path) -> Path:
    """Write the ONNX model of the policy at `path` (a run folder, a model file in one or a
    shipped agent's name); the metadata name the current env id."""
    import onnx

    from agents.control.lqi_residual import ResidualPolicy

    path = trained_path(path)
    if not path.exists():
        raise FileNotFoundError(f"{str(path)!r} does not exist: give a run folder or a model "
                                f"file (.zip, .npz) inside one")
    policy = load_trained_policy(path)
    folder = runs.run_folder_of(Path(path))
    config = runs.read_config(folder)
    env = config.get("env", {})
    # the model's name (its run folder's, and the file in it), not a path of this machine
    source = folder.name if Path(path).is_dir() else f"{folder.name}/{Path(path).name}"
    metadata = {"env_id": canonical_env_id(str(env.get("env_id"))), "hemp_env_version":
                str(env.get("hemp_env_version")), "observation": json.dumps(
                    env.get("observation", [])), "source": source,
                "ctrl_dt_s": str(_ctrl_dt(runs.load_env_params(runs.run_folder_of(Path(path))))),
                "action": "steering command in [-1, 1] x max_steering_angle (+ left)"}
    if isinstance(policy, ResidualPolicy):
        metadata["residual"] = json.dumps(config.get("residual"))
    model = onnx_model(deployed_controller(policy), metadata)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(model, str(out))
    return out
