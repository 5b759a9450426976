"""A trained steering policy as one pure `jax.numpy` step: what is exported to ONNX.

`deployed_controller(policy)` gives the deterministic controller of a trained policy as a
function of float32 arrays with a batch axis N, `step(observation, *state) -> (command,
*next_state)`, built from the code the policy runs in training and evaluation: the network's
forward pass (`agents.jaxrl.policy.JaxPolicy`'s, or SB3's MLP actor from its torch weights,
with the observation normalisation), and for a residual policy (`agents.control.lqi_residual`)
the LQI law `LQRPolicy.command`/`next_integral` (on curved rows about the steady turn of
`LQRPolicy.reference`), the frame stack, the GRU cell (`agents.jaxrl.recurrent.gru_cell`) and
the dead reckoning (`agents.control.fix_aware.DeadReckoning.update`), each with
`xp=jax.numpy`. `agents.deployment.onnx_graph` converts it (jax2onnx).

Inputs and outputs, in order (`DeployedController.inputs`/`.outputs`: name and width):

- `observation` (N, D): the env's raw observation; output `steering_command` (N, 1) in [-1, 1];
- a residual: `lqi_integral` (N, 1) (m s, 0 at the start of a row) -> `next_lqi_integral`;
- with a frame stack K: `past_observations` (N, K D) (the K previous observations as seen,
  most recent first; at the start of a row the first observation repeated) ->
  `next_past_observations`;
- with a GRU of H units: `gru_hidden` (N, H) (0 at the start of a row) -> `next_gru_hidden`;
- with the fix quality observed: `dead_reckoning` (N, 4 + D) = [y1 estimate, header-error
  estimate, control steps since the last float reading, the header error's model residual on
  the last gentle route, the last observation] (at the start of a row: the first
  observation's y1 and header error, `RECOVERY_STEPS`, 0 and that observation) ->
  `next_dead_reckoning`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from agents.common.hyperparams import ACTIVATION_NAMES
from agents.jaxrl.networks import ACTIVATION_FUNCTIONS

LEAKY_SLOPE = 0.01
"""Negative slope of LeakyReLU (torch's and jax.nn.leaky_relu's default)."""
TORCH_ACTIVATIONS: dict[str, Callable[[jax.Array], jax.Array]] = {
    **ACTIVATION_FUNCTIONS, "GELU": lambda x: jax.nn.gelu(x, approximate=False),
    "GELU_tanh": ACTIVATION_FUNCTIONS["GELU"]}
"""torch's hidden activations (class names) in jax: the JAX learners' (`ACTIVATION_FUNCTIONS`;
LeakyReLU's slope is `LEAKY_SLOPE` in both), but torch's GELU is the exact one and
`GELU(approximate="tanh")` (GELU_tanh) jax.nn.gelu's default."""

Network = Callable[[jax.Array, jax.Array], tuple[jax.Array, jax.Array]]
"""(inputs (N, D), hidden (N, H)) -> (action (N, 1) in [-1, 1], next hidden (N, H))."""


class DeployedController(NamedTuple):
    """`step(observation, *state) -> (steering_command, *next_state)` on float32 (N, width)
    arrays, and the (name, width) of its inputs and outputs (see the module docstring)."""

    step: Callable[..., tuple[jax.Array, ...]]
    inputs: list[tuple[str, int]]
    outputs: list[tuple[str, int]]


class TorchMLP(NamedTuple):
    """SB3's deterministic actor as arrays: layers [(W (in, out), b (out,))], the hidden
    activation (a key of `TORCH_ACTIVATIONS`), squash (tanh on the output: SAC, TD3, squashed
    gSDE), and VecNormalize's mean, std = sqrt(var + eps) (D,) and clip (None: none)."""

    layers: list[tuple[np.ndarray, np.ndarray]]
    activation: str
    squash: bool
    mean: np.ndarray | None
    std: np.ndarray | None
    clip: float | None

    def __call__(self, x: jax.Array, hidden: jax.Array) -> tuple[jax.Array, jax.Array]:
        if self.mean is not None:
            x = jnp.clip((x - self.mean) / self.std, -self.clip, self.clip)
        act = TORCH_ACTIVATIONS[self.activation]
        for i, (weight, bias) in enumerate(self.layers):
            x = x @ weight + bias
            if i < len(self.layers) - 1:
                x = act(x)
        if self.squash:
            x = jnp.tanh(x)
        return jnp.clip(x, -1.0, 1.0), hidden


def torch_layers(modules: Any) -> tuple[list[tuple[np.ndarray, np.ndarray]], str | None, bool]:
    """(layers, hidden activation, ends with tanh) of a sequence of torch Linear and
    activation modules; `ValueError` for any other module."""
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
            raise ValueError(f"cannot export a {name} layer")
    return layers, activation, squash


def sb3_actor(policy: Any) -> TorchMLP:
    """The `TorchMLP` of an `agents.sb3.policy.TrainedPolicy` (SB3 PPO/A2C, SAC, TD3)."""
    import torch

    model = policy.model
    net = model.policy
    if getattr(net, "features_extractor", None) is not None and type(
            net.features_extractor).__name__ != "FlattenExtractor":
        raise ValueError(f"cannot export the {type(net.features_extractor).__name__} features")
    if hasattr(net, "mlp_extractor"):  # on-policy actor-critic: action_net(policy_net(obs))
        # with gSDE the deterministic action is the same mean (tanh of it when squashed)
        hidden, activation, _ = torch_layers(net.mlp_extractor.policy_net)
        head, _, _ = torch_layers([net.action_net])
        layers, squash = hidden + head, bool(getattr(net, "squash_output", False))
    elif hasattr(net, "actor") and hasattr(net.actor, "latent_pi"):  # SAC: tanh(mu(latent))
        hidden, activation, _ = torch_layers(net.actor.latent_pi)
        head, _, _ = torch_layers([net.actor.mu])
        layers, squash = hidden + head, True
    elif hasattr(net, "actor") and isinstance(net.actor.mu, torch.nn.Sequential):  # TD3
        layers, activation, squash = torch_layers(net.actor.mu)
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
    return TorchMLP(layers, activation or "Tanh", squash, mean, std, clip)


def network_function(network: Any) -> tuple[Network, int, int]:
    """(the deterministic `Network` of a `JaxPolicy`, an SB3 `TrainedPolicy` or a `TorchMLP`,
    its input width, its hidden width)."""
    from agents.jaxrl.policy import JaxPolicy
    from agents.jaxrl.recurrent import input_size

    if isinstance(network, TorchMLP):
        return network, network.layers[0][0].shape[0], 0
    if isinstance(network, JaxPolicy):
        # float32 as trained, also where the arrays were loaded under jax_enable_x64
        params, moments = jax.tree.map(lambda a: np.asarray(a, np.float32),
                                       (network.params, network.obs_moments))

        def forward(x: jax.Array, hidden: jax.Array) -> tuple[jax.Array, jax.Array]:
            mean, hidden = network._action_mean(params, moments, x, hidden)
            return jnp.clip(mean, -1.0, 1.0), hidden

        return forward, input_size(network.params), network.hidden_size
    actor = sb3_actor(network)
    return actor, actor.layers[0][0].shape[0], 0


def policy_controller(network: Any) -> DeployedController:
    """The controller of a network played on its own (no LQI): observation -> command."""
    forward, width, hidden = network_function(network)
    if hidden:
        raise ValueError("a recurrent network is exported inside its residual policy")

    def step(observation: jax.Array) -> tuple[jax.Array]:
        action, _ = forward(observation, jnp.zeros((observation.shape[0], 0), jnp.float32))
        return (action,)

    return DeployedController(step, [("observation", width)], [("steering_command", 1)])


def residual_controller(policy: Any) -> DeployedController:
    """The controller of a `ResidualPolicy` (see the module docstring), one step of
    `ResidualPolicy.predict` in jax.numpy."""
    from agents.control.fix_aware import DeadReckoningState

    lqi, reckon, history, scale = policy.lqi, policy.reckon, policy.history, policy.scale
    forward, width, hidden_size = network_function(policy.network)
    n_obs = (width - 2) // (1 + history)

    def step(observation: jax.Array, lqi_integral: jax.Array, *memory: jax.Array
             ) -> tuple[jax.Array, ...]:
        parts = list(memory)
        past = parts.pop(0) if history else None
        hidden = (parts.pop(0) if hidden_size
                  else jnp.zeros((observation.shape[0], 0), jnp.float32))
        seen, outputs = observation, []
        if reckon is not None:
            reckoning = parts.pop(0)
            state = DeadReckoningState(reckoning[:, :2], reckoning[:, 4:],
                                       reckoning[:, 2].astype(jnp.int32), reckoning[:, 3])
            seen, state = reckon.update(observation, state, jnp)
            outputs.append(jnp.concatenate([state.position, state.since_float[:, None].astype(
                jnp.float32), state.residual[:, None], state.previous], axis=1))
        integral = lqi_integral[:, 0]
        u_lqi = lqi.command(seen, integral, jnp)
        extra = jnp.stack([integral / lqi.integral_limit, u_lqi], axis=1)
        inputs = jnp.concatenate([seen, extra] + ([past] if history else []), axis=1)
        action, hidden = forward(inputs.astype(jnp.float32), hidden)
        command = jnp.clip(u_lqi[:, None] + scale * action, -1.0, 1.0)
        kept = [lqi.next_integral(seen, integral, jnp)[:, None]]
        if history:
            kept.append(jnp.concatenate([seen, past[:, :(history - 1) * n_obs]], axis=1))
        if hidden_size:
            kept.append(hidden)
        return (command, *kept, *outputs)

    inputs = [("observation", n_obs), ("lqi_integral", 1)]
    outputs = [("steering_command", 1), ("next_lqi_integral", 1)]
    for used, name, size in ((history, "past_observations", history * n_obs),
                             (hidden_size, "gru_hidden", hidden_size),
                             (reckon is not None, "dead_reckoning", 4 + n_obs)):
        if used:
            inputs.append((name, size))
            outputs.append((f"next_{name}", size))
    return DeployedController(step, inputs, outputs)


def deployed_controller(policy: Any) -> DeployedController:
    """The `DeployedController` of a trained policy (`load_trained_policy`'s)."""
    from agents.control.lqi_residual import ResidualPolicy

    if isinstance(policy, ResidualPolicy):
        return residual_controller(policy)
    return policy_controller(policy)
