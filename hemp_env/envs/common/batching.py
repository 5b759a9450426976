"""What every task's functional core shares to run N envs at once: the key protocol
(`split_keys`), same-step autoreset inside jit (`batched_autoreset`, `fresh_episodes`), the
batched reset (`batched_reset_with`) and `CoreFunctions`, what a front end needs of a core.

Key protocol (shared by every front end, so single and batched envs agree for a seed): each env
owns a key stream `k`; every step and every reset advances it with
`k, step_key, reset_key = split_keys(k)`. A step uses `step_key`; the reset that follows an
episode end (inside `batched_autoreset`, or the next unseeded `reset()` of a single env) uses
that step's `reset_key`; a seeded reset, a reset of the vector env and an unseeded single-env
reset with no step since the last reset use the `reset_key` of a split of their own.

Any core with `reset_env(key, params) -> (obs, state)` and `step_env(key, state, action,
params) -> (obs, state, reward, terminated, truncated, info)` runs batched through these;
`params_axes` is the vmap `in_axes` prefix of its params (0 = one entry per env, None =
shared).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp


class BatchedStep(NamedTuple):
    """Result of `autoreset_step` for N envs: keys (N,) the advanced key streams; obs (N, d) is
    the first observation of the new episode where one ended, final_obs (N, d) the last
    observation of the step either way."""

    keys: jax.Array
    obs: jax.Array
    state: Any
    reward: jax.Array
    terminated: jax.Array
    truncated: jax.Array
    final_obs: jax.Array
    info: dict[str, Any]


def split_keys(key: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(next stream key, step key, reset key) from an env's stream key (one PRNG call)."""
    keys = jax.random.split(key, 3)
    return keys[0], keys[1], keys[2]


def reset_slots(num_envs: int) -> int:
    """Resets computed per batched step when few envs finish: an eighth of the batch.

    Episodes end at different steps, so in a typical step a few percent of the envs finish;
    when more than this many do (e.g. all truncate together), that step resets every env.
    """
    return max(1, -(-num_envs // 8))


def take_envs(params: Any, rows: jax.Array, params_axes: Any) -> Any:
    """The `rows` of batched params: leaves whose `params_axes` entry (a vmap `in_axes`
    prefix: 0 = one entry per env, None = shared) is 0 are indexed, shared ones kept."""
    if params_axes is None:
        return params
    if params_axes == 0:
        return jax.tree_util.tree_map(lambda x: x[rows], params)
    return jax.tree_util.tree_map(lambda axis, sub: take_envs(sub, rows, axis), params_axes,
                                  params, is_leaf=lambda x: x is None or isinstance(x, int))


def fresh_episodes(reset_fn: Any, done: jax.Array, reset_keys: jax.Array, obs: jax.Array,
                   state: Any, params: Any, params_axes: Any) -> tuple[jax.Array, Any]:
    """obs (N, d) and state with the envs where `done` restarted from `reset_fn(reset_key)`.

    Only the finished envs are reset: up to `reset_slots(N)` of them are gathered, reset and
    scattered back; if more finished, every env is reset and the finished ones selected; if
    none finished, nothing is computed.
    """
    num_envs = done.shape[0]
    slots = reset_slots(num_envs)

    def select(new, old):
        return jnp.where(done.reshape(done.shape + (1,) * (old.ndim - 1)), new, old)

    def reset_all(_):
        fresh_obs, fresh_state = jax.vmap(reset_fn, in_axes=(0, params_axes))(reset_keys, params)
        return select(fresh_obs, obs), jax.tree_util.tree_map(select, fresh_state, state)

    def reset_few(_):
        (rows,) = jnp.nonzero(done, size=slots, fill_value=num_envs)  # padding: out of range
        fresh_obs, fresh_state = jax.vmap(reset_fn, in_axes=(0, params_axes))(
            reset_keys[rows], take_envs(params, rows, params_axes))

        def scatter(old, new):
            return old.at[rows].set(new, mode="drop")  # padding rows are dropped

        return scatter(obs, fresh_obs), jax.tree_util.tree_map(scatter, state, fresh_state)

    def reset_some(_):
        if slots >= num_envs:
            return reset_all(None)
        return jax.lax.cond(jnp.sum(done) <= slots, reset_few, reset_all, None)

    # most steps end no episode: then no reset is computed at all
    return jax.lax.cond(jnp.any(done), reset_some, lambda _: (obs, state), None)


def batched_autoreset(step_fn: Any, reset_fn: Any, keys: jax.Array, state: Any,
                      action: jax.Array, params: Any, params_axes: Any) -> BatchedStep:
    """`autoreset_step` for any core with the `reset_env`/`step_env` signatures and key
    protocol of the module docstring; `params_axes` is the vmap `in_axes` prefix of its
    params."""
    def advance_env(key, env_state, env_action, env_params):
        key, step_key, reset_key = split_keys(key)
        return key, reset_key, step_fn(step_key, env_state, env_action, env_params)

    keys, reset_keys, (obs, new_state, reward, terminated, truncated, info) = jax.vmap(
        advance_env, in_axes=(0, 0, 0, params_axes))(keys, state, action, params)
    new_obs, new_state = fresh_episodes(reset_fn, terminated | truncated, reset_keys, obs,
                                        new_state, params, params_axes)
    return BatchedStep(keys, new_obs, new_state, reward, terminated, truncated, obs, info)


def batched_reset_with(reset_fn: Any, keys: jax.Array, params: Any, params_axes: Any
                       ) -> tuple[jax.Array, jax.Array, Any]:
    """`batched_reset` for any core (see `batched_autoreset`)."""
    def one(key, env_params):
        key, _, reset_key = split_keys(key)
        obs, state = reset_fn(reset_key, env_params)
        return key, obs, state

    return jax.vmap(one, in_axes=(0, params_axes))(keys, params)


MEASURES = ("header_error", "lateral_offset", "heading_error", "along", "tractor_along",
            "row_index", "row_curvature")
"""What `CoreFunctions.measure` returns of a state, in the task's frame: the header error and
C1's lateral offset (m, + left), the heading error of the tractor (rad), the distance along the
row that reports use (m: C1's x1 on the straight row, `info["x1"]`; the header's arc length on
rows, `info["row_s"]`), C1's position along the row (m: x1, or its arc length on rows), the
episode's row (int32, 0 on the straight row) and the row's curvature at the header (1/m, 0 on
the straight row)."""


class CoreFunctions(NamedTuple):
    """What a front end needs of a functional core (hashable: a static jit argument).

    name: the Gymnasium id; reset_env, step_env: the unjitted functions (module docstring);
    autoreset_step, batched_reset: the batched ones (`hemp_env.envs.common.jitted`);
    info_keys: the step info's scalars; bounds(params): (low, high) float32 arrays of the
    observation; per_env(params): the part of the params a batched front end stacks per env
    (an `EnvParams`); shared(params): the rest (passed to jitted calls as is, never flattened
    or stacked; None on the straight row); assemble(per_env, shared): the params again;
    params_axes(params, batched): vmap `in_axes` prefix of the params. What is measured and
    recorded of one env's state (true values, no sensor noise; jit-able): env_state(state):
    the straight row's `EnvState` inside the task's state (physics, steering angle, traction
    energy, field draws); measure(params, state): the errors in the task's frame, a dict of
    `MEASURES`; record(params, state): the task's own records beyond those (a dict of arrays,
    empty where the task has none).
    """

    name: str
    reset_env: Any
    step_env: Any
    autoreset_step: Any
    batched_reset: Any
    info_keys: tuple[str, ...]
    bounds: Any
    per_env: Any
    shared: Any
    assemble: Any
    params_axes: Any
    env_state: Any
    measure: Any
    record: Any
