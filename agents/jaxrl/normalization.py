"""Running observation and reward normalisation inside jit, as SB3's `VecNormalize` does it.

`RunningMoments` is SB3's `RunningMeanStd` (parallel-variance update of Chan et al., count
starting at 1e-4). Observations: `(obs - mean) / sqrt(var + 1e-8)` clipped to `clip_obs`, the
statistics updated with every batch of new observations. Rewards: divided by the standard
deviation of the discounted return `R <- gamma R + r` (reset where an episode ended), clipped
to `clip_reward`; not centred.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

EPSILON = 1e-8
INITIAL_COUNT = 1e-4


class RunningMoments(NamedTuple):
    """mean (D,) or (), var (same), count () of the samples seen."""

    mean: jax.Array
    var: jax.Array
    count: jax.Array


def init_moments(shape: tuple[int, ...] = ()) -> RunningMoments:
    return RunningMoments(jnp.zeros(shape, jnp.float32), jnp.ones(shape, jnp.float32),
                          jnp.asarray(INITIAL_COUNT, jnp.float32))


def update_moments(moments: RunningMoments, batch: jax.Array,
                   axis_name: str | None = None) -> RunningMoments:
    """The moments after a batch (B, *shape) of samples; with `axis_name` (inside
    `shard_map`) the batch is the union of the devices' batches along that mesh axis."""
    total_of = (lambda x: x) if axis_name is None else (lambda x: jax.lax.psum(x, axis_name))
    batch_count = total_of(jnp.asarray(batch.shape[0], jnp.float32))
    batch_mean = total_of(jnp.sum(batch, axis=0)) / batch_count
    batch_var = total_of(jnp.sum((batch - batch_mean) ** 2, axis=0)) / batch_count
    delta = batch_mean - moments.mean
    total = moments.count + batch_count
    mean = moments.mean + delta * batch_count / total
    m2 = (moments.var * moments.count + batch_var * batch_count
          + delta * delta * moments.count * batch_count / total)
    return RunningMoments(mean, m2 / total, total)


def normalize_obs(moments: RunningMoments, obs: jax.Array, clip: float) -> jax.Array:
    return jnp.clip((obs - moments.mean) / jnp.sqrt(moments.var + EPSILON), -clip, clip)


def scale_reward(moments: RunningMoments, reward: jax.Array, clip: float) -> jax.Array:
    return jnp.clip(reward / jnp.sqrt(moments.var + EPSILON), -clip, clip)


def update_returns(returns: jax.Array, reward: jax.Array, gamma: float) -> jax.Array:
    """Discounted running return per env (N,) after this step's raw reward (N,); the caller
    zeroes it where an episode ended, after updating the moments with it."""
    return returns * gamma + reward
