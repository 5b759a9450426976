"""Batched front ends' shared driver and the Gymnasium `VectorEnv` over the jitted core.

`BatchedCore` holds N env states on the device and the N per-env key streams, and advances all
of them with one jitted call per step (`env.autoreset_step`: same-step autoreset inside jit).
`HempHarvesterVectorEnv` (reachable through `gymnasium.make_vec("hemp_env:HempHarvesterStraight-v2",
num_envs=N, vectorization_mode="vector_entry_point")`) and the SB3 adapter in `sb3_vec` both
drive it. Env i reset with seed s + i behaves exactly like a single `HempHarvesterEnv` reset
with seed s + i, given the same actions (also across autoresets).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from hemp_env._compile import jit
from hemp_env._names import check_names
from hemp_env.envs.common import batching
from hemp_env.envs.common.env_params import EnvParams
from hemp_env.envs.common.rewards import term_names
from hemp_env.envs.curved import core as row_core
from hemp_env.envs.curved.params import POOL_SIZE, RowEnvParams, make_row_env_params
from hemp_env.envs.field import core as field_core
from hemp_env.envs.field.params import FieldEnvParams
from hemp_env.envs.straight import core
from hemp_env.wrappers.gym_env import (
    LENGTH_OPTIONS,
    OPTIONS,
    check_action,
    make_params,
    with_episode_steps,
)
from hemp_env.wrappers.packing import StepLayout

_CAUSES = np.asarray(core.TERMINATION_CAUSES)


@jit(static_argnames=("info_keys", "reward_terms"))
def _pack_batch(out: batching.BatchedStep, info_keys: tuple[str, ...],
                reward_terms: tuple[str, ...]) -> jax.Array:
    """(N, k) float32: each env's obs, final obs and info scalars in `StepLayout` order."""
    layout = StepLayout(out.obs.shape[-1], info_keys, reward_terms)
    return jax.vmap(layout.pack)(out.obs, out.final_obs, out.reward, out.terminated,
                                 out.truncated, out.info)


def keys_from_seeds(seeds: list[int | None], fallback: np.random.Generator,
                    current: np.ndarray | None) -> np.ndarray:
    """Key data (N, 2) uint32: a seeded env gets the key a single env reset with that seed
    gets; an unseeded one keeps its stream (`current`) or draws from `fallback`."""
    words = np.empty((len(seeds), 2), dtype=np.uint32)
    for i, seed in enumerate(seeds):
        if seed is not None:
            rng, _ = seeding.np_random(int(seed))
            words[i] = rng.integers(0, 2**32, size=2, dtype=np.uint32)
        elif current is not None:
            words[i] = current[i]
        else:
            words[i] = fallback.integers(0, 2**32, size=2, dtype=np.uint32)
    return words


def core_of(params: Any) -> batching.CoreFunctions:
    """The functional core whose params these are: the field task's for `FieldEnvParams`, the curved
    row's for `RowEnvParams`, else the straight row's."""
    if isinstance(params, FieldEnvParams):
        return field_core.FIELD_CORE
    return row_core.CURVED_CORE if isinstance(params, RowEnvParams) else core.STRAIGHT_CORE


class BatchedCore:
    """N environments advanced together by the jitted batched core.

    Args: params (shared `EnvParams` of the straight row or `RowEnvParams` of curved rows, whose
    `EnvParams` may be stacked along a leading axis of size N with `params_batched=True`), num_envs,
    kind: the functional core to drive (default `core_of(params)`; another task built on it, e.g. a
    residual on a controller, with jitted `autoreset_step` and `batched_reset`). Shared params are
    broadcast to N copies (the rows stay one shared table), so that every front end runs the one
    compiled `autoreset_step(..., params_batched=True)` of its core.
    """

    def __init__(self, params: Any, num_envs: int, params_batched: bool = False,
                 kind: batching.CoreFunctions | None = None) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or (
                num_envs < 1):
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        self.kind = kind = core_of(params) if kind is None else kind
        per_env = kind.per_env(params)
        if params_batched:
            leaves = jax.tree_util.tree_leaves(per_env)
            sizes = {np.shape(x)[0] if np.ndim(x) else None for x in leaves}
            if sizes != {int(num_envs)}:
                raise ValueError(f"batched EnvParams must have leading axis {num_envs} on every "
                                 f"leaf, got sizes {sorted(map(str, sizes))}")
        self.params = params
        self.num_envs = int(num_envs)
        self._batched_params = kind.assemble(per_env if params_batched else jax.tree_util.tree_map(
            lambda x: jnp.broadcast_to(x, (self.num_envs, *jnp.shape(x))), per_env),
            kind.shared(params))
        self.layout = StepLayout(kind.bounds(params)[0].shape[0], kind.info_keys,
                                 term_names(per_env.reward))
        self._keys: jax.Array | None = None
        self._state: core.EnvState | None = None

    def reset(self, seeds: list[int | None], fallback: np.random.Generator) -> np.ndarray:
        """Reset all envs (per-env seeds or None); observations (N, d) float32."""
        current = None if self._keys is None else np.asarray(jax.random.key_data(self._keys))
        words = keys_from_seeds(seeds, fallback, current)
        keys = jax.random.wrap_key_data(jnp.asarray(words))
        self._keys, obs, self._state = self.kind.batched_reset(keys, self._batched_params,
                                                               params_batched=True)
        return np.array(obs, dtype=np.float32)  # a writable copy

    def step(self, actions: Any) -> dict[str, np.ndarray]:
        """Step all envs; the unpacked arrays of `StepLayout` (obs, final_obs, reward, ...)."""
        if self._state is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        action = jnp.asarray(check_action(actions, self.num_envs))
        out = self.kind.autoreset_step(self._keys, self._state, action, self._batched_params,
                                       params_batched=True)
        self._keys, self._state = out.keys, out.state
        return self.layout.unpack(np.asarray(_pack_batch(out, self.kind.info_keys,
                                                         self.layout.reward_terms)))

    @property
    def state(self) -> Any:
        """The batched device state (for inspection and tests)."""
        return self._state


def batched_env_params(scenario: str, env_params: Any, num_envs: int, params_batched: bool,
                       max_episode_steps: int | None, row: Any = None, row_seed: int = 0,
                       pool_size: int = POOL_SIZE, **options: Any) -> Any:
    """Params of a batched front end: `make_params` plus the episode-length override (one value per
    env when `params_batched`; it must agree with `episode_duration`, `max_steps` or `env_params`
    where those are given); with a `row` (or `RowEnvParams` given as `env_params`) the
    `RowEnvParams` of HempHarvesterCurved-v2."""
    rows = None
    length_given = env_params is not None or any(k in options for k in LENGTH_OPTIONS)
    if isinstance(env_params, RowEnvParams):
        rows, env_params = env_params, env_params.env
    params = make_params(scenario, env_params, **options)
    params = with_episode_steps(params, core.STRAIGHT_CORE, max_episode_steps, length_given)
    if rows is not None:
        return rows.replace(env=params)
    if row is None:
        return params
    return make_row_env_params(row, env_params=params, row_seed=row_seed, pool_size=pool_size)


def normalise_seeds(seed: int | list[int | None] | None, num_envs: int) -> list[int | None]:
    """Per-env seeds: an int s gives s, s+1, ...; a list must have one entry per env."""
    if seed is None:
        return [None] * num_envs
    if isinstance(seed, (int, np.integer)):
        return [int(seed) + i for i in range(num_envs)]
    seeds = list(seed)
    if len(seeds) != num_envs:
        raise ValueError(f"seed list must have {num_envs} entries, got {len(seeds)}")
    return seeds


class HempHarvesterVectorEnv(VectorEnv):
    """N HempHarvesterStraight-v2 envs in one jitted call per step (same-step autoreset).

    Spaces, reward and episode end as in `hemp_env.wrappers.gym_env.HempHarvesterEnv`. `step`
    returns the first observation of the new episode for envs that just finished; their last
    observation is in `infos["final_obs"]` ((N, d) array, valid where `infos["_final_obs"]`),
    and that step's info in `infos["final_info"]` (mask `"_final_info"`). Other infos are
    arrays over envs: termination (names), termination_code, x1, time, traction_energy,
    traction_power, stalk_density, slope, trailer_load, steering_angle, header_error,
    lateral_offset, reward_terms (dict of arrays). `max_episode_steps` (given by `make_vec`
    from the registration) sets the truncation length.
    """

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": [],
                                "render_fps": 10}

    def __init__(self, num_envs: int = 1, scenario: str = "typical",
                 render_mode: str | None = None, *, max_episode_steps: int | None = None,
                 terms: dict[str, bool] | None = None, disturbance: dict[str, Any] | None = None,
                 reward: Any = None, aggregate: Any = None, include_x1: bool = False,
                 env_params: EnvParams | None = None, params_batched: bool = False,
                 **env_fields: Any) -> None:
        check_names("option", env_fields, (*OPTIONS, "num_envs", "max_episode_steps",
                                           "params_batched"))
        params = batched_env_params(scenario, env_params, num_envs, params_batched,
                                    max_episode_steps, terms=terms, disturbance=disturbance,
                                    reward=reward, aggregate=aggregate, include_x1=include_x1,
                                    **env_fields)
        self._setup(params, num_envs, params_batched, render_mode)

    def _setup(self, params: Any, num_envs: int, params_batched: bool,
               render_mode: str | None) -> None:
        self._core = BatchedCore(params, num_envs, params_batched)
        if render_mode is not None:
            raise ValueError(f"the vector env does not render; render a single gymnasium.make("
                             f"'hemp_env:{self._core.kind.name}', render_mode=...) env")
        self.params = params
        self.render_mode = None
        self.num_envs = self._core.num_envs
        ctrl_dt = self._core.kind.per_env(params).ctrl_dt
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / ctrl_dt))}
        low, high = self._core.kind.bounds(params)
        self.single_observation_space = spaces.Box(low, high, dtype=np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every env; an int seed s seeds env i with s + i."""
        if options:
            raise ValueError(f"reset options {sorted(options)} are not supported (none exist)")
        if isinstance(seed, (int, np.integer)):
            self._np_random, self._np_random_seed = seeding.np_random(int(seed))
        seeds = normalise_seeds(seed, self.num_envs)
        obs = self._core.reset(seeds, self.np_random)
        return obs, {}

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                          dict[str, Any]]:
        """Step all envs with actions (N, 1) or (N,) in [-1, 1] (clipped; NaN raises)."""
        out = self._core.step(actions)
        terminated = out["terminated"] > 0.5
        truncated = out["truncated"] > 0.5
        done = terminated | truncated
        codes = out["termination"].astype(np.int64)
        infos: dict[str, Any] = {"termination": _CAUSES[codes], "termination_code": codes}
        for key in self._core.kind.info_keys:
            infos[key] = out[key]
        if "header_x" in infos:
            for point in ("header", "tractor"):
                infos[f"{point}_xy"] = np.stack([infos[f"{point}_x"], infos[f"{point}_y"]], -1)
        infos["reward_terms"] = {name[len("reward_"):]: out[name]
                                 for name in self._core.layout.scalars
                                 if name.startswith("reward_")}
        if done.any():
            infos["final_obs"] = out["final_obs"].copy()
            infos["_final_obs"] = done
            infos["final_info"] = {k: v for k, v in infos.items() if k != "final_obs"
                                   and k != "_final_obs"}
            infos["_final_info"] = done
        return (out["obs"].copy(), out["reward"].copy(), terminated, truncated, infos)
