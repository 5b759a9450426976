"""Analytic policy gradient: a steering policy trained by backpropagation through the
differentiable JAX simulator, on the evaluation's own objective.

Each update plays `n_envs` whole episodes (fresh seeds from the run's key stream) with the
deterministic policy, in one jitted scan of the env's `step_env`, and takes the gradient of
the objective below with respect to the network weights, through the policy, the actuator,
the RK4 integration of the Lagrange equations and the tyres (Brax's APG and SHAC work this
way). The gradient is exact for the sampled episodes, so it has none of the variance of a
likelihood-ratio (PPO) estimate, and the objective is the evaluation's own measures, not a
reward proxy. Steps after an episode's termination or truncation (the field task's end of its
last pass) do not count.

The objective per episode is

    J = header MSE + steering_rate_weight x steering-rate MS (+ smooth_weight x change MS)

the header MSE (m^2) the square of the header RMS that every evaluation reports (on the field
task the MSE of the path error its reward measures: the header's on the passes, times
1 + `double_cut_weight` where it lies left of the pass line, into the strip cut before, and
C1's offset from the turn path in the headland, where the header is lifted, times
`headland_weight`), the
steering-rate MS ((rad/s)^2) the mean square of the rate of the actual front-wheel angle,
(alpha_t - alpha_{t-1}) / ctrl_dt, the square of the steering-rate RMS that
`agents.evaluation.metrics` reports (alpha is 0 at the reset). `steering_rate_weight` is in
m^2 per (rad/s)^2: 0.01 prices 0.1 rad/s (5.7 deg/s) of RMS steering rate like 1 cm of header
RMS. The actual angle, not the command: it is what the valve and the operator feel and what
the evaluation measures, and the actuator's lag and rate limit are inside the gradient (the
command's own rate would also price command jitter that the actuator filters out).
`smooth_weight` is the former form of the same term, the per-step change MS (rad^2), kept for
stored runs: smooth_weight = steering_rate_weight / ctrl_dt^2. The env reward's `smooth` term
(a kernel of the command change) plays no part here. A batch's loss is the mean of its
episodes' J (`batch_loss` "mean", the evaluations' pooled measure) or of log J ("log": each
episode's gradient divided by its own J, so that episodes of every difficulty, e.g. with and
without GNSS faults, count alike).

With `gru_size` H > 0 the residual network is recurrent (`agents.jaxrl.recurrent`: the MLP
trunk, a GRU cell of H units, a linear head): its hidden state starts at 0 at each episode's
reset and is carried through the whole episode, and the gradient flows back through it over all
the episode's steps (backpropagation through time, untruncated: the episode is one scan).

The policy is a residual on LQI (`agents.control.lqi_residual`): the last layer starts at zero, so
training starts from LQI, and the network sees LQI's integral and command. The observation
normaliser is fixed before training, from LQI's observations on `n_envs` episodes. Saved in
the JAX PPO's `model.npz` format (`agents.jaxrl.policy`), so evaluation, the matrix and
the ONNX export take APG runs as they are. The run itself is `agents.training.apg_experiment`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

from agents.common.episodes import episode_key_data, play_step, start_episode
from agents.jaxrl.networks import ACTIVATION_FUNCTIONS, _mlp, action_mean
from agents.jaxrl.normalization import RunningMoments, normalize_obs
from agents.jaxrl.recurrent import init_recurrent, is_recurrent, recurrent_action
from hemp_env.envs.common import batching

BATCH_LOSSES = ("mean", "log")
"""How a batch's episode objectives J make its loss (`APGConfig.batch_loss`)."""


@dataclasses.dataclass(frozen=True)
class APGConfig:
    """n_envs: episodes per gradient step; n_updates: gradient steps; learning_rate: Adam's
    step, decayed linearly to 0 over the run when `lr_schedule` is "linear"; max_grad_norm:
    global-norm clip; layers: hidden sizes; activation: a name of
    `agents.jaxrl.networks.ACTIVATION_FUNCTIONS`; steering_rate_weight: weight of the
    steering-rate MS ((rad/s)^2) against the header MSE (m^2), so in m^2 per (rad/s)^2 (the
    module docstring); smooth_weight: the same term per step (rad^2, stored runs); clip_obs:
    normalised observation clip; residual_scale: the correction's authority on top of LQI
    (command units); history: previous observations the policy also sees (a frame stack,
    `agents.control.lqi_residual`); gru_size: hidden units of a GRU after the `layers` trunk (0: a
    plain MLP; `agents.jaxrl.recurrent`); batch_loss: "mean" of the episodes' objectives or of
    their "log" (the module docstring); headland_weight: the field task's weight of C1's
    squared offset from the turn path against the header's squared error on the passes (the
    module docstring; no part on the other tasks); double_cut_weight: the field task's extra
    weight of the header's squared error on a pass where it lies left of the pass line (there
    it leaves a gap on the strip's right and cuts into the strip cut before: missed and
    double-cut area at once on the ground, `hemp_env.envs.field.coverage`; 1 prices the
    squares as those areas are summed)."""

    n_envs: int = 32
    n_updates: int = 300
    learning_rate: float = 3e-4
    lr_schedule: str = "linear"
    max_grad_norm: float = 1.0
    layers: tuple[int, ...] = (64, 64)
    activation: str = "Tanh"
    smooth_weight: float = 0.0
    steering_rate_weight: float = 0.0
    clip_obs: float = 10.0
    residual_scale: float = 0.3
    history: int = 0
    gru_size: int = 0
    batch_loss: str = "mean"
    headland_weight: float = 1.0
    double_cut_weight: float = 0.0

    def validate(self) -> None:
        if self.n_envs < 1 or self.n_updates < 1:
            raise ValueError(f"n_envs and n_updates must be >= 1, got {self.n_envs}, "
                             f"{self.n_updates}")
        if not (self.learning_rate > 0 and self.max_grad_norm > 0 and self.clip_obs > 0):
            raise ValueError("learning_rate, max_grad_norm and clip_obs must be > 0")
        if self.lr_schedule not in ("linear", "constant"):
            raise ValueError(f"lr_schedule must be linear or constant, got "
                             f"{self.lr_schedule!r}")
        if self.activation not in ACTIVATION_FUNCTIONS:
            raise ValueError(f"unknown activation {self.activation!r}; valid: "
                             f"{sorted(ACTIVATION_FUNCTIONS)}")
        if any(int(n) < 1 for n in self.layers):
            raise ValueError(f"layer sizes must be >= 1, got {self.layers}")
        for name in ("smooth_weight", "steering_rate_weight", "headland_weight",
                     "double_cut_weight"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not 0.0 < self.residual_scale <= 2.0:
            raise ValueError(f"residual_scale must lie in (0, 2], got {self.residual_scale}")
        if int(self.history) != self.history or self.history < 0:
            raise ValueError(f"history must be an integer >= 0, got {self.history}")
        if self.batch_loss not in BATCH_LOSSES:
            raise ValueError(f"batch_loss must be one of {BATCH_LOSSES}, got "
                             f"{self.batch_loss!r}")
        if int(self.gru_size) != self.gru_size or self.gru_size < 0:
            raise ValueError(f"gru_size must be an integer >= 0, got {self.gru_size}")

    def to_dict(self) -> dict[str, Any]:
        values = dataclasses.asdict(self)
        values["layers"] = list(self.layers)
        return values

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> APGConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise ValueError(f"unknown APG setting(s) {unknown}; valid: {sorted(names)}")
        values = dict(values)
        if "layers" in values:
            values["layers"] = tuple(int(n) for n in values["layers"])
        config = cls(**values)
        config.validate()
        return config

    def policy_settings(self) -> dict[str, Any]:
        """What `agents.jaxrl.policy.JaxPolicy` needs to play the saved network."""
        return {"activation": self.activation, "norm_obs": True, "clip_obs": self.clip_obs}


class APGState(NamedTuple):
    """params: the policy network ({"pi": layers, "log_std": (1,)}); opt_state: Adam's;
    key: the episode key stream; update: gradient steps done."""

    params: Any
    opt_state: Any
    key: jax.Array
    update: jax.Array


def init_network(key: jax.Array, obs_size: int, config: APGConfig) -> dict[str, Any]:
    """Orthogonal hidden layers (gain sqrt 2) and a zero output layer: the zero correction
    (with `gru_size`, `agents.jaxrl.recurrent.init_recurrent`'s, its head zero)."""
    if config.gru_size:
        return init_recurrent(key, obs_size, tuple(config.layers), int(config.gru_size))
    layers = _mlp(key, (obs_size, *config.layers, 1), 1.0, True)
    weight, bias = layers[-1]
    layers[-1] = (jnp.zeros_like(weight), jnp.zeros_like(bias))
    return {"pi": layers, "log_std": jnp.zeros(1, jnp.float32)}


def policy_step(params: Any, moments: RunningMoments, obs: jax.Array, hidden: jax.Array,
                config: APGConfig) -> tuple[jax.Array, jax.Array]:
    """(the deterministic action (1,) in [-1, 1], the next hidden state (H,)) as
    `JaxPolicy.predict` computes them; an MLP's hidden state is empty (0,) and stays so."""
    x = normalize_obs(moments, obs, config.clip_obs)
    if is_recurrent(params):
        mean, new = recurrent_action(params, x, hidden, config.activation)
        hidden = new.astype(hidden.dtype)
    else:
        mean = action_mean(params, x, config.activation)
    return jnp.clip(mean, -1.0, 1.0), hidden


def episode(kind: batching.CoreFunctions, env_params: Any, config: APGConfig, params: Any,
            moments: RunningMoments, key_data: jax.Array, horizon: int
            ) -> dict[str, jax.Array]:
    """One episode from the env key data (2,) (the key protocol of `agents.common.episodes`): the
    header MSE (m^2; on the field task the weighted path error's, `squared_error`), the mean
    squared steering-angle change per step (rad^2) and the steering-rate MS ((rad/s)^2) over
    its steps up to termination or truncation, the number of those steps, whether it
    terminated and the objective J (the module docstring). A recurrent network's hidden state
    starts at 0."""
    stream, obs, state = start_episode(kind, env_params, key_data)
    dt = kind.per_env(env_params).ctrl_dt

    def body(carry, _):
        stream, obs, state, hidden, running, failed, last = carry
        action, hidden = policy_step(params, moments, obs, hidden, config)
        stream, obs, state, _, terminated, truncated, info = play_step(
            kind, env_params, stream, state, action)
        angle = info["steering_angle"]
        weight = running.astype(angle.dtype)
        out = (weight * squared_error(info, config.headland_weight, config.double_cut_weight),
               weight * (angle - last) ** 2, weight)
        return (stream, obs, state, hidden, running & ~terminated & ~truncated,
                failed | (running & terminated), angle), out

    hidden = jnp.zeros(int(config.gru_size), jax.tree_util.tree_leaves(params)[0].dtype)
    carry = (stream, obs, state, hidden, jnp.asarray(True), jnp.asarray(False),
             jnp.zeros((), jnp.result_type(float)))  # the steering angle is 0 at the reset
    (*_, failed, _), (sq_error, sq_change, weight) = jax.lax.scan(
        jax.checkpoint(body), carry, None, length=horizon)
    steps = jnp.maximum(jnp.sum(weight), 1.0)
    header_mse, change_ms = jnp.sum(sq_error) / steps, jnp.sum(sq_change) / steps
    rate_ms = change_ms / dt ** 2
    objective = (header_mse + config.steering_rate_weight * rate_ms
                 + config.smooth_weight * change_ms)
    return {"header_mse": header_mse, "change_ms": change_ms, "steering_rate_ms": rate_ms,
            "objective": objective, "steps": jnp.sum(weight), "terminated": failed}


def squared_error(info: dict[str, jax.Array], headland_weight: float,
                  double_cut_weight: float = 0.0) -> jax.Array:
    """The squared tracking error of a step (m^2): the header's; on the field task (its info
    has the phase) the header's on passes, times 1 + `double_cut_weight` where it is > 0 (left
    of the pass line, into the cut strip), and `headland_weight` x C1's squared offset from
    the turn path in the headland (phase 1)."""
    error = info["header_error"]
    if "phase" not in info:
        return error ** 2
    header = (1.0 + double_cut_weight * (error > 0).astype(error.dtype)) * error ** 2
    return jnp.where(info["phase"] > 0.5, headland_weight * info["lateral_offset"] ** 2, header)


def make_episodes(kind: batching.CoreFunctions, env_params: Any, config: APGConfig,
                  horizon: int) -> Any:
    """Batched `episode`: fn(params, moments, key_data (N, 2)) -> dict of (N,) arrays."""
    def run(params, moments, key_data):
        return jax.vmap(lambda k: episode(kind, env_params, config, params, moments, k,
                                          horizon))(key_data)

    return run


def observation_moments(kind: batching.CoreFunctions, env_params: Any, config: APGConfig,
                        obs_size: int, key: jax.Array, horizon: int) -> RunningMoments:
    """Mean and variance of the observations of `n_envs` episodes under the zero correction
    (LQI)."""
    def one(key_data):
        stream, obs, state = start_episode(kind, env_params, key_data)

        def body(carry, _):
            stream, obs, state = carry
            stream, new_obs, state, *_ = play_step(kind, env_params, stream, state,
                                                   jnp.zeros(1))
            return (stream, new_obs, state), obs

        return jax.lax.scan(body, (stream, obs, state), None, length=horizon)[1]

    keys = jax.random.key_data(jax.random.split(key, config.n_envs))
    obs = jax.jit(jax.vmap(one))(keys).reshape(-1, obs_size).astype(jnp.float32)
    return RunningMoments(jnp.mean(obs, axis=0), jnp.var(obs, axis=0),
                          jnp.asarray(obs.shape[0], jnp.float32))


class APGTrainer:
    """The jitted update and validation of an APG run.

    Args: config, kind (the residual core of `agents.control.lqi_residual.residual_core`),
    env_params (`EnvParams`), obs_size, horizon (control steps per episode), validation_seeds
    (episode seeds of the validation that picks the best model); clean_params, fault_share: with
    clean_params (the same env without GNSS faults, same observation layout) the first
    round(fault_share x n_envs) episodes of each batch (at least 1) play on env_params and the rest
    on clean_params; the validation plays on env_params. more_fields: further tasks of the
    same observation layout, each (params, clean params or None, horizon): the batch is shared
    evenly among env_params and them (the first ones one episode more where n_envs does not
    divide), each share split by `fault_share` as above (the field task on several fields).
    """

    def __init__(self, config: APGConfig, kind: batching.CoreFunctions, env_params: Any,
                 obs_size: int, horizon: int, validation_seeds: Sequence[int],
                 clean_params: Any = None, fault_share: float = 1.0,
                 more_fields: Sequence[tuple[Any, Any, int]] = ()) -> None:
        config.validate()
        if not 0.0 < fault_share <= 1.0:
            raise ValueError(f"fault_share must lie in (0, 1], got {fault_share}")
        tasks = [(env_params, clean_params, horizon), *more_fields]
        if config.n_envs < len(tasks):
            raise ValueError(f"n_envs = {config.n_envs} is fewer than the {len(tasks)} fields "
                             f"it trains on")
        sizes = [config.n_envs // len(tasks) + (i < config.n_envs % len(tasks))
                 for i in range(len(tasks))]
        self.groups: list[tuple[Any, int]] = []
        """(batched episodes, their count) of each part of the batch, in order."""
        for (params, clean, steps), size in zip(tasks, sizes, strict=True):
            faulty = size if clean is None else max(1, round(fault_share * size))
            self.groups.append((make_episodes(kind, params, config, steps), faulty))
            if faulty < size:
                self.groups.append((make_episodes(kind, clean, config, steps), size - faulty))
        self.config, self.kind, self.env_params = config, kind, env_params
        self.obs_size, self.horizon = obs_size, horizon
        schedule: Any = (optax.linear_schedule(config.learning_rate, 0.0, config.n_updates)
                         if config.lr_schedule == "linear" else config.learning_rate)
        self.optimizer = optax.chain(optax.clip_by_global_norm(config.max_grad_norm),
                                     optax.adam(schedule))
        self.episodes = self.groups[0][0]
        self.validation_keys = episode_key_data([int(s) for s in validation_seeds])
        self.update = jax.jit(self._update, donate_argnums=0)
        self.validate = jax.jit(self._validate)

    def init(self, key: jax.Array) -> tuple[APGState, RunningMoments]:
        """(fresh state, the fixed observation moments) from the run's key."""
        net_key, moment_key, stream = jax.random.split(key, 3)
        params = init_network(net_key, self.obs_size, self.config)
        moments = observation_moments(self.kind, self.env_params, self.config, self.obs_size,
                                      moment_key, self.horizon)
        return (APGState(params, self.optimizer.init(params), jax.random.key_data(stream),
                         jnp.zeros((), jnp.int32)), moments)

    def _loss(self, params: Any, moments: RunningMoments, key_data: jax.Array
              ) -> tuple[jax.Array, dict[str, jax.Array]]:
        parts, start = [], 0
        for episodes, count in self.groups:
            parts.append(episodes(params, moments, key_data[start:start + count]))
            start += count
        out = jax.tree_util.tree_map(lambda *a: jnp.concatenate(a), *parts)
        objective = out["objective"]
        if self.config.batch_loss == "log":
            objective = jnp.log(jnp.maximum(objective, 1e-12))
        return jnp.mean(objective), out

    def _update(self, state: APGState, moments: RunningMoments
                ) -> tuple[APGState, dict[str, jax.Array]]:
        stream, batch = jax.random.split(jax.random.wrap_key_data(state.key))
        key_data = jax.random.key_data(jax.random.split(batch, self.config.n_envs))
        (loss, out), grad = jax.value_and_grad(self._loss, has_aux=True)(
            state.params, moments, key_data)
        finite = jnp.all(jnp.asarray([jnp.all(jnp.isfinite(g))
                                      for g in jax.tree_util.tree_leaves(grad)]))
        grad = jax.tree_util.tree_map(lambda g: jnp.where(finite, g, 0.0), grad)
        updates, opt_state = self.optimizer.update(grad, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        metrics = {"loss": loss, "header_rms": jnp.sqrt(jnp.mean(out["header_mse"])),
                   "steering_rate_rms": jnp.sqrt(jnp.mean(out["steering_rate_ms"])),
                   "terminated": jnp.mean(out["terminated"].astype(jnp.float32)),
                   "grad_norm": optax.global_norm(grad), "finite": finite}
        return APGState(params, opt_state, jax.random.key_data(stream),
                        state.update + 1), metrics

    def _validate(self, params: Any, moments: RunningMoments) -> dict[str, jax.Array]:
        """Over the validation episodes' pooled steps: header RMS (m), steering-rate RMS
        (rad/s), the objective J, terminations."""
        out = self.episodes(params, moments, self.validation_keys)
        weight = jnp.maximum(out["steps"], 1.0)

        def pooled(values: jax.Array) -> jax.Array:
            return jnp.sum(values * weight) / jnp.sum(weight)

        return {"header_rms": jnp.sqrt(pooled(out["header_mse"])),
                "steering_rate_rms": jnp.sqrt(pooled(out["steering_rate_ms"])),
                "objective": pooled(out["objective"]),
                "terminated": jnp.sum(out["terminated"].astype(jnp.int32))}
