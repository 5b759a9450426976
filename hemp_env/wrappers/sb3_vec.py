"""stable-baselines3 `VecEnv` adapter over the jitted batched core (needs stable-baselines3).

SB3 algorithms step all N envs with one jitted call. Infos follow SB3's `DummyVecEnv`: every
info has `TimeLimit.truncated` (truncated and not terminated); an env whose episode ended also
has `terminal_observation` (its last observation; the returned one is the first of the new
episode) and the step's `termination`, `x1`, `time`, `traction_energy`. The full info arrays of
the last step are in `last_info` (as in `HempHarvesterVectorEnv`).

    from hemp_env.wrappers.sb3_vec import HempHarvesterSB3VecEnv
    venv = HempHarvesterSB3VecEnv(num_envs=16, scenario="typical")
    PPO("MlpPolicy", venv).learn(10_000)
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from hemp_env._names import check_names
from hemp_env.envs.common import batching
from hemp_env.envs.common.env_params import EnvParams
from hemp_env.envs.curved.params import POOL_SIZE, RowEnvParams
from hemp_env.envs.straight import core
from hemp_env.wrappers.row_env import ROW_OPTIONS
from hemp_env.wrappers.vector import BatchedCore, batched_env_params, normalise_seeds

_DONE_INFO_KEYS = ("x1", "time", "traction_energy")


class HempHarvesterSB3VecEnv(VecEnv):
    """N HempHarvesterStraight-v2 envs as an SB3 `VecEnv` (same options as the Gymnasium env, plus
    `max_episode_steps`, default the options' episode length; `params_batched=True` takes stacked
    `env_params`; `kind` another functional core over these params, e.g.
    `agents.control.lqi_residual.residual_core`'s, as in `BatchedCore`). With `row` (a curved row:
    name, file, waypoints; `row_seed`, `pool_size` for `random`) or `RowEnvParams` as `env_params`,
    N HempHarvesterCurved-v2 envs."""

    def __init__(self, num_envs: int = 8, scenario: str = "typical", *,
                 max_episode_steps: int | None = None, terms: dict[str, bool] | None = None,
                 disturbance: dict[str, Any] | None = None, reward: Any = None,
                 aggregate: Any = None, include_x1: bool = False,
                 env_params: EnvParams | RowEnvParams | None = None,
                 params_batched: bool = False, seed: int | None = None, row: Any = None,
                 row_seed: int = 0, pool_size: int = POOL_SIZE,
                 kind: batching.CoreFunctions | None = None, **env_fields: Any) -> None:
        import gymnasium as gym

        check_names("option", env_fields, (*ROW_OPTIONS, "num_envs", "max_episode_steps",
                                           "params_batched", "seed"))
        params = batched_env_params(scenario, env_params, num_envs, params_batched,
                                    max_episode_steps, terms=terms, disturbance=disturbance,
                                    row=row, row_seed=row_seed, pool_size=pool_size,
                                    reward=reward, aggregate=aggregate, include_x1=include_x1,
                                    **env_fields)
        self.params = params
        self.render_mode = None
        self._core = BatchedCore(params, num_envs, params_batched, kind)
        self._actions: np.ndarray | None = None
        self._rng = np.random.default_rng(seed)
        self.last_info: dict[str, Any] = {}
        low, high = self._core.kind.bounds(params)
        super().__init__(self._core.num_envs, gym.spaces.Box(low, high, dtype=np.float32),
                         gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32))
        if seed is not None:
            self.seed(seed)

    def reset(self) -> np.ndarray:
        """Reset all envs (with the seeds set by `seed()`, if any); obs (N, d) float32."""
        seeds = normalise_seeds(self._seeds, self.num_envs)
        obs = self._core.reset(seeds, self._rng)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        out = self._core.step(self._actions)
        self._actions = None
        terminated = out["terminated"] > 0.5
        truncated = out["truncated"] > 0.5
        dones = terminated | truncated
        time_limit = truncated & ~terminated
        infos: list[dict[str, Any]] = [{"TimeLimit.truncated": bool(t)} for t in time_limit]
        for i in np.flatnonzero(dones):
            info = infos[i]
            info["terminal_observation"] = out["final_obs"][i].copy()
            info["termination"] = core.TERMINATION_CAUSES[int(out["termination"][i])]
            for key in _DONE_INFO_KEYS:
                info[key] = float(out[key][i])
        self.last_info = {key: out[key] for key in ("termination", *self._core.kind.info_keys)}
        return out["obs"].copy(), out["reward"].copy(), dones, infos

    def close(self) -> None:
        self._actions = None

    # ------------------------------------------------------------------ attribute access
    def _indices(self, indices: VecEnvIndices) -> Sequence[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return list(indices) if isinstance(indices, Iterable) else [indices]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The adapter's attribute, once per index (all envs share one configuration)."""
        return [getattr(self, attr_name) for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if indices is not None and len(self._indices(indices)) != self.num_envs:
            raise ValueError("attributes are shared by all envs of the batch: set them for all")
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        method = getattr(self, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._indices(indices)]
