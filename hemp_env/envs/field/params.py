"""`FieldEnvParams` of HempHarvesterField-v2: the curved-row params on a planned field's route.

    params = make_field_env_params("trapezoid", passes=2, scenario="typical")

A field (`hemp_env.envs.field.planning`: a shipped name, a .geojson/.csv file, (K, 2) boundary
vertices in metres or a `Field`) is planned once per field, machine and plan options in the process
(`plan_for`: planning takes seconds to half a minute) and kept on disk for the next process
(`field.plan_cache`). The route the env follows is the plan's C1 path shifted `header_offset`
to the right (`header_line`): on the passes that is the header line of the strip, so the
curved-row core (`curved.core`, which takes its row as the header's line and C1's as the row
shifted left by `header_offset`) follows the plan unchanged; on the turns C1's reference is the
planned turn path exactly (parallel curves).

Per pass the tables hold, as arc lengths on that route (m): where the header drops
(`header_start`, the header reaches the working area), where it lifts (`header_end`) and where
C1's entry to the pass starts (`entry_start`: `PlanOptions.entry_length` before the header
drops, where an episode starting at that pass places C1). An episode is `passes` passes and
the turns between them from a start pass drawn by the reset key (or `start_pass`), or the
whole field (`passes=None`).

Header and speed per phase (`phase_aggregate`): with `lift_header` the stalk draft (stalk_p0,
stalk_p1) and the trailer's filling are zero while the header is outside the pass's work span;
the drive's no-load speed is scaled by `headland_speed_ratio` in the headland, ramped linearly
over `speed_ramp` m after the header lifts and before it drops.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
from pathlib import Path
from typing import Any

import jax
import numpy as np

from hemp_env._pytree import pytree_dataclass
from hemp_env.envs.common.env_params import EnvParams, make_env_params
from hemp_env.envs.curved import geometry
from hemp_env.envs.curved.params import PREVIEW_DISTANCES, PROJECTION_WINDOW, RowEnvParams
from hemp_env.envs.field.coverage import StationTables, station_tables
from hemp_env.envs.field.outlines import Footprint, polygon_edges
from hemp_env.envs.field.plan_cache import load_plan, store_plan
from hemp_env.envs.field.planning import (
    Field,
    FieldPlan,
    PlanOptions,
    field_from_points,
    plan_field,
)
from hemp_env.envs.field.planning.boundary import RANDOM_PREFIX, SHIPPED_FIELDS, read_field
from hemp_env.envs.field.planning.plan import header_lag
from hemp_env.physics.params import AggregateParams

HEADLAND_SPEED_RATIO = 0.75
"""Headland speed over working speed (estimate: operators slow down for headland turns; the
drive's no-load speed is scaled by it)."""
SPEED_RAMP = 5.0
"""Distance (m of the header's travel) over which the speed target ramps between the pass and
the headland value, after the header lifts and before it drops (estimate)."""
EPISODE_MARGIN = 1.5
"""Default episode length: this many times the longest episode's route at the headland speed."""
DEFAULT_PASSES = 2
"""Passes per episode unless given: two passes and the turn between them."""


GUIDANCE_MODES = ("gnss", "edge")
"""What the header-error channel reads on passes: the GNSS's offset from the planned line, or
the edge sensor's distance from the header's left divider to the standing crop's edge."""
EDGE_SENSOR_NOISE = 0.03
"""Standard deviation (m) of the edge sensor's reading (estimate: an ultrasonic or lidar crop
edge sensor on an irregular stalk edge)."""
TRAILER_MASSES = tuple(float(bound[3]) for bound in AggregateParams.ranges()["m"])
"""(empty, full) mass (kg) of the trailer: m4's range, the 2PTS-4's 1.7 t empty and 5.7 t with
its 4 t payload. The trailer fills to the full mass and no further; with `trailer_swap` a
trailer the next pass would overfill is exchanged for an empty one at the pass's end."""


@pytree_dataclass(meta=("footprint", "lift_header", "headland_speed_ratio", "speed_ramp",
                        "passes", "start_pass", "name", "guidance", "edge_noise", "trailer_swap",
                        "trailer_masses"))
class FieldTables:
    """The planned field inside jit (shared by every env): boundary (M, 2) and working_area
    (W, 2) polygons (m, counter-clockwise) and their edge tables boundary_edges (M, 7),
    working_edges (W, 7) (`field.outlines.polygon_edges`); header_start, header_end,
    entry_start (P,) route arc lengths per pass (module docstring); footprint
    (`outlines.Footprint`, the bodies' outlines); lift_header (bool: the header is lifted in
    the headland); headland_speed_ratio (-); speed_ramp (m); passes (passes per episode,
    0 = the whole field); start_pass (the first pass of every episode, -1 = drawn per
    episode); name (the field's label); stations (`coverage.StationTables`: the strip frame
    the cut ground is kept in); guidance (`GUIDANCE_MODES`: what the header-error channel
    reads on passes); edge_noise (m, the edge sensor's noise std); trailer_swap (bool: a
    trailer the next pass would overfill is exchanged at the pass's end); trailer_masses
    ((empty, full) kg, `TRAILER_MASSES`). All static but the arrays."""

    boundary: Any
    working_area: Any
    header_start: Any
    header_end: Any
    entry_start: Any
    boundary_edges: Any = None
    working_edges: Any = None
    footprint: Footprint = Footprint()
    lift_header: bool = True
    headland_speed_ratio: float = HEADLAND_SPEED_RATIO
    speed_ramp: float = SPEED_RAMP
    passes: int = DEFAULT_PASSES
    start_pass: int = -1
    name: str = "field"
    stations: StationTables | None = None
    guidance: str = "gnss"
    edge_noise: float = EDGE_SENSOR_NOISE
    trailer_swap: bool = True
    trailer_masses: tuple[float, float] = TRAILER_MASSES

    @property
    def pass_count(self) -> int:
        return int(np.shape(self.header_start)[0])


@pytree_dataclass(meta=("preview", "window", "source", "dropped_fixes"))
class FieldEnvParams(RowEnvParams):
    """`RowEnvParams` (env, rows: the one route, preview, window, source) plus field: the
    `FieldTables`. A `RowEnvParams`, so the curved-row controllers and recorders take it."""

    field: FieldTables | None = None

    def route_params(self) -> RowEnvParams:
        """The curved-row params of the route alone (the field tables left out): what a
        curved-row controller or agent sees of the field task."""
        import dataclasses

        return RowEnvParams(**{f.name: getattr(self, f.name)
                               for f in dataclasses.fields(RowEnvParams)})


def field_params_axes(params: FieldEnvParams, batched: bool) -> FieldEnvParams | None:
    """vmap `in_axes` prefix: per-env `env` (batched) or all shared; route and field shared."""
    if not batched:
        return None
    return params.replace(env=0, rows=None, field=None)


# ---------------------------------------------------------------------------- planning cache
_PLANS: dict[tuple, FieldPlan] = {}


def _digest(*items: Any) -> str:
    h = hashlib.sha1()
    for item in items:
        for leaf in jax.tree_util.tree_leaves(item):
            h.update(np.ascontiguousarray(np.asarray(leaf, np.float64)).tobytes())
        h.update(repr(type(item)).encode())
    return h.hexdigest()


def as_field(field: Any) -> Field:
    """The `Field` of a shipped name, `random:SEED` (`boundary.random_field`), a
    .geojson/.json/.csv file, (K, 2) vertices (m) or a `Field`; `ValueError` naming the
    valid shipped names for an unknown name."""
    if isinstance(field, Field):
        return field
    if isinstance(field, (str, Path)):
        text = str(field)
        if text.startswith(RANDOM_PREFIX):
            return read_field(text)
        if text in SHIPPED_FIELDS or Path(text).suffix.lower() in (".geojson", ".json", ".csv"):
            if text not in SHIPPED_FIELDS and not Path(text).is_file():
                raise ValueError(f"field file {text!r} does not exist")
            return read_field(text)
        from hemp_env._names import suggestion

        raise ValueError(f"unknown field {text!r}{suggestion(text, list(SHIPPED_FIELDS))}; "
                         f"valid: {list(SHIPPED_FIELDS)}, {RANDOM_PREFIX}SEED, a .geojson/.csv "
                         f"file or (K, 2) boundary vertices in metres")
    try:
        points = np.asarray(field, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"field must be a name, a file, (K, 2) vertices or a Field, got "
                         f"{type(field).__name__}") from err
    return field_from_points(points)


def plan_for(field: Field, env: EnvParams, options: PlanOptions) -> FieldPlan:
    """`plan_field(field, env.aggregate, options)`, computed once per field, machine and
    options: kept in this process and on disk (`field.plan_cache`)."""
    key = (field.name, _digest(field.boundary), _digest(env.aggregate), repr(options))
    if key not in _PLANS:
        plan = load_plan(key)
        if plan is None:
            plan = plan_field(field, env.aggregate, options)
            store_plan(key, plan)
        _PLANS[key] = plan
    return _PLANS[key]


# ---------------------------------------------------------------------------- the route
def header_line(path: geometry.Row, header_offset: float, spacing: float
                ) -> tuple[geometry.Row, np.ndarray]:
    """The route: C1's `path` shifted `header_offset` m to the right, resampled every
    `spacing` m (curvature kappa / (1 + h kappa) of the shifted curve), and the route's arc
    length at each of the path's samples (K,)."""
    xy = np.asarray(path.xy, np.float64)
    heading = np.asarray(path.heading, np.float64)
    kappa = np.asarray(path.curvature, np.float64)
    shifted = xy + header_offset * np.stack([np.sin(heading), -np.cos(heading)], axis=1)
    stretch = 1.0 + header_offset * kappa
    if np.any(stretch <= 0.05):
        raise ValueError("the path turns tighter than the header offset: its offset folds over")
    step = np.linalg.norm(np.diff(shifted, axis=0), axis=1)
    s_of = np.concatenate([[0.0], np.cumsum(step)])
    s = spacing * np.arange(int(math.floor(s_of[-1] / spacing + 1e-9)) + 1)
    out = geometry.Row(s, np.stack([np.interp(s, s_of, shifted[:, i]) for i in range(2)], 1),
                      np.interp(s, s_of, heading), np.interp(s, s_of, kappa / stretch))
    return out, s_of


def pass_tables(plan: FieldPlan, s_of: np.ndarray, lag: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(header_start, header_end, entry_start) (P,) on the route (module docstring): a pass
    segment's ends are where C1 is when the header enters and leaves the work (the header
    `lag` m behind C1 on the straight)."""
    path_s = np.asarray(plan.path.s)
    starts, ends, entries = [], [], []
    for seg in plan.segments:
        where = float(np.interp(seg.start, path_s, s_of)), float(np.interp(seg.end, path_s,
                                                                            s_of))
        if seg.kind == "pass":
            starts.append(where[0] - lag)
            ends.append(where[1] - lag)
        elif seg.kind == "entry":
            entries.append(where[0])
    return np.array(starts), np.array(ends), np.array(entries)


def make_field_env_params(field: Any = "rectangle", scenario: str = "typical", *,
                          passes: int | None = DEFAULT_PASSES, start_pass: int | None = None,
                          headland_width: float | None = None,
                          headland_speed_ratio: float = HEADLAND_SPEED_RATIO,
                          speed_ramp: float = SPEED_RAMP, lift_header: bool = True,
                          footprint: Footprint | None = None, guidance: str = "gnss",
                          edge_noise: float = EDGE_SENSOR_NOISE, trailer_swap: bool = True,
                          env_params: EnvParams | None = None,
                          preview: tuple[float, ...] = PREVIEW_DISTANCES,
                          auto_length: bool | None = None, **options: Any) -> FieldEnvParams:
    """Validated `FieldEnvParams` (module docstring): `env_params` or `make_env_params(scenario,
    **options)`; the field planned with `headland_width` (m, None: the plan's default) for the
    env's aggregate, steering rate limit and jackknife angle. Without an episode length among
    the options the episode lasts `EPISODE_MARGIN` times the longest episode's route at the
    headland speed (`auto_length`: True sets it also for given `env_params`, False never).
    `trailer_swap`: a full trailer is exchanged at a pass's end (`TRAILER_MASSES`). `ValueError`
    (one line) for a bad field or option."""
    env = make_env_params(scenario, **options) if env_params is None else env_params
    f = as_field(field)
    total_passes = None
    if passes is not None and (isinstance(passes, bool) or int(passes) != passes or passes < 1):
        raise ValueError(f"passes must be a positive integer or None (the whole field), got "
                         f"{passes!r}")
    if not 0.0 < float(headland_speed_ratio) <= 1.5:
        raise ValueError(f"headland_speed_ratio must be in (0, 1.5], got {headland_speed_ratio}")
    if not float(speed_ramp) >= 0.0:
        raise ValueError(f"speed_ramp must be >= 0 m, got {speed_ramp}")
    if guidance not in GUIDANCE_MODES:
        raise ValueError(f"guidance must be one of {list(GUIDANCE_MODES)}, got {guidance!r}")
    if not float(edge_noise) >= 0.0:
        raise ValueError(f"edge_noise must be >= 0 m, got {edge_noise}")
    if not isinstance(trailer_swap, (bool, np.bool_)):
        raise ValueError(f"trailer_swap must be True or False, got {trailer_swap!r}")
    if headland_width is not None and not float(headland_width) > 0:
        raise ValueError(f"headland_width must be > 0 m, got {headland_width}")
    p = env.aggregate
    plan_options = PlanOptions(
        headland_width=None if headland_width is None else float(headland_width),
        steering_rate_limit=float(np.max(np.asarray(env.steering_rate_limit))),
        jackknife_angle=float(np.min(np.asarray(env.jackknife_angle))),
        footprint=Footprint() if footprint is None else footprint)
    plan = plan_for(f, env, plan_options)
    total_passes = len(plan.passes)
    if passes is not None and passes > total_passes:
        raise ValueError(f"passes = {passes} is more than the {total_passes} passes of field "
                         f"{f.name!r}")
    count = total_passes if passes is None else int(passes)
    if start_pass is not None and not (0 <= int(start_pass) <= total_passes - count):
        raise ValueError(f"start_pass must be in [0, {total_passes - count}] for {count} passes "
                         f"of the {total_passes} of field {f.name!r}, got {start_pass}")
    h = float(np.asarray(p.header_offset))
    route, s_of = header_line(plan.path, h, geometry.SPACING)
    geometry.check_followable(route, p)
    start, end, entry = pass_tables(plan, s_of, header_lag(p))
    max_step = 2.0 * float(np.max(np.asarray(env.initial_speed))) * float(env.ctrl_dt)
    stations = station_tables(plan.passes, plan.working_area, start,
                              float(np.asarray(p.working_width)), max_step=max(max_step, 0.5))
    tables = FieldTables(
        np.asarray(f.boundary), np.asarray(plan.working_area), start, end, entry,
        polygon_edges(f.boundary), polygon_edges(plan.working_area), plan_options.footprint,
        bool(lift_header), float(headland_speed_ratio),
        float(speed_ramp), 0 if passes is None else count,
        -1 if start_pass is None and passes is not None else int(start_pass or 0), f.name,
        stations, guidance, float(edge_noise), bool(trailer_swap))
    length_given = env_params is not None or any(k in options for k in (
        "episode_duration", "max_steps"))
    if auto_length if auto_length is not None else not length_given:
        firsts = range(total_passes - count + 1)
        longest = max(end[i + count - 1] - entry[i] for i in firsts)
        speed = float(np.asarray(env.initial_speed)) * min(1.0, float(headland_speed_ratio))
        env = env.replace(max_steps=int(math.ceil(EPISODE_MARGIN * longest / speed
                                                  / env.ctrl_dt)))
    preview = tuple(float(d) for d in preview)
    reach = PROJECTION_WINDOW * geometry.SPACING / env.ctrl_dt
    if float(np.max(np.asarray(env.initial_speed))) > 0.5 * reach:
        raise ValueError(f"initial speed above half of the {reach:.1f} m/s the route "
                         f"projection follows")
    source = (str(field),) if isinstance(field, (str, Path)) else ()
    return FieldEnvParams(env=env, rows=geometry.row_set([route]), preview=preview,
                          source=source, field=jax.tree_util.tree_map(
                              lambda x: jax.numpy.asarray(x, jax.numpy.result_type(float)),
                              tables))


def field_plan(params: FieldEnvParams) -> FieldPlan | None:
    """The cached plan these params were made from (None if it is not in this process)."""
    for (name, _, _, _), plan in _PLANS.items():
        if name == params.field.name and np.allclose(plan.field.boundary,
                                                     np.asarray(params.field.boundary)):
            return plan
    return None


def with_field(params: FieldEnvParams, **changes: Any) -> FieldEnvParams:
    """`params` with fields of its `FieldTables` changed (e.g. `start_pass=0`)."""
    return params.replace(field=dataclasses.replace(params.field, **changes))
