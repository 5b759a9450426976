"""Gymnasium front ends of HempHarvesterField-v2 (a whole field) over `hemp_env.envs.field.core`.

    env = gymnasium.make("hemp_env:HempHarvesterField-v2", field="trapezoid", passes=2)
    venv = gymnasium.make_vec("hemp_env:HempHarvesterField-v2", num_envs=16, field="rectangle",
                              vectorization_mode="vector_entry_point")
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from hemp_env._names import check_names
from hemp_env.envs.common.env_params import EnvParams
from hemp_env.envs.field import core as field_core
from hemp_env.envs.field.params import (
    DEFAULT_PASSES,
    HEADLAND_SPEED_RATIO,
    SPEED_RAMP,
    FieldEnvParams,
    field_plan,
    make_field_env_params,
)
from hemp_env.wrappers.field_render import FieldRenderer
from hemp_env.wrappers.gym_env import LENGTH_OPTIONS, OPTIONS, RENDER_MODES, with_episode_steps
from hemp_env.wrappers.render import HumanWindow, geometry
from hemp_env.wrappers.row_env import HempHarvesterRowEnv, _with_points
from hemp_env.wrappers.vector import HempHarvesterVectorEnv

FIELD_OPTIONS = ("field", "passes", "start_pass", "headland_width", "headland_speed_ratio",
                 "speed_ramp", "lift_header", "guidance", "edge_noise", "trailer_swap",
                 *OPTIONS)
"""The `gymnasium.make` options of HempHarvesterField-v2."""


def field_env_params(field: Any, scenario: str, env_params: Any, max_episode_steps: int | None,
                     **options: Any) -> FieldEnvParams:
    """`env_params` when it is a `FieldEnvParams` (then no field option may be set), else
    `make_field_env_params(field, scenario, env_params=..., **options)`; then gymnasium's
    `max_episode_steps` (which must agree with an episode length the options set)."""
    if isinstance(env_params, FieldEnvParams):
        given = sorted(k for k in options if k != "reward_form")
        if given or field is not None:
            raise ValueError(f"pass either a FieldEnvParams or the field options "
                             f"{['field', *given] if field is not None else given}, not both")
        params = env_params
    else:
        if env_params is not None and not isinstance(env_params, EnvParams):
            raise ValueError(f"env_params must be an EnvParams or FieldEnvParams, got "
                             f"{type(env_params).__name__}")
        params = make_field_env_params("rectangle" if field is None else field, scenario,
                                       env_params=env_params, **options)
    length_given = env_params is not None or any(k in options and options[k] is not None
                                                 for k in LENGTH_OPTIONS)
    return with_episode_steps(params, field_core.FIELD_CORE, max_episode_steps, length_given)


class HempHarvesterFieldEnv(HempHarvesterRowEnv):
    """Harvest a field with the trailed hemp harvesting aggregate: passes and headland turns
    (id `HempHarvesterField-v2`).

    Physics, action, actuator, scenarios and reward weights are the curved-row env's
    (`hemp_env.wrappers.row_env.HempHarvesterRowEnv`) on the field's route
    (`hemp_env.envs.field.core`): the planned passes and forward headland turns of
    `hemp_env.envs.field.planning`, the header lifted in the headland (no stalk draft), the speed
    slower there (`headland_speed_ratio`).

    ## Observation
    Box float32 (26,) ((27,) with `include_x1=True`): the curved-row env's 24 (row frame of the
    route, curvature preview), then the phase (0 pass: header down, 1 headland) and the
    distance (m along the route, up to 100) to the next phase change.

    ## Reward
    The curved-row reward on passes; in the headland the header term measures C1's offset from
    the turn path (the header is lifted).

    ## Episode
    Starts with C1 at the entry of a pass drawn per episode (or `start_pass`), straight on the
    route; `passes` passes and the turns between them (None: the whole field). Terminated by
    the corridor (C1's offset; on passes also the header error), jackknife, non-finite, or
    `boundary` (a body's outline leaving the field boundary); truncated at `max_steps`
    (default 1.5 times the longest episode at the headland speed) or when the header leaves
    the last pass.

    ## Info
    The curved-row env's, plus pass_index, phase, phase_distance, pass_area, pass_covered,
    pass_missed, pass_overlap, pass_headland_cut (m^2 of the current pass so far, measured on
    the ground against the plan and the neighbours' real edges: `hemp_env.envs.field.coverage`),
    pass_length (m),
    boundary_clearance (m), excursion_<body> (m outside the working area: tractor, harvester,
    header, hitch, trailer); the reset's info has start_pass.

    ## Arguments
    `gymnasium.make("hemp_env:HempHarvesterField-v2", field="rectangle", scenario="typical",
    passes=2, start_pass=None, headland_width=None, headland_speed_ratio=0.75, speed_ramp=5,
    lift_header=True, guidance="gnss", edge_noise=0.03, trailer_swap=True, render_mode=None,
    env_params=None, **options)`: `field` a shipped name
    (`rectangle`, `trapezoid`, `concave_edge`), a .geojson/.csv file, (K, 2) boundary vertices
    (m) or a `Field`; `guidance` what the header-error channel reads on passes ("gnss": the
    offset from the planned line; "edge": the edge sensor's distance from the header's left
    divider to the standing crop's edge, `edge_noise` m std); `trailer_swap` whether a trailer
    the next pass would overfill is exchanged for an empty one at a pass's end (it fills to
    5.7 t in any case); `options` as the straight env's;
    `env_params` an `EnvParams` or a whole `FieldEnvParams`.
    """

    def __init__(self, field: Any = None, scenario: str = "typical",
                 render_mode: str | None = None, *, passes: int | None = DEFAULT_PASSES,
                 start_pass: int | None = None, headland_width: float | None = None,
                 headland_speed_ratio: float = HEADLAND_SPEED_RATIO,
                 speed_ramp: float = SPEED_RAMP, lift_header: bool = True,
                 env_params: EnvParams | FieldEnvParams | None = None,
                 **options: Any) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"unknown render_mode {render_mode!r}; valid modes: "
                             f"{[None, *RENDER_MODES]}")
        check_names("option", options, FIELD_OPTIONS)
        field_options = {} if isinstance(env_params, FieldEnvParams) else dict(
            passes=passes, start_pass=start_pass, headland_width=headland_width,
            headland_speed_ratio=headland_speed_ratio, speed_ramp=speed_ramp,
            lift_header=lift_header)
        params = field_env_params(field, scenario, env_params, None, **field_options,
                                  **options)
        self._length_given = env_params is not None or any(k in options
                                                           for k in LENGTH_OPTIONS)
        self.row = None
        self.field = params.field.name if field is None else field
        self._bars: list[np.ndarray] = []
        self._down: list[bool] = []
        self._configure(params, scenario if env_params is None else "custom", render_mode,
                        field_core.FIELD_CORE)

    def _default_options(self) -> dict[str, Any]:
        return {"field": self.field}

    def _reset_info(self) -> dict[str, Any]:
        state = self._state_layout.host_unflatten(tuple(np.asarray(c) for c in
                                                        self._state_flat))
        physics = np.asarray(state.env.physics)
        self._episode_row = 0
        self._start_pass = int(state.start_pass)
        self._bars, self._down = [], []
        if self._renderer is not None:
            self._renderer.start(self._start_pass)
        return {"x1": float(physics[0]), "time": 0.0, "row_index": 0,
                "row_s": float(state.s_header), "tractor_xy": physics[:2].copy(),
                "start_pass": self._start_pass, "pass_index": self._start_pass}

    def _extend_info(self, info: dict[str, Any]) -> dict[str, Any]:
        info = _with_points(info)
        info["pass_index"] = int(info["pass_index"])
        return info

    def _record(self, info: dict[str, Any], speed: float) -> None:
        super()._record(info, speed)
        self._last.update(pass_index=info.get("pass_index", self.__dict__.get("_start_pass", 0)),
                          phase=info.get("phase", 1.0))

    def _make_renderer(self) -> FieldRenderer:
        params = self.params
        plan = field_plan(params)
        strips = [] if plan is None else [p.strip_polygon for p in plan.passes]
        route = params.rows.row(0)
        f = params.field
        s = np.asarray(route.s)
        start, end = np.asarray(f.header_start), np.asarray(f.header_end)
        headland = ~np.any((s[:, None] >= start[None]) & (s[:, None] < end[None]), axis=1)
        renderer = FieldRenderer(np.asarray(f.boundary), strips, np.asarray(route.xy), headland,
                                 params.env.aggregate, f.footprint)
        renderer.start(self.__dict__.get("_start_pass", 0))
        return renderer

    def _catch_up_geometry(self) -> dict[str, Any]:
        f = self.params.field
        start, end = np.asarray(f.header_start), np.asarray(f.header_end)
        half = 0.5 * float(np.asarray(self.params.env.aggregate.working_width))
        for flat in self._unrendered:
            state = self._state_layout.host_unflatten(tuple(np.asarray(c) for c in flat))
            env_state = state.env
            self._geo = geometry(self.params.env.aggregate, env_state.physics,
                                 env_state.steering_angle)
            beta2 = self._geo["beta"][1]
            normal = np.array([-np.sin(beta2), np.cos(beta2)])
            header = self._geo["header"]
            self._bars.append(np.stack([header + half * normal, header - half * normal]))
            s = float(state.s_header)
            self._down.append(bool(np.any((s >= start) & (s < end))))
            self._geo["q"] = np.asarray(env_state.physics[:6])
            self._trace.append(np.stack([self._geo["centres"][0], self._geo["axles"][4]]))
        self._unrendered = []
        return self._geo

    def _status_text(self, geo: dict[str, Any]) -> str:
        last = self._last
        phase = "headland" if last.get("phase", 1.0) > 0.5 else "pass"
        return (f"t {last.get('time', 0.0):5.1f} s  pass {int(last.get('pass_index', 0))} "
                f"{phase}  C1 {last.get('lateral_offset', 0.0):+.2f} m  header "
                f"{last.get('header_error', 0.0):+.3f} m  {last.get('speed', 0.0):.2f} m/s")

    def render(self) -> np.ndarray | None:
        """rgb_array: a (480, 480, 3) uint8 plan view of the field; human: a window."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode= to make")
            return None
        if self._state_flat is None:
            raise gym.error.ResetNeeded("call reset() before render()")
        if self._renderer is None:
            self._renderer = self._make_renderer()
        geo = self._catch_up_geometry()
        frame = self._renderer.draw(geo["q"], np.asarray(self._bars), np.asarray(self._down),
                                    np.asarray(self._trace), self._status_text(geo))
        if self.render_mode == "rgb_array":
            return frame
        if self._window is None:
            self._window = HumanWindow(self.metadata["render_fps"], self.kind.name)
        self._window.show(frame)
        return None


class HempHarvesterFieldVectorEnv(HempHarvesterVectorEnv):
    """N HempHarvesterField-v2 envs in one jitted call per step (same-step autoreset; as
    `HempHarvesterVectorEnv`, with the field env's observation and infos). Every env plays the
    one planned field; each episode draws its first pass."""

    def __init__(self, num_envs: int = 1, field: Any = None, scenario: str = "typical",
                 render_mode: str | None = None, *, max_episode_steps: int | None = None,
                 passes: int | None = DEFAULT_PASSES, start_pass: int | None = None,
                 headland_width: float | None = None,
                 headland_speed_ratio: float = HEADLAND_SPEED_RATIO,
                 speed_ramp: float = SPEED_RAMP, lift_header: bool = True,
                 env_params: EnvParams | FieldEnvParams | None = None,
                 **options: Any) -> None:
        check_names("option", options, (*FIELD_OPTIONS, "num_envs", "max_episode_steps"))
        field_options = {} if isinstance(env_params, FieldEnvParams) else dict(
            passes=passes, start_pass=start_pass, headland_width=headland_width,
            headland_speed_ratio=headland_speed_ratio, speed_ramp=speed_ramp,
            lift_header=lift_header)
        params = field_env_params(field, scenario, env_params, max_episode_steps,
                                  **field_options, **options)
        self._setup(params, num_envs, False, render_mode)
