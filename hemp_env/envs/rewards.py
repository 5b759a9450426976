"""Bounded reward for rectilinear, stable motion of the aggregate.

Each term is a Gaussian kernel `exp(-0.5 (e / scale)^2)` of an error e, weighted by
`weight / sum(weights)`, so a normal step earns a reward in [0, 1] (1 = perfect straight
tracking with a still steering wheel). A terminating step (corridor, jackknife, non-finite)
earns `termination_reward` in [-1, 0] instead. Errors:

| term | error e | default scale |
|---|---|---|
| `header` | header lateral error from the crop strip centre (m) | 0.10 m |
| `lateral` | tractor lateral offset y1 (m) | 0.25 m |
| `heading` | tractor heading beta1 (rad) | 0.03 rad |
| `joint` | RMS of the three joint angles (rad) | 0.05 rad |
| `rate` | RMS of the four yaw rates (rad/s) | 0.05 rad/s |
| `smooth` | change of the steering command in one step (normalised units) | 0.10 |
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env._pytree import float_array, pytree_dataclass, replace_checked, validated
from hemp_env.physics.linalg import sum_items

TERM_NAMES = ("header", "lateral", "heading", "joint", "rate", "smooth")
"""Kernel terms of the reward, in `info["reward_terms"]` order (then `termination`)."""


@pytree_dataclass()
class RewardParams:
    """Weights (>= 0, not all zero) and scales (> 0) of the reward terms; see module docstring."""

    header_weight: Any
    lateral_weight: Any
    heading_weight: Any
    joint_weight: Any
    rate_weight: Any
    smooth_weight: Any
    header_scale: Any
    lateral_scale: Any
    heading_scale: Any
    joint_scale: Any
    rate_scale: Any
    smooth_scale: Any
    termination_reward: Any

    @classmethod
    def default(cls) -> RewardParams:
        """The documented default weights and scales."""
        return validated(cls(**{k: float_array(k, v) for k, v in DEFAULT_REWARD.items()}))

    def replace(self, **changes: Any) -> RewardParams:
        """A new object with `changes` applied (validated)."""
        return replace_checked(self, changes, float_array)

    def validate(self) -> None:
        """Raise `ValueError` naming the offending field."""
        for f in dataclasses.fields(self):
            value = np.asarray(getattr(self, f.name))
            if not np.all(np.isfinite(value)):
                raise ValueError(f"reward '{f.name}' must be finite, got {value.tolist()}")
            if f.name.endswith("_weight") and not np.all(value >= 0):
                raise ValueError(f"reward '{f.name}' must be >= 0, got {value.tolist()}")
            if f.name.endswith("_scale") and not np.all(value > 0):
                raise ValueError(f"reward '{f.name}' must be > 0, got {value.tolist()}")
        if not np.all(sum(np.asarray(getattr(self, f"{t}_weight")) for t in TERM_NAMES) > 0):
            raise ValueError("reward weights must not all be zero")
        if not np.all((np.asarray(self.termination_reward) >= -1)
                      & (np.asarray(self.termination_reward) <= 0)):
            raise ValueError("reward 'termination_reward' must lie in [-1, 0], "
                             f"got {np.asarray(self.termination_reward).tolist()}")


DEFAULT_REWARD: dict[str, float] = {
    "header_weight": 0.4, "lateral_weight": 0.15, "heading_weight": 0.1,
    "joint_weight": 0.1, "rate_weight": 0.1, "smooth_weight": 0.15,
    "header_scale": 0.10, "lateral_scale": 0.25, "heading_scale": 0.03,
    "joint_scale": 0.05, "rate_scale": 0.05, "smooth_scale": 0.10,
    "termination_reward": -1.0,
}


def reward_terms(rp: RewardParams, header_error: jax.Array, lateral_offset: jax.Array,
                 heading: jax.Array, joint_angles: jax.Array, yaw_rates: jax.Array,
                 command_change: jax.Array, terminated: jax.Array
                 ) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Reward (scalar in [-1, 1]) and its terms (dict of scalars that sum to the reward).

    Args: header_error (m), lateral_offset y1 (m), heading beta1 (rad), joint_angles (3,) rad,
    yaw_rates (4,) rad/s, command_change (-), terminated (bool).
    """
    errors = {
        "header": header_error,
        "lateral": lateral_offset,
        "heading": heading,
        "joint": jnp.sqrt(sum_items(joint_angles**2) / joint_angles.shape[0]),
        "rate": jnp.sqrt(sum_items(yaw_rates**2) / yaw_rates.shape[0]),
        "smooth": command_change,
    }
    total_weight = sum(getattr(rp, f"{t}_weight") for t in TERM_NAMES)
    terms = {}
    for name in TERM_NAMES:
        error = errors[name] / getattr(rp, f"{name}_scale")
        kernel = jnp.exp(-0.5 * jnp.minimum(error**2, 1e4))
        share = getattr(rp, f"{name}_weight") / total_weight * kernel
        terms[name] = jnp.where(terminated, 0.0, share)
    terms["termination"] = jnp.where(terminated, rp.termination_reward, 0.0)
    reward = sum(terms.values())
    return reward, terms
