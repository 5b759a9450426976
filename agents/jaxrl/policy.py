"""A trained JAX policy (PPO or APG): saved as `model.npz`, loaded as an evaluation policy.

`model.npz` holds the policy network (`pi` layers), `log_std` and the observation
normaliser's mean, variance and count of one seed, plus the settings that give them meaning
(activation, clip, whether observations are normalised) in its `config.json`. A recurrent
network (`agents.jaxrl.recurrent`) also holds `gru_wx`, `gru_wh`, `gru_bx`, `gru_bh`,
`head_weight` and `head_bias`. `JaxPolicy` has SB3's `predict`, so `agents.evaluate` plays it
beside SB3 models and the baselines; a recurrent one carries its hidden state (N, H) as the
policy state, 0 where `episode_start`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from agents.common import runs
from agents.jaxrl.checkpoint import write_npz
from agents.jaxrl.distributions import gaussian_sample
from agents.jaxrl.networks import action_mean
from agents.jaxrl.normalization import RunningMoments, normalize_obs
from agents.jaxrl.recurrent import GRU_KEYS, hidden_size, input_size, is_recurrent, recurrent_action


def save_policy(path: Path, params: Any, obs_moments: RunningMoments) -> Path:
    """Write one seed's policy (`params` of `agents.jaxrl.networks`) and normaliser."""
    params, obs_moments = jax.device_get((params, obs_moments))
    arrays = {f"pi_{i}_weight": np.asarray(w) for i, (w, _) in enumerate(params["pi"])}
    arrays.update({f"pi_{i}_bias": np.asarray(b) for i, (_, b) in enumerate(params["pi"])})
    arrays.update(log_std=np.asarray(params["log_std"]), obs_mean=np.asarray(obs_moments.mean),
                  obs_var=np.asarray(obs_moments.var), obs_count=np.asarray(obs_moments.count))
    if is_recurrent(params):
        arrays.update({f"gru_{k}": np.asarray(params["gru"][k]) for k in GRU_KEYS})
        weight, bias = params["head"][0]
        arrays.update(head_weight=np.asarray(weight), head_bias=np.asarray(bias))
    return write_npz(path, arrays)


def load_policy_arrays(path: Path) -> tuple[dict[str, Any], RunningMoments]:
    """(policy params, observation moments) from `save_policy`'s file."""
    if not path.is_file():
        raise FileNotFoundError(f"policy file {str(path)!r} not found")
    with np.load(path) as data:
        n_layers = sum(1 for k in data.files if k.startswith("pi_") and k.endswith("_weight"))
        recurrent = "gru_wx" in data.files
        try:
            layers = [(jnp.asarray(data[f"pi_{i}_weight"]), jnp.asarray(data[f"pi_{i}_bias"]))
                      for i in range(n_layers)]
            moments = RunningMoments(jnp.asarray(data["obs_mean"]), jnp.asarray(data["obs_var"]),
                                     jnp.asarray(data["obs_count"]))
            params = {"pi": layers, "log_std": jnp.asarray(data["log_std"])}
            if recurrent:
                params["gru"] = {k: jnp.asarray(data[f"gru_{k}"]) for k in GRU_KEYS}
                params["head"] = [(jnp.asarray(data["head_weight"]),
                                   jnp.asarray(data["head_bias"]))]
        except KeyError as err:
            raise ValueError(f"{str(path)!r} is not a JAX policy file: missing {err}") from err
    if n_layers == 0 and not recurrent:
        raise ValueError(f"{str(path)!r} is not a JAX policy file: no layers")
    return params, moments


class JaxPolicy:
    """A JAX policy network as a batched, SB3-style `predict` (deterministic: the mean).

    Load with `JaxPolicy.load(path)`, path a JAX run folder (its `model.npz`) or a policy
    .npz inside one (`best_model.npz`).
    """

    def __init__(self, params: dict[str, Any], obs_moments: RunningMoments,
                 settings: dict[str, Any], path: Path) -> None:
        self.params, self.obs_moments, self.path = params, obs_moments, path
        self.activation = settings["activation"]
        self.norm_obs = bool(settings["norm_obs"])
        self.clip_obs = float(settings["clip_obs"])
        self.hidden_size = hidden_size(params)
        self._mean = jax.jit(self._action_mean)
        self._key = jax.random.PRNGKey(0)

    @classmethod
    def load(cls, path: str | Path, params: Any = None) -> Any:
        """Load and, given env `params`, check the run was trained for that env; a residual
        run (`agents.control.lqi_residual`) gives its `ResidualPolicy` around the network."""
        path = Path(path)
        run_dir = path if path.is_dir() else path.parent
        file = path / runs.JAX_MODEL if path.is_dir() else path
        config = runs.read_config(run_dir)
        if config.get("backend") != "jax":
            raise ValueError(f"{str(run_dir)!r} is not a JAX run (backend "
                             f"{config.get('backend', 'sb3')!r})")
        if params is not None:
            runs.check_identity(config.get("env", {}), params, f"policy {str(file)!r}")
        policy_params, moments = load_policy_arrays(file)
        residual = config.get("residual")
        size = len(config["env"]["observation"])
        history = int(residual.get("history", 0)) if residual else 0
        expected = size + (2 + history * size if residual else 0)
        if input_size(policy_params) != expected:
            raise ValueError(f"policy {str(file)!r} takes {input_size(policy_params)} "
                             f"observations, the run's env gives {expected}")
        network = cls(policy_params, moments, config.get("policy") or config["jax_ppo"], file)
        if not residual:
            return network
        from agents.control.lqi_residual import ResidualPolicy

        env_params = params if params is not None else runs.load_env_params(run_dir)
        return ResidualPolicy(network, env_params, residual["scale"], history)

    def _action_mean(self, params: dict[str, Any], moments: RunningMoments,
                     obs: jax.Array, hidden: jax.Array) -> tuple[jax.Array, jax.Array]:
        if self.norm_obs:
            obs = normalize_obs(moments, obs, self.clip_obs)
        if is_recurrent(params):
            return recurrent_action(params, obs, hidden, self.activation)
        return action_mean(params, obs, self.activation), hidden

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """Actions (N, 1) in [-1, 1] for observations (N, D) (or (D,)); a stochastic draw
        from the Gaussian when not `deterministic`. A recurrent network's state is its hidden
        state (N, H) float32 (None: 0), reset to 0 where `episode_start`, and the next one is
        returned; an MLP's `state` is passed through."""
        obs = jnp.asarray(np.asarray(observation, dtype=np.float32).reshape(
            -1, input_size(self.params)))
        if self.hidden_size:
            hidden = (np.zeros((obs.shape[0], self.hidden_size), np.float32) if state is None
                      else np.array(state, np.float32).reshape(obs.shape[0], -1))
            if episode_start is not None:
                hidden[np.asarray(episode_start, bool).reshape(-1)] = 0.0
        else:
            hidden = np.zeros((obs.shape[0], 0), np.float32)
        mean, hidden = self._mean(self.params, self.obs_moments, obs, jnp.asarray(hidden))
        if not deterministic:
            self._key, key = jax.random.split(self._key)
            mean = gaussian_sample(key, mean, self.params["log_std"])
        actions = np.clip(np.asarray(mean, dtype=np.float32), -1.0, 1.0)
        if self.hidden_size:
            state = np.asarray(hidden, np.float32)
        return actions.reshape(-1, 1), state
