"""The jitted entry points of a task's functional core, made once per task by `jitted`.

    reset, step, autoreset_step, batched_reset = jitted(reset_env, step_env, params_axes)

`reset` and `step` are `reset_env` and `step_env` jitted; `autoreset_step` is the batched step of
N envs with same-step autoreset inside jit (`batching.batched_autoreset`) and `batched_reset`
the batched reset (`batching.batched_reset_with`), both with `params_batched` static. All four
are compiled with the package's XLA options (`hemp_env._compile.jit`). The batched step traces
inside `batched_tracing`, where the core's random draws are copied once for all their uses
(`hemp_env.physics.linalg.copied_once_if_batched`).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax

from hemp_env._compile import jit
from hemp_env.envs.common.batching import BatchedStep, batched_autoreset, batched_reset_with
from hemp_env.physics.linalg import batched_tracing


class Jitted(NamedTuple):
    """The jitted `reset`, `step`, `autoreset_step` and `batched_reset` of one core."""

    reset: Any
    step: Any
    autoreset_step: Any
    batched_reset: Any


def jitted(reset_env: Callable[..., Any], step_env: Callable[..., Any],
           params_axes: Callable[[Any, bool], Any]) -> Jitted:
    """The jitted functions of the core `reset_env`, `step_env` (the signatures and key
    protocol of `hemp_env.envs.common.batching`); `params_axes(params, batched)` is the vmap
    `in_axes` prefix of its params (per-env params stacked with `params_batched=True`)."""

    def reset(key: jax.Array, params: Any) -> tuple[jax.Array, Any]:
        """Start an episode: (obs (d,) float32, state) from a PRNG key and the task's params."""
        return reset_env(key, params)

    def step(key: jax.Array, state: Any, action: jax.Array, params: Any
             ) -> tuple[jax.Array, Any, jax.Array, jax.Array, jax.Array, dict[str, Any]]:
        """One control step of `ctrl_dt` s.

        Args: key (PRNG key: soil-force update and sensor noise), state, action (scalar or
        (1,): steering command, clipped to [-1, 1]; NaN ends the episode as non-finite),
        params. Returns: obs (d,) float32, next state, reward (scalar in [-1, 1]),
        terminated, truncated (bools), info (dict of scalars: `termination` code (see
        `hemp_env.envs.straight.core.TERMINATION_CAUSES`), the task's info keys and
        `reward_terms`).
        """
        return step_env(key, state, action, params)

    def autoreset_step(keys: jax.Array, state: Any, action: jax.Array, params: Any,
                       params_batched: bool = False) -> BatchedStep:
        """Batched step of N envs with same-step autoreset inside jit.

        Args: keys (N,) per-env key streams (`hemp_env.envs.common.batching`), state (batched),
        action (N,) or (N, 1), params (shared, or per-env stacked with
        `params_batched=True`). Returns a `BatchedStep`: finished envs restart from a fresh
        random reset drawn with their step's reset key; their last observation is kept in
        `final_obs`.
        """
        with batched_tracing():
            return batched_autoreset(step_env, reset_env, keys, state, action, params,
                                     params_axes(params, params_batched))

    def batched_reset(keys: jax.Array, params: Any, params_batched: bool = False
                      ) -> tuple[jax.Array, jax.Array, Any]:
        """Reset N envs: key streams (N,) -> (advanced keys (N,), obs (N, d), batched
        state)."""
        return batched_reset_with(reset_env, keys, params, params_axes(params, params_batched))

    batched = ("params_batched",)
    return Jitted(jit(reset), jit(step), jit(autoreset_step, static_argnames=batched),
                  jit(batched_reset, static_argnames=batched))
