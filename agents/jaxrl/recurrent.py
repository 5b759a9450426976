"""A small recurrent policy network: an MLP trunk, one GRU cell and a linear head.

For a (normalised) input x (..., D) and the hidden state h (..., H) of the previous step:

    f  = trunk(x)                                  (the `layers` MLP; f = x with no layers)
    r  = sigmoid(f Wx_r + bx_r + h Wh_r + bh_r)     reset gate
    z  = sigmoid(f Wx_z + bx_z + h Wh_z + bh_z)     update gate
    n  = tanh(f Wx_n + bx_n + r * (h Wh_n + bh_n))  candidate
    h' = (1 - z) * n + z * h
    a  = [f, h'] W_head + b_head                   action (..., 1)

The gates are stacked [r, z, n] along the last axis of Wx (F, 3H), Wh (H, 3H), bx, bh (3H,):
PyTorch's `GRUCell` and ONNX's `GRU` with `linear_before_reset=1`. The head sees the trunk's
features and the new hidden state, so the network has the MLP's instantaneous map and the
GRU's memory; the head starts at zero (the zero correction, LQI). The hidden state is 0 at the
start of an episode.

Parameters: {"pi": trunk [(W, b), ...], "gru": {"wx", "wh", "bx", "bh"}, "head": [(W, b)],
"log_std": (1,)}; `is_recurrent` tells them from the MLP's {"pi", "log_std"}.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from agents.jaxrl.networks import ACTIVATION_FUNCTIONS, _layer, _mlp

GRU_KEYS = ("wx", "wh", "bx", "bh")
"""The GRU cell's arrays (see the module docstring)."""


def is_recurrent(params: Any) -> bool:
    """Whether policy `params` are this module's (a GRU) rather than a plain MLP."""
    return "gru" in params


def hidden_size(params: Any) -> int:
    """H of recurrent `params`; 0 for an MLP."""
    return int(params["gru"]["wh"].shape[0]) if is_recurrent(params) else 0


def input_size(params: Any) -> int:
    """D, the width of the network's input, of MLP or recurrent `params`."""
    if params["pi"]:
        return int(params["pi"][0][0].shape[0])
    return int(params["gru"]["wx"].shape[0])


def init_recurrent(key: jax.Array, input_dim: int, layers: tuple[int, ...], hidden: int
                   ) -> dict[str, Any]:
    """Fresh float32 parameters: orthogonal trunk (gain sqrt 2), orthogonal input and
    recurrent GRU weights per gate (gain 1), zero biases, zero head."""
    if hidden < 1:
        raise ValueError(f"the GRU needs >= 1 hidden units, got {hidden}")
    trunk_key, x_key, h_key = jax.random.split(key, 3)
    trunk = (_mlp(trunk_key, (input_dim, *layers, 1), 1.0, True)[:-1] if layers else [])
    features = layers[-1] if layers else input_dim
    wx = jnp.concatenate([_layer(k, features, hidden, 1.0, True)[0]
                          for k in jax.random.split(x_key, 3)], axis=1)
    wh = jnp.concatenate([_layer(k, hidden, hidden, 1.0, True)[0]
                          for k in jax.random.split(h_key, 3)], axis=1)
    head = (jnp.zeros((features + hidden, 1), jnp.float32), jnp.zeros(1, jnp.float32))
    gru = {"wx": wx, "wh": wh, "bx": jnp.zeros(3 * hidden, jnp.float32),
           "bh": jnp.zeros(3 * hidden, jnp.float32)}  # distinct buffers: the update donates
    return {"pi": trunk, "gru": gru,
            "head": [head], "log_std": jnp.zeros(1, jnp.float32)}


def gru_cell(gru: dict[str, jax.Array], f: jax.Array, h: jax.Array) -> jax.Array:
    """h' (..., H) from the features f (..., F) and h (..., H) (the module's equations)."""
    size = h.shape[-1]
    gx = f @ gru["wx"] + gru["bx"]
    gh = h @ gru["wh"] + gru["bh"]
    r = jax.nn.sigmoid(gx[..., :size] + gh[..., :size])
    z = jax.nn.sigmoid(gx[..., size:2 * size] + gh[..., size:2 * size])
    n = jnp.tanh(gx[..., 2 * size:] + r * gh[..., 2 * size:])
    return (1.0 - z) * n + z * h


def recurrent_action(params: Any, x: jax.Array, h: jax.Array, activation: str
                     ) -> tuple[jax.Array, jax.Array]:
    """(action mean (..., 1), h' (..., H)) for the normalised input x (..., D) and h."""
    act = ACTIVATION_FUNCTIONS[activation]
    f = x
    for weight, bias in params["pi"]:
        f = act(f @ weight + bias)
    h = gru_cell(params["gru"], f, h.astype(f.dtype))
    weight, bias = params["head"][0]
    return jnp.concatenate([f, h], axis=-1) @ weight + bias, h
