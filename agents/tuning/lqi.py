"""LQI with its gains tuned by gradient through the simulator: the strongest linear design on the
evaluation's own objective.

The law is LQI's (`agents.control.lqr.LQRPolicy.command` and `next_integral` in jax.numpy, about
the row's steady turn on curved rows), with the gain K (14,) = K_lqi * f, f the elementwise gain
factors (one per state of the augmented model, the integral's last), initialised at 1 (LQI). The
objective of an episode is its header MSE (m^2) plus `steering_weight` x its mean squared
steering rate ((rad/s)^2, the rate of the actual steering angle from the second step on, as the
evaluation's `steering_rate_rms_deg_s`), averaged over episodes; steps after a termination do not
count. Its gradient with respect to log f (the factors keep their sign) flows through the law,
the actuator, the RK4 integration of the physics and the tyres, as APG's does
(`agents.jaxrl.apg`), and Adam minimises it on a fixed pool of training episodes (minibatches of
`n_envs` per update). The factors with the lowest objective on the validation episodes are kept.
Where the env observes the fix quality (tuned through GNSS faults), the law steers on the
dead-reckoned observation, as the fix-aware `lqi_tuned` baseline does.

    tuner = LQITuner(params, LQITuningConfig(), training_seeds, validation_seeds)
    result = tuner.run()          # {"gain_factors": [...], "history": [...], ...}
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from agents.common.episodes import episode_key_data, play_step, start_episode
from agents.common.watchdog import beat
from agents.control.fix_aware import DeadReckoning, observes_fix_quality
from agents.control.lqr import LQI_WEIGHT, LQRPolicy, integral_limit
from hemp_env.envs.common.observation import OBS_INDEX
from hemp_env.wrappers.vector import core_of


@dataclasses.dataclass(frozen=True)
class LQITuningConfig:
    """n_envs: training episodes per gradient step (a minibatch of the pool); n_updates:
    gradient steps; learning_rate: Adam's step on the log gain factors; max_grad_norm:
    global-norm clip; steering_weight: weight of the mean squared steering rate ((rad/s)^2)
    against the header MSE (m^2); eval_every: updates between validations."""

    n_envs: int = 8
    n_updates: int = 30
    learning_rate: float = 0.05
    max_grad_norm: float = 1.0
    steering_weight: float = 0.01
    eval_every: int = 5

    def validate(self) -> None:
        if self.n_envs < 1 or self.n_updates < 1 or self.eval_every < 1:
            raise ValueError(f"n_envs, n_updates and eval_every must be >= 1, got "
                             f"{self.n_envs}, {self.n_updates}, {self.eval_every}")
        if not (self.learning_rate > 0 and self.max_grad_norm > 0):
            raise ValueError("learning_rate and max_grad_norm must be > 0")
        if not self.steering_weight >= 0:
            raise ValueError(f"steering_weight must be >= 0, got {self.steering_weight}")


def lqi_episode(law: LQRPolicy, kind: Any, env_params: Any, gain: jax.Array,
                key_data: jax.Array, horizon: int, reckon: DeadReckoning | None = None
                ) -> dict[str, jax.Array]:
    """One episode of the LQI law with gain (14,) from the env key data (2,): header MSE
    (m^2), mean squared steering rate ((rad/s)^2), the steps counted and whether it
    terminated. With `reckon` (the env observes the fix quality) the law steers on the
    dead-reckoned observation, as the fix-aware baseline does (`agents.control.fix_aware`)."""
    stream, obs, state = start_episode(kind, env_params, key_data)
    dtype = jnp.result_type(float)
    limit = integral_limit(gain, jnp)
    dt = law.dt
    reckoning = None if reckon is None else reckon.initial(obs.astype(dtype)[None], jnp)

    def body(carry, _):
        stream, obs, state, integral, alive, last, first, reckoning = carry
        obs64 = obs.astype(dtype)[None]
        if reckon is not None:
            obs64, reckoning = reckon.update(obs64, reckoning, jnp)
        command = law.command(obs64, integral[None], jnp, gain=gain)[0]
        integral = law.next_integral(obs64, integral[None], jnp, limit=limit)[0]
        stream, obs, state, _, terminated, _, info = play_step(
            kind, env_params, stream, state, command[None])
        angle = info["steering_angle"].astype(dtype)
        weight = alive.astype(dtype)
        rate_weight = weight * (1.0 - first.astype(dtype))
        out = (weight * info["header_error"].astype(dtype) ** 2,
               rate_weight * ((angle - last) / dt) ** 2, weight, rate_weight)
        return (stream, obs, state, integral, alive & ~terminated, angle,
                jnp.asarray(False), reckoning), out

    angle0 = obs[OBS_INDEX["steering_angle"]].astype(dtype)
    carry = (stream, obs, state, jnp.zeros((), dtype), jnp.asarray(True), angle0,
             jnp.asarray(True), reckoning)
    (*_, alive, _, _, _), (sq_error, sq_rate, weight, rate_weight) = jax.lax.scan(
        jax.checkpoint(body), carry, None, length=horizon)
    return {"header_mse": jnp.sum(sq_error) / jnp.maximum(jnp.sum(weight), 1.0),
            "rate_ms": jnp.sum(sq_rate) / jnp.maximum(jnp.sum(rate_weight), 1.0),
            "steps": jnp.sum(weight), "terminated": ~alive}


class LQITuner:
    """Gradient tuning of LQI's gain factors on `params` (`EnvParams` of the straight row or
    `RowEnvParams` of curved rows).

    Args: params, config, training_seeds (the pool of training episodes), validation_seeds
    (the episodes that pick the kept factors), horizon (control steps per episode; default the
    env's episode length).
    """

    def __init__(self, params: Any, config: LQITuningConfig, training_seeds: Sequence[int],
                 validation_seeds: Sequence[int], horizon: int | None = None) -> None:
        config.validate()
        self.config, self.params = config, params
        self.kind = core_of(params)
        self.horizon = int(horizon or np.asarray(self.kind.per_env(params).max_steps))
        self.law = LQRPolicy(params, integral_weight=LQI_WEIGHT)
        self.reckon = DeadReckoning.of(params) if observes_fix_quality(params) else None
        self.K = jnp.asarray(self.law.K)
        self.training_keys = episode_key_data([int(s) for s in training_seeds])
        self.validation_keys = episode_key_data([int(s) for s in validation_seeds])
        if config.n_envs > self.training_keys.shape[0]:
            raise ValueError(f"n_envs {config.n_envs} exceeds the {self.training_keys.shape[0]} "
                             f"training episodes")
        self.optimizer = optax.chain(optax.clip_by_global_norm(config.max_grad_norm),
                                     optax.adam(config.learning_rate))
        self.evaluate = jax.jit(self._evaluate)
        self.update = jax.jit(self._update)

    def _episodes(self, log_factors: jax.Array, key_data: jax.Array) -> dict[str, jax.Array]:
        gain = self.K * jnp.exp(log_factors)
        return jax.vmap(lambda k: lqi_episode(self.law, self.kind, self.params, gain, k,
                                              self.horizon, self.reckon))(key_data)

    def _objective(self, log_factors: jax.Array, key_data: jax.Array
                   ) -> tuple[jax.Array, dict[str, jax.Array]]:
        out = self._episodes(log_factors, key_data)
        weight = self.config.steering_weight
        return jnp.mean(out["header_mse"] + weight * out["rate_ms"]), out

    def _evaluate(self, log_factors: jax.Array, key_data: jax.Array) -> dict[str, jax.Array]:
        objective, out = self._objective(log_factors, key_data)
        return {"objective": objective, "header_rms": jnp.sqrt(jnp.mean(out["header_mse"])),
                "rate_rms": jnp.sqrt(jnp.mean(out["rate_ms"])),
                "terminated": jnp.sum(out["terminated"].astype(jnp.int32))}

    def _update(self, log_factors: jax.Array, opt_state: Any, key_data: jax.Array
                ) -> tuple[jax.Array, Any, jax.Array]:
        (objective, _), grad = jax.value_and_grad(self._objective, has_aux=True)(
            log_factors, key_data)
        grad = jnp.where(jnp.all(jnp.isfinite(grad)), grad, 0.0)
        updates, opt_state = self.optimizer.update(grad, opt_state, log_factors)
        return optax.apply_updates(log_factors, updates), opt_state, objective

    def scores(self, log_factors: jax.Array) -> dict[str, dict[str, float]]:
        """Objective, header RMS (m), steering-rate RMS (rad/s) and terminations on the
        training pool and the validation episodes."""
        return {name: {k: float(v) for k, v in jax.device_get(self.evaluate(
            log_factors, keys)).items()}
                for name, keys in (("training", self.training_keys),
                                   ("validation", self.validation_keys))}

    def run(self, seed: int = 0, log: Callable[[str], None] | None = None) -> dict[str, Any]:
        """Tune; the kept gain factors, LQI's and the tuned scores, and the history."""
        started = time.perf_counter()
        c = self.config
        log_factors = jnp.zeros_like(self.K)
        opt_state = self.optimizer.init(log_factors)
        rng = np.random.default_rng(seed)
        pool = self.training_keys.shape[0]
        start = self.scores(log_factors)
        best, best_factors = start["validation"]["objective"], log_factors
        if start["validation"]["terminated"]:
            best = math.inf
        history = [{"update": 0, "validation_objective": start["validation"]["objective"]}]
        order = rng.permutation(pool)
        cursor = 0
        for update in range(1, c.n_updates + 1):
            beat()
            if cursor + c.n_envs > pool:
                order, cursor = rng.permutation(pool), 0
            batch = self.training_keys[order[cursor:cursor + c.n_envs]]
            cursor += c.n_envs
            log_factors, opt_state, objective = self.update(log_factors, opt_state, batch)
            row: dict[str, Any] = {"update": update, "training_batch_objective": float(objective)}
            if update % c.eval_every == 0 or update == c.n_updates:
                valid = jax.device_get(self.evaluate(log_factors, self.validation_keys))
                row["validation_objective"] = float(valid["objective"])
                if int(valid["terminated"]) == 0 and float(valid["objective"]) < best:
                    best, best_factors = float(valid["objective"]), log_factors
            history.append(row)
            if log is not None:
                log(", ".join(f"{k} {v:.4g}" if isinstance(v, float) else f"{k} {v}"
                              for k, v in row.items()))
        return {"gain_factors": np.exp(np.asarray(best_factors)).tolist(),
                "lqi": start, "tuned": self.scores(best_factors), "history": history,
                "wall_time_s": time.perf_counter() - started}
