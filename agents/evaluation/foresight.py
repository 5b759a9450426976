"""The foresight reference: the steering of a driver who knows the whole episode in advance.

For each held-out episode (its seed fixes the start perturbation, the field and every disturbance
draw), the command sequence u_1..u_T is optimised by gradient descent through the differentiable
JAX simulator (the env's own `step_env`, the key protocol of `agents.common.episodes`) to minimise
the episode's mean squared header error (plus an optional small weight on command changes). It
starts from a causal controller's commands (LQI's by default), so it never ends worse than that
controller, and is then replayed through `run_episodes` and scored by the same metrics as every
policy.

No causal policy can do better than the true foresight optimum: it sees only the past. The
optimisation is local (L-BFGS on u = tanh(theta), a fixed number of iterations), so its result is
an upper estimate of that optimum; the gap between a controller and this reference is how much
any controller could still gain, and the split into the first 10 s and after says where.

The command is `python -m agents.oracle`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from agents.common.episodes import episode_key_data, next_step_key, start_episode
from agents.control.lqr import LQI_WEIGHT, LQRPolicy
from agents.evaluation.rollout import EpisodeBatch, run_episodes
from hemp_env.envs.common.batching import CoreFunctions
from hemp_env.wrappers.vector import core_of

ITERATIONS = 300
"""L-BFGS iterations on each episode's command sequence."""
SMOOTH_WEIGHT = 0.0
"""Weight of the mean squared command change (command units^2) against the header MSE (m^2)."""
TANH_LIMIT = 0.999
"""Warm-start commands are clipped to +-this before arctanh."""


class EpisodeKeys(NamedTuple):
    """The randomness of N episodes: reset states and the step keys (N, T) of every step."""

    state: Any
    step_keys: jax.Array


def episode_keys(params: Any, seeds: Sequence[int], kind: CoreFunctions) -> EpisodeKeys:
    """Reset states and per-step keys of the episodes `seeds`, as `run_episodes` draws them
    (`kind`: the task's core)."""
    horizon = int(np.asarray(kind.per_env(params).max_steps))

    def one(data):
        stream, _, state = start_episode(kind, params, data)
        _, step_keys = jax.lax.scan(lambda k, _: next_step_key(k), stream, None,
                                    length=horizon)
        return state, step_keys

    state, step_keys = jax.jit(jax.vmap(one))(episode_key_data(seeds))
    return EpisodeKeys(state, step_keys)


def header_errors(commands: jax.Array, keys: EpisodeKeys, params: Any, kind: CoreFunctions
                  ) -> jax.Array:
    """True header errors (N, T) (m) after each of the commands (N, T) in [-1, 1]."""
    def one(state, step_keys, u):
        def body(s, inputs):
            step_key, command = inputs
            _, s, _, _, _, info = kind.step_env(step_key, s, command[None], params)
            return s, info["header_error"]

        return jax.lax.scan(body, state, (step_keys, u))[1]

    return jax.vmap(one)(keys.state, keys.step_keys, commands)


def _episode_objective(theta: jax.Array, state: Any, step_keys: jax.Array, params: Any,
                       kind: CoreFunctions, smooth_weight: float) -> jax.Array:
    """Header MSE (m^2) of one episode's commands tanh(theta) (T,), plus the smoothing term."""
    u = jnp.tanh(theta)
    keys = EpisodeKeys(jax.tree.map(lambda x: x[None], state), step_keys[None])
    errors = header_errors(u[None], keys, params, kind)[0]
    return jnp.mean(errors**2) + smooth_weight * jnp.mean(jnp.diff(u) ** 2)


class ForesightResult(NamedTuple):
    """commands (N, T) of the foresight steering; history: the objective's root (m; the header
    RMS over all episodes without smoothing) per iteration, index 0 the warm start; seconds:
    optimisation time."""

    commands: np.ndarray
    history: np.ndarray
    seconds: float


def optimise(params: Any, seeds: Sequence[int], warm_start: np.ndarray,
             iterations: int = ITERATIONS, smooth_weight: float = SMOOTH_WEIGHT,
             progress: Any = None, kind: CoreFunctions | None = None) -> ForesightResult:
    """Foresight commands for the episodes `seeds`, from `warm_start` commands (N, T).

    L-BFGS (optax, zoom line search) on each episode's own objective, vmapped over episodes;
    per episode the best iterate is kept, so the result is never worse than the warm start.
    `progress`: optional callable(iteration, root of the mean objective over episodes);
    `kind`: the task's core (default `core_of(params)`)."""
    if iterations < 0 or not smooth_weight >= 0:
        raise ValueError(f"need iterations >= 0 and smooth_weight >= 0; got {iterations}, "
                         f"{smooth_weight}")
    kind = core_of(params) if kind is None else kind
    keys = episode_keys(params, seeds, kind)
    horizon = keys.step_keys.shape[1]
    warm_start = np.asarray(warm_start, np.float64)
    if warm_start.shape != (len(seeds), horizon):
        raise ValueError(f"warm_start must have shape {(len(seeds), horizon)}, got "
                         f"{warm_start.shape}")
    theta = jnp.asarray(np.arctanh(np.clip(warm_start, -TANH_LIMIT, TANH_LIMIT)),
                        jnp.result_type(float))
    optimizer = optax.lbfgs()

    def one(theta_i, opt_state_i, state_i, step_keys_i):
        def objective(t):
            return _episode_objective(t, state_i, step_keys_i, params, kind, smooth_weight)

        value, grad = optax.value_and_grad_from_state(objective)(theta_i, state=opt_state_i)
        updates, opt_state_i = optimizer.update(grad, opt_state_i, theta_i, value=value,
                                                grad=grad, value_fn=objective)
        return optax.apply_updates(theta_i, updates), opt_state_i, value

    update = jax.jit(jax.vmap(one))
    start = time.perf_counter()
    opt_state = jax.vmap(optimizer.init)(theta)
    best_theta, best_value, history = theta, None, []
    for i in range(iterations + 1):
        new_theta, new_opt_state, value = update(theta, opt_state, keys.state, keys.step_keys)
        value = np.asarray(value)  # each episode's objective at theta
        value = np.where(np.isfinite(value), value, np.inf)
        best_value = value if best_value is None else best_value
        better = value <= best_value
        best_theta = jnp.where(jnp.asarray(better)[:, None], theta, best_theta)
        best_value = np.where(better, value, best_value)
        history.append(math.sqrt(float(np.mean(best_value))))
        if progress is not None:
            progress(i, history[-1])
        theta, opt_state = new_theta, new_opt_state
    return ForesightResult(np.asarray(jnp.tanh(best_theta)), np.asarray(history),
                           time.perf_counter() - start)


class CommandSequence:
    """Replays fixed command sequences (N, T) as a policy (SB3 `predict`; the recurrent state is
    the step index)."""

    def __init__(self, commands: np.ndarray) -> None:
        self.commands = np.asarray(commands, np.float32)

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None, deterministic: bool = True
                ) -> tuple[np.ndarray, Any]:
        t = 0 if state is None else int(state)
        n = np.atleast_2d(observation).shape[0]
        if n != self.commands.shape[0] or t >= self.commands.shape[1]:
            raise ValueError(f"CommandSequence holds {self.commands.shape} commands; asked for "
                             f"step {t} of {n} episodes")
        return self.commands[:, t, None], t + 1


def foresight(params: Any, seeds: Sequence[int], warm_policy: Any = None,
              **options: Any) -> tuple[EpisodeBatch, EpisodeBatch, ForesightResult]:
    """(warm-start policy's episodes, foresight episodes, optimisation result); `warm_policy`
    defaults to LQI; options go to `optimise`."""
    warm_policy = warm_policy or LQRPolicy(params, integral_weight=LQI_WEIGHT)
    kind = core_of(params)
    warm = run_episodes(warm_policy, params, seeds, kind=kind)
    if not np.all(warm.length == warm.length.max()) or warm.terminated.any():
        raise ValueError("the warm-start policy must finish every episode (none terminated)")
    result = optimise(params, seeds, warm.command[:, 1:], kind=kind, **options)
    return warm, run_episodes(CommandSequence(result.commands), params, seeds, kind=kind), result
