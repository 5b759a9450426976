"""Periodic evaluation of JAX PPO runs inside jit, on the validation seeds of SB3's
`EvalCallback` (`agents.common.episodes.VALIDATION_SEED` + i): the same episodes, deterministic
actions, the key protocol of `agents.common.episodes`.

`HeldOutEvaluator(config, env_params, n_episodes)(params, obs_moments)` plays one episode per
seed for every run (leading seed axis S) and returns per-episode returns, header RMS (m) and
termination flags, (S, n_episodes) each. Episodes that end early are held, as in
`agents.evaluation.rollout.run_episodes`.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from agents.common.episodes import episode_key_data, play_step, start_episode
from agents.jaxrl.config import PPOConfig
from agents.jaxrl.networks import action_mean
from agents.jaxrl.normalization import RunningMoments, normalize_obs
from hemp_env.envs.common import batching
from hemp_env.envs.common.env_params import EnvParams
from hemp_env.envs.straight import core
from hemp_env.wrappers.vector import core_of


class HeldOutEvaluator:
    """A jitted function of (params, obs_moments) with a leading seed axis."""

    def __init__(self, config: PPOConfig, env_params: EnvParams, n_episodes: int,
                 first_seed: int, kind: batching.CoreFunctions | None = None) -> None:
        self.key_data = episode_key_data(range(first_seed, first_seed + n_episodes))
        self.config, self.env_params = config, env_params
        self.kind = core_of(env_params) if kind is None else kind
        self.horizon = int(np.asarray(self.kind.per_env(env_params).max_steps))
        self._run = jax.jit(jax.vmap(self._episodes, in_axes=(0, 0, None)))

    def __call__(self, params: Any, obs_moments: RunningMoments) -> dict[str, np.ndarray]:
        return jax.device_get(self._run(params, obs_moments, self.key_data))

    def _episodes(self, params: Any, obs_moments: RunningMoments, key_data: jax.Array
                  ) -> dict[str, jax.Array]:
        c, p = self.config, self.env_params

        def reset(data: jax.Array) -> tuple[jax.Array, jax.Array, core.EnvState]:
            return start_episode(self.kind, p, data)

        def step(stream, state, action):
            stream, obs, state, reward, terminated, truncated, info = play_step(
                self.kind, p, stream, state, action)
            return stream, obs, state, reward, terminated, truncated, info["header_error"]

        keys, obs, state = jax.vmap(reset)(key_data)
        n = key_data.shape[0]
        zeros = jnp.zeros(n, jnp.float32)

        def body(carry, _):
            keys, obs, state, done, ret, sq, length, terminated = carry
            net_obs = normalize_obs(obs_moments, obs, c.clip_obs) if c.norm_obs else obs
            action = jnp.clip(action_mean(params, net_obs, c.activation)[:, 0], -1.0, 1.0)
            action = jnp.where(done, 0.0, action)
            keys, obs, state, reward, term, trunc, error = jax.vmap(step)(keys, state, action)
            live = ~done
            ret = ret + jnp.where(live, reward, 0.0)
            sq = sq + jnp.where(live, error * error, 0.0)
            length = length + live.astype(jnp.float32)
            terminated = terminated | (live & term)
            return (keys, obs, state, done | term | trunc, ret, sq, length, terminated), None

        init = (keys, obs, state, jnp.zeros(n, bool), zeros, zeros, zeros, jnp.zeros(n, bool))
        (_, _, _, _, ret, sq, length, terminated), _ = jax.lax.scan(body, init, None,
                                                                    self.horizon)
        return {"return": ret, "header_rms": jnp.sqrt(sq / jnp.maximum(length, 1.0)),
                "length": length, "terminated": terminated}
