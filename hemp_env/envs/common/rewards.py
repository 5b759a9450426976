"""The env's reward: two forms, each bounded in [-1, 1] per step.

`TaskRewardParams` (the tasks' `-v2` ids, the default of `make_env_params`): the task itself,
the header on the crop strip's centre at a moderate steering effort, with the jackknife and the
corridor as constraints. `RewardParams` (the `-v1` ids): six Gaussian kernels of the tracking
and stability errors, kept for the runs and ids trained on it.

The task reward
---------------

A step that does not terminate earns

    r = 1 - 2 tanh(c / 2),   c = (e^2 + w_rate alpha_rate^2) / s^2 + w_c b^2

in (-1, 1]: e the path error (m; the header's lateral error from the crop strip centre; on the
field task's passes times sqrt(1 + `double_cut_weight`) where it lies left of the pass line,
into the strip cut before, and in the headland, where the header is lifted,
sqrt(`headland_weight`) x C1's offset from the turn path), alpha_rate the rate of the actual
front-wheel angle (rad/s), s = `header_scale`, w_rate = `steering_rate_weight` (m^2 per
(rad/s)^2, the price the shipped APG agents are trained with), and b the constraint margin
term: 0 while the largest of |joint angle| / jackknife_angle, |y1| / corridor_half_width and
|header error| / corridor_half_width stays below `constraint_margin`, rising to 1 at the limit
((m - margin) / (1 - margin), squared), weighted by `constraint_weight`. A step that
terminates (corridor, jackknife, non-finite; the field's boundary) earns `termination_reward`.

Why this form: for c << 1, r = 1 - c + O(c^3), so an episode's return is its length minus
sum(c) / 1, i.e. T - T J / s^2 with J = header MSE + w_rate x steering-rate MS, the objective
the evaluation measures and the APG agents minimise. The policy with the highest return is
the one with the smallest J; nothing else pays: the tractor's offset, the body headings and
the joint angles are free (on a cross-slope or under the header's draft the aggregate must
crab to keep the header on the strip), and the constraints cost nothing far from their limits.
The constant 1 per step (an alive bonus) makes a terminating episode lose the rest of its
return; the tanh bounds the step in [-1, 1] (it departs from 1 - c by 2 % at c = 0.5, e = 7 cm
at s = 0.1 m), so PPO, SAC and TD3 need no reward scaling.

The kernel reward
-----------------

Each term is a Gaussian kernel `exp(-0.5 (e / scale)^2)` of an error e, weighted by
`weight / sum(weights)`, so a normal step earns a reward in [0, 1] (1 = perfect straight
tracking with a still steering wheel). A terminating step (corridor, jackknife, non-finite)
earns `termination_reward` in [-1, 0] instead. Its optimum is not the task: the `lateral`,
`heading` and `joint` kernels pay for the tractor on its line and the bodies straight, which
the header's tracking may need to give up. Errors:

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
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env._pytree import float_array, pytree_dataclass, replace_checked, validated
from hemp_env.physics.linalg import sum_items


def _positive(v: np.ndarray) -> np.ndarray:
    return v > 0


def _non_negative(v: np.ndarray) -> np.ndarray:
    return v >= 0


def check_fields(params: Any, rules: dict[str, tuple[Callable[[np.ndarray], Any], str]]) -> None:
    """`ValueError` naming the first field of the reward `params` that is not finite or breaks
    its rule in `rules` (name -> (predicate on the value, the rule in words))."""
    for f in dataclasses.fields(params):
        value = np.asarray(getattr(params, f.name))
        if not np.all(np.isfinite(value)):
            raise ValueError(f"reward '{f.name}' must be finite, got {value.tolist()}")
        ok, text = rules.get(f.name, (None, ""))
        if ok is not None and not np.all(ok(value)):
            raise ValueError(f"reward '{f.name}' must be {text}, got {value.tolist()}")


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
        names = [f.name for f in dataclasses.fields(self)]
        check_fields(self, {**{n: (_non_negative, ">= 0") for n in names if n.endswith("_weight")},
                            **{n: (_positive, "> 0") for n in names if n.endswith("_scale")}})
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


TASK_TERM_NAMES = ("alive", "header", "steering", "constraint")
"""Terms of the task reward, in `info["reward_terms"]` order (then `termination`): the bonus
1 of a step that does not terminate, and the shares of the saturated cost 2 tanh(c / 2) of the
header (path) error, the steering rate and the constraint margin (<= 0)."""


@pytree_dataclass()
class TaskRewardParams:
    """The task reward's parameters (module docstring): header_scale s (m, > 0),
    steering_rate_weight (m^2 per (rad/s)^2, >= 0), double_cut_weight and headland_weight
    (field task only, >= 0), constraint_margin (in [0, 1)), constraint_weight (>= 0),
    termination_reward (in [-1, 0])."""

    header_scale: Any
    steering_rate_weight: Any
    double_cut_weight: Any
    headland_weight: Any
    constraint_margin: Any
    constraint_weight: Any
    termination_reward: Any

    @classmethod
    def default(cls) -> TaskRewardParams:
        """The documented defaults (`DEFAULT_TASK_REWARD`)."""
        return validated(cls(**{k: float_array(k, v) for k, v in DEFAULT_TASK_REWARD.items()}))

    def replace(self, **changes: Any) -> TaskRewardParams:
        """A new object with `changes` applied (validated)."""
        return replace_checked(self, changes, float_array)

    def validate(self) -> None:
        """Raise `ValueError` naming the offending field."""
        check_fields(self, {
            "header_scale": (_positive, "> 0 m"),
            "steering_rate_weight": (_non_negative, ">= 0"),
            "double_cut_weight": (_non_negative, ">= 0"),
            "headland_weight": (_non_negative, ">= 0"),
            "constraint_margin": (lambda v: (v >= 0) & (v < 1), "in [0, 1)"),
            "constraint_weight": (_non_negative, ">= 0"),
            "termination_reward": (lambda v: (v >= -1) & (v <= 0), "in [-1, 0]")})


DEFAULT_TASK_REWARD: dict[str, float] = {
    "header_scale": 0.10,           # m: the header error whose cost equals the alive bonus
    "steering_rate_weight": 0.002,  # m^2/(rad/s)^2: the shipped APG agents' price (apg.yml)
    "double_cut_weight": 1.0,       # field passes: the whole-field APG agent's weight
    "headland_weight": 0.001,       # field headland: the whole-field APG agent's weight
    "constraint_margin": 0.8,       # of the jackknife angle and the corridor half-width
    "constraint_weight": 1.0,       # cost at the limit, in alive bonuses
    "termination_reward": -1.0,
}

REWARD_FORMS = {"task": TaskRewardParams, "kernels": RewardParams}
"""`make_env_params(reward_form=...)` names -> the reward's parameter class."""


def term_names(rp: RewardParams | TaskRewardParams) -> tuple[str, ...]:
    """Names of `info["reward_terms"]` for the reward `rp`, in order (`termination` last)."""
    names = TASK_TERM_NAMES if isinstance(rp, TaskRewardParams) else TERM_NAMES
    return (*names, "termination")


def form_of(rp: RewardParams | TaskRewardParams) -> str:
    """The `REWARD_FORMS` name of `rp`."""
    return "task" if isinstance(rp, TaskRewardParams) else "kernels"


def path_error_squared(rp: TaskRewardParams, header_error: jax.Array,
                       lateral_offset: jax.Array, headland: jax.Array | None) -> jax.Array:
    """The squared path error of a step (m^2): the header's; with `headland` (the field task's
    phase flag, bool) the header's times 1 + double_cut_weight where it is > 0 on a pass, and
    headland_weight x C1's squared offset in the headland."""
    if headland is None:
        return header_error ** 2
    double = (header_error > 0).astype(header_error.dtype)
    on_pass = (1.0 + rp.double_cut_weight * double) * header_error ** 2
    return jnp.where(headland, rp.headland_weight * lateral_offset ** 2, on_pass)


def task_reward_terms(rp: TaskRewardParams, header_error: jax.Array, lateral_offset: jax.Array,
                      joint_angles: jax.Array, steering_rate: jax.Array,
                      jackknife_angle: jax.Array, corridor_half_width: jax.Array,
                      terminated: jax.Array, headland: jax.Array | None = None
                      ) -> tuple[jax.Array, dict[str, jax.Array]]:
    """The task reward (scalar in [-1, 1]) and its `TASK_TERM_NAMES` terms + `termination`
    (they sum to it).

    Args: header_error (m), lateral_offset y1 (m), joint_angles (3,) rad, steering_rate: the
    actual front-wheel angle's rate over the step (rad/s), jackknife_angle (rad) and
    corridor_half_width (m): the termination limits, terminated (bool), headland: the field
    task's phase flag (bool; None elsewhere).
    """
    tracking = path_error_squared(rp, header_error, lateral_offset, headland) / rp.header_scale**2
    steering = rp.steering_rate_weight * steering_rate ** 2 / rp.header_scale ** 2
    corridor_error = header_error if headland is None else jnp.where(headland, 0.0, header_error)
    used = jnp.maximum(jnp.max(jnp.abs(joint_angles)) / jackknife_angle,
                       jnp.maximum(jnp.abs(lateral_offset), jnp.abs(corridor_error))
                       / corridor_half_width)
    margin = jnp.clip((used - rp.constraint_margin) / (1.0 - rp.constraint_margin), 0.0, 1.0)
    constraint = rp.constraint_weight * margin ** 2
    cost = jnp.minimum(tracking + steering + constraint, 1e4)
    saturated = 2.0 * jnp.tanh(0.5 * cost)
    share = saturated / jnp.maximum(cost, 1e-30)  # -> 1 as the cost -> 0
    alive = jnp.where(terminated, 0.0, 1.0)
    terms = {"alive": alive,
             "header": -alive * share * tracking,
             "steering": -alive * share * steering,
             "constraint": -alive * share * constraint,
             "termination": jnp.where(terminated, rp.termination_reward, 0.0)}
    return sum(terms.values()), terms


def step_reward(rp: RewardParams | TaskRewardParams, header_error: jax.Array,
                lateral_offset: jax.Array, heading: jax.Array, joint_angles: jax.Array,
                yaw_rates: jax.Array, command_change: jax.Array, steering_rate: jax.Array,
                jackknife_angle: jax.Array, corridor_half_width: jax.Array,
                terminated: jax.Array, headland: jax.Array | None = None
                ) -> tuple[jax.Array, dict[str, jax.Array]]:
    """The reward of a step and its terms, in the form of `rp` (the arguments of
    `task_reward_terms` and `reward_terms`; the kernel form's header term measures C1's offset
    in the field's headland)."""
    if isinstance(rp, TaskRewardParams):
        return task_reward_terms(rp, header_error, lateral_offset, joint_angles, steering_rate,
                                 jackknife_angle, corridor_half_width, terminated, headland)
    path = header_error if headland is None else jnp.where(headland, lateral_offset,
                                                           header_error)
    return reward_terms(rp, path, lateral_offset, heading, joint_angles, yaw_rates,
                        command_change, terminated)
