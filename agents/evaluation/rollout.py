"""Batched episode rollouts of any policy on any task (straight row, curved rows, a field), with
the true states recorded.

`run_episodes(policy, params, seeds)` runs one episode per seed, all in one jitted, vmapped call of
the environment core per control step, and returns an `EpisodeBatch` of numpy arrays. Episode `i`
is exactly the episode a single `gymnasium.make("hemp_env:HempHarvesterStraight-v2")` env (or the
task's id) plays after `reset(seed=seeds[i])` under the same actions (the key protocol of
`agents.common.episodes`), so every policy evaluated with the same seeds meets the same
disturbance realisations. What is recorded of a state is the task core's to say
(`CoreFunctions.env_state`, `measure`, `record`): on curved rows and a field the errors are in
the row's frame and `x1` holds the header's arc length along the row.

A policy is anything with SB3's `predict(observation, state, episode_start, deterministic)`
signature taking a batch of observations (N, d) and returning actions (N, 1) in [-1, 1] and its
recurrent state (the classical controllers of `agents.control`; trained models loaded by
`agents.evaluation.policies`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from functools import partial
from typing import Any, Protocol

import jax
import jax.numpy as jnp
import numpy as np

from agents.common.episodes import check_seeds, episode_key_data, play_step, start_episode
from agents.common.watchdog import beat
from hemp_env.envs.common.batching import CoreFunctions
from hemp_env.envs.common.disturbances import cross_slope
from hemp_env.envs.common.env_params import EnvParams
from hemp_env.envs.straight import core
from hemp_env.physics.kinematics import (
    axle_points,
    forward_speed,
    header_point,
    joint_angles,
    mass_centres,
)
from hemp_env.wrappers.vector import core_of


class Policy(Protocol):
    """SB3's prediction interface (what `run_episodes` calls once per control step)."""

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None, deterministic: bool = True
                ) -> tuple[np.ndarray, Any]: ...


@dataclasses.dataclass
class EpisodeBatch:
    """Recorded episodes: N episodes of at most T control steps (SI units, radians).

    Per-step arrays have a step axis of length T + 1 (index 0: the reset state, index t: after
    the t-th action); `valid[i, t]` marks the samples that belong to episode i (t <= its
    length). seeds (N,); length (N,) steps taken; terminated (N,) bool; cause (N,) termination
    names (`hemp_env.envs.straight.core.TERMINATION_CAUSES`); reward (N, T+1) (entry 0 is 0);
    command (N, T+1) action applied before the sample (entry 0 is 0); steering_angle alpha;
    header_error; lateral_offset y1; heading beta1; joints (N, T+1, 3); yaw_rates (N, T+1, 4);
    speed (tractor forward speed, m/s); x1; traction_energy (J since reset); centres C1..C4 (N,
    T+1, 4, 2); header (N, T+1, 2) header point; trailer_axle (N, T+1, 2); physics (N, T+1, 12);
    row_index (N, T+1) the episode's row in the row set (0 on the straight row); slope (N, T+1)
    the field's cross-slope at the tractor (rad: on the straight and curved rows the one the
    next step holds, the step `info`'s `slope` one step later); row_curvature (N, T+1) the
    row's curvature at the header's projection (1/m, + left; 0 on the straight row, the
    `info`'s `row_curvature` on rows). On rows the errors and heading are in the row's frame and
    x1 is the header's arc length (m). extra: the task core's own records
    (`CoreFunctions.record`; the field's `hemp_env.envs.field.core.field_record`: pass index,
    phase, coverage sums, clearance, excursions), each (N, T+1); empty on the row tasks. kind:
    the task's `CoreFunctions`. final_state: the task's state (batched, N) at each episode's
    end (the field's cut ground: `hemp_env.envs.field.core.station_accounts`).
    """

    params: Any
    seeds: np.ndarray
    length: np.ndarray
    terminated: np.ndarray
    cause: np.ndarray
    valid: np.ndarray
    reward: np.ndarray
    command: np.ndarray
    steering_angle: np.ndarray
    header_error: np.ndarray
    lateral_offset: np.ndarray
    heading: np.ndarray
    joints: np.ndarray
    yaw_rates: np.ndarray
    speed: np.ndarray
    x1: np.ndarray
    traction_energy: np.ndarray
    centres: np.ndarray
    header: np.ndarray
    trailer_axle: np.ndarray
    physics: np.ndarray
    row_index: np.ndarray
    slope: np.ndarray
    row_curvature: np.ndarray
    extra: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    kind: CoreFunctions | None = None
    final_state: Any = None

    @property
    def n_episodes(self) -> int:
        return int(self.seeds.shape[0])

    @property
    def env_params(self) -> EnvParams:
        """The `EnvParams` (on rows and fields: those inside the task's params)."""
        return self.kind.per_env(self.params)

    @property
    def on_rows(self) -> bool:
        """Whether the episodes ran on a row set (curved rows, a field's route: the part of
        the params shared by every env holds the rows), errors in the row's frame."""
        return self.kind.shared(self.params) is not None


def _record(kind: CoreFunctions, params: Any, state: Any) -> dict[str, jax.Array]:
    """What is recorded of one env state (true values, no sensor noise): the core's measures
    in its frame and its own records (`extra_` + name), and the aggregate's configuration."""
    env_state = kind.env_state(state)
    env_params = kind.per_env(params)
    p, d = env_params.aggregate, env_params.disturbance
    q, qd = env_state.physics[:6], env_state.physics[6:12]
    measures = kind.measure(params, state)
    frame = {"header_error": measures["header_error"],
             "lateral_offset": measures["lateral_offset"],
             "heading": measures["heading_error"], "x1": measures["along"],
             "row_index": measures["row_index"], "row_curvature": measures["row_curvature"]}
    extra = kind.record(params, state)
    return {
        "steering_angle": env_state.steering_angle,
        **frame,
        "joints": joint_angles(q),
        "yaw_rates": qd[2:6],
        "speed": forward_speed(qd, q),
        "traction_energy": env_state.traction_energy,
        "centres": mass_centres(p, q),
        "header": header_point(p, q),
        "trailer_axle": axle_points(p, q)[4],
        "physics": env_state.physics,
        # the cross-slope at C1's position along the row: on the straight and curved rows the
        # argument `core.advance` gives `field_conditions` on the next step (the field task
        # gives it C1's arc length from the episode's start, `FieldState.s_start`)
        "slope": cross_slope(d, env_state.field, measures["tractor_along"]),
        **{f"extra_{k}": v for k, v in extra.items()},
    }


@jax.jit
def _keep_where(kept: Any, state: Any, mask: jax.Array) -> Any:
    """`state` where `mask` (N,) else `kept` (batched pytrees of one structure)."""
    def pick(a, b):
        return jnp.where(mask.reshape(mask.shape + (1,) * (a.ndim - 1)), b, a)

    return jax.tree_util.tree_map(pick, kept, state)


@partial(jax.jit, static_argnums=0)
def _reset_batch(kind: CoreFunctions, key_data: jax.Array, params: Any
                 ) -> tuple[jax.Array, jax.Array, Any, dict[str, jax.Array]]:
    def one(data):
        stream, obs, state = start_episode(kind, params, data)
        return jax.random.key_data(stream), obs, state, _record(kind, params, state)

    return jax.vmap(one)(key_data)


@partial(jax.jit, static_argnums=0)
def _step_batch(kind: CoreFunctions, key_data: jax.Array, state: Any, action: jax.Array,
                params: Any) -> tuple[jax.Array, jax.Array, Any, jax.Array, jax.Array,
                                      jax.Array, jax.Array, dict[str, jax.Array]]:
    def one(data, env_state, env_action):
        stream, obs, new_state, reward, terminated, truncated, info = play_step(
            kind, params, jax.random.wrap_key_data(data), env_state, env_action)
        return (jax.random.key_data(stream), obs, new_state, reward, terminated, truncated,
                info["termination"], _record(kind, params, new_state))

    return jax.vmap(one)(key_data, state, action)


def policy_actions(policy: Policy, obs: np.ndarray, state: Any, episode_start: np.ndarray,
                   n_envs: int) -> tuple[np.ndarray, Any]:
    """Call `policy.predict` on a batch and check the actions: (N,) float32, finite."""
    actions, state = policy.predict(obs, state=state, episode_start=episode_start,
                                    deterministic=True)
    actions = np.asarray(actions, dtype=np.float32)
    if actions.size != n_envs:
        raise ValueError(f"policy {type(policy).__name__} returned actions of shape "
                         f"{actions.shape} for {n_envs} observations; expected ({n_envs}, 1)")
    actions = actions.reshape(n_envs)
    if not np.all(np.isfinite(actions)):
        raise ValueError(f"policy {type(policy).__name__} returned non-finite actions")
    return np.clip(actions, -1.0, 1.0), state


def run_episodes(policy: Policy, params: Any, seeds: Sequence[int],
                 progress: Any = None, kind: CoreFunctions | None = None) -> EpisodeBatch:
    """Play one episode per seed with `policy` (deterministic) and record it.

    Args: policy (SB3 `predict` interface, batched), params (shared params of any task:
    scenario, rows or field, and episode length), seeds (episode seeds, as for
    `env.reset(seed=...)`), progress (optional callable(n_steps_done) called once per control
    step, e.g. a tqdm `update`), kind (the task's `CoreFunctions`, default
    `hemp_env.wrappers.vector.core_of(params)`).
    Episodes that end early are held (their samples after the end are not `valid`).
    """
    seeds = check_seeds(seeds)
    kind = core_of(params) if kind is None else kind
    n, horizon = seeds.size, int(np.asarray(kind.per_env(params).max_steps))
    keys, obs, state, rec = _reset_batch(kind, episode_key_data(seeds), params)
    records = {k: [np.asarray(v)] for k, v in rec.items()}
    rewards, commands = [np.zeros(n)], [np.zeros(n)]
    obs = np.asarray(obs)
    done = np.zeros(n, dtype=bool)
    length = np.full(n, horizon, dtype=np.int64)
    terminated = np.zeros(n, dtype=bool)
    cause = np.zeros(n, dtype=np.int64)
    policy_state: Any = None
    final: Any = None
    episode_start = np.ones(n, dtype=bool)
    for t in range(1, horizon + 1):
        actions, policy_state = policy_actions(policy, obs, policy_state, episode_start, n)
        episode_start = np.zeros(n, dtype=bool)
        # finished episodes are held: they keep stepping (masked out) with a zero command
        actions = np.where(done, 0.0, actions).astype(np.float32)
        keys, obs_j, state, reward, term, trunc, code, rec = _step_batch(
            kind, keys, state, jnp.asarray(actions), params)
        obs = np.asarray(obs_j)
        for k, v in rec.items():
            records[k].append(np.asarray(v))
        rewards.append(np.where(done, 0.0, np.asarray(reward)))
        commands.append(actions.astype(np.float64))
        ended = ~done & (np.asarray(term) | np.asarray(trunc))
        new_term = ~done & np.asarray(term)
        terminated |= new_term
        cause = np.where(new_term, np.asarray(code), cause)
        length = np.where(ended, t, length)
        if ended.any():
            final = state if final is None else _keep_where(final, state, jnp.asarray(ended))
        done |= ended
        beat()
        if progress is not None:
            progress(1)
        if done.all():
            break
    final = state if final is None else _keep_where(final, state, jnp.asarray(~done))
    steps = len(rewards)
    valid = np.arange(steps)[None, :] <= length[:, None]
    stacked = {k: np.stack(v, axis=1).astype(np.float64) for k, v in records.items()}
    extra = {k[len("extra_"):]: stacked.pop(k) for k in list(stacked) if k.startswith("extra_")}
    return EpisodeBatch(extra=extra, kind=kind, params=params, seeds=seeds, length=length,
                        terminated=terminated,
                        cause=np.asarray(core.TERMINATION_CAUSES)[cause], valid=valid,
                        reward=np.stack(rewards, axis=1), command=np.stack(commands, axis=1),
                        final_state=final, **stacked)
