"""Which episodes a policy plays: the seed ranges of every use, and the episode key protocol.

Seed ranges (disjoint, so no evaluation replays an episode that training or tuning saw):
training envs use `seed` .. `seed + n_envs - 1` and the key streams that follow; the periodic
evaluation and APG's validation `VALIDATION_SEED` + i; PPO tuning trials `TUNE_SEED` + i; the
path-tracker gain search `BASELINE_TUNING_SEED` + i; final evaluations, the matrix and the
foresight reference `HELD_OUT_SEED` + i. On curved rows, random rows come from the row pool
`TRAINING_ROW_SEED` in training and `HELD_OUT_ROW_SEED` in evaluations.

Key protocol (that of `hemp_env.envs.straight.core`, so that an episode is the one a single
`gymnasium.make` env plays after `reset(seed=s)`): the seed gives the key data of the env's
stream (`episode_key_data`); `start_episode` splits it once and resets with the reset key;
`play_step` splits the stream once per step and steps with the step key. Every consumer (the
rollout, the JAX evaluator, APG, the foresight reference) uses these three, so all policies
meet the same disturbance realisations.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env.envs.common import batching
from hemp_env.wrappers.vector import keys_from_seeds

VALIDATION_SEED = 500_000
"""First seed of the periodic evaluation during training (SB3 and JAX PPO) and of APG's
validation that picks the best model."""
TUNE_SEED = 700_000
"""First seed of the held-out episodes of PPO tuning trials (`agents.tune`)."""
BASELINE_TUNING_SEED = 900_000
"""First seed of the path trackers' gain search (`agents.tune_baselines`)."""
HELD_OUT_SEED = 1_000_000
"""First seed of final evaluations, the matrix and the foresight reference."""
TRAINING_ROW_SEED = 0
"""`row_seed` of the random-row pool of training on curved rows."""
HELD_OUT_ROW_SEED = 1_000_000
"""`row_seed` of the random-row pool of evaluations on curved rows."""


def check_seeds(seeds: Sequence[int]) -> np.ndarray:
    """Seeds as an int64 array; `ValueError` for an empty, non-integer or negative list."""
    array = np.asarray(list(seeds))
    if array.ndim != 1 or array.size == 0:
        raise ValueError(f"need a non-empty list of episode seeds, got {seeds!r}")
    if not np.issubdtype(array.dtype, np.integer) or np.any(array < 0):
        raise ValueError(f"episode seeds must be non-negative integers, got {array.tolist()}")
    return array.astype(np.int64)


def episode_key_data(seeds: Sequence[int]) -> jax.Array:
    """Key data (N, 2) uint32 of the episodes `seeds` (as `env.reset(seed=s)` draws it)."""
    seeds = check_seeds(seeds)
    return jnp.asarray(keys_from_seeds(seeds.tolist(), np.random.default_rng(0), None))


def start_episode(kind: batching.CoreFunctions, params: Any, key_data: jax.Array
                  ) -> tuple[jax.Array, jax.Array, Any]:
    """(stream key, observation, state) of one episode from its key data (2,)."""
    stream, _, reset_key = batching.split_keys(jax.random.wrap_key_data(key_data))
    obs, state = kind.reset_env(reset_key, params)
    return stream, obs, state


def next_step_key(stream: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(next stream key, this step's key)."""
    stream, step_key, _ = batching.split_keys(stream)
    return stream, step_key


def play_step(kind: batching.CoreFunctions, params: Any, stream: jax.Array, state: Any,
              action: jax.Array) -> tuple[jax.Array, ...]:
    """One step of one episode: (stream, obs, state, reward, terminated, truncated, info)."""
    stream, step_key = next_step_key(stream)
    return (stream, *kind.step_env(step_key, state, action, params))
