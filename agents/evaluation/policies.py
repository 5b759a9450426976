"""Policies by name: the classical controllers' specs, the shipped agents and trained runs.

A policy spec (`POLICY_SPECS`) is one of: `fixed:DEG` (constant angle in degrees, e.g.
`fixed:0`), `calibrated`, `lqr`, `lqi`, `lqi_tuned` (LQI with gradient-tuned gains), `mpc`,
`mpc_of` (offset-free MPC), `stanley`, `stanley_header`, `pure_pursuit`, `pure_pursuit_header`
(`agents.control`); a shipped agent by name (`apg_field`, `apg_hard`, `apg_curved`,
`apg_whole_field`, `ppo_field`, `ppo_hard`, `ppo_curved`); a run folder of either training
backend or a model file in one (SB3 .zip, JAX .npz); `module:Class`, an importable class
constructed with the env params or an object with SB3's `predict` (`import_policy`);
`NAME=SPEC` names it in tables.
`SHIPPED_AGENTS` lists the trained agents that ship in `agents/pretrained/`.
`load_trained_policy` loads a run of either backend (`agents.sb3.policy.TrainedPolicy`,
`agents.jaxrl.policy.JaxPolicy` and its residual-on-LQI form) and checks it against the env it
is to play.
"""

from __future__ import annotations

import importlib
import math
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

import hemp_env
from agents.common import runs
from agents.control.fix_aware import (
    FixAwarePolicy,
    WithFixQuality,
    WithoutFixQuality,
    fix_quality_index,
    observes_fix_quality,
    observing_fix_quality,
)
from agents.control.row_reference import split_params, with_env_options
from agents.evaluation.rollout import Policy
from hemp_env import canonical_env_id
from hemp_env._names import suggestion
from hemp_env.envs.common.observation import (
    FIX_QUALITY_NAME,
    HEADER_INTEGRAL_BOUND,
    HEADER_INTEGRAL_NAME,
    OBS_INDEX,
)

PRETRAINED_DIR = Path(__file__).resolve().parents[1] / "pretrained"
"""The shipped run folders."""
PRETRAINED = PRETRAINED_DIR / "ppo_field"
"""The shipped PPO run folder."""
SHIPPED_AGENTS = {
    hemp_env.ENV_ID: {name: name for name in ("apg_field", "apg_hard", "ppo_field", "ppo_hard")},
    hemp_env.ROW_ENV_ID: {name: name for name in ("apg_curved", "ppo_curved")},
    hemp_env.FIELD_ENV_ID: {name: name for name in ("apg_whole_field", "apg_curved")},
}
"""Name -> folder under `PRETRAINED_DIR` of the shipped agents of each env id (one name for each
agent: its folder's, in the tables, the CLI and `--recipe`): the recommended agents (APG residuals
on LQI, `agents.jaxrl.apg`: trained on `typical`, on `hard`, for curved rows on random rows, which
also follows the field task's route, `RouteFollower`, and on the field task itself) and the SB3 PPO
residuals on LQI (trained on `typical`, on `hard`, on the mixed curved rows)."""
BASELINE_SPECS = ("fixed:0", "calibrated", "lqr", "lqi", "lqi_tuned", "mpc", "mpc_of",
                  "stanley", "stanley_header", "pure_pursuit", "pure_pursuit_header")
"""The baselines of the default comparison."""
POLICY_SPECS = ("fixed:DEG", "calibrated", "lqr", "lqi", "lqi_tuned", "mpc", "mpc_of",
                "stanley", "stanley_header",
                "pure_pursuit", "pure_pursuit_header", "SHIPPED_NAME", "RUN_DIR or MODEL.zip/.npz",
                "module:Class", "NAME=SPEC")
SHIPPED_NAMES = tuple(dict.fromkeys(folder for agents in SHIPPED_AGENTS.values()
                                    for folder in agents.values()))
"""The shipped agents as policy specs: their folder names."""
FORMER_NAMES = {"apg_v1_random": "apg_curved", "apg_v1_mixed": "apg_curved",
                "apg_v1": "apg_curved", "ppo": "ppo_field"}
"""Former names of shipped agents -> the agent's name (its folder): scripts and run folders
naming them still run, on that agent."""
IMPORT_SPEC = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")
"""`module:Class` (a spec that is neither `fixed:DEG` nor a file)."""


def shipped_specs(env_id: str) -> list[str]:
    """`NAME=PATH` specs of the shipped agents of `env_id` (`SHIPPED_AGENTS`)."""
    return [f"{name}={PRETRAINED_DIR / folder}" for name, folder in SHIPPED_AGENTS[env_id].items()]


def make_baseline(spec: str, params: Any) -> Policy:
    """A baseline policy from its spec (see `POLICY_SPECS`); `ValueError` for unknown specs."""
    from agents.control import baselines
    from agents.control.lqi_tuned import tuned_lqi
    from agents.control.lqr import LQI_WEIGHT, LQRPolicy
    from agents.control.mpc import MPCPolicy
    from agents.control.row_reference import split_params

    env_params, _ = split_params(params)
    if spec.startswith("fixed:"):
        try:
            degrees = float(spec.split(":", 1)[1])
        except ValueError as err:
            raise ValueError(f"fixed steering angle spec {spec!r} must be fixed:DEGREES, e.g. "
                             f"fixed:0 or fixed:-0.7") from err
        return baselines.FixedAlpha(math.radians(degrees),
                                    float(np.asarray(env_params.aggregate.max_steering_angle)))
    factories: dict[str, Callable[[], Policy]] = {
        "calibrated": lambda: baselines.FixedAlpha.calibrated(env_params),
        "lqr": lambda: LQRPolicy(params),
        "lqi": lambda: LQRPolicy(params, integral_weight=LQI_WEIGHT),
        "lqi_tuned": lambda: tuned_lqi(params),
        "mpc": lambda: MPCPolicy(params, integral_weight=LQI_WEIGHT),
        "mpc_of": lambda: MPCPolicy(params, integral_weight=0.0, offset_free=True),
        "stanley": lambda: baselines.Stanley(params, "tractor"),
        "stanley_header": lambda: baselines.Stanley(params, "header"),
        "pure_pursuit": lambda: baselines.PurePursuit(params, "tractor"),
        "pure_pursuit_header": lambda: baselines.PurePursuit(params, "header"),
    }
    if spec not in factories:
        valid = [*factories, *SHIPPED_NAMES]
        raise ValueError(f"unknown policy {spec!r}{suggestion(spec, valid)}: give a run folder, "
                         f"a model file, module:Class, or one of {['fixed:DEG', *valid]}")
    return factories[spec]()


def import_policy(spec: str, params: Any) -> Policy:
    """The policy of a `module:Class` spec: the class constructed with the env params, or the
    object itself when it has SB3's `predict`; `ValueError` saying what is missing."""
    module_name, _, attribute = spec.partition(":")
    try:
        target = getattr(importlib.import_module(module_name), attribute)
    except ImportError as err:
        raise ValueError(f"policy {spec!r}: cannot import {module_name!r} ({err})") from err
    except AttributeError as err:
        raise ValueError(f"policy {spec!r}: {module_name!r} has no {attribute!r}") from err
    policy = target(params) if isinstance(target, type) else target
    if not callable(getattr(policy, "predict", None)):
        raise ValueError(f"policy {spec!r} has no predict(observation, state, episode_start, "
                         f"deterministic) method (SB3's interface)")
    return policy


def baseline_label(spec: str) -> str:
    """Table name of a baseline spec (`fixed:0` -> `fixed 0.000 deg`)."""
    if spec.startswith("fixed:"):
        return f"fixed {float(spec.split(':', 1)[1]):.3f} deg"
    return spec


def evaluated_baseline(spec: str, params: Any) -> Policy:
    """The baseline of `spec` as every evaluation plays it: where `params` observe the fix
    quality, the steering controllers (all but `fixed:` and `calibrated`) ride through the
    faults on dead reckoning (`FixAwarePolicy`)."""
    policy = make_baseline(spec, params)
    if observes_fix_quality(params) and not spec.startswith(("fixed:", "calibrated")):
        policy = FixAwarePolicy(policy, params)
    return policy


def resolve_policies(specs: Sequence[str], params: Any) -> dict[str, Policy]:
    """Policies by table name from specs; trained models are checked against `params`."""
    policies: dict[str, Policy] = {}
    for spec in specs:
        name, _, target = spec.rpartition("=")
        if not name:
            target = spec
        looks_like_path = ("/" in target or target.endswith((".zip", ".npz"))
                           or Path(target).exists())
        if trained_path(target) != Path(target):  # a shipped agent's (or former) name
            policies[name or target] = load_trained_policy(target, params)
        elif IMPORT_SPEC.match(target) and not target.startswith("fixed:"):
            policies[name or target] = import_policy(target, params)
        elif looks_like_path:
            path = Path(target)
            if not path.exists():
                raise FileNotFoundError(f"policy {spec!r}: {str(path)!r} does not exist")
            label = name or (path.name if path.is_dir() else f"{path.parent.name}/{path.stem}")
            policies[label] = load_trained_policy(path, params)
        else:
            policy = evaluated_baseline(target, params)
            if target == "calibrated":
                label = name or f"calibrated {math.degrees(policy.alpha):.3f} deg"
            else:
                label = name or baseline_label(target)
            policies[label] = policy
    if len(policies) != len(specs):
        raise ValueError(f"policy names must be unique, got {list(specs)}")
    return policies


def trained_path(path: str | Path) -> Path:
    """The run folder or model file `path` names: a shipped agent's name (`SHIPPED_NAMES`, or a
    former one, `FORMER_NAMES`, when no such file is here) is its folder under
    `PRETRAINED_DIR`."""
    name = FORMER_NAMES.get(str(path), str(path))
    if name in SHIPPED_NAMES and not Path(path).exists():
        return PRETRAINED_DIR / name
    return Path(path)


def load_trained_policy(path: str | Path, params: Any = None) -> Policy:
    """A trained policy of either backend from a run folder, a model file in one or a shipped
    agent's name (`trained_path`): `TrainedPolicy` for SB3 runs (.zip models), `JaxPolicy` (or
    its `ResidualPolicy`) for JAX runs (.npz); a JAX run of several seeds needs one of its seed
    folders (`ValueError` listing them). A curved-row agent on the field task plays as a
    `RouteFollower` on the route's params; an agent trained with(out) the fix-quality
    element on an env without (with) it gets it added as RTK fixed (dropped)."""
    path = trained_path(path)
    config = runs.read_config(runs.run_folder_of(path))
    layout = config.get("env", {}).get("observation", [])
    if hasattr(params, "route_params") and canonical_env_id(
            config.get("env_id", "")) == hemp_env.ROW_ENV_ID:  # a task that drives a route
        return RouteFollower(load_trained_policy(path, params.route_params()))
    if params is not None and observes_fix_quality(params) != (FIX_QUALITY_NAME in layout):
        changed = observing_fix_quality(params, not observes_fix_quality(params))
        flag = fix_quality_index(params if observes_fix_quality(params) else changed)
        inner = load_trained_policy(path, changed)
        return (WithoutFixQuality(inner, flag) if observes_fix_quality(params)
                else WithFixQuality(inner, flag))
    if params is not None and (HEADER_INTEGRAL_NAME in layout) != observes_integral(params):
        if not observes_integral(params):
            return WithHeaderIntegral(load_trained_policy(path, observing_integral(params)),
                                      params)
        raise ValueError(f"{str(path)!r} was trained without the header-error integral in its "
                         f"observation; play it on an env without observe_header_integral")
    if config.get("backend", "sb3") != "jax":
        from agents.sb3.policy import TrainedPolicy

        model = TrainedPolicy.load(path, params)
        if not config.get("residual"):
            return model
        from agents.control.lqi_residual import ResidualPolicy

        env_params = params if params is not None else runs.load_env_params(
            runs.run_folder_of(path))
        return ResidualPolicy(model, env_params, config["residual"]["scale"])
    from agents.jaxrl.policy import JaxPolicy

    if path.is_dir() and not (path / runs.JAX_MODEL).is_file() and len(config.get("seeds", [])) > 1:
        seeds = [str(path / f"seed{s}") for s in config["seeds"]]
        raise ValueError(f"{str(path)!r} is a JAX run of {len(seeds)} seeds: give one of "
                         f"{seeds}")
    return JaxPolicy.load(path, params)


def observes_integral(params: Any) -> bool:
    """Whether env `params` observe the header-error integral."""
    return bool(split_params(params)[0].observe_header_integral)


def observing_integral(params: Any) -> Any:
    """`params` with the header-error integral observed."""
    return with_env_options(params, observe_header_integral=True)


class WithHeaderIntegral:
    """A policy trained with the header-error integral in its observation, played on an env
    without it: the integral is computed from the observations as the env does
    (`hemp_env.envs.common.observation.with_extras`: ctrl_dt x the observed header errors since the
    episode's start, clamped) and inserted where the policy's layout has it, before the fix
    quality (and the field task's phase elements). SB3 `predict`; the state is (integral (N,),
    the inner policy's state)."""

    def __init__(self, policy: Policy, params: Any) -> None:
        env = split_params(params)[0]
        self.policy, self.dt = policy, float(env.ctrl_dt)
        layout = runs.observation_layout(observing_integral(params))
        self.after = len(layout) - 1 - layout.index(HEADER_INTEGRAL_NAME)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        obs = np.atleast_2d(np.asarray(observation, dtype=np.float32))
        n = obs.shape[0]
        integral, inner = (np.zeros(n), None) if state is None else state
        integral = np.asarray(integral, np.float64).copy()
        if episode_start is not None:
            integral[np.asarray(episode_start, bool).reshape(n)] = 0.0
        error = obs[:, OBS_INDEX["header_error"]].astype(np.float64)
        integral = np.clip(integral + self.dt * error, -HEADER_INTEGRAL_BOUND,
                           HEADER_INTEGRAL_BOUND)
        inputs = np.insert(obs, obs.shape[1] - self.after, integral.astype(np.float32), axis=1)
        action, inner = self.policy.predict(inputs, inner, episode_start, deterministic)
        return action, (integral, inner)


class RouteFollower:
    """A curved-row agent on the field task: it follows the field's route (passes and turns,
    the same row-frame observation and preview) without the two elements the field task adds,
    the phase flag and the distance to the next phase change (SB3 `predict`)."""

    def __init__(self, policy: Policy) -> None:
        self.policy = policy

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        obs = np.atleast_2d(np.asarray(observation, dtype=np.float32))
        return self.policy.predict(obs[:, :-2], state, episode_start, deterministic)


def is_trained(policy: Policy) -> bool:
    """Whether `policy` is a trained agent of either backend (not a classical controller)."""
    from agents.control.lqi_residual import ResidualPolicy
    from agents.jaxrl.policy import JaxPolicy
    from agents.sb3.policy import TrainedPolicy

    if isinstance(policy, WithoutFixQuality | WithFixQuality | RouteFollower | WithHeaderIntegral):
        return is_trained(policy.policy)
    return isinstance(policy, TrainedPolicy | JaxPolicy | ResidualPolicy)
