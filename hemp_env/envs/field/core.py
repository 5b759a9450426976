"""Pure functional core of HempHarvesterField-v2: passes and headland turns of a planned field.

    obs, state = reset(key, params)                 # params: FieldEnvParams
    obs, state, reward, terminated, truncated, info = step(key, state, action, params)

The field's route (`field.params`: the plan's C1 path shifted to the header's line) is one long
row of the curved-row core, whose stages this core reuses (`curved.core.measure`, its observation,
`core.advance`, `core.next_state`); what the field adds is the phase of the header's position
on the route:

- pass (header down) while the header's arc length lies in a pass's work span
  [`header_start`, `header_end`], headland (header lifted) elsewhere;
- header and speed per phase (`phase_aggregate`): the stalk draft and the trailer's filling are
  off in the headland (`lift_header`), the drive's no-load speed scaled to the headland speed;
- the trailer (`trailer_load`): it fills to its full mass and no further, and at a pass's end a
  trailer the next pass would overfill is exchanged for an empty one (`trailer_swap`);
- observation: the curved-row observation (row frame, curvature preview) + the phase flag
  (0 pass, 1 headland) + the distance (m, along the route) to the next phase change;
- reward (`hemp_env.envs.common.rewards.step_reward`): the task reward's path error is the header's
  on passes, counted with `double_cut_weight` left of the pass line, and C1's offset from the
  turn path in the headland, weighted by `headland_weight`; the kernel reward's header term
  measures C1 on the turn path in the headland (same weight and scale);
- termination: the curved row's corridor on passes; in the headland the corridor on C1's
  offset only; jackknife, non-finite as before; `boundary` when any body's outline
  (`field.outlines`) leaves the field boundary;
- truncation: `max_steps`, or the header leaving the episode's last pass;
- the ground account (`coverage`: the header bar swept while it is down, per station of each
  strip, against the planned ground and the neighbours' real cuts), the distance of each body
  outside the working area (headland excursion) and the smallest clearance to the boundary in
  `info`.

An episode starts with C1 at the entry of its first pass (`entry_start`, straight motion along
the route, the scenario's perturbations as in the curved-row core); the first pass is drawn
from the reset key (`PASS_DRAW`) unless `FieldTables.start_pass` fixes it. The stalk density
and slope fields are functions of the distance along the route from that start (as they are
of the arc length on a curved row).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env._pytree import pytree_dataclass
from hemp_env.envs.common.batching import CoreFunctions
from hemp_env.envs.common.disturbances import episode_aggregate
from hemp_env.envs.common.jitted import jitted
from hemp_env.envs.common.rewards import step_reward
from hemp_env.envs.curved import core as row_core
from hemp_env.envs.field import coverage
from hemp_env.envs.field.outlines import BODIES, outline_points, signed_distance
from hemp_env.envs.field.params import FieldEnvParams, field_params_axes
from hemp_env.envs.straight import core
from hemp_env.physics.kinematics import header_point, joint_angles
from hemp_env.physics.params import AggregateParams

PASS_DRAW = 0x70617373
"""`fold_in` tag of the reset key that draws the episode's first pass."""
BOUNDARY_CAUSE = core.TERMINATION_CAUSES.index("boundary")
"""`info["termination"]` code of a body leaving the field boundary."""
DISTANCE_BOUND = 100.0
"""Bound (m) of the observed distance to the next phase change."""
FIELD_INFO_KEYS = (*row_core.ROW_INFO_KEYS, "pass_index", "phase", "phase_distance",
                   "pass_area", "pass_covered", "pass_missed", "pass_overlap",
                   "pass_headland_cut", "pass_length",
                   "boundary_clearance", *(f"excursion_{b}" for b in BODIES))
"""Scalar step info of the field env: the curved row's, then the pass index (the pass the
header is on or last left), phase (0 pass, 1 headland), distance to the next phase change (m),
the current pass's planned ground counted so far, covered, missed, double-cut and headland-cut
area (m^2, measured on the ground: `coverage`), its planned work length (m), the smallest
distance of any body to the boundary (m, + inside), and each body's distance outside the
working area (m, 0 inside)."""


@pytree_dataclass()
class FieldState(row_core.RowState):
    """`RowState` (env, row, s_header, s_tractor) plus start_pass, last_pass (int32: the
    episode's first and last pass), s_start (route arc length of C1's start, m: the origin of
    the field conditions), cuts (`coverage.Cuts`: the sections of the kept strips' stations
    their passes have cut), bar ((2, 2) m: the header bar's left and right ends, world)."""

    start_pass: jax.Array
    last_pass: jax.Array
    s_start: jax.Array
    cuts: coverage.Cuts
    bar: jax.Array


def phase_at(params: FieldEnvParams, s: jax.Array, first: jax.Array
             ) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(pass index (int32: the last pass whose work starts at or before s, `first` before
    that pass), header down (bool), distance (m) to the next phase change) at route arc
    length s."""
    f = params.field
    count = f.header_start.shape[0]
    index = jnp.clip(jnp.searchsorted(f.header_start, s, side="right") - 1, first, count - 1)
    down = (s >= f.header_start[index]) & (s < f.header_end[index])
    following = jnp.where(index + 1 < count, f.header_start[jnp.minimum(index + 1, count - 1)],
                          jnp.inf)
    nxt = jnp.where(s < f.header_start[index], f.header_start[index],
                    jnp.where(down, f.header_end[index], following))
    return index.astype(jnp.int32), down, nxt - s


def speed_ratio(params: FieldEnvParams, s: jax.Array) -> jax.Array:
    """Speed target over the pass speed at route arc length s of the header: 1 on passes,
    `headland_speed_ratio` in the headland, ramped linearly over `speed_ramp` m after the
    header lifts and before it drops."""
    f = params.field
    r = f.headland_speed_ratio
    if r == 1.0:
        return jnp.ones_like(s)
    to_start = f.header_start - s       # > 0 before each pass
    from_end = s - f.header_end         # > 0 after each pass
    inside = (to_start <= 0) & (from_end < 0)
    distance = jnp.min(jnp.where(inside, 0.0, jnp.where(to_start > 0, to_start,
                                                        jnp.where(from_end >= 0, from_end,
                                                                  jnp.inf))))
    w = jnp.clip(distance / max(f.speed_ramp, 1e-9), 0.0, 1.0)
    return 1.0 + (r - 1.0) * w


def phase_aggregate(params: FieldEnvParams, down: jax.Array, ratio: jax.Array
                    ) -> AggregateParams:
    """The aggregate of a step: stalk draft off where the header is lifted (`lift_header`),
    the drive's no-load speed times `ratio`."""
    p = params.env.aggregate
    changes: dict[str, Any] = {}
    if params.field.lift_header:
        cut = down.astype(jnp.asarray(p.stalk_p0).dtype)
        changes.update(stalk_p0=p.stalk_p0 * cut, stalk_p1=p.stalk_p1 * cut)
    if params.field.headland_speed_ratio != 1.0:
        changes["drive_no_load_speed"] = p.drive_no_load_speed * ratio
    return dataclasses.replace(p, **changes) if changes else p


def trailer_load(params: FieldEnvParams, state: core.EnvState, load: jax.Array,
                 lifted: jax.Array, index: jax.Array) -> jax.Array:
    """The trailer's load (kg over the episode's drawn m4) after a step that filled it to
    `load` from `state.trailer_load`: held at the full trailer's mass (`FieldTables.
    trailer_masses`; a trailer drawn heavier keeps its mass), and where the header `lifted` at
    the end of pass `index` and the next pass's length at the mean stalk density would
    overfill it, the trailer exchanged for an empty one (`trailer_swap`)."""
    f, d = params.field, params.env.disturbance
    drawn = episode_aggregate(params.env.aggregate, d, state.field, jnp.zeros(())).m[3]
    empty, full = f.trailer_masses
    mass = jnp.minimum(drawn + load, jnp.maximum(full, drawn + state.trailer_load))
    if not f.trailer_swap:
        return mass - drawn
    count = f.header_start.shape[0]
    following = jnp.minimum(index + 1, count - 1)
    expected = d.trailer_fill * (f.header_end[following] - f.header_start[following])
    swap = lifted & (index + 1 < count) & (mass + expected > full)
    return jnp.where(swap, empty, mass) - drawn


def bar_of(params: FieldEnvParams, q: jax.Array) -> jax.Array:
    """World (2, 2) of the header bar's left and right ends in configuration q (6,)."""
    p = params.env.aggregate
    return coverage.bar_ends(p.working_width, header_point(p, q), q[3])


def strip_orders(params: FieldEnvParams) -> jax.Array:
    """(J,) the work order of each strip's pass (a strip without a pass: never cut)."""
    order = params.field.stations.strip_pass
    return jnp.where(order < 0, 1.0e9, order)


def cut_status(params: FieldEnvParams, index: jax.Array, s_header: jax.Array,
               u_header: jax.Array, strips: jax.Array) -> jax.Array:
    """(n, K) bool for the strips (n,): the strip's station holds its real cut (its pass came
    before pass `index`, or is pass `index` and the header, at route arc length s_header and
    strip coordinate u_header, has passed the station)."""
    f = params.field
    st = f.stations
    u = st.u0 + st.spacing * jnp.arange(st.plan_lo.shape[1], dtype=st.plan_lo.dtype)
    passed = (st.pass_sign[index] * (u - u_header) <= 0.0) | (s_header >= f.header_end[index])
    order = strip_orders(params)[strips]
    return (order < index)[:, None] | ((order == index)[:, None] & passed[None, :])


def account(params: FieldEnvParams, cuts: coverage.Cuts, index: jax.Array,
            s_header: jax.Array, u_header: jax.Array, j: jax.Array, first: jax.Array,
            per_station: bool = False) -> tuple[jax.Array, ...]:
    """(planned, covered, missed, double cut, headland cut) m^2 of strip j
    (`coverage.strip_account`; `per_station`: (K,) each, `coverage.station_account`) with the
    header on pass `index` at s_header, u_header (`cut_status`), over its stations counted in
    the episode from pass `first` (none for a strip cut before it)."""
    order = strip_orders(params)
    strips = order.shape[0]
    jl, jr = jnp.maximum(j - 1, 0), jnp.minimum(j + 1, strips - 1)
    three = jnp.stack([j - 1, j, j + 1]).astype(jnp.int32)
    real = cut_status(params, index, s_header, u_header, jnp.stack([jl, j, jr]))
    counted = real[1] & (order[j] >= first)
    earlier = jnp.stack([order[jl] < order[j], order[jr] < order[j]])
    lo, hi = coverage.cut_rows(cuts, three)
    of = coverage.station_account if per_station else coverage.strip_account
    return of(params.field.stations, j, lo, hi, counted, real[::2],
              jnp.broadcast_to(earlier[:, None], real[::2].shape))


def header_coordinates(params: FieldEnvParams, index: jax.Array, s_header: jax.Array,
                       points: jax.Array) -> jax.Array:
    """`coverage.strip_coordinates` of world points (n, 2) near pass `index`."""
    return coverage.strip_coordinates(params.field.stations, index, params.rows, s_header,
                                      points)


def edge_error(params: FieldEnvParams, cuts: coverage.Cuts, index: jax.Array,
               u_header: jax.Array, header_error: jax.Array) -> jax.Array:
    """The header's error (m, + left) from the line B/2 right of the standing crop's edge: the
    real cut edge of the strip on the pass's left (the side cut before it) at the header's
    station; the planned strip edge where that strip has no real cut there (the headland
    beside the first strips, a gap). Equal to `header_error` where the edge is as planned."""
    st = params.field.stations
    width = params.env.aggregate.working_width
    strips, count = st.plan_lo.shape
    j = st.pass_strip[index].astype(jnp.int32)
    sign = st.pass_sign[index]
    n = j - sign.astype(jnp.int32)
    nc = jnp.clip(n, 0, strips - 1)
    lo, hi = coverage.cut_rows(cuts, n[None])
    row = jnp.where(sign > 0, hi[0], lo[0])
    k_float = (u_header - st.u0) / st.spacing
    k = jnp.clip(jnp.floor(k_float).astype(jnp.int32), 0, count - 2)
    w = jnp.clip(k_float - k, 0.0, 1.0)
    a, b = row[k], row[k + 1]
    valid = ((n >= 0) & (n < strips) & (strip_orders(params)[nc] < index)
             & (jnp.abs(a) < 0.5 * coverage.EMPTY) & (jnp.abs(b) < 0.5 * coverage.EMPTY))
    v_edge = jnp.where(valid, (1 - w) * a + w * b, st.strip_v[j] - sign * 0.5 * width)
    return header_error + 0.5 * width - sign * (st.strip_v[j] - v_edge)


def body_measures(params: FieldEnvParams, q: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(smallest signed distance of any body's outline to the boundary (m, + inside),
    each body's distance outside the working area (5,) m, 0 inside)."""
    f = params.field
    points = outline_points(params.env.aggregate, q, f.footprint)
    flat = points.reshape(-1, 2)
    clearance = jnp.min(signed_distance(f.boundary_edges, flat))
    outside = -signed_distance(f.working_edges, flat).reshape(points.shape[:2])
    return clearance, jnp.maximum(jnp.max(outside, axis=1), 0.0)


def header_lag_of(p: AggregateParams) -> jax.Array:
    """Distance (m) along the axes from C1 back to the header in straight motion."""
    return p.l[0] - p.a[0] + p.header_behind


def _extras(params: FieldEnvParams, s_header: jax.Array, first: jax.Array
            ) -> tuple[jax.Array, ...]:
    index, down, distance = phase_at(params, s_header, first)
    flag = jnp.where(down, 0.0, 1.0)
    return index, down, distance, flag


def _observation(base: jax.Array, flag: jax.Array, distance: jax.Array) -> jax.Array:
    extra = jnp.stack([flag, jnp.clip(distance, 0.0, DISTANCE_BOUND)]).astype(jnp.float32)
    return jnp.concatenate([base, extra])


def reset_env(key: jax.Array, params: FieldEnvParams) -> tuple[jax.Array, FieldState]:
    env, f = params.env, params.field
    count = f.header_start.shape[0]
    span = count if f.passes == 0 else f.passes
    if f.start_pass >= 0:
        first = jnp.asarray(f.start_pass, jnp.int32)
    else:
        first = jax.random.randint(jax.random.fold_in(key, PASS_DRAW), (), 0,
                                   count - span + 1, jnp.int32)
    last = first + span - 1
    state, noise = core.reset_state(key, env)
    q, qd = state.physics[:6], state.physics[6:12]
    rows = params.rows
    s0 = f.entry_start[first]
    spacing = rows.s[1] - rows.s[0]
    k = jnp.clip(jnp.floor(s0 / spacing).astype(jnp.int32), 0, rows.s.shape[0] - 2)
    w = s0 / spacing - k
    start = (1 - w) * rows.xy[0, k] + w * rows.xy[0, k + 1]
    theta = (1 - w) * rows.heading[0, k] + w * rows.heading[0, k + 1]
    c, s = jnp.cos(theta), jnp.sin(theta)
    lateral = q[1] + env.aggregate.header_offset
    position = start + lateral * jnp.stack([-s, c])
    q = jnp.concatenate([position, q[2:] + theta])
    # the start's speed is the speed profile's there (the header lag behind C1 on the entry)
    ratio = speed_ratio(params, s0 - header_lag_of(env.aggregate))
    velocity = ratio * jnp.stack([c * qd[0] - s * qd[1], s * qd[0] + c * qd[1]])
    physics = state.physics.at[:6].set(q).at[6:8].set(velocity)
    state = state.replace(physics=physics)
    s_header = s0 + (header_point(env.aggregate, q) - start) @ jnp.stack([c, s])
    row = jnp.zeros((), jnp.int32)
    track = row_core.measure(params, row, q, physics[6:12], s_header, s0)
    obs, fix, integral = row_core._observe(key, params, noise, row, track, q, physics[6:12],
                                           state.steering_angle, state.last_command, None)
    state = state.replace(gnss=fix, header_integral=integral)
    _, _, distance, flag = _extras(params, track["s_header"], first)
    st = f.stations
    kept = coverage.episode_strips(st, first, None if f.passes == 0 else span)
    before = strip_orders(params)[jnp.clip(kept, 0, None)] < first
    lo, hi = coverage.previous_pass_cuts(jax.random.fold_in(key, coverage.PREVIOUS_DRAW), st,
                                         kept, before)
    return _observation(obs, flag, distance), FieldState(
        state, row, track["s_header"], track["s_tractor"], first, last, s0,
        coverage.Cuts(kept, lo, hi), bar_of(params, q))


def step_env(key: jax.Array, state: FieldState, action: jax.Array, params: FieldEnvParams
             ) -> tuple[jax.Array, FieldState, jax.Array, jax.Array, jax.Array, dict[str, Any]]:
    env, f = params.env, params.field
    _, down_before, _ = phase_at(params, state.s_header, state.start_pass)
    aggregate = phase_aggregate(params, down_before, speed_ratio(params, state.s_header))
    step_params = (env if aggregate is env.aggregate
                   else dataclasses.replace(env, aggregate=aggregate))
    step = core.advance(key, state.env, action, step_params, state.s_header - state.s_start,
                        state.s_tractor - state.s_start)
    q, qd = step.physics[:6], step.physics[6:12]
    track = row_core.measure(params, state.row, q, qd, state.s_header, state.s_tractor)
    index, down, distance, flag = _extras(params, track["s_header"], state.start_pass)
    start, end = f.header_start[index], f.header_end[index]
    cut = jnp.maximum(jnp.minimum(track["s_header"], end) - jnp.maximum(state.s_header, start),
                      0.0)
    if not f.lift_header:
        cut_fill = jnp.maximum(track["s_header"] - state.s_header, 0.0)
    else:
        cut_fill = cut
    new_env = core.next_state(state.env, step, env, cut_fill)
    new_env = new_env.replace(trailer_load=trailer_load(
        params, state.env, new_env.trailer_load, down_before & ~down, index))
    # the bar's sweep over pass `index`'s work span (the step clipped to its ends): measured,
    # not differentiated (an analytic gradient sees the edge error's dependence on the header
    # error only)
    st = f.stations
    bar = bar_of(params, jax.lax.stop_gradient(q))
    s_old, s_new = jax.lax.stop_gradient((state.s_header, track["s_header"]))
    old_uv = header_coordinates(params, index, s_old, state.bar)
    new_uv = header_coordinates(params, index, s_new, bar)
    travel = s_new - s_old
    safe = jnp.where(travel > 0.0, travel, 1.0)
    f0 = jnp.clip((start - s_old) / safe, 0.0, 1.0)
    f1 = jnp.clip((end - s_old) / safe, 0.0, 1.0)
    strip = st.pass_strip[index].astype(jnp.int32)
    row, _ = coverage.row_of(state.cuts, strip[None])
    cut_lo, cut_hi = coverage.sweep(st, state.cuts.lo, state.cuts.hi, row[0],
                                    old_uv + f0 * (new_uv - old_uv),
                                    old_uv + f1 * (new_uv - old_uv),
                                    (travel > 0.0) & (f1 > f0))
    cuts = coverage.Cuts(state.cuts.strip, cut_lo, cut_hi)
    u_header = jnp.mean(new_uv[:, 0])
    # what the header-error channel, the reward and the corridor see on passes
    header_error, lateral = track["header_error"], track["lateral_offset"]
    reading = None
    if f.guidance == "edge":
        edge = edge_error(params, cuts, index, u_header, header_error)
        header_error = jnp.where(down, edge, header_error)
        reading = (down, edge + f.edge_noise * step.sensor_noise[9])
    # termination and reward (core.outcome with the phase's errors, and the boundary)
    joints = joint_angles(q)
    exceeded = jnp.abs(joints) > env.jackknife_angle
    jackknife = exceeded[0] | exceeded[1] | exceeded[2]
    corridor = (jnp.abs(lateral) > env.corridor_half_width) | (
        down & (jnp.abs(header_error) > env.corridor_half_width))
    clearance, excursion = body_measures(params, q)
    boundary = clearance < 0.0
    non_finite = ~step.finite
    terminated = non_finite | jackknife | boundary | corridor
    cause = jnp.where(non_finite, 3, jnp.where(jackknife, 2, jnp.where(
        boundary, BOUNDARY_CAUSE, jnp.where(corridor, 1, 0))))
    reward, terms = step_reward(env.reward, header_error, lateral, track["heading_error"],
                                joints, qd[2:6] - track["yaw_rate"],
                                new_env.last_command - state.env.last_command,
                                core.steering_rate_over(env, state.env, new_env),
                                env.jackknife_angle, env.corridor_half_width, terminated,
                                headland=~down)
    ended = track["s_header"] >= f.header_end[state.last_pass]
    truncated = ((new_env.step_count >= env.max_steps) | ended) & ~terminated
    result = core.Outcome(terminated, cause, truncated, reward, terms)
    # the ground account of the current pass (`coverage`)
    area, covered, missed, overlap, recut = account(params, cuts, index, s_new, u_header,
                                                    strip, state.start_pass)
    obs, fix, integral = row_core._observe(key, params, step.sensor_noise, state.row, track,
                                           q, qd, step.steering_angle, step.command,
                                           state.env.gnss, state.env.header_integral,
                                           header_reading=reading)
    new_env = new_env.replace(gnss=fix, header_integral=integral)
    info = core.step_info(env, state.env, new_env, step, result, q[0], header_error, lateral)
    info.update(heading_error=track["heading_error"], row_s=track["s_header"],
                row_curvature=track["row_curvature"], header_x=track["header"][0],
                header_y=track["header"][1], tractor_x=q[0], tractor_y=q[1],
                row_index=state.row, pass_index=index, phase=flag, phase_distance=distance,
                pass_area=area, pass_covered=covered, pass_missed=missed,
                pass_overlap=overlap, pass_headland_cut=recut, pass_length=end - start,
                boundary_clearance=clearance,
                **{f"excursion_{b}": excursion[i] for i, b in enumerate(BODIES)})
    new_state = FieldState(new_env, state.row, track["s_header"], track["s_tractor"],
                           state.start_pass, state.last_pass, state.s_start, cuts, bar)
    return _observation(obs, flag, distance), new_state, reward, terminated, truncated, info


def field_record(params: FieldEnvParams, state: FieldState) -> dict[str, jax.Array]:
    """What the evaluation records of a field state (true values): pass_index, phase (0 pass,
    1 headland); the ground account (m^2, `coverage`) of the current pass (pass_area: its
    planned ground counted so far, covered, missed, overlap: double cut, headland_cut);
    clearance (m, + inside the boundary) and excursion (5,) m of each body outside the working
    area. The episode's account is `episode_account` of its last state."""
    index, down, _ = phase_at(params, state.s_header, state.start_pass)
    clearance, excursion = body_measures(params, state.env.physics[:6])
    u_header = jnp.mean(header_coordinates(params, index, state.s_header, state.bar)[:, 0])
    strip = params.field.stations.pass_strip[index].astype(jnp.int32)
    area, covered, missed, overlap, recut = account(params, state.cuts, index, state.s_header,
                                                    u_header, strip, state.start_pass)
    return {"pass_index": index, "phase": jnp.where(down, 0.0, 1.0), "pass_area": area,
            "covered": covered, "missed": missed, "overlap": overlap, "headland_cut": recut,
            "clearance": clearance, "excursion": excursion}


@jax.jit
def episode_account(params: FieldEnvParams, state: FieldState) -> jax.Array:
    """(5,) the ground account (m^2: planned, covered, missed, double cut, headland cut) of
    the passes an episode has worked by `state` (one env's), each against its neighbours'
    real cuts where they have been cut: at the episode's end, for a whole-field run, the
    field's."""
    index, _, _ = phase_at(params, state.s_header, state.start_pass)
    u_header = jnp.mean(header_coordinates(params, index, state.s_header, state.bar)[:, 0])
    kept = state.cuts.strip
    per_strip = jax.vmap(lambda j: jnp.stack(account(params, state.cuts, index, state.s_header,
                                                     u_header, jnp.maximum(j, 0),
                                                     state.start_pass)))
    return jnp.sum(jnp.where((kept >= 0)[:, None], per_strip(kept), 0.0), axis=0)


@jax.jit
def station_accounts(params: FieldEnvParams, state: FieldState) -> jax.Array:
    """(J, K, 5) the ground account of every strip's stations in `state` (one env's: planned,
    covered, missed, double cut, headland cut m^2 per station, `account`): the coverage map
    of an episode's end."""
    index, _, _ = phase_at(params, state.s_header, state.start_pass)
    u_header = jnp.mean(header_coordinates(params, index, state.s_header, state.bar)[:, 0])
    strips = jnp.arange(params.field.stations.plan_lo.shape[0])
    return jax.vmap(lambda j: jnp.stack(account(params, state.cuts, index, state.s_header,
                                                u_header, j, state.start_pass,
                                                per_station=True), axis=-1))(strips)


def observation_size(params: FieldEnvParams) -> int:
    """Length of the field observation: the curved row's + phase flag + phase distance."""
    return row_core.observation_size(params) + 2


reset, step, autoreset_step, batched_reset = jitted(reset_env, step_env, field_params_axes)
"""The jitted `reset_env`, `step_env` and batched forms (`hemp_env.envs.common.jitted`)."""


def observation_bounds(params: FieldEnvParams) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) float32: the curved row's, then the phase flag's [0, 1] and the phase
    distance's [0, DISTANCE_BOUND]."""
    low, high = row_core.observation_bounds(params)
    return (np.concatenate([low, np.zeros(2, np.float32)]),
            np.concatenate([high, np.array([1.0, DISTANCE_BOUND], np.float32)]))


# the per-env / shared split of the curved row's params (FieldEnvParams is a RowEnvParams), its
# state and measures (FieldState is a RowState; the route is the row), and the field's records
FIELD_CORE = CoreFunctions("HempHarvesterField-v2", reset_env, step_env, autoreset_step,
                           batched_reset, FIELD_INFO_KEYS, observation_bounds,
                           row_core._per_env, row_core._shared, row_core._assemble,
                           field_params_axes, row_core.env_state_of, row_core.measure_state,
                           field_record)
"""HempHarvesterField-v2's functions for the front ends."""
