"""SB3 algorithms from hyperparameters: the class of a name and its constructor keywords.

`algorithm_kwargs(algo, hyperparams)` turns an entry of a hyperparameter file
(`agents.common.hyperparams`) into the keywords of SB3's constructor: `SPECIAL_KEYS` are read
by the training run, not passed; `lin_X` schedules become callables of SB3's progress;
`policy_kwargs` get their torch classes; `noise_type: normal` becomes the action noise.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable
from typing import Any

import numpy as np

from agents.common.hyperparams import (
    TORCH_CLASSES,
    class_name,
    normalize_settings,
    parse_linear,
    policy_kwargs_literal,
)

ALGORITHM_NAMES = ("ppo", "sac", "td3")
SPECIAL_KEYS = ("n_timesteps", "n_envs", "policy", "normalize", "noise_type", "noise_std",
                "residual_scale")
"""Hyperparameter-file keys that are not arguments of the algorithm's constructor."""
SCHEDULE_KEYS = ("learning_rate", "clip_range", "clip_range_vf")
"""Keys whose value may be a `lin_X` schedule."""


def algorithm_class(name: str) -> type:
    """The SB3 class of an algorithm name; `ValueError` listing the valid names otherwise."""
    if name not in ALGORITHM_NAMES:
        raise ValueError(f"unknown algorithm {name!r}; valid: {list(ALGORITHM_NAMES)}")
    import stable_baselines3

    return getattr(stable_baselines3, name.upper())


def linear_schedule(start: float) -> Callable[[float], float]:
    """rl-zoo's `lin_X`: `start` times SB3's progress remaining (1 at the start, 0 at the end)."""

    def schedule(progress_remaining: float) -> float:
        return progress_remaining * start

    return schedule


def parse_schedule(key: str, value: Any) -> Any:
    """A `lin_X` string as `linear_schedule(X)`; any other value unchanged."""
    start, linear = parse_linear(key, value)
    return linear_schedule(start) if linear else value


def algorithm_kwargs(algo: str, hyperparams: dict[str, Any], n_actions: int = 1
                     ) -> dict[str, Any]:
    """Constructor keywords of the SB3 algorithm from the hyperparameters; `ValueError` for
    names the algorithm does not take. `n_actions`: size of the action noise of `noise_type`."""
    cls = algorithm_class(algo)
    accepted = set(inspect.signature(cls.__init__).parameters) - {"self", "policy", "env"}
    kwargs = {k: v for k, v in hyperparams.items() if k not in SPECIAL_KEYS}
    unknown = sorted(set(kwargs) - accepted)
    if unknown:
        raise ValueError(f"{algo}: unknown hyperparameter(s) {unknown}; valid: "
                         f"{sorted(accepted | set(SPECIAL_KEYS))}")
    for key in SCHEDULE_KEYS:
        if key in kwargs:
            kwargs[key] = parse_schedule(key, kwargs[key])
    if "policy_kwargs" in kwargs:
        kwargs["policy_kwargs"] = parse_policy_kwargs(kwargs["policy_kwargs"])
    noise = hyperparams.get("noise_type")
    if noise is not None:
        from stable_baselines3.common.noise import NormalActionNoise

        if noise != "normal":
            raise ValueError(f"noise_type {noise!r} is not supported (use 'normal')")
        std = float(hyperparams.get("noise_std", 0.1))
        kwargs["action_noise"] = NormalActionNoise(np.zeros(n_actions), std * np.ones(n_actions))
    return kwargs


def normalize_kwargs(hyperparams: dict[str, Any], gamma: float) -> dict[str, Any] | None:
    """VecNormalize keywords from the `normalize` entry (`normalize_settings`) and the
    discount `gamma`; None for no normalisation."""
    settings = normalize_settings(hyperparams.get("normalize", True))
    return None if settings is None else {**settings, "gamma": gamma}


def parse_policy_kwargs(raw: Any) -> dict[str, Any]:
    """`policy_kwargs` as SB3 takes them, from a mapping (YAML) or an rl-zoo string such as
    `"dict(net_arch=dict(pi=[64], vf=[64]), activation_fn=nn.ReLU)"`; None gives `{}`.

    Strings may hold only dict literals, `dict(key=value, ...)`, lists, tuples, numbers,
    strings, booleans, None and negative numbers, plus torch names as the values of
    `TORCH_CLASSES` entries. Those entries (from strings or mappings) name the class as
    `nn.ReLU`, `th.nn.ReLU`, `torch.nn.ReLU` or a string (`"relu"`, `"ReLU"`, `"nn.ReLU"`;
    optimizers likewise with `optim.`) and become the torch class. Anything else is a
    `ValueError` naming it.
    """
    return {key: torch_class(key, value) if key in TORCH_CLASSES else value
            for key, value in policy_kwargs_literal(raw).items()}


def torch_class(key: str, value: Any) -> type:
    """The torch class that `value` names for the `TORCH_CLASSES` entry `key` (the class
    itself, or a name with or without its module prefix, in any case, `_` ignored)."""
    module_name, names = TORCH_CLASSES[key]
    if isinstance(value, type) and value.__name__ in names:
        module = importlib.import_module(module_name)
        if getattr(module, value.__name__) is value:
            return value
    return getattr(importlib.import_module(module_name), class_name(key, value))


OFF_POLICY_LEARNING_STARTS = 100
"""SB3's default `learning_starts` of SAC and TD3 (env steps before the first update)."""


def check_updates(algo: str, total_timesteps: int, kwargs: dict[str, Any]) -> None:
    """`ValueError` (one line) when a run of `total_timesteps` env steps would make no gradient
    step: SAC and TD3 update only after `learning_starts` steps."""
    if algo in ("sac", "td3"):
        starts = int(kwargs.get("learning_starts", OFF_POLICY_LEARNING_STARTS))
        if total_timesteps <= starts:
            raise ValueError(f"{algo} with {total_timesteps} env steps makes no update: its "
                             f"learning_starts is {starts}; give --total-timesteps above it "
                             f"or --hyperparams learning_starts=N with N < {total_timesteps}")


def rollout_steps(algo: str, total_timesteps: int, n_envs: int, kwargs: dict[str, Any]) -> int:
    """The env steps SB3 will take for `total_timesteps`: PPO collects whole rollouts of
    `n_steps` x `n_envs` steps, so it rounds up to their multiple; SAC and TD3 step all envs
    at once, so they round up to a multiple of `n_envs`."""
    chunk = n_envs * (int(kwargs.get("n_steps", 2048)) if algo == "ppo" else 1)
    return -(-int(total_timesteps) // chunk) * chunk


def zero_last_layer(model: Any) -> None:
    """Start an SB3 model's deterministic action at 0 (a residual then starts as its base
    controller): the weights and bias of the layer that gives the action's mean are zeroed,
    PPO's `action_net`, SAC's `actor.mu`, TD3's last Linear of `actor.mu` (and of its target);
    the critics keep their initialisation."""
    import torch

    policy = model.policy
    if hasattr(policy, "action_net"):
        layers = [policy.action_net]
    elif hasattr(policy.actor, "latent_pi"):
        layers = [policy.actor.mu, policy.actor_target.mu] if hasattr(
            policy, "actor_target") else [policy.actor.mu]
    else:
        layers = [[m for m in actor.mu if isinstance(m, torch.nn.Linear)][-1]
                  for actor in (policy.actor, policy.actor_target)]
    with torch.no_grad():
        for layer in layers:
            layer.weight.zero_()
            layer.bias.zero_()
