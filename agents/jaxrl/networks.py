"""The actor-critic MLP of the JAX PPO, laid out as SB3's `MlpPolicy` for a Box action.

Separate policy and value MLPs on the (normalised) observation; a linear head gives the action
mean, a state-independent `log_std` vector the spread; a linear head gives the value. With
`ortho_init` the weights are orthogonal with SB3's gains (sqrt(2) hidden, 0.01 policy head,
1 value head) and the biases 0; otherwise LeCun-uniform like torch's default `Linear`.
Parameters are a plain pytree of arrays: {"pi": [(W, b), ...], "vf": [...], "log_std": (A,)}.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp

from agents.jaxrl.config import PPOConfig

Params = dict[str, Any]
ACTIVATION_FUNCTIONS = {"Tanh": jnp.tanh, "ReLU": jax.nn.relu, "ELU": jax.nn.elu,
                        "LeakyReLU": jax.nn.leaky_relu, "GELU": jax.nn.gelu,
                        "SiLU": jax.nn.silu}


def _layer(key: jax.Array, n_in: int, n_out: int, gain: float, ortho: bool
           ) -> tuple[jax.Array, jax.Array]:
    if ortho:
        weight = jax.nn.initializers.orthogonal(gain)(key, (n_in, n_out), jnp.float32)
        return weight, jnp.zeros(n_out, jnp.float32)
    w_key, b_key = jax.random.split(key)
    bound = 1.0 / math.sqrt(n_in)
    return (jax.random.uniform(w_key, (n_in, n_out), jnp.float32, -bound, bound),
            jax.random.uniform(b_key, (n_out,), jnp.float32, -bound, bound))


def _mlp(key: jax.Array, sizes: tuple[int, ...], head_gain: float, ortho: bool
         ) -> list[tuple[jax.Array, jax.Array]]:
    keys = jax.random.split(key, len(sizes) - 1)
    gains = [math.sqrt(2.0)] * (len(sizes) - 2) + [head_gain]
    return [_layer(k, a, b, g, ortho) for k, a, b, g in zip(keys, sizes[:-1], sizes[1:], gains,
                                                               strict=True)]


def init_params(key: jax.Array, config: PPOConfig, obs_size: int, action_size: int) -> Params:
    """Fresh actor-critic parameters (float32)."""
    pi_key, vf_key = jax.random.split(key)
    ortho = config.ortho_init
    return {"pi": _mlp(pi_key, (obs_size, *config.pi_layers, action_size), 0.01, ortho),
            "vf": _mlp(vf_key, (obs_size, *config.vf_layers, 1), 1.0, ortho),
            "log_std": jnp.full((action_size,), config.log_std_init, jnp.float32)}


def _forward(layers: list[tuple[jax.Array, jax.Array]], x: jax.Array, activation: Any
             ) -> jax.Array:
    for weight, bias in layers[:-1]:
        x = activation(x @ weight + bias)
    weight, bias = layers[-1]
    return x @ weight + bias


def actor_critic(params: Params, obs: jax.Array, activation: str
                 ) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(action mean (..., A), log_std (A,), value (...,)) for normalised observations
    (..., obs_size)."""
    act = ACTIVATION_FUNCTIONS[activation]
    mean = _forward(params["pi"], obs, act)
    value = _forward(params["vf"], obs, act)[..., 0]
    return mean, params["log_std"], value


def action_mean(params: Params, obs: jax.Array, activation: str) -> jax.Array:
    """The deterministic action (the Gaussian's mean), (..., A), without the value net."""
    return _forward(params["pi"], obs, ACTIVATION_FUNCTIONS[activation])
