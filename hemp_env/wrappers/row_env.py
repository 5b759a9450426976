"""Gymnasium front ends of HempHarvesterCurved-v2 (curved crop rows) over
`hemp_env.envs.curved.core`.

    env = gymnasium.make("hemp_env:HempHarvesterCurved-v2", row="s_curve", scenario="typical")
    venv = gymnasium.make_vec("hemp_env:HempHarvesterCurved-v2", num_envs=16, row="random",
                              vectorization_mode="vector_entry_point")
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hemp_env._names import check_names
from hemp_env.envs.common.env_params import EnvParams
from hemp_env.envs.curved import core as row_core
from hemp_env.envs.curved.params import POOL_SIZE, RowEnvParams
from hemp_env.wrappers.gym_env import LENGTH_OPTIONS, OPTIONS, RENDER_MODES, HempHarvesterEnv
from hemp_env.wrappers.render import RowRenderer
from hemp_env.wrappers.vector import HempHarvesterVectorEnv, batched_env_params

ROW_OPTIONS = ("row", "row_seed", "pool_size", *OPTIONS)
"""The `gymnasium.make` options of HempHarvesterCurved-v2."""


def _with_points(info: dict[str, Any]) -> dict[str, Any]:
    """`header_xy` and `tractor_xy` (2,) arrays (world frame, m) from their scalars."""
    info["header_xy"] = np.array([info["header_x"], info["header_y"]])
    info["tractor_xy"] = np.array([info["tractor_x"], info["tractor_y"]])
    info["row_index"] = int(info["row_index"])
    return info


class HempHarvesterRowEnv(HempHarvesterEnv):
    """Steer the trailed hemp harvesting aggregate along a curved crop row (id
    `HempHarvesterCurved-v2`).

    Physics, action, actuator, scenarios and reward weights are the straight row's
    (`hemp_env.wrappers.gym_env.HempHarvesterEnv`); the task is taken in the row's frame
    (`hemp_env.envs.curved.core`): the header must pull the crop strip centred on the row.

    ## Observation
    Box float32 of shape (24,) ((25,) with `include_x1=True`): the straight row's 17 entries in
    the row frame (y1: lateral offset of C1 from its line, the row shifted left by
    `header_offset`; beta1..4: headings minus the row's tangent at C1's projection; y1_rate:
    velocity of C1 across the row; header_error: header centre from the row, + left; the joint
    angles, yaw rates, speed, steering angle and last command as on the straight row), [the
    header's arc length with `include_x1`], then the row's curvature (1/m, +-1) at 0, 2.5, 5,
    7.5, 10, 15 and 20 m ahead of the header's projection (`RowEnvParams.preview`). Sensor noise
    as on the straight row; the preview is the stored row (exact).

    ## Reward
    The straight row's terms with the errors to the curved row: header error, lateral offset
    and heading error to the row, and the yaw rates minus the row's yaw rate at C1 (speed times
    curvature).

    ## Starting state and episode end
    C1 at the row's start on its line, every body along the start tangent, perturbed as on the
    straight row. Terminated as there (corridor on the row-frame lateral offset and header
    error, jackknife, non-finite); truncated at `max_steps` or when the header passes the row's
    end.

    ## Info
    The straight row's entries (x1 is C1's world x) plus heading_error (rad), row_s (header's
    arc length, m), row_curvature (1/m there), header_xy and tractor_xy ((2,) world frame, m;
    also as header_x, ...), row_index (the episode's row in the set); the reset's info also has
    dropped_fixes (repeated consecutive fixes dropped from a row file or waypoints).

    ## Arguments
    `gymnasium.make("hemp_env:HempHarvesterCurved-v2", row="random", scenario="typical",
    render_mode=None, row_seed=0, pool_size=256, env_params=None, **options)`: `row` is a
    built-in name (`straight`, `arc`, `s_curve`, `clothoid` with `:RADIUS` in m, `random`), a
    shipped example row (`field_row_3`, `field_row_7`), a .csv/.geojson file, (K, 2) waypoints
    or a `Row` (`hemp_env.envs.curved.params`); `options` as the straight row's; `env_params` is
    an `EnvParams` or a whole `RowEnvParams`.
    """

    metadata: dict[str, Any] = {"render_modes": list(RENDER_MODES), "render_fps": 10}

    def __init__(self, row: Any = "random", scenario: str = "typical",
                 render_mode: str | None = None, *, row_seed: int = 0,
                 pool_size: int = POOL_SIZE, env_params: EnvParams | RowEnvParams | None = None,
                 **options: Any) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"unknown render_mode {render_mode!r}; valid modes: "
                             f"{[None, *RENDER_MODES]}")
        check_names("option", options, ROW_OPTIONS)
        params = batched_env_params(scenario, env_params, 1, False, None,
                                    row="random" if row is None else row, row_seed=row_seed,
                                    pool_size=pool_size, **options)
        label = scenario if env_params is None else "custom"
        self._length_given = env_params is not None or any(k in options
                                                           for k in LENGTH_OPTIONS)
        self.row = row
        self._configure(params, label, render_mode, row_core.CURVED_CORE)

    def _default_options(self) -> dict[str, Any]:
        return {"row": "random" if self.row is None else self.row}

    def _reset_info(self) -> dict[str, Any]:
        state = self._state_layout.host_unflatten(tuple(np.asarray(c) for c in
                                                        self._state_flat))
        physics = np.asarray(state.env.physics)
        self._episode_row = int(state.row)  # the renderer draws this row
        return {"x1": float(physics[0]), "time": 0.0, "row_index": self._episode_row,
                "row_s": float(state.s_header), "tractor_xy": physics[:2].copy(),
                "dropped_fixes": self.params.dropped_fixes}

    def _extend_info(self, info: dict[str, Any]) -> dict[str, Any]:
        return _with_points(info)

    def _record(self, info: dict[str, Any], speed: float) -> None:
        super()._record(info, speed)
        self._last["lateral_offset"] = info.get("lateral_offset", 0.0)

    def _make_renderer(self) -> RowRenderer:
        p = self.params.env.aggregate
        return RowRenderer(self.params.rows, float(p.header_offset), float(p.working_width))

    def _status_text(self, geo: dict[str, Any]) -> str:
        last = self._last
        return (f"t {last.get('time', 0.0):5.1f} s   offset {last.get('lateral_offset', 0.0):+.3f}"
                f" m   header {last.get('header_error', 0.0):+.3f} m   speed "
                f"{last.get('speed', 0.0):.2f} m/s   alpha {np.degrees(geo['alpha']):+.1f} deg")

    def render(self) -> np.ndarray | None:
        if self._renderer is None and self.render_mode is not None:
            self._renderer = self._make_renderer()
        if self._renderer is not None and self._state_flat is not None:
            self._renderer.select(self._episode_row)
        return super().render()


class HempHarvesterRowVectorEnv(HempHarvesterVectorEnv):
    """N HempHarvesterCurved-v2 envs in one jitted call per step (same-step autoreset; as
    `HempHarvesterVectorEnv`, with the curved row's observation and infos, plus header_xy and
    tractor_xy (N, 2) arrays). Every env draws its rows from the one shared row set."""

    def __init__(self, num_envs: int = 1, row: Any = "random", scenario: str = "typical",
                 render_mode: str | None = None, *, max_episode_steps: int | None = None,
                 row_seed: int = 0, pool_size: int = POOL_SIZE,
                 env_params: EnvParams | RowEnvParams | None = None,
                 params_batched: bool = False, **options: Any) -> None:
        check_names("option", options, (*ROW_OPTIONS, "num_envs", "max_episode_steps",
                                         "params_batched"))
        params = batched_env_params(scenario, env_params, num_envs, params_batched,
                                    max_episode_steps, row="random" if row is None else row,
                                    row_seed=row_seed,
                                    pool_size=pool_size, **options)
        self._setup(params, num_envs, params_batched, render_mode)
