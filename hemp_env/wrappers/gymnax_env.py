"""HempHarvesterStraight-v2 as a gymnax 1.x environment, for PureJaxRL-style trainers.

    from hemp_env.wrappers.gymnax_env import HempHarvesterGymnax
    env = HempHarvesterGymnax()                    # or HempHarvesterGymnax.from_scenario("hard")
    params = env.default_params                    # GymnaxParams(max_steps_in_episode, env)
    obs, state = env.reset(key, params)
    obs, state, reward, terminated, truncated, info = env.step(key, state, action, params)

`step_env`/`reset_env` are the functional core's `hemp_env.envs.step_env`/`reset_env` on
`params.env` (same keys and actions give the same episodes); gymnax's `Environment.step` adds its
auto-reset (the step key split into a transition and a reset key) and the time limit: `truncated` is
`state.time >= params.max_steps_in_episode` (default: the env params' `max_steps`, 600 = 60 s; on
curved rows also the row's end), `terminated` is the core's termination only (corridor, jackknife,
non-finite). `info` carries the core's entries plus gymnax's `terminated`, `truncated` and
`final_observation`. Rewards are float32, as the observations. Needs gymnax (`pip install
"hemp_env[jax]"`).

HempHarvesterCurved-v2 (curved rows) is the same class over `RowEnvParams`:
`HempHarvesterGymnax.from_row("s_curve", "typical")` or `HempHarvesterGymnax(row_env_params)`;
then `params.env` is the `RowEnvParams` and the core is `hemp_env.envs.curved.core`; and
HempHarvesterField-v2 over `FieldEnvParams` (`hemp_env.envs.field.core`; truncated also when
the header leaves the episode's last pass).
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct
from gymnax.environments import environment, spaces

from hemp_env.envs.common.env_params import EnvParams, make_env_params
from hemp_env.envs.curved.params import RowEnvParams, make_row_env_params
from hemp_env.envs.field.params import FieldEnvParams
from hemp_env.envs.straight import core
from hemp_env.wrappers.vector import core_of


@struct.dataclass
class GymnaxParams(environment.EnvParams):
    """gymnax parameters: `max_steps_in_episode` (control steps, the time limit) and `env`, the
    functional core's `EnvParams` (scenario, aggregate, reward, timing)."""

    env: EnvParams | None = None


@struct.dataclass
class GymnaxState(environment.EnvState):
    """gymnax state: `time` (control steps since reset) and the core's `EnvState`."""

    env_state: core.EnvState | None = None


class HempHarvesterGymnax(environment.Environment[GymnaxState, GymnaxParams]):
    """The aggregate-steering task in gymnax's `Environment` interface.

    Action: Box(-1, 1, (1,)) steering command; observation: Box of the core's observation
    (17,) ((18,) with `include_x1`), float32; reward in [-1, 1]. See
    `hemp_env.wrappers.gym_env.HempHarvesterEnv` and docs/straight.md for the semantics.
    """

    def __init__(self, env_params: EnvParams | RowEnvParams | None = None) -> None:
        super().__init__()
        self._env_params = make_env_params("typical") if env_params is None else env_params
        self._kind = core_of(self._env_params)

    @classmethod
    def from_scenario(cls, scenario: str = "typical", **overrides: Any) -> HempHarvesterGymnax:
        """The env of a scenario (`nominal`, `typical`, `hard`), keywords as `make_env_params`."""
        return cls(make_env_params(scenario, **overrides))

    @classmethod
    def from_row(cls, row: Any = "random", scenario: str = "typical", **options: Any
                 ) -> HempHarvesterGymnax:
        """HempHarvesterCurved-v2 on `row` (as `make_row_env_params(row, scenario, **options)`)."""
        return cls(make_row_env_params(row, scenario, **options))

    @property
    def default_params(self) -> GymnaxParams:
        steps = self._kind.per_env(self._env_params).max_steps
        return GymnaxParams(max_steps_in_episode=int(jnp.asarray(steps)), env=self._env_params)

    def step_env(self, key: jax.Array, state: GymnaxState, action: jax.Array,
                 params: GymnaxParams) -> tuple[jax.Array, GymnaxState, jax.Array, jax.Array,
                                                dict[str, Any]]:
        obs, env_state, reward, terminated, _, info = self._kind.step_env(
            key, state.env_state, action, params.env)
        next_state = GymnaxState(time=state.time + 1, env_state=env_state)
        # float32 like the observation, also under jax_enable_x64: gymnax's wrappers keep
        # float32 running sums (LogWrapper) that must not change dtype inside lax.scan
        return obs, next_state, reward.astype(jnp.float32), terminated, info

    def reset_env(self, key: jax.Array, params: GymnaxParams
                  ) -> tuple[jax.Array, GymnaxState]:
        obs, env_state = self._kind.reset_env(key, params.env)
        return obs, GymnaxState(time=jnp.zeros((), jnp.int32), env_state=env_state)

    def observe(self, key: jax.Array, state: GymnaxState, action: Any,
                params: GymnaxParams) -> jax.Array:
        raise NotImplementedError("observations are noisy and drawn inside step_env; use the "
                                  "observation that reset/step return")

    def is_truncated(self, state: GymnaxState, params: GymnaxParams) -> jax.Array:
        """gymnax's time limit; on curved rows also the header passing the row's end."""
        truncated = super().is_truncated(state, params)
        if not isinstance(params.env, RowEnvParams):
            return truncated
        rows = params.env.rows
        truncated = truncated | (state.env_state.s_header >= rows.length[state.env_state.row])
        if isinstance(params.env, FieldEnvParams):  # the header leaving the episode's last pass
            end = params.env.field.header_end[state.env_state.last_pass]
            truncated = truncated | (state.env_state.s_header >= end)
        return truncated

    def is_terminated(self, state: GymnaxState, params: GymnaxParams) -> jax.Array:
        raise NotImplementedError("termination is decided inside step_env (the core's "
                                  "corridor, jackknife and non-finite checks)")

    @property
    def name(self) -> str:
        return self._kind.name

    @property
    def num_actions(self) -> int:
        return 1

    def action_space(self, params: GymnaxParams | None = None) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, (1,), jnp.float32)

    def observation_space(self, params: GymnaxParams | None = None) -> spaces.Box:
        low, high = self._kind.bounds((params or self.default_params).env)
        return spaces.Box(jnp.asarray(low), jnp.asarray(high), low.shape, jnp.float32)
