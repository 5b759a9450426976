"""Residual steering on top of LQI: the learned policy corrects the best classical controller.

The command applied to the env is `u = clip(u_lqi + scale * a, -1, 1)`: u_lqi the LQI law of
`agents.control.lqr` (the `lqi` baseline: LQR with the header-error integral, its integral kept
with the same anti-windup clamp; designed with the default kernel weights whatever reward the
policy trains on), a in [-1, 1] the policy's action, `scale` (command units) the authority of
the correction. The policy observes the env's observation plus the LQI integral (divided by
its clamp, so in [-1, 1]) and u_lqi: it has the integral's memory and knows what LQI will
do. A policy whose action is 0 is LQI itself, so training starts from LQI's performance and
PPO's exploration acts around it.

With `history` K > 0 the policy also observes the K previous raw observations (most recent
first; at the reset, the first observation repeated): a frame stack, so a learned part can
estimate rates and disturbances from the recent past. The other memory is a recurrent network
(`agents.jaxrl.recurrent`, APG's `gru_size`): the same input, a GRU hidden state carried by the
policy (`ResidualPolicy`'s state) and by APG's rollout, 0 at each episode's start.

With the fix quality observed (`observe_fix_quality=True`, the GNSS-fault task) the LQI law and
the policy see the observation with its position channels dead-reckoned while the fix is not
RTK fixed (`agents.control.fix_aware`, the `lqi` baseline's fix-aware form), the estimate
carried in the state.

Three front ends of the one law, for any learner:

- `residual_core(params, scale, history)`: the functional core of this task
  (`hemp_env.envs.common.batching.CoreFunctions`, the straight, curved-row or field core
  inside), for the JAX trainers and, jitted (`jitted_core`), for SB3's batched VecEnv
  (`hemp_env.wrappers.sb3_vec.HempHarvesterSB3VecEnv(kind=...)`, `train.py --algo ppo|sac|td3
  --residual-scale S`);
- `LQIResidual(env, scale)`: a Gymnasium wrapper of one env (numpy LQI), for any learner that
  takes a `gymnasium.Env` (SB3's `make_vec_env(..., wrapper_class=LQIResidual)` included); its
  episodes equal the core's for the same seeds and actions;
- `ResidualPolicy`: a trained residual (any network with SB3's `predict`: the JAX policy, an
  SB3 model) played on the plain env, so that `agents.evaluate` evaluates it as any policy.

On curved rows (`RowEnvParams`) the LQI works about the row's steady turn from the
observation's preview, in JAX as in numpy (`LQRPolicy.reference`).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np

from agents.control.fix_aware import DeadReckoning, DeadReckoningState, observes_fix_quality
from agents.control.lqr import LQI_WEIGHT, LQRPolicy
from hemp_env._pytree import pytree_dataclass
from hemp_env.envs.common import batching
from hemp_env.envs.common.env_params import EnvParams
from hemp_env.envs.common.rewards import RewardParams
from hemp_env.envs.curved.params import RowEnvParams
from hemp_env.wrappers.vector import core_of

EXTRA_OBSERVATIONS = ("lqi_integral", "lqi_command")
"""What the residual policy observes beyond the env's observation, in order."""


@pytree_dataclass()
class ResidualState:
    """env: the inner core's state (`EnvState`, `RowState`, `FieldState`); obs: the env's last
    observation (d,) float32 (position channels dead-reckoned when fix-aware); integral: the LQI's
    header-error integral (m s); past: the K previous observations (K, d), most recent first (K = 0:
    none); reckoning: the `DeadReckoningState` of one env (batch axis 1) when fix-aware, else
    None."""

    env: Any
    obs: jax.Array
    integral: jax.Array
    past: jax.Array
    reckoning: Any = None


def base_lqi(params: EnvParams | RowEnvParams) -> LQRPolicy:
    """The `lqi` baseline of `params`' aggregate and actuator (and rows), designed with the
    default reward (whatever reward the residual policy is trained on)."""
    default = RewardParams.default()
    if isinstance(params, RowEnvParams):
        params = params.replace(env=params.env.replace(reward=default))
    else:
        params = params.replace(reward=default)
    return LQRPolicy(params, integral_weight=LQI_WEIGHT)


class LQILaw:
    """The LQI law of `base_lqi(params)` for one env inside jit (`LQRPolicy.command` and
    `next_integral` with jax.numpy), and the residual policy's observation."""

    def __init__(self, params: EnvParams | RowEnvParams) -> None:
        self.policy = base_lqi(params)
        self.limit = float(self.policy.integral_limit)

    def command(self, obs: jax.Array, integral: jax.Array) -> jax.Array:
        """u_lqi for the raw observation (d,) and the integral (m s)."""
        return self.policy.command(obs.astype(integral.dtype)[None], integral[None], jnp)[0]

    def next_integral(self, obs: jax.Array, integral: jax.Array) -> jax.Array:
        return self.policy.next_integral(obs[None], integral[None], jnp)[0]

    def augment(self, obs: jax.Array, integral: jax.Array, past: jax.Array) -> jax.Array:
        """The residual policy's observation (d + 2 + K d,) float32."""
        extra = jnp.stack([integral / self.limit, self.command(obs, integral)])
        return jnp.concatenate([obs, extra.astype(jnp.float32), jnp.ravel(past)])


def check_scale(scale: float) -> None:
    """`ValueError` unless the residual's authority `scale` lies in (0, 2] command units."""
    if not (0.0 < scale <= 2.0):
        raise ValueError(f"residual scale must lie in (0, 2] command units, got {scale}")


def residual_core(params: EnvParams | RowEnvParams, scale: float, history: int = 0
                  ) -> batching.CoreFunctions:
    """The residual task's functional core (see the module docstring)."""
    if not isinstance(params, (EnvParams, RowEnvParams)):
        raise ValueError("residual steering needs HempHarvesterStraight-v2 EnvParams or "
                         "HempHarvesterCurved-v2 RowEnvParams")
    check_scale(scale)
    if int(history) != history or history < 0:
        raise ValueError(f"history must be an integer >= 0, got {history}")
    law = LQILaw(params)
    inner = core_of(params)
    low, high = inner.bounds(params)
    reckon = DeadReckoning.of(params) if observes_fix_quality(params) else None

    def estimated(raw: jax.Array, reckoning: DeadReckoningState | None
                  ) -> tuple[jax.Array, DeadReckoningState | None]:
        """The observation the law and the policy see, and the new dead-reckoning state."""
        if reckon is None:
            return raw, None
        if reckoning is None:
            reckoning = reckon.initial(raw[None], jnp)
        obs, reckoning = reckon.update(raw[None], reckoning, jnp)
        return obs[0], reckoning

    def reset_env(key: jax.Array, p: Any) -> tuple[jax.Array, ResidualState]:
        raw, state = inner.reset_env(key, p)
        obs, reckoning = estimated(raw, None)
        integral = jnp.zeros((), jnp.result_type(float))
        past = jnp.repeat(obs[None], history, axis=0)
        return (law.augment(obs, integral, past),
                ResidualState(state, obs, integral, past, reckoning))

    def step_env(key: jax.Array, state: ResidualState, action: jax.Array, p: Any
                 ) -> tuple[jax.Array, ResidualState, Any, Any, Any, dict[str, Any]]:
        correction = jnp.clip(jnp.reshape(jnp.asarray(action, state.integral.dtype), ()),
                              -1.0, 1.0)
        command = jnp.clip(law.command(state.obs, state.integral) + scale * correction,
                           -1.0, 1.0)
        raw, env, reward, terminated, truncated, info = inner.step_env(key, state.env,
                                                                       command, p)
        obs, reckoning = estimated(raw, state.reckoning)
        integral = law.next_integral(state.obs, state.integral)
        past = jnp.concatenate([state.obs[None], state.past[:-1]])[:history]
        return (law.augment(obs, integral, past),
                ResidualState(env, obs, integral, past, reckoning),
                reward, terminated, truncated, info)

    def autoreset_step(keys, state, action, p, params_batched=False):
        return batching.batched_autoreset(step_env, reset_env, keys, state, action, p,
                                      inner.params_axes(p, params_batched))

    def batched_reset(keys, p, params_batched=False):
        return batching.batched_reset_with(reset_env, keys, p, inner.params_axes(p, params_batched))

    def bounds(_: Any) -> tuple[np.ndarray, np.ndarray]:
        return (np.concatenate([low, [-1.0, -1.0], np.tile(low, history)]).astype(np.float32),
                np.concatenate([high, [1.0, 1.0], np.tile(high, history)]).astype(np.float32))

    def env_state(state: ResidualState) -> Any:
        return inner.env_state(state.env)

    def measure(p: Any, state: ResidualState) -> dict[str, jax.Array]:
        return inner.measure(p, state.env)

    def record(p: Any, state: ResidualState) -> dict[str, jax.Array]:
        return inner.record(p, state.env)

    return batching.CoreFunctions(f"{inner.name}+residual-lqi", reset_env, step_env,
                                  autoreset_step, batched_reset, inner.info_keys, bounds,
                                  inner.per_env, inner.shared, inner.assemble,
                                  inner.params_axes, env_state, measure, record)


class ResidualPolicy:
    """A trained residual policy on the plain env (SB3 `predict`; the recurrent state is the
    LQI integral per env (N,); with a frame stack K > 0, a recurrent network (`network`'s
    `hidden_size` H > 0) or the fix quality observed the tuple ([the `DeadReckoningState`,]
    integral, [past observations (N, K, d),] [the network's hidden state (N, H)]); all reset
    where `episode_start`)."""

    def __init__(self, network: Any, params: EnvParams | RowEnvParams, scale: float,
                 history: int = 0) -> None:
        self.network, self.scale, self.history = network, float(scale), int(history)
        self.hidden_size = int(getattr(network, "hidden_size", 0))
        self.lqi = base_lqi(params)
        self.reckon = DeadReckoning.of(params) if observes_fix_quality(params) else None

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        obs = np.atleast_2d(np.asarray(observation, dtype=np.float32))
        n = obs.shape[0]
        start = (np.zeros(n, bool) if episode_start is None
                 else np.asarray(episode_start, bool).reshape(n))
        memory = bool(self.history or self.hidden_size or self.reckon)
        parts = list(state) if memory and state is not None else [state]
        if self.reckon is not None:
            reckoning = self.reckon.restarted(obs, parts.pop(0) if parts else None, start)
            obs, reckoning = self.reckon.update(obs, reckoning)
            obs = obs.astype(np.float32)
        integral = parts.pop(0) if parts else None
        past = parts.pop(0) if self.history and parts else None
        hidden = parts.pop(0) if self.hidden_size and parts else None
        integral = np.zeros(n) if integral is None else np.asarray(integral, np.float64).copy()
        repeated = np.repeat(obs[:, None], self.history, axis=1)
        past = repeated if past is None else np.asarray(past, np.float32).copy()
        integral[start] = 0.0
        past[start] = repeated[start]
        u_lqi, next_integral = self.lqi.predict(obs, integral, None)
        extra = np.stack([integral / self.lqi.integral_limit, u_lqi[:, 0]], axis=1)
        inputs = np.concatenate([obs, extra, past.reshape(n, -1)], axis=1).astype(np.float32)
        if self.hidden_size:
            action, next_hidden = self.network.predict(inputs, hidden, start,
                                                       deterministic=deterministic)
        else:
            action, _ = self.network.predict(inputs, deterministic=deterministic)
        command = np.clip(u_lqi + self.scale * action, -1.0, 1.0)
        if not memory:
            return command.astype(np.float32), next_integral
        next_state: list[Any] = [reckoning] if self.reckon is not None else []
        next_state.append(next_integral)
        if self.history:
            next_state.append(np.concatenate([obs[:, None], past[:, :-1]], axis=1))
        if self.hidden_size:
            next_state.append(next_hidden)
        return command.astype(np.float32), tuple(next_state)


def jitted_core(kind: batching.CoreFunctions) -> batching.CoreFunctions:
    """`kind` with its batched `autoreset_step` and `batched_reset` jitted (`params_batched`
    static), for the batched front ends (`hemp_env.wrappers.vector.BatchedCore`)."""
    return kind._replace(
        autoreset_step=jax.jit(kind.autoreset_step, static_argnames="params_batched"),
        batched_reset=jax.jit(kind.batched_reset, static_argnames="params_batched"))


class LQIResidual(gym.Wrapper):
    """One env as the residual-on-LQI task (module docstring), for any Gymnasium learner.

    The action a in [-1, 1] is the correction (clipped); the env gets clip(u_lqi + scale a,
    -1, 1). The observation is the env's (dead-reckoned through GNSS faults when it observes
    the fix quality) followed by the LQI integral / its clamp and u_lqi, (d + 2,) float32 in
    the bounds of `residual_core`'s. `info` adds `lqi_command` and `command`, the command the
    env got. Args: env (a hemp_env env, `gymnasium.make(...)` or its wrappers), scale (command
    units, in (0, 2]).
    """

    def __init__(self, env: gym.Env, scale: float = 0.3) -> None:
        super().__init__(env)
        check_scale(scale)
        params = env.unwrapped.params
        if not isinstance(params, (EnvParams, RowEnvParams)):
            raise ValueError(f"LQIResidual wraps a hemp_env env, got {type(env.unwrapped)}")
        self.scale = float(scale)
        self.lqi = base_lqi(params)
        self.reckon = DeadReckoning.of(params) if observes_fix_quality(params) else None
        low, high = residual_core(params, self.scale).bounds(params)
        self.observation_space = gym.spaces.Box(low, high, dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self._obs = np.zeros((1, low.shape[0] - 2))
        self._integral = np.zeros(1)
        self._lqi_command = 0.0
        self._reckoning: Any = None

    def _estimated(self, raw: np.ndarray) -> np.ndarray:
        obs = np.asarray(raw, np.float32)[None]
        if self.reckon is None:
            return obs
        if self._reckoning is None:
            self._reckoning = self.reckon.initial(obs)
        obs, self._reckoning = self.reckon.update(obs, self._reckoning)
        return np.asarray(obs, np.float32)

    def _augmented(self) -> np.ndarray:
        """The observation with LQI's integral and command (kept for the next step)."""
        self._lqi_command = float(self.lqi.command(self._obs.astype(np.float64),
                                                   self._integral)[0])
        extra = np.array([self._integral[0] / self.lqi.integral_limit, self._lqi_command])
        return np.concatenate([self._obs[0], extra]).astype(np.float32)

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict[str, Any]]:
        raw, info = self.env.reset(**kwargs)
        self._reckoning = None
        self._integral = np.zeros(1)
        self._obs = self._estimated(raw)
        return self._augmented(), info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        correction = float(np.clip(np.reshape(np.asarray(action, np.float64), -1)[0], -1, 1))
        obs, u_lqi = self._obs.astype(np.float64), self._lqi_command
        command = float(np.clip(u_lqi + self.scale * correction, -1.0, 1.0))
        raw, reward, terminated, truncated, info = self.env.step(
            np.array([command], np.float32))
        self._integral = self.lqi.next_integral(obs, self._integral)
        self._obs = self._estimated(raw)
        info = {**info, "lqi_command": u_lqi, "command": command}
        return self._augmented(), reward, terminated, truncated, info
