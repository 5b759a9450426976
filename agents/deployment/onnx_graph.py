"""A trained steering policy as an ONNX graph, for a tractor's guidance computer.

The command is `python -m agents.export`. The ONNX graph is the deterministic policy with its
observation normalisation inside: input `observation` float32 (N, D) in the env's raw observation
layout (the run's `config.json` lists it; also in the model's metadata `observation`), output
`steering_command` float32 (N, 1) in [-1, 1] (times the max steering angle, 30 deg, is the target
front-wheel angle, + left). Nodes: (obs - mean) / sqrt(var + eps) clipped to +-clip_obs
(VecNormalize's statistics, or the JAX normaliser's), the actor's MLP (MatMul, Add and the hidden
activation: any of `agents.common.hyperparams.ACTIVATION_NAMES`, GELU and SiLU written out of
elementary nodes), SAC's tanh squash, a clip to [-1, 1]. Any ONNX runtime runs it
(`onnxruntime.InferenceSession(path).run(None, {"observation": obs})`), at the env's control rate
`ctrl_dt` (0.1 s). Needs `onnx` (`pip install "hemp_env[export]"`).

Supported: SB3 PPO/A2C (`MlpPolicy`), SAC and TD3 runs, JAX PPO runs (`--backend jax`), and
residual-on-LQI runs (`--residual-scale`, `--algo apg`) on both tasks, with or without an
observation history. A residual graph holds the whole controller: the LQI law of
`agents.control.lqr` (its state from the observation, the trim and the gains of
`LQRPolicy.command`; on curved rows the steady-turn reference of `LQRPolicy.reference`, read
from the observation's preview at C1 and a table of `steady_turn` over the curvatures the
aggregate can follow), the network on the observation, LQI's scaled integral and command (and
the frame stack), and the clipped sum. It is stateful: a second input `lqi_integral` (N, 1)
(m s, 0 at the start of a row) with the output `next_lqi_integral` to feed back at the next
step, and with a history K a third input `past_observations` (N, K D) (the K previous raw
observations, most recent first; at the start of a row the first observation repeated) with the
output `next_past_observations`. A recurrent residual (`agents.jaxrl.recurrent`) has the GRU
cell unrolled for one step (MatMul, Add, Sigmoid, Tanh, Mul): an input `gru_hidden` (N, H) (0 at
the start of a row) and the output `next_gru_hidden` to feed back. A fix-aware residual (trained
with the fix quality observed, `agents.control.fix_aware`) has the dead reckoning inside: an input
`dead_reckoning` (N, 3 + D) = [y1, header error, control steps since the last float reading, the
last observation] (at the start of a row: the first observation's y1 and header error,
`RECOVERY_STEPS` 15, and that observation) with the output `next_dead_reckoning` (on curved rows
with the row's bend from the preview); the LQI law and the network see the observation with its
position channels estimated.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from agents.common import runs
from agents.common.hyperparams import ACTIVATION_NAMES
from agents.evaluation.policies import load_trained_policy, trained_path
from hemp_env import canonical_env_id

OPSET = 17
"""ONNX opset of the exported graph."""
ONNX_OPS = {"Tanh": "Tanh", "ReLU": "Relu", "ELU": "Elu", "LeakyReLU": "LeakyRelu"}
"""Hidden activations that are one ONNX operator (torch class / JAX backend name -> op); GELU
(exact, torch's default; `GELU_tanh` the tanh approximation, jax.nn.gelu's default) and SiLU
are built from elementary nodes (`_activation`)."""
LEAKY_SLOPE = 0.01
"""Negative slope of LeakyReLU (torch's and jax.nn.leaky_relu's default)."""


class PolicyArrays(NamedTuple):
    """A deterministic MLP policy as arrays: layers [(W (in, out), b (out,))], hidden
    activation (a name of `ACTIVATION_NAMES` or GELU_tanh), squash (tanh on the output,
    SAC/TD3), the normaliser's mean, std = sqrt(var + eps) (D,) and clip (None: no
    normalisation)."""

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
        name = type(module).__name__
        if isinstance(module, torch.nn.Linear):
            layers.append((module.weight.detach().cpu().numpy().T.astype(np.float32),
                           module.bias.detach().cpu().numpy().astype(np.float32)))
        elif name in ACTIVATION_NAMES:
            if i == len(items) - 1 and name == "Tanh":
                squash = True
            elif name == "LeakyReLU" and module.negative_slope != LEAKY_SLOPE:
                raise ValueError(f"cannot export LeakyReLU with slope {module.negative_slope}")
            else:
                approximate = name == "GELU" and module.approximate == "tanh"
                activation = "GELU_tanh" if approximate else name
        else:
            raise ValueError(f"cannot export a {type(module).__name__} layer")
    return layers, activation, squash


def sb3_arrays(policy: Any) -> PolicyArrays:
    """`PolicyArrays` of an `agents.sb3.policy.TrainedPolicy` (SB3 PPO/A2C, SAC, TD3)."""
    import torch

    model = policy.model
    net = model.policy
    if getattr(net, "features_extractor", None) is not None and type(
            net.features_extractor).__name__ != "FlattenExtractor":
        raise ValueError(f"cannot export the {type(net.features_extractor).__name__} features")
    if hasattr(net, "mlp_extractor"):  # on-policy actor-critic: action_net(policy_net(obs))
        # with gSDE the deterministic action is the same mean (tanh of it when squashed)
        hidden, activation, _ = _torch_layers(net.mlp_extractor.policy_net)
        head, _, _ = _torch_layers([net.action_net])
        layers, squash = hidden + head, bool(getattr(net, "squash_output", False))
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
    # jax.nn.gelu is the tanh approximation by default
    activation = "GELU_tanh" if policy.activation == "GELU" else policy.activation
    return PolicyArrays(layers, activation, False, mean, std, clip)


class _Graph:
    """Nodes and float32 initialisers of an ONNX graph under construction; `n_obs`: the width
    of its observation input."""

    def __init__(self, n_obs: int = 0) -> None:
        self.nodes: list[Any] = []
        self.initializers: list[Any] = []
        self.n_obs = n_obs

    def constant(self, name: str, value: Any, dtype: Any = np.float32) -> str:
        from onnx import numpy_helper

        self.initializers.append(numpy_helper.from_array(np.asarray(value, dtype), name))
        return name

    def node(self, op: str, inputs: list[str], output: str, **attrs: Any) -> str:
        from onnx import helper

        self.nodes.append(helper.make_node(op, inputs, [output], **attrs))
        return output


def _activation(g: _Graph, name: str, x: str, out: str) -> str:
    """The hidden activation `name` applied to `x`, written as ONNX nodes ending in `out`."""
    if name in ONNX_OPS:
        attrs = {"alpha": LEAKY_SLOPE} if name == "LeakyReLU" else {}
        return g.node(ONNX_OPS[name], [x], out, **attrs)
    if name == "SiLU":
        return g.node("Mul", [x, g.node("Sigmoid", [x], f"{out}_sigmoid")], out)
    if name == "GELU":  # 0.5 x (1 + erf(x / sqrt 2))
        inner = g.node("Erf", [g.node("Mul", [x, g.constant(f"{out}_c", 1 / math.sqrt(2))],
                                      f"{out}_scaled")], f"{out}_erf")
    elif name == "GELU_tanh":  # 0.5 x (1 + tanh(sqrt(2 / pi) (x + 0.044715 x^3)))
        cube = g.node("Mul", [g.node("Mul", [x, x], f"{out}_sq"), x], f"{out}_cube")
        poly = g.node("Add", [x, g.node("Mul", [cube, g.constant(f"{out}_k", 0.044715)],
                                        f"{out}_kc")], f"{out}_poly")
        inner = g.node("Tanh", [g.node("Mul", [poly, g.constant(
            f"{out}_c", math.sqrt(2 / math.pi))], f"{out}_scaled")], f"{out}_tanh")
    else:
        raise ValueError(f"cannot export the activation {name!r}; valid: "
                         f"{[*ACTIVATION_NAMES, 'GELU_tanh']}")
    half = g.node("Mul", [x, g.constant(f"{out}_half", 0.5)], f"{out}_half_x")
    return g.node("Mul", [half, g.node("Add", [inner, g.constant(f"{out}_one", 1.0)],
                                       f"{out}_one_plus")], out)


def network_arrays(network: Any) -> PolicyArrays:
    """`PolicyArrays` of a memory-less network of either backend (`JaxPolicy`, or an SB3
    `TrainedPolicy`)."""
    from agents.jaxrl.policy import JaxPolicy

    return jax_arrays(network) if isinstance(network, JaxPolicy) else sb3_arrays(network)


def _normalise_nodes(g: _Graph, arrays: PolicyArrays, x: str, prefix: str = "") -> str:
    """The observation normalisation of `arrays` (none without its mean) applied to `x`."""
    if arrays.mean is not None:
        x = g.node("Sub", [x, g.constant(f"{prefix}obs_mean", arrays.mean)], f"{prefix}centred")
        x = g.node("Div", [x, g.constant(f"{prefix}obs_std", arrays.std)], f"{prefix}scaled")
        x = g.node("Clip", [x, g.constant(f"{prefix}clip_low", -arrays.clip),
                            g.constant(f"{prefix}clip_high", arrays.clip)],
                   f"{prefix}normalised")
    return x


def _policy_nodes(g: _Graph, arrays: PolicyArrays, x: str, prefix: str = "") -> str:
    """Normalisation, MLP, squash and clip of `arrays` applied to `x`; the output's name."""
    x = _normalise_nodes(g, arrays, x, prefix)
    for i, (weight, bias) in enumerate(arrays.layers):
        x = g.node("MatMul", [x, g.constant(f"{prefix}w{i}", weight)], f"{prefix}mm{i}")
        x = g.node("Add", [x, g.constant(f"{prefix}b{i}", bias)], f"{prefix}z{i}")
        if i < len(arrays.layers) - 1:
            x = _activation(g, arrays.activation, x, f"{prefix}h{i}")
    if arrays.squash:
        x = g.node("Tanh", [x], f"{prefix}squashed")
    return g.node("Clip", [x, g.constant(f"{prefix}action_low", -1.0),
                           g.constant(f"{prefix}action_high", 1.0)], f"{prefix}action")


def _recurrent_nodes(g: _Graph, network: Any, x: str) -> str:
    """The recurrent network of a `JaxPolicy` (`agents.jaxrl.recurrent`) on `x`: normalisation,
    trunk, one GRU step from the input `gru_hidden` (its output `next_gru_hidden`), the head
    on [features, h'] and the clip; the action's name."""
    params = network.params
    arrays = jax_arrays(network)
    f = _normalise_nodes(g, arrays, x)
    for i, (weight, bias) in enumerate(arrays.layers):
        f = g.node("Add", [g.node("MatMul", [f, g.constant(f"w{i}", weight)], f"mm{i}"),
                           g.constant(f"b{i}", bias)], f"z{i}")
        f = _activation(g, arrays.activation, f, f"h{i}")
    gru = {k: np.asarray(v, np.float32) for k, v in params["gru"].items()}
    size = gru["wh"].shape[0]
    gx = g.node("Add", [g.node("MatMul", [f, g.constant("gru_wx", gru["wx"])], "gru_xw"),
                        g.constant("gru_bx", gru["bx"])], "gru_gx")
    gh = g.node("Add", [g.node("MatMul", ["gru_hidden", g.constant("gru_wh", gru["wh"])],
                               "gru_hw"), g.constant("gru_bh", gru["bh"])], "gru_gh")

    def gate(source: str, k: int) -> str:
        return g.node("Slice", [source, g.constant(f"{source}_{k}_start", [k * size], np.int64),
                                g.constant(f"{source}_{k}_end", [(k + 1) * size], np.int64),
                                g.constant(f"{source}_{k}_axis", [1], np.int64)],
                      f"{source}_{k}")

    r = g.node("Sigmoid", [g.node("Add", [gate(gx, 0), gate(gh, 0)], "gru_r_in")], "gru_r")
    z = g.node("Sigmoid", [g.node("Add", [gate(gx, 1), gate(gh, 1)], "gru_z_in")], "gru_z")
    n = g.node("Tanh", [g.node("Add", [gate(gx, 2), g.node("Mul", [r, gate(gh, 2)],
                                                          "gru_r_h")], "gru_n_in")], "gru_n")
    # h' = (1 - z) n + z h = n + z (h - n)
    h = g.node("Add", [n, g.node("Mul", [z, g.node("Sub", ["gru_hidden", n], "gru_h_minus_n")],
                                 "gru_z_step")], "next_gru_hidden")
    weight, bias = (np.asarray(a, np.float32) for a in params["head"][0])
    head = g.node("Concat", [f, h], "head_input", axis=1)
    out = g.node("Add", [g.node("MatMul", [head, g.constant("head_w", weight)], "head_mm"),
                         g.constant("head_b", bias)], "head_out")
    return g.node("Clip", [out, g.constant("action_low", -1.0),
                           g.constant("action_high", 1.0)], "action")


def _finish(g: _Graph, inputs: list[tuple[str, int]], outputs: list[tuple[str, int]],
            metadata: dict[str, str]) -> Any:
    import onnx
    from onnx import TensorProto, helper

    graph = helper.make_graph(
        g.nodes, "hemp_env_steering_policy",
        [helper.make_tensor_value_info(n, TensorProto.FLOAT, ["batch", d]) for n, d in inputs],
        [helper.make_tensor_value_info(n, TensorProto.FLOAT, ["batch", d]) for n, d in outputs],
        g.initializers)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                              producer_name="hemp_env")
    for key, value in metadata.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(model)
    return model


TURN_TABLE_POINTS = 4001
"""Grid points of the steady-turn table over the line curvatures the aggregate can follow (the
curved-row LQI reference in the graph; linear interpolation, error below 1e-8 rad)."""


def turn_table(lqi: Any) -> tuple[np.ndarray, np.ndarray]:
    """(line curvatures (P,) 1/m, reference offsets (P, 6)) of `lqi`'s curved-row reference
    `LQRPolicy.reference`: the state offsets of y1, beta1..beta4 and alpha from the straight
    trim on the steady turn of each curvature (the yaw rates, speed x curvature, are formed in
    the graph); the curvature range is that of the tightest turn the steering allows."""
    from agents.control.row_reference import steady_turn

    p = lqi.params.aggregate
    wheelbase = float(np.asarray(p.tractor_wheelbase))
    k_max = 1.05 * math.tan(float(np.asarray(p.max_steering_angle))) / wheelbase
    kappa = np.linspace(-k_max, k_max, TURN_TABLE_POINTS)
    turn = steady_turn(p, kappa)
    heading = turn.heading[:, None] - np.concatenate(
        [np.zeros((kappa.size, 1)), np.cumsum(turn.joints, axis=1)], axis=1)
    return kappa, np.concatenate([-turn.header_error[:, None], heading, turn.alpha[:, None]],
                                 axis=1)


def _reference_nodes(g: _Graph, lqi: Any, speed: str) -> tuple[str, str]:
    """(x* (N, 12), u* (N, 1)) of `LQRPolicy.reference` on the observation's row preview: the
    preview read at C1 (constant interpolation weights), the tractor line's curvature, the
    steady-turn table interpolated at it."""
    from agents.control.lqr import N_LQR

    model, preview = lqi.design.model, lqi.preview
    p = lqi.params.aggregate
    alpha_max = float(np.asarray(p.max_steering_angle))
    d = preview.distances
    ahead = float(np.clip(preview.c1_ahead, d[0], d[-1]))
    k = int(np.clip(np.searchsorted(d, ahead, side="right") - 1, 0, d.size - 2))
    w = (ahead - d[k]) / (d[k + 1] - d[k])
    row = np.zeros((g.n_obs, 1))
    row[preview.start + k, 0], row[preview.start + k + 1, 0] = 1.0 - w, w
    kappa = g.node("MatMul", ["observation", g.constant("preview_at_c1", row)], "row_kappa")
    offset = float(np.asarray(p.header_offset))
    denominator = g.node("Max", [g.node("Sub", [g.constant("one", [1.0]), g.node(
        "Mul", [kappa, g.constant("header_offset", [offset])], "kappa_offset")],
                                        "one_minus"), g.constant("min_denominator", [0.05])],
                         "line_denominator")
    line = g.node("Div", [kappa, denominator], "line_kappa")
    grid, table = turn_table(lqi)
    step = float(grid[1] - grid[0])
    position = g.node("Div", [g.node("Sub", [line, g.constant("grid_start", [grid[0]])],
                                     "from_start"), g.constant("grid_step", [step])],
                      "grid_position")
    position = g.node("Clip", [position, g.constant("position_low", 0.0),
                               g.constant("position_high", float(grid.size - 1) - 1e-9)],
                      "grid_clipped")
    floor = g.node("Floor", [position], "grid_floor")
    fraction = g.node("Sub", [position, floor], "grid_fraction")
    index = g.node("Cast", [floor], "grid_index", to=7)  # int64
    index = g.node("Squeeze", [index, g.constant("axis_one", [1], np.int64)], "grid_rows")
    lower = g.node("Gather", [g.constant("turn_table", table), index], "table_lower", axis=0)
    upper = g.node("Gather", [g.constant("turn_table_next", np.concatenate(
        [table[1:], table[-1:]])), index], "table_upper", axis=0)
    offsets = g.node("Add", [lower, g.node("Mul", [fraction, g.node(
        "Sub", [upper, lower], "table_slope")], "table_step")], "turn_offsets")  # (N, 6)
    rate = g.node("Mul", [speed, line], "turn_rate")
    # scatter the table's 6 columns and the 4 yaw rates into the 12 LQR states
    place = np.zeros((6, N_LQR))
    for column, state in enumerate((0, 1, 2, 3, 4, 11)):
        place[column, state] = 1.0
    rates = np.zeros((1, N_LQR))
    rates[0, 7:11] = 1.0
    delta = g.node("Add", [g.node("MatMul", [offsets, g.constant("place_offsets", place)],
                                  "placed_offsets"),
                           g.node("MatMul", [rate, g.constant("place_rates", rates)],
                                  "placed_rates")], "reference_delta")
    x_ref = g.node("Add", [delta, g.constant("x_trim", model.x_trim[None])], "x_ref")
    alpha = g.node("Gather", [offsets, g.constant("alpha_column", [5], np.int64)],
                   "turn_alpha", axis=1)
    u_ref = g.node("Add", [g.constant("u_trim", [model.u_trim]), g.node(
        "Div", [alpha, g.constant("alpha_max", [alpha_max])], "turn_command")], "u_ref")
    return x_ref, u_ref


def residual_model(policy: Any, metadata: dict[str, str]) -> Any:
    """The stateful ONNX `ModelProto` of a `ResidualPolicy` on either task (see the module
    docstring): the LQI law `LQRPolicy.command` with its gains, on curved rows about the
    steady turn from the preview, the network on the observation, LQI's scaled integral and
    command and the frame stack, the clipped sum, and the next integral and frame stack."""
    from agents.control.lqr import LQR_STATE_NAMES, N_LQR
    from agents.jaxrl.recurrent import input_size
    from hemp_env.envs.common.observation import OBS_INDEX

    lqi = policy.lqi
    model = lqi.design.model
    K = np.asarray(lqi.K, np.float64)
    history, hidden = policy.history, policy.hidden_size
    arrays = None if hidden else network_arrays(policy.network)
    inputs_size = (input_size(policy.network.params) if arrays is None
                   else arrays.layers[0][0].shape[0])
    n_obs = (inputs_size - 2) // (1 + history)
    g = _Graph(n_obs)
    seen = "observation" if policy.reckon is None else _reckoning_nodes(g, policy.reckon, n_obs)

    def column(name: str) -> str:
        return g.node("Gather", [seen, g.constant(f"i_{name}", [OBS_INDEX[name]],
                                                  np.int64)], name, axis=1)

    # the LQR state x (N, 12): observed columns, x1_rate = (speed - y1_rate sin beta1) / cos beta1
    beta1, y1_rate, speed = column("beta1"), column("y1_rate"), column("speed")
    along = g.node("Sub", [speed, g.node("Mul", [y1_rate, g.node("Sin", [beta1], "sin_b1")],
                                         "cross_part")], "along_part")
    x1_rate = g.node("Div", [along, g.node("Cos", [beta1], "cos_b1")], "x1_rate")
    observed = {"alpha": "steering_angle"}  # the LQR state alpha is the observed angle
    select = np.zeros((n_obs, N_LQR))
    for j, name in enumerate(LQR_STATE_NAMES):
        if name != "x1_rate":
            select[OBS_INDEX[observed.get(name, name)], j] = 1.0
    unit = np.zeros((1, N_LQR))
    unit[0, LQR_STATE_NAMES.index("x1_rate")] = 1.0
    x = g.node("Add", [g.node("MatMul", [seen, g.constant("select", select)],
                              "observed_states"),
                       g.node("MatMul", [x1_rate, g.constant("x1_rate_unit", unit)],
                              "x1_rate_state")], "lqr_state")
    if lqi.preview is None:
        x_ref, u_ref = g.constant("x_trim", model.x_trim[None]), g.constant("u_trim",
                                                                            [model.u_trim])
    else:
        x_ref, u_ref = _reference_nodes(g, lqi, speed)
    # u_lqi = clip(u* - [x - x*, u_prev - u*, integral] K, -1, 1)
    z = g.node("Concat", [g.node("Sub", [x, x_ref], "x_deviation"),
                          g.node("Sub", [column("last_command"), u_ref], "u_deviation"),
                          "lqi_integral"], "lqi_z", axis=1)
    u_lqi = g.node("Clip", [g.node("Sub", [u_ref, g.node("MatMul", [z, g.constant(
        "lqi_gain", K[:, None])], "lqi_feedback")], "u_lqi_raw"), g.constant("u_low", -1.0),
                            g.constant("u_high", 1.0)], "u_lqi")
    scaled = g.node("Div", ["lqi_integral", g.constant("integral_limit",
                                                       [lqi.integral_limit])], "scaled_integral")
    parts = [seen, scaled, u_lqi] + (["past_observations"] if history else [])
    inputs = g.node("Concat", parts, "network_input", axis=1)
    action = (_recurrent_nodes(g, policy.network, inputs) if arrays is None
              else _policy_nodes(g, arrays, inputs))
    command = g.node("Add", [u_lqi, g.node("Mul", [action, g.constant(
        "residual_scale", [policy.scale])], "correction")], "command_raw")
    g.node("Clip", [command, g.constant("command_low", -1.0),
                    g.constant("command_high", 1.0)], "steering_command")
    step = g.node("Mul", [column("header_error"), g.constant("ctrl_dt", [lqi.dt])],
                  "integral_step")
    g.node("Clip", [g.node("Add", ["lqi_integral", step], "integral_raw"),
                    g.constant("integral_low", -lqi.integral_limit),
                    g.constant("integral_high", lqi.integral_limit)], "next_lqi_integral")
    graph_inputs = [("observation", n_obs), ("lqi_integral", 1)]
    graph_outputs = [("steering_command", 1), ("next_lqi_integral", 1)]
    if history:
        older = g.node("Slice", ["past_observations", g.constant("keep_start", [0], np.int64),
                                 g.constant("keep_end", [(history - 1) * n_obs], np.int64),
                                 g.constant("keep_axis", [1], np.int64)], "older_observations")
        g.node("Concat", [seen, older], "next_past_observations", axis=1)
        graph_inputs.append(("past_observations", history * n_obs))
        graph_outputs.append(("next_past_observations", history * n_obs))
    if hidden:
        graph_inputs.append(("gru_hidden", hidden))
        graph_outputs.append(("next_gru_hidden", hidden))
    if policy.reckon is not None:
        graph_inputs.append(("dead_reckoning", 3 + n_obs))
        graph_outputs.append(("next_dead_reckoning", 3 + n_obs))
    return _finish(g, graph_inputs, graph_outputs, metadata)


def _reckoning_nodes(g: _Graph, reckon: Any, n_obs: int) -> str:
    """The nodes of `agents.control.fix_aware.DeadReckoning.update`: from the input
    `dead_reckoning` (N, 3 + D) = [y1 estimate, header-error estimate, control steps since the
    last float reading, the last observation (D)] and the observation, the observation with its
    position channels estimated (returned) and the output `next_dead_reckoning`."""
    from agents.control.fix_aware import RECOVERY_STEPS, RTK_FIXED, RTK_FLOAT
    from hemp_env.envs.common.observation import OBS_INDEX

    def part(source: str, start: int, stop: int, name: str) -> str:
        return g.node("Slice", [source, g.constant(f"{name}_start", [start], np.int64),
                                g.constant(f"{name}_stop", [stop], np.int64),
                                g.constant(f"{name}_axis", [1], np.int64)], name)

    def pick(source: str, index: int, name: str) -> str:
        return part(source, index, index + 1, name)

    state = "dead_reckoning"
    previous = part(state, 3, 3 + n_obs, "dr_previous")
    y_hat, e_hat, since = (pick(state, 0, "dr_y1"), pick(state, 1, "dr_header"),
                           pick(state, 2, "dr_since"))
    rate = OBS_INDEX["y1_rate"]
    dy = g.node("Mul", [g.node("Add", [pick(previous, rate, "dr_rate_prev"),
                                       pick("observation", rate, "dr_rate_now")], "dr_rates"),
                        g.constant("dr_half_dt", [0.5 * reckon.dt])], "dr_dy")
    headings = slice(OBS_INDEX["beta1"], OBS_INDEX["beta4"] + 1)
    turn = g.node("Sub", [part("observation", headings.start, headings.stop, "dr_beta_now"),
                          part(previous, headings.start, headings.stop, "dr_beta_prev")],
                  "dr_dbeta")
    h = reckon.header_row
    y_pred = g.node("Add", [y_hat, dy], "dr_y_pred")
    e_pred = g.node("Add", [g.node("Add", [e_hat, g.node("Mul", [dy, g.constant(
        "dr_h_y", [h[0]])], "dr_e_from_y")], "dr_e_part"), g.node("MatMul", [turn, g.constant(
            "dr_h_beta", h[1:5, None])], "dr_e_from_beta")], "dr_e_pred")
    if reckon.bend is not None:
        ahead = reckon.preview_slice
        bend = g.node("MatMul", [g.node("Sub", [
            part("observation", ahead.start, ahead.stop, "dr_preview_now"),
            part(previous, ahead.start, ahead.stop, "dr_preview_prev")], "dr_dpreview"),
            g.constant("dr_bend", reckon.bend[:, None])], "dr_dbend")
        e_pred = g.node("Sub", [e_pred, bend], "dr_e_pred_bent")
    flag = pick("observation", n_obs + reckon.flag if reckon.flag < 0 else reckon.flag,
                "dr_flag")
    fixed = g.node("Cast", [g.node("Equal", [flag, g.constant("dr_rtk", [float(RTK_FIXED)])],
                                   "dr_is_fixed")], "dr_fixed", to=1)
    # gain = fixed * recovery_gains[since] (since: control steps since the last float reading)
    index = g.node("Cast", [g.node("Min", [since, g.constant("dr_since_cap", [float(
        RECOVERY_STEPS)])], "dr_since_capped")], "dr_since_index", to=7)
    gain = g.node("Mul", [fixed, g.node("Gather", [g.constant("dr_gains", reckon.gains),
                                                   index], "dr_gain_table")], "dr_gain")
    estimates = []
    for name, pred in (("y1", y_pred), ("header_error", e_pred)):
        reading = pick("observation", OBS_INDEX[name], f"dr_read_{name}")
        estimates.append(g.node("Add", [pred, g.node("Mul", [gain, g.node(
            "Sub", [reading, pred], f"dr_innovation_{name}")], f"dr_pull_{name}")],
            f"dr_estimate_{name}"))
        unit = np.zeros((1, n_obs))
        unit[0, OBS_INDEX[name]] = 1.0
        shift = g.node("MatMul", [g.node("Sub", [estimates[-1], reading], f"dr_shift_{name}"),
                                  g.constant(f"dr_unit_{name}", unit)], f"dr_column_{name}")
        estimates.append(shift)
    seen = g.node("Add", [g.node("Add", ["observation", estimates[1]], "dr_seen_y1"),
                          estimates[3]], "estimated_observation")
    count = g.node("Min", [g.node("Add", [since, g.constant("dr_one", [1.0])], "dr_count"),
                           g.constant("dr_cap", [float(RECOVERY_STEPS)])], "dr_capped")
    # a float reading restarts the count; fixed and outage readings advance it
    not_float = g.node("Cast", [g.node("Not", [g.node("Equal", [flag, g.constant(
        "dr_rtk_float", [float(RTK_FLOAT)])], "dr_is_float")], "dr_is_not_float")],
        "dr_not_float", to=1)
    g.node("Concat", [estimates[0], estimates[2], g.node("Mul", [not_float, count],
                                                         "dr_since_next"),
                      "observation"], "next_dead_reckoning", axis=1)
    return seen


def onnx_model(arrays: PolicyArrays, metadata: dict[str, str]) -> Any:
    """The ONNX `ModelProto` of a memory-free policy (see the module docstring)."""
    g = _Graph()
    action = _policy_nodes(g, arrays, "observation")
    g.node("Identity", [action], "steering_command")
    n_obs, n_act = arrays.layers[0][0].shape[0], arrays.layers[-1][0].shape[1]
    return _finish(g, [("observation", n_obs)], [("steering_command", n_act)], metadata)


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
        model = residual_model(policy, metadata)
    else:
        model = onnx_model(network_arrays(policy), metadata)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(model, str(out))
    return out
