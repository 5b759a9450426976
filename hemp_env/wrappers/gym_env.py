"""Gymnasium front end `HempHarvesterEnv` (id `HempHarvesterStraight-v2`) over the jitted core."""

from __future__ import annotations

import dataclasses
import math
import sys
import threading
from concurrent.futures import Future, ThreadPoolExecutor
from functools import partial
from typing import Any

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces

from hemp_env._compile import jit
from hemp_env._names import check_names
from hemp_env.envs.common import batching
from hemp_env.envs.common.disturbances import scenario_name
from hemp_env.envs.common.env_params import OPTION_NAMES, EnvParams, make_env_params
from hemp_env.envs.common.rewards import term_names
from hemp_env.envs.straight import core
from hemp_env.wrappers.packing import FlatLayout, StepLayout
from hemp_env.wrappers.render import HumanWindow, Renderer, geometry

RENDER_MODES = ("human", "rgb_array")
OPTIONS = ("render_mode", "env_params", *OPTION_NAMES)
"""The `gymnasium.make` options of HempHarvesterStraight-v2 (docs/straight.md has the table)."""
LENGTH_OPTIONS = ("episode_duration", "max_steps", "env_params")
"""Options that set the episode length; `max_episode_steps` must agree with them."""


def key_from_rng(rng: np.random.Generator) -> np.ndarray:
    """Key data (2,) uint32 of a JAX PRNG key from a numpy generator (64 bits of entropy)."""
    return rng.integers(0, 2**32, size=2, dtype=np.uint32)


def make_params(scenario: str, env_params: EnvParams | None, **kwargs: Any) -> EnvParams:
    """`env_params` if given (then no other option may be set; the reward form its id
    registers is the params' own), else `make_env_params`."""
    if env_params is None:
        return make_env_params(scenario, **kwargs)
    if not isinstance(env_params, EnvParams):
        raise ValueError(f"env_params must be an EnvParams, got {type(env_params).__name__}")
    given = sorted(k for k, v in kwargs.items()
                   if v is not None and v is not False and k != "reward_form")
    if scenario_name(scenario) != "typical":
        given.insert(0, "scenario")
    if given:
        raise ValueError(f"pass either env_params or the options {given}, not both")
    return env_params


def with_episode_steps(params: Any, kind: batching.CoreFunctions, steps: int | None,
                       length_given: bool) -> Any:
    """`params` with `max_steps = steps` (gymnasium's `max_episode_steps`), unless `steps` is
    None; `ValueError` if the options set another episode length (`length_given`)."""
    per_env = kind.per_env(params)
    if steps is None or np.all(np.asarray(per_env.max_steps) == steps):
        return params
    if length_given:
        current = np.asarray(per_env.max_steps)
        raise ValueError(f"max_episode_steps = {steps} disagrees with the episode length of "
                         f"{current.tolist()} control steps ({(current * per_env.ctrl_dt).tolist()}"
                         f" s) that episode_duration, max_steps or env_params set: give one of "
                         f"them")
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ValueError(f"max_episode_steps must be a positive integer, got {steps!r}")
    return kind.assemble(per_env.replace(max_steps=int(steps)), kind.shared(params))


def make_time_limit() -> int | None:
    """The TimeLimit that the calling `gymnasium.make` applies after creating the env: its
    `max_episode_steps` argument, else that of the spec it makes; None when there is none (or
    no `gymnasium.make` is calling). Called while `make` sets the new env's spec."""
    frame = sys._getframe(1)
    while frame is not None and not (frame.f_code.co_name == "make" and frame.f_globals.get(
            "__name__") == "gymnasium.envs.registration"):
        frame = frame.f_back
    if frame is None:
        return None
    steps = frame.f_locals.get("max_episode_steps")
    if steps is None:
        spec = frame.f_locals.get("env_spec")
        steps = getattr(spec, "max_episode_steps", None)
    return None if steps is None or steps == -1 else steps


# The single env keeps its keys as raw data (4,) uint32: [stream key, reset key of the last
# step]; typed key arrays cost a few microseconds each at the jit boundary.
def _wrap(data: jax.Array) -> jax.Array:
    return jax.random.wrap_key_data(data)


@jit(static_argnames=("state_layout", "params_layout", "kind"))
def _reset_flat(keys: jax.Array, use_pending: jax.Array, params_flat: tuple[jax.Array, ...],
                shared: Any, state_layout: FlatLayout, params_layout: FlatLayout,
                kind: batching.CoreFunctions = core.STRAIGHT_CORE
                ) -> tuple[jax.Array, tuple[jax.Array, ...], jax.Array]:
    params = kind.assemble(params_layout.unflatten(params_flat), shared)
    stream, _, split_reset = batching.split_keys(_wrap(keys[:2]))
    stream_data = jnp.where(use_pending, keys[:2], jax.random.key_data(stream))
    reset_data = jnp.where(use_pending, keys[2:], jax.random.key_data(split_reset))
    obs, state = kind.reset_env(_wrap(reset_data), params)
    return (jnp.concatenate([stream_data, jnp.zeros_like(stream_data)]),
            state_layout.flatten(state), obs)


@jit(static_argnames=("state_layout", "params_layout", "kind"))
def _step_flat(keys: jax.Array, state_flat: tuple[jax.Array, ...], action: jax.Array,
               params_flat: tuple[jax.Array, ...], shared: Any,
               state_layout: FlatLayout, params_layout: FlatLayout,
               kind: batching.CoreFunctions = core.STRAIGHT_CORE
               ) -> tuple[jax.Array, tuple[jax.Array, ...], jax.Array]:
    params = kind.assemble(params_layout.unflatten(params_flat), shared)
    stream, step_key, reset_key = batching.split_keys(_wrap(keys[:2]))
    obs, state, reward, terminated, truncated, info = kind.step_env(
        step_key, state_layout.unflatten(state_flat), action, params)
    layout = StepLayout(obs.shape[-1], kind.info_keys, term_names(kind.per_env(params).reward))
    packed = layout.pack(obs, obs, reward, terminated, truncated, info)
    keys = jnp.concatenate([jax.random.key_data(stream), jax.random.key_data(reset_key)])
    return keys, state_layout.flatten(state), packed


_compiled_steps: dict[tuple[Any, ...], Future] = {}
_compile_lock = threading.Lock()
_compiler: ThreadPoolExecutor | None = None


def compile_step_in_background(state_layout: FlatLayout, params_layout: FlatLayout,
                               shared: Any = None, kind: batching.CoreFunctions = core.STRAIGHT_CORE
                               ) -> Future:
    """Ahead-of-time compile `_step_flat` for these layouts (and `shared` params' shapes) in a
    worker thread.

    XLA compiles outside the GIL, so the step's compile (the longest) overlaps the reset's and
    whatever the caller does before the first step. Returns a future of the compiled step
    `(keys, state_flat, action, params_flat, shared) -> (keys, state_flat, packed)`, shared by
    every env with the same layouts.
    """
    global _compiler
    dtype = jnp.result_type(float)
    shared_specs = jax.tree_util.tree_map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype),
                                          shared)
    key = (state_layout, params_layout, str(dtype), kind.name,
           str(jax.tree_util.tree_structure(shared)),
           tuple((s.shape, str(s.dtype)) for s in jax.tree_util.tree_leaves(shared_specs)))
    with _compile_lock:
        if key not in _compiled_steps:
            if _compiler is None:
                _compiler = ThreadPoolExecutor(max_workers=1, thread_name_prefix="hemp_env-jit")
            specs = (jax.ShapeDtypeStruct((4,), jnp.uint32), state_layout.specs(),
                     jax.ShapeDtypeStruct((), jnp.float32), params_layout.specs(), shared_specs)
            _compiled_steps[key] = _compiler.submit(
                lambda: _step_flat.lower(*specs, state_layout=state_layout,
                                         params_layout=params_layout, kind=kind).compile())
        return _compiled_steps[key]


class HempHarvesterEnv(gym.Env[np.ndarray, np.ndarray]):
    """Steer a trailed hemp harvesting aggregate straight along a crop row.

    Tractor (4K2, front axle steered) + trailed hemp harvester with a header offset to the right
    + hitch mechanism + tractor trailer: the seed paper's 6-DOF Lagrange model integrated by a
    4-stage Runge-Kutta-Chebyshev step per control step `ctrl_dt` = 0.1 s (RK4 with 0.025 s
    substeps on request). The header must pull
    the crop strip (centred 1.0 m right of the tractor's target line y = 0) while stalk
    resistance, cross-slope and soil forces push the aggregate off the line.

    ## Action
    Box(-1, 1, (1,), float32): steering command u. The target steering angle is
    u * max_steering_angle (30 deg); the actual angle alpha follows it through a first-order lag
    (`steering_time_constant` 0.15 s) and a rate limit (`steering_rate_limit` 25 deg/s), so the
    wheels cannot jump. Positive u steers left. Out-of-range actions are clipped to [-1, 1];
    NaN or infinite actions raise `ValueError`.

    ## Observation
    Box float32 of shape (17,) ((18,) with `include_x1=True`), clipped to finite bounds:

    | index | name | meaning | unit | bounds |
    |---|---|---|---|---|
    | 0 | y1 | lateral offset of the tractor mass centre C1 from the target row | m | +-10 |
    | 1-4 | beta1..beta4 | headings of tractor, harvester, hitch mechanism, trailer | rad | +-pi |
    | 5-7 | joint1..joint3 | beta1-beta2, beta2-beta3, beta3-beta4 (articulation) | rad | +-pi |
    | 8 | y1_rate | lateral velocity of C1 | m/s | +-10 |
    | 9-12 | beta1_rate..beta4_rate | yaw rates of the four bodies | rad/s | +-10 |
    | 13 | speed | tractor forward speed | m/s | +-10 |
    | 14 | steering_angle | actual steering angle alpha | rad | +-pi/2 |
    | 15 | last_command | previous action | - | +-1 |
    | 16 | header_error | header lateral offset from the crop strip centre (+ left) | m | +-10 |
    | 17 | x1 | along-row position (only with `include_x1=True`) | m | +-1e5 |

    x1 is always in `info["x1"]`. Scenarios `typical`/`hard` add sensor noise (RTK-GNSS about
    2 cm, heading, hitch-angle sensors, gyros, speed, steering angle).

    ## Reward
    In [0, 1] per normal step: the weighted mean of Gaussian kernels of the header error
    (weight 0.4, scale 0.1 m), y1 (0.15, 0.25 m), beta1 (0.1, 0.03 rad), RMS joint angle (0.1,
    0.05 rad), RMS yaw rate (0.1, 0.05 rad/s) and command change (0.15, 0.1); a terminating step
    earns `termination_reward` (-1). Terms in `info["reward_terms"]` (they sum to the reward),
    weights and scales in `EnvParams.reward`.

    ## Starting state
    Straight motion along the row at the working speed 1.54 m/s with alpha = 0; the random
    scenarios perturb y1 (std 0.1 m in `typical`), the body angles and the speed.

    ## Episode end Terminated when |y1| or |header error| exceeds `corridor_half_width` (1.5 m:
    "corridor"), a |joint angle| exceeds `jackknife_angle` (40 deg: "jackknife"), or the simulation
    gives a non-finite state ("non_finite": the observation stays finite); `info["termination"]`
    names the cause ("none" otherwise). Truncated after `max_steps` control steps (600 = 60 s), and
    when the header passes a curved row's end. `gymnasium.make(..., max_episode_steps=N)` sets
    `max_steps = N`; `episode_duration` (s), `max_steps` and `max_episode_steps` must agree when
    more than one is given. `env.spec.max_episode_steps` is the episode length and `env.spec.kwargs`
    the options (with `scenario` and `max_steps`).

    ## Info
    termination, termination_code, x1 (m), time (s), traction_energy (J since reset),
    traction_power (W, mean over the step), stalk_density (-), slope (rad), trailer_load (kg),
    steering_angle (rad), header_error (m), lateral_offset (m), reward_terms (dict).

    ## Arguments
    `gymnasium.make("hemp_env:HempHarvesterStraight-v2", scenario="typical", render_mode=None,
    terms=None, disturbance=None, reward=None, aggregate=None, include_x1=False,
    env_params=None, **env_fields)`: see `hemp_env.envs.common.env_params.make_env_params` and the
    table in docs/straight.md; `env_params` replaces all of them. Unknown names raise
    `ValueError` with the closest valid one.
    """

    metadata: dict[str, Any] = {"render_modes": list(RENDER_MODES), "render_fps": 10}

    def __init__(self, scenario: str = "typical", render_mode: str | None = None, *,
                 terms: dict[str, bool] | None = None, disturbance: dict[str, Any] | None = None,
                 reward: Any = None, aggregate: Any = None, include_x1: bool = False,
                 env_params: EnvParams | None = None, **env_fields: Any) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"unknown render_mode {render_mode!r}; valid modes: "
                             f"{[None, *RENDER_MODES]}")
        check_names("option", env_fields, OPTIONS)
        params = make_params(scenario, env_params, terms=terms, disturbance=disturbance,
                             reward=reward, aggregate=aggregate, include_x1=include_x1,
                             **env_fields)
        self._length_given = env_params is not None or any(k in env_fields
                                                           for k in LENGTH_OPTIONS)
        self._configure(params, scenario if env_params is None else "custom", render_mode,
                        core.STRAIGHT_CORE)

    @property
    def spec(self) -> gym.envs.registration.EnvSpec | None:
        """The spec `gymnasium.make` gave: the episode length as `max_episode_steps`, the
        options (with `scenario` and `max_steps`) as `kwargs`."""
        return self.__dict__.get("_spec")

    @spec.setter
    def spec(self, value: gym.envs.registration.EnvSpec | None) -> None:
        if value is not None:
            steps = make_time_limit()
            if steps is not None:
                self._configure(with_episode_steps(self.params, self.kind, steps,
                                                   self._length_given),
                                self.scenario, self.render_mode, self.kind)
            kwargs = dict(value.kwargs)
            if "env_params" not in kwargs:
                kwargs = {"scenario": self.scenario, **self._default_options(), **kwargs,
                          "max_steps": self.max_steps}
            value = dataclasses.replace(value, max_episode_steps=self.max_steps, kwargs=kwargs)
        self.__dict__["_spec"] = value

    def _default_options(self) -> dict[str, Any]:
        """Options recorded in the spec besides the given ones (curved rows: the row)."""
        return {}

    @property
    def max_steps(self) -> int:
        """Episode length in control steps (truncation)."""
        return int(np.asarray(self.kind.per_env(self.params).max_steps))

    def _configure(self, params: Any, scenario: str, render_mode: str | None,
                   kind: batching.CoreFunctions) -> None:
        """Spaces, layouts and the background compile for `params` of the core `kind`."""
        self.params = params
        self.kind = kind
        env_params = kind.per_env(params)
        self.scenario = scenario
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / env_params.ctrl_dt))}
        low, high = kind.bounds(params)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)

        self._params_layout = FlatLayout.of(env_params)
        self._params_flat = self._params_layout.flatten(env_params)
        self._shared = kind.shared(params)
        _, state_shape = jax.eval_shape(kind.reset_env, jax.random.key(0), params)
        self._state_layout = FlatLayout.of(state_shape)
        self._step_layout = StepLayout(low.shape[0], kind.info_keys,
                                       term_names(env_params.reward))
        self._compiled_step = compile_step_in_background(self._state_layout, self._params_layout,
                                                         self._shared, kind)
        self._step_fn: Any = None
        self._keys: Any = None  # key data (4,) uint32: stream, reset key of the last step
        self._key_source: np.random.Generator | None = None
        self._stepped = False
        self._state_flat: tuple[jax.Array, ...] | None = None
        self._unrendered: list[jax.Array] = []  # states since the last frame (device arrays)
        self._trace: list[np.ndarray] = []
        self._geo: dict[str, Any] = {}
        self._last: dict[str, float] = {}
        self._renderer: Renderer | None = None
        self._window: HumanWindow | None = None

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; `seed` makes it reproducible (also for `make_vec` env 0).

        Without a seed the episode's key comes from this env's key stream: the reset key of
        the last step if there was one since the previous reset (after an episode end that is
        what the batched autoreset uses), else a fresh split. No options exist.
        """
        super().reset(seed=seed)
        if options:
            raise ValueError(f"reset options {sorted(options)} are not supported (none exist)")
        use_pending = self._stepped
        if seed is not None or self._keys is None or self._key_source is not self._np_random:
            self._keys = np.concatenate([key_from_rng(self.np_random), np.zeros(2, np.uint32)])
            self._key_source = self._np_random
            use_pending = False
        self._keys, self._state_flat, obs = _reset_flat(
            self._keys, use_pending, self._params_flat, self._shared, self._state_layout,
            self._params_layout, self.kind)
        self._stepped = False
        obs = np.array(obs, dtype=np.float32)  # a writable copy
        self._trace, self._unrendered, self._geo = [], [], {}
        info = self._reset_info()
        if self.render_mode is not None:
            self._record({"time": 0.0, "header_error": float(obs[16])}, float(obs[13]))
            if self.render_mode == "human":
                self.render()
        return obs, info

    def _reset_info(self) -> dict[str, Any]:
        return {"x1": 0.0, "time": 0.0}

    def _extend_info(self, info: dict[str, Any]) -> dict[str, Any]:
        """Hook for a core's extra step info (the straight row: none)."""
        return info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Advance one control step (`ctrl_dt` s); see the class docstring."""
        if self._state_flat is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        command = check_action(action, 1)[0]
        if self._step_fn is None:
            self._step_fn = self._resolve_step()
        self._keys, self._state_flat, packed = self._step_fn(
            self._keys, self._state_flat, command, self._params_flat, self._shared)
        self._stepped = True
        host = np.asarray(packed)
        d = self._step_layout.obs_size
        obs = host[:d].copy()
        scalars = host[2 * d:].tolist()
        info = self._extend_info(self._step_layout.info(scalars))
        if self.render_mode is not None:
            self._record(info, float(obs[13]))
            if self.render_mode == "human":
                self.render()
        return obs, scalars[0], scalars[1] > 0.5, scalars[2] > 0.5, info

    def _record(self, info: dict[str, Any], speed: float) -> None:
        """Keep the new state for the trail (a device-array reference: no transfer, no
        geometry) and the text line's numbers; `render` computes the geometry."""
        self._unrendered.append(self._state_flat)
        self._last = {"time": info["time"], "header_error": info["header_error"],
                      "speed": speed}

    def _catch_up_geometry(self) -> dict[str, Any]:
        """Geometry of the current state; the trail (traced points (3, 2) per state: C1, header
        centre, trailer rear axle) extended by the states since the last frame."""
        for flat in self._unrendered:
            state = self._state_layout.host_unflatten(tuple(np.asarray(c) for c in flat))
            env_state = self.kind.env_state(state)
            self._geo = geometry(self.kind.per_env(self.params).aggregate, env_state.physics,
                                 env_state.steering_angle)
            self._trace.append(np.stack([self._geo["centres"][0], self._geo["header"],
                                         self._geo["axles"][4]]))
        self._unrendered = []
        return self._geo

    def _resolve_step(self) -> Any:
        """The background-compiled step, or (if that failed) the jitted one, which then
        compiles in the foreground and reports any error."""
        try:
            return self._compiled_step.result()
        except Exception:  # noqa: BLE001 - the foreground compile raises it again
            return partial(_step_flat, state_layout=self._state_layout,
                           params_layout=self._params_layout, kind=self.kind)

    def render(self) -> np.ndarray | None:
        """rgb_array: a (400, 640, 3) uint8 frame; human: show it in a window (returns None)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode= to make")
            return None
        if self._state_flat is None:
            raise gym.error.ResetNeeded("call reset() before render()")
        if self._renderer is None:
            self._renderer = self._make_renderer()
        geo = self._catch_up_geometry()
        frame = self._renderer.draw(geo, np.stack(self._trace), self._status_text(geo))
        if self.render_mode == "rgb_array":
            return frame
        if self._window is None:
            self._window = HumanWindow(self.metadata["render_fps"])
        self._window.show(frame)
        return None

    def _make_renderer(self) -> Renderer:
        p = self.params.aggregate
        return Renderer(float(p.header_offset), float(p.working_width))

    def _status_text(self, geo: dict[str, Any]) -> str:
        last = self._last
        return (f"t {last.get('time', 0.0):5.1f} s   y1 {geo['centres'][0, 1]:+.3f} m   header "
                f"{last.get('header_error', 0.0):+.3f} m   speed {last.get('speed', 0.0):.2f} m/s"
                f"   alpha {np.degrees(geo['alpha']):+.1f} deg")

    def close(self) -> None:
        if self._window is not None:
            self._window.close()
            self._window = None
        super().close()


def check_action(action: Any, num_envs: int) -> np.ndarray:
    """Actions as float32 (num_envs,): one steering command per env; `ValueError` if the shape
    is wrong or a value is NaN/inf. Values outside [-1, 1] are clipped by the core."""
    if type(action) is np.ndarray and action.dtype == np.float32 and action.size == num_envs:
        array = action  # the common case, checked without conversions
    else:
        try:
            array = np.asarray(action, dtype=np.float32)
        except (TypeError, ValueError) as err:
            raise ValueError(f"action must be numeric, got {action!r}") from err
        if array.size != num_envs:
            expected = "(1,)" if num_envs == 1 else f"({num_envs}, 1) or ({num_envs},)"
            raise ValueError(f"action must have shape {expected}, got {array.shape}")
    finite = math.isfinite(array.flat[0]) if num_envs == 1 else np.isfinite(array).all()
    if not finite:
        raise ValueError(f"action contains NaN or infinite values: {array.ravel().tolist()}")
    return array.reshape(num_envs)
