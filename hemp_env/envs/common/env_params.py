"""`EnvParams`: everything the environment's pure `reset`/`step` need besides the state.

A pytree: `jax.vmap` over a stacked `EnvParams` runs a parameter sweep or domain randomisation in
one call. `ctrl_dt`, `sim_dt` and `include_x1` are static (they fix loop lengths and shapes), the
rest are arrays. Build one with `make_env_params(scenario, ...)`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env._names import check_names, unknown_name
from hemp_env._pytree import float_array, pytree_dataclass, replace_checked, validated
from hemp_env.envs.common.disturbances import (
    SCALE_RANGE,
    DisturbanceParams,
    parameter_bounds,
    scenario_name,
)
from hemp_env.envs.common.gnss import GnssParams, make_gnss_params
from hemp_env.envs.common.rewards import REWARD_FORMS, RewardParams, TaskRewardParams
from hemp_env.physics.dynamics import tyre_states_needed
from hemp_env.physics.integrators import REAL_STABILITY
from hemp_env.physics.params import AggregateParams

CTRL_DT = 0.1
"""Default control period (s), the rate of real autosteer loops."""
ENV_RK4_DT = 0.025
"""Integration step (s) of the env with `integrator="rk4"` and tyres without relaxation
length: 4 substeps per control step (benchmarks/convergence.py). (The open-loop `simulate`
has its own default step, `hemp_env.SIM_DT`, stable from rest.)"""
DEFAULT_INTEGRATOR = "rk4"
"""Default `EnvParams.integrator`: with relaxed tyres (the default) one RK4 step of ctrl_dt,
4 derivative evaluations per control step."""
EPISODE_DURATION = 60.0
"""Default episode length (s of travel)."""
MAX_SIM_DT = {"rk4": 0.05, "rkc2": 0.1}
"""Largest accepted step (s) per integrator for tyres without relaxation length. Their stiffest
eigenvalue is real, about -52/s at working speed: RK4 needs |lambda dt| < 2.78, the 4-stage
RKC2 |lambda dt| < 9.85 (benchmarks/convergence.py: RKC2 at 0.1 s stays within 2 mm of DOP853
over 30 s of working motion)."""
RELAXED_STEP_CONSTANT = {"rk4": 0.71, "rkc2": 0.178}
"""K (s sqrt(rad m)) of the largest stable step `K / sqrt(max_j C_j / sigma_j)` for relaxed tyres
(`max_sim_dt`), C_j the cornering coefficient (1/rad) and sigma_j the relaxation length (m) of
axle j. The lag turns the tyres into lightly damped modes whose frequency is about
sqrt(g C / sigma) (a side force C N slip building up over sigma of rolling on a load N = m g),
and a fixed-step method is stable while |lambda dt| stays inside its stability region near the
imaginary axis. Derived by `python benchmarks/step_stability.py`: the eigenvalues of the
linearised 15-state model (`hemp_env.analysis.step_stability`) of the default machine, 32
aggregates drawn from the `hard` parameter ranges at full spread, the ranges' corner with the
stiffest tyres, and 10 of these with the cornering stiffness x2, x5, x10, each trimmed at 0.5,
1.54 and 3 m/s (189 spectra); for each, the largest step whose amplification on every
eigenvalue stays within the exact flow's was bisected, and K is the minimum of
dt_max sqrt(max C / sigma) over all of them (RK4 0.7116, from a `hard` draw at 0.5 m/s; RKC2
0.1784, from x10 tyres at 0.5 m/s: RKC2's region hugs the real axis, so its K falls as the tyre
modes lose damping). The `hard` range reaches C / sigma = 20 (C 6, sigma 0.3): RK4 is stable to
0.159 s there (one 0.1 s step per control step), RKC2 to 0.040 s; 10x stiffer tyres (C / sigma
200) need RK4 steps of 0.050 s."""
STABILITY_MARGIN = 0.9
"""Share of an integrator's real stability interval the actuator lag may use
(`_check_actuator`)."""
INTEGRATORS = tuple(MAX_SIM_DT)
"""Valid `EnvParams.integrator` names."""


def max_sim_dt(integrator: str, relaxed: bool, stiffness_ratio: float | None = None) -> float:
    """Largest stable integration step (s) of `integrator` for lag-free tyres (`MAX_SIM_DT`)
    or relaxed ones with the largest cornering coefficient / relaxation length
    `stiffness_ratio` (1/(rad m)) of the aggregates an env draws (`RELAXED_STEP_CONSTANT`;
    None: the default machine's)."""
    if not relaxed:
        return MAX_SIM_DT[integrator]
    if stiffness_ratio is None:
        stiffness_ratio = tyre_stiffness_ratio(AggregateParams.default(), None)
    return RELAXED_STEP_CONSTANT[integrator] / math.sqrt(stiffness_ratio)


def default_sim_dt(integrator: str, ctrl_dt: float, relaxed: bool,
                   stiffness_ratio: float | None = None) -> float:
    """Integration step (s) used when none is given: ctrl_dt where stable, else the largest
    stable step that divides it (`ENV_RK4_DT` for lag-free RK4)."""
    if integrator == "rk4" and not relaxed:
        return min(ctrl_dt, ENV_RK4_DT)
    limit = max_sim_dt(integrator, relaxed, stiffness_ratio)
    return ctrl_dt / max(1, math.ceil(ctrl_dt / limit - 1e-9))


WORKING_SPEED = 1.54
"""Forward speed (m/s) at which the aggregate settles with the default drive."""

_ENV_DEFAULTS: dict[str, float] = {
    "steering_rate_limit": math.radians(25.0),
    "steering_time_constant": 0.15,
    "corridor_half_width": 1.5,
    "jackknife_angle": math.radians(40.0),
    "initial_speed": WORKING_SPEED,
}
DEFAULT_STEERING_RATE_LIMIT = _ENV_DEFAULTS["steering_rate_limit"]
"""Default steering rate limit (rad/s) of the actuator."""
DEFAULT_JACKKNIFE_ANGLE = _ENV_DEFAULTS["jackknife_angle"]
"""Default largest |joint angle| (rad) before an episode terminates."""
OBS_SPEED_LIMIT = 10.0
"""Bound (m/s) of the speed and lateral-velocity observations: `initial_speed` must lie below."""
OBS_OFFSET_LIMIT = 10.0
"""Bound (m) of the y1 and header-error observations: `corridor_half_width` must not exceed it."""
OPTION_NAMES = ("scenario", "terms", "disturbance", "reward", "reward_form", "aggregate",
                "episode_duration",
                "max_steps", "ctrl_dt", "sim_dt", "include_x1", "integrator", "gnss_faults",
                "observe_fix_quality", "observe_header_integral", *_ENV_DEFAULTS)
"""Keywords of `make_env_params`: the environment options of every front end."""


STATIC_FIELDS = ("ctrl_dt", "sim_dt", "include_x1", "integrator", "observe_fix_quality",
                 "observe_header_integral")
"""`EnvParams` fields that are static under jit (pytree metadata): a change recompiles."""
REWARD_CLASSES = (TaskRewardParams, RewardParams)
"""The parameter classes of the reward forms (`hemp_env.envs.common.rewards.REWARD_FORMS`)."""


@pytree_dataclass(meta=STATIC_FIELDS)
class EnvParams:
    """Parameters of the environment.

    aggregate: physical parameters (`AggregateParams`); disturbance: amplitudes of the scenario's
    disturbance terms; reward: the reward's parameters (`TaskRewardParams`, the task reward
    of the `-v2` ids, or the kernel reward's `RewardParams` of the `-v1` ids); max_steps:
    episode length in control steps (int); steering_rate_limit (rad/s) and
    steering_time_constant (s): steering actuator;
    corridor_half_width (m): largest |y1| and |header error| before termination;
    jackknife_angle (rad): largest |joint angle| before termination; initial_speed (m/s): forward
    speed at reset; ctrl_dt (s): control period; sim_dt (s): integration step, ctrl_dt / sim_dt
    an integer; include_x1: append the along-row position x1 to the observation; integrator:
    "rk4" (default: classical Runge-Kutta, one step of sim_dt = ctrl_dt = 0.1 s with relaxed
    tyres, 4 substeps of 0.025 s without) or "rkc2" (4-stage Runge-Kutta-Chebyshev: one step of
    0.1 s for lag-free tyres, 2 of 0.05 s for the nominal relaxed machine, 3 for the `typical` and
    `hard` ranges); see `MAX_SIM_DT` and `RELAXED_STEP_CONSTANT`. steering_time_constant must
    be > 0 and resolved by the step (`_check_actuator`). gnss: the GNSS fault process
    (`hemp_env.envs.common.gnss.GnssParams`, rates 0: off); observe_fix_quality: append the fix
    quality code to the observation (static); observe_header_integral: append the integral of
    the observed header error (static; `hemp_env.envs.common.observation`).

    Build with `make_env_params` or `replace` (both validate); the constructor does not
    validate, since JAX rebuilds the tree through it (call `validate()` after building one by
    hand).
    """

    aggregate: AggregateParams
    disturbance: DisturbanceParams
    reward: TaskRewardParams | RewardParams
    max_steps: Any
    steering_rate_limit: Any
    steering_time_constant: Any
    corridor_half_width: Any
    jackknife_angle: Any
    initial_speed: Any
    gnss: GnssParams
    ctrl_dt: float = CTRL_DT
    sim_dt: float = CTRL_DT
    include_x1: bool = False
    integrator: str = DEFAULT_INTEGRATOR
    observe_fix_quality: bool = False
    observe_header_integral: bool = False

    @property
    def n_substeps(self) -> int:
        """RK4 substeps per control step."""
        return int(round(self.ctrl_dt / self.sim_dt))

    @property
    def episode_duration(self) -> float:
        """Episode length (s) of concrete, unbatched params."""
        return float(np.asarray(self.max_steps)) * self.ctrl_dt

    def validate(self) -> None:
        """Raise `ValueError` naming the first invalid field (values, then the timing)."""
        if not isinstance(self.include_x1, bool):
            raise ValueError(f"include_x1 must be a bool, got {self.include_x1!r}")
        for name in ("observe_fix_quality", "observe_header_integral"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be a bool, got {getattr(self, name)!r}")
        for name, kind in (("aggregate", AggregateParams), ("disturbance", DisturbanceParams),
                           ("reward", REWARD_CLASSES), ("gnss", GnssParams)):
            part = getattr(self, name)
            if not isinstance(part, kind):
                kinds = kind if isinstance(kind, tuple) else (kind,)
                expected = " or ".join(k.__name__ for k in kinds)
                raise ValueError(f"'{name}' must be a {expected}, got {type(part).__name__}")
            part.validate()
        _check_timing(self.ctrl_dt, self.sim_dt, self.integrator,
                      tyre_states_needed(self.aggregate),
                      tyre_stiffness_ratio(self.aggregate, self.disturbance))
        steps = np.asarray(self.max_steps)
        if not np.issubdtype(steps.dtype, np.integer) or not np.all(steps >= 1):
            raise ValueError(f"max_steps must be a positive integer, got {steps.tolist()}")
        for name, (low, high, brackets, reason) in FIELD_RANGES.items():
            value = np.asarray(getattr(self, name))
            if not np.all(np.isfinite(value)):
                raise ValueError(f"'{name}' must be finite, got {value.tolist()}")
            above = value >= low if brackets[0] == "[" else value > low
            below = value <= high if brackets[1] == "]" else value < high
            if not np.all(above & below):
                raise ValueError(f"'{name}' = {value.tolist()} is outside {brackets[0]}{low:g}, "
                                 f"{high:g}{brackets[1]}: {reason}")
        _check_actuator(np.asarray(self.steering_time_constant), self.sim_dt, self.integrator)

    def replace(self, **changes: Any) -> EnvParams:
        """A new `EnvParams` with `changes` applied (validated)."""
        return replace_checked(self, changes, _convert_env_field)


FIELD_RANGES: dict[str, tuple[float, float, str, str]] = {
    "steering_rate_limit": (0.0, math.inf, "()", "a steering rate limit of 0 never steers"),
    "steering_time_constant": (0.0, 5.0, "(]", "the actuator is a first-order lag (> 0 s) "
                               "integrated with the physics, and one above 5 s leaves the "
                               "aggregate no steering within a corridor's width of travel"),
    "corridor_half_width": (0.0, OBS_OFFSET_LIMIT, "(]", "the y1 and header-error "
                            "observations saturate at 10 m, so a wider corridor hides the error"),
    "jackknife_angle": (0.0, math.pi, "()", "joint angles are observed within +-pi rad"),
    "initial_speed": (0.0, OBS_SPEED_LIMIT, "()", "the speed observation saturates at 10 m/s, "
                      "and the aggregate must move forward"),
}
"""Accepted values of the scalar `EnvParams` fields (SI units): (low, high, brackets: "(]"
and so on for open and closed ends, the physical reason)."""


def _check_integrator(integrator: str) -> None:
    if integrator not in MAX_SIM_DT:
        raise unknown_name("integrator", integrator, INTEGRATORS)


def _check_timing(ctrl_dt: float, sim_dt: float, integrator: str, relaxed: bool,
                  stiffness_ratio: float | None = None) -> None:
    _check_integrator(integrator)
    for name, value in (("ctrl_dt", ctrl_dt), ("sim_dt", sim_dt)):
        if not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive Python number of seconds, got {value!r}")
    limit = max_sim_dt(integrator, relaxed, stiffness_ratio)
    if sim_dt > limit + 1e-12:
        tyres = (f"relaxed tyres (largest cornering coefficient / relaxation length drawn: "
                 f"{stiffness_ratio:.3g} 1/(rad m))" if relaxed
                 else "tyres without relaxation length")
        raise ValueError(f"sim_dt = {sim_dt} s is above {limit:.4g} s, where {integrator} is "
                         f"unstable for this model with {tyres}; leave sim_dt out to substep")
    ratio = ctrl_dt / sim_dt
    if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
        raise ValueError(f"ctrl_dt / sim_dt must be a positive integer, got {ctrl_dt} / {sim_dt}")


def tyre_stiffness_ratio(p: AggregateParams, d: DisturbanceParams | None) -> float:
    """Largest cornering coefficient / relaxation length (1/(rad m)) over the relaxed axles of
    every aggregate the disturbance `d` draws from `p` (the parameter ranges at its spread and
    the stiffness perturbation at its worst; `d` None: `p` itself). Host numpy; 0 for lag-free
    tyres."""
    if d is None:
        coeff_high = np.asarray(p.cornering_coeff, np.float64)
        sigma_low = np.asarray(p.relaxation_length, np.float64)
    else:
        coeff_high = parameter_bounds(p, d, "cornering_coeff")[1]
        sigma_low = parameter_bounds(p, d, "relaxation_length")[0]
        if np.any(np.asarray(d.stiffness_rel_std) > 0):
            coeff_high = coeff_high * SCALE_RANGE[1]
    sigma_default = np.asarray(p.relaxation_length, np.float64)
    relaxed = (sigma_default > 0) & (sigma_low > 0)
    ratio = np.where(relaxed, coeff_high / np.where(relaxed, sigma_low, 1.0), 0.0)
    return float(np.max(ratio))


def _check_actuator(time_constant: np.ndarray, sim_dt: float, integrator: str) -> None:
    """The actuator's eigenvalue -1 / tau (`hemp_env.envs.common.actuator`) must lie in the
    integrator's real stability interval at sim_dt (with the margin of `STABILITY_MARGIN`)."""
    if not np.all(time_constant > 0):
        raise ValueError(f"'steering_time_constant' must be > 0 s (the actuator is a lag "
                         f"integrated with the physics), got {time_constant.tolist()}")
    smallest = sim_dt / (STABILITY_MARGIN * REAL_STABILITY[integrator])
    if np.any(time_constant < smallest - 1e-12):
        raise ValueError(f"'steering_time_constant' = {np.min(time_constant)} s is below "
                         f"{smallest:.4g} s, the fastest lag {integrator} resolves at sim_dt = "
                         f"{sim_dt} s; use a smaller sim_dt")


def _convert_env_field(name: str, value: Any) -> Any:
    if name in ("aggregate", "disturbance", "reward", "gnss"):
        expected = {"aggregate": (AggregateParams,), "disturbance": (DisturbanceParams,),
                    "reward": REWARD_CLASSES, "gnss": (GnssParams,)}[name]
        if not isinstance(value, expected):
            raise ValueError(f"'{name}' must be a {' or '.join(k.__name__ for k in expected)}, "
                             f"got {type(value).__name__}")
        return value
    if name == "max_steps":
        return _steps_array(value)
    if name in STATIC_FIELDS:
        return value
    return float_array(name, value)


def _steps_array(value: Any) -> jax.Array:
    if isinstance(value, jax.core.Tracer):
        return value
    array = np.asarray(value)
    try:
        integral = np.issubdtype(array.dtype, np.integer) or bool(
            np.all(np.isfinite(array)) and np.all(array == np.round(array)))
    except TypeError:
        integral = False
    if not integral:
        raise ValueError(f"max_steps must be a positive integer, got {value!r}")
    return jnp.asarray(array, dtype=jnp.int32)


def make_env_params(scenario: str = "typical", *, terms: Mapping[str, bool] | None = None,
                    disturbance: Mapping[str, Any] | None = None,
                    reward: Mapping[str, Any] | TaskRewardParams | RewardParams | None = None,
                    reward_form: str = "task",
                    aggregate: Mapping[str, Any] | AggregateParams | None = None,
                    episode_duration: float | None = None, max_steps: int | None = None,
                    ctrl_dt: float = CTRL_DT, sim_dt: float | None = None,
                    include_x1: bool = False, integrator: str = DEFAULT_INTEGRATOR,
                    gnss_faults: bool | Mapping[str, Any] | GnssParams | None = False,
                    observe_fix_quality: bool = False, observe_header_integral: bool = False,
                    **env_fields: Any) -> EnvParams:
    """Build validated `EnvParams`.

    Args:
        scenario: `nominal`, `typical` (default; `field` is read as `typical`) or `hard` (see
            `hemp_env.envs.common.disturbances`).
        terms: switch disturbance terms on/off, e.g. `{"slope": False}` (names in `TERMS`).
        disturbance: overrides of single `DisturbanceParams` fields.
        reward: the reward's params (`TaskRewardParams` or `RewardParams`) or overrides of
            the fields of the `reward_form`'s defaults.
        reward_form: "task" (default: `TaskRewardParams`, the `-v2` ids' task reward) or
            "kernels" (`RewardParams`, the `-v1` ids' kernel reward); see
            `hemp_env.envs.common.rewards`. Ignored when `reward` is a params object.
        aggregate: `AggregateParams`, overrides of its fields (default parameter set) or a
            parameter file (`AggregateParams.load`: .toml, .json, .yaml).
        episode_duration: episode length (s), default 60; or give `max_steps` directly (both
            only when they agree).
        ctrl_dt, sim_dt: control period and integration step (s); sim_dt defaults to
            `default_sim_dt` (ctrl_dt for rk4 with relaxed tyres).
        include_x1: append x1 to the observation.
        integrator: "rk4" (default) or "rkc2" (see `EnvParams`).
        gnss_faults: GNSS fix faults over the scenario (`hemp_env.envs.common.gnss`): False
            (default) off, True the `GNSS_FAULTS` process, a mapping of `GnssParams` fields changing
            it, or `GnssParams`.
        observe_fix_quality: append the fix quality (NMEA GGA code) to the observation.
        observe_header_integral: append the integral of the observed header error (m s,
            clamped; before the fix quality), what a memory-less policy needs to reject a
            constant disturbance as LQI does.
        env_fields: steering_rate_limit, steering_time_constant, corridor_half_width,
            jackknife_angle, initial_speed (SI units, defaults in `_ENV_DEFAULTS`, ranges in
            `FIELD_RANGES`).
    Raises:
        ValueError: unknown scenario, term or field names (the closest and all valid ones),
            values out of range (with the reason).
    """
    scenario = scenario_name(scenario)
    check_names("option", env_fields, OPTION_NAMES)
    _check_integrator(integrator)  # before `default_sim_dt` looks it up
    dist = DisturbanceParams.preset(scenario)
    if terms:
        dist = dist.with_terms(terms, scenario)
    if disturbance:
        dist = dist.replace(**disturbance)
    if isinstance(reward, REWARD_CLASSES):
        reward_params = reward
    else:
        if reward_form not in REWARD_FORMS:
            raise unknown_name("reward form", reward_form, list(REWARD_FORMS))
        reward_params = REWARD_FORMS[reward_form].default()
        if reward:
            reward_params = reward_params.replace(**reward)
    if isinstance(aggregate, (str, Path)):
        aggregate = AggregateParams.load(aggregate)
    if isinstance(aggregate, AggregateParams):
        aggregate_params = aggregate
    elif aggregate is not None and not isinstance(aggregate, Mapping):
        raise ValueError(f"aggregate must be an AggregateParams, a mapping of its fields or a "
                         f"parameter file (.toml, .json, .yaml), got {type(aggregate).__name__}")
    else:
        aggregate_params = AggregateParams.default()
        if aggregate:
            aggregate_params = aggregate_params.replace(**aggregate)
    relaxed = tyre_states_needed(aggregate_params)
    ratio = tyre_stiffness_ratio(aggregate_params, dist)
    if sim_dt is None:
        sim_dt = (default_sim_dt(integrator, ctrl_dt, relaxed, ratio)
                  if isinstance(ctrl_dt, (int, float)) else ctrl_dt)
    _check_timing(ctrl_dt, sim_dt, integrator, relaxed, ratio)
    max_steps = episode_steps(ctrl_dt, episode_duration, max_steps)
    values = {**_ENV_DEFAULTS, **env_fields}
    return validated(EnvParams(
        aggregate=aggregate_params, disturbance=dist, reward=reward_params,
        max_steps=_steps_array(max_steps), **{k: float_array(k, v) for k, v in values.items()},
        gnss=make_gnss_params(gnss_faults), ctrl_dt=float(ctrl_dt), sim_dt=float(sim_dt),
        include_x1=bool(include_x1), integrator=integrator,
        observe_fix_quality=_flag("observe_fix_quality", observe_fix_quality),
        observe_header_integral=_flag("observe_header_integral", observe_header_integral)))


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be a bool, got {value!r}")
    return bool(value)


def episode_steps(ctrl_dt: float, episode_duration: float | None = None,
                  max_steps: Any = None) -> Any:
    """Episode length in control steps from `episode_duration` (s) or `max_steps` (either, or
    both when they agree; `EPISODE_DURATION` when neither is given)."""
    if episode_duration is None:
        return steps_of(EPISODE_DURATION, ctrl_dt) if max_steps is None else max_steps
    try:
        duration = float(episode_duration)
    except (TypeError, ValueError) as err:
        raise ValueError(f"episode_duration must be a number of seconds, got "
                         f"{episode_duration!r}") from err
    steps = steps_of(duration, ctrl_dt)
    if max_steps is not None and np.any(np.asarray(max_steps) != steps):
        raise ValueError(f"episode_duration = {duration} s is {steps} control steps of "
                         f"{ctrl_dt} s, but max_steps = {np.asarray(max_steps).tolist()}: give "
                         f"one of them")
    return steps


def steps_of(duration: float, ctrl_dt: float) -> int:
    """Control steps of an episode of `duration` seconds (at least ctrl_dt)."""
    if not (math.isfinite(duration) and duration >= ctrl_dt - 1e-12):
        raise ValueError(f"episode_duration must be at least ctrl_dt = {ctrl_dt} s, "
                         f"got {duration}")
    return int(round(duration / ctrl_dt))


def stack_env_params(params: list[EnvParams]) -> EnvParams:
    """Stack several `EnvParams` (same static fields) along a new leading axis for `jax.vmap`."""
    if not params:
        raise ValueError("stack_env_params needs at least one EnvParams")
    statics = {tuple(getattr(p, name) for name in STATIC_FIELDS) for p in params}
    if len(statics) > 1:
        raise ValueError(f"EnvParams to stack must share {', '.join(STATIC_FIELDS)}, got "
                         f"{sorted(statics)}")
    return jax.tree_util.tree_map(lambda *leaves: jnp.stack(leaves), *params)


__all__ = ["CTRL_DT", "ENV_RK4_DT", "EPISODE_DURATION", "FIELD_RANGES", "OPTION_NAMES",
           "WORKING_SPEED", "EnvParams", "default_sim_dt", "episode_steps", "max_sim_dt",
           "tyre_stiffness_ratio",
           "make_env_params", "stack_env_params"]
