"""The whole field: headland, passes, turns and the path the tractor's C1 follows, checked for
the whole aggregate.

`plan_field(field, p, options)`:

1. working area = the boundary moved `headland_width` inwards (`polygon.inset`; the headland is
   the band between, cut ground the turns run on: opened beforehand, as the first laps round
   the field are, or a grass margin);
2. the passes of `passes.make_passes` from the first pass (an AB line or a recorded curve;
   default: along the working area's longest edge, the area on its right, its strip's left edge
   on that edge);
3. between consecutive passes a forward CC turn (`turns.turns_between`) from where the header
   leaves the working area (C1 `header_lag` m further on: C1 -> hitch -> header along the axes)
   to `entry_length` m before the header reaches the next pass's working edge, so that the
   aggregate runs straight onto the pass; of the turns found, shortest first, the first whose
   swept path (`chain`) keeps every body `footprint.clearance` inside the boundary and every
   joint within the jackknife angle;
4. the whole path sampled by arc length as a curved-row `Row` of C1, with the segment and phase
   (pass: header down; headland: lifted) of every sample, and the check of the whole aggregate
   along it (`check_path`).

`headland_needed` is the depth the aggregate needs past the working edge to turn between passes
perpendicular to a straight headland (the tightest, omega turn between the last two adjacent
strips, and the corner turn between far-apart ones): a headland narrower than that is refused
before planning.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import numpy as np

from hemp_env.envs.common.env_params import (
    DEFAULT_JACKKNIFE_ANGLE,
    DEFAULT_STEERING_RATE_LIMIT,
    WORKING_SPEED,
)
from hemp_env.envs.curved import geometry
from hemp_env.envs.field.outlines import BODIES, Footprint, outlines
from hemp_env.envs.field.planning import chain, polygon
from hemp_env.envs.field.planning.boundary import Field
from hemp_env.envs.field.planning.curves import Clothoid, Pose, end_pose, sample_pieces, transition
from hemp_env.envs.field.planning.passes import Pass, first_line, make_passes
from hemp_env.envs.field.planning.turns import Turn, TurnLimits, turns_between
from hemp_env.physics.params import AggregateParams

PASS, HEADLAND = 0, 1
"""Phases of a path sample: on a pass (header down) or in the headland (header lifted)."""
SETTLE_LENGTHS = 3.0
"""Harvester axle lengths of straight travel before the header reaches the working edge
(default entry length): the harvester's heading error decays as exp(-s / harvester_axle) once
the tractor runs straight, to 5 % after three."""


@dataclasses.dataclass(frozen=True)
class PlanOptions:
    """headland_width (m; None: `headland_needed` rounded up to whole working widths, the
    headland worked as laps of the header); first_pass: AB line (2, 2) or recorded curve
    (K, 2) m, the first header line (None: along the working area's longest edge);
    entry_length (m, None:
    header_lag + SETTLE_LENGTHS harvester axles); turn_speed (m/s); steering_rate_limit (rad/s);
    steering_margin (fraction of steering range and rate the turns use); jackknife_angle (rad);
    footprint (body outlines and the clearance kept from the boundary); spacing (m) of the
    path's samples."""

    headland_width: float | None = None
    first_pass: Any = None
    entry_length: float | None = None
    turn_speed: float = WORKING_SPEED
    steering_rate_limit: float = DEFAULT_STEERING_RATE_LIMIT
    steering_margin: float = 0.8
    jackknife_angle: float = DEFAULT_JACKKNIFE_ANGLE
    footprint: Footprint = Footprint()
    spacing: float = geometry.SPACING


class Segment(NamedTuple):
    """A stretch of the path: kind ("entry", "pass", "turn"), index (the pass's order; a
    turn's index i joins pass i to i + 1; an entry leads onto pass index), start and end arc
    length on the path (m), family of a turn ("" otherwise)."""

    kind: str
    index: int
    start: float
    end: float
    family: str = ""


class Check(NamedTuple):
    """The whole aggregate along a path: clearance (m) of each body in `BODIES` from the
    boundary (its smallest signed distance, + inside) and where (x, y); headland_used (m): the
    largest distance any body reaches outside the working area; max_joint (rad); max_steering
    (rad) and max_steering_rate (rad/s) the kinematic chain asks for; max_curvature (1/m) and
    max_curvature_rate (1/m^2) of the path."""

    clearance: dict[str, float]
    where: dict[str, tuple[float, float]]
    headland_used: float
    max_joint: float
    max_steering: float
    max_steering_rate: float
    max_curvature: float
    max_curvature_rate: float


@dataclasses.dataclass(frozen=True)
class FieldPlan:
    """A planned field: field, working_area (M, 2), options, limits (`TurnLimits`), passes,
    turns (turn i between pass i and i + 1), path (a curved-row `Row` of C1, every `spacing` m),
    segment (K,) int index into `segments`, phase (K,) PASS / HEADLAND, segments, q (K, 6) the
    kinematic chain along the path, check (`Check`)."""

    field: Field
    working_area: np.ndarray
    options: PlanOptions
    limits: TurnLimits
    passes: list[Pass]
    turns: list[Turn]
    path: geometry.Row
    segment: np.ndarray
    phase: np.ndarray
    segments: list[Segment]
    q: np.ndarray
    check: Check


class _Stretch(NamedTuple):
    """A planned stretch: kind, index, family, and either a row with (start, end) arc lengths
    on it or clothoid pieces from a start pose."""

    kind: str
    index: int
    family: str
    row: geometry.Row | None
    span: tuple[float, float]
    start: Pose | None
    pieces: list[Clothoid]

    @property
    def length(self) -> float:
        if self.row is not None:
            return self.span[1] - self.span[0]
        return float(sum(p.length for p in self.pieces))

    def sample(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """xy (n, 2), heading (n,), curvature (n,) at `u` (n,) m from the stretch's start."""
        if self.row is None:
            return sample_pieces(self.start, self.pieces, u)
        s = self.span[0] + np.asarray(u)
        row_s = np.asarray(self.row.s)
        xy = np.stack([np.interp(s, row_s, np.asarray(self.row.xy)[:, i]) for i in range(2)],
                      axis=1)
        return (xy, np.interp(s, row_s, np.asarray(self.row.heading)),
                np.interp(s, row_s, np.asarray(self.row.curvature)))

    def end(self) -> Pose:
        xy, heading, kappa = self.sample(np.array([self.length]))
        return Pose(float(xy[0, 0]), float(xy[0, 1]), float(heading[0]), float(kappa[0]))


def header_lag(p: AggregateParams) -> float:
    """Distance (m) along the axes from C1 back to the header in straight motion."""
    return float(np.asarray(p.l)[0] - np.asarray(p.a)[0] + np.asarray(p.header_behind))


def default_entry_length(p: AggregateParams) -> float:
    """`header_lag` + SETTLE_LENGTHS harvester axle lengths (m)."""
    return header_lag(p) + SETTLE_LENGTHS * float(np.asarray(p.harvester_axle))


def _arc_length_at(line: geometry.Row, point: np.ndarray) -> float:
    """Arc length (m) of the foot of `point` on `line` (nearest sample, refined)."""
    xy = np.asarray(line.xy)
    k = int(np.argmin(np.sum((xy - point) ** 2, axis=1)))
    k = min(max(k, 0), len(xy) - 2)
    seg = xy[k + 1] - xy[k]
    t = float(np.clip((point - xy[k]) @ seg / (seg @ seg), -1.0, 2.0))
    return float(np.asarray(line.s)[k]) + t * float(np.linalg.norm(seg))


def _work_span(pass_: Pass, header_offset: float, lag: float) -> tuple[float, float]:
    """Arc lengths on the tractor line where C1 is when the header enters / leaves the work."""
    out = []
    for s in pass_.work:
        heading = float(np.interp(s, np.asarray(pass_.header.s),
                                  np.asarray(pass_.header.heading)))
        point = np.array([np.interp(s, np.asarray(pass_.header.s),
                                    np.asarray(pass_.header.xy)[:, i]) for i in range(2)])
        point = point + header_offset * np.array([-math.sin(heading), math.cos(heading)])
        out.append(_arc_length_at(pass_.tractor, point) + lag)
    return out[0], out[1]


def _sample_stretches(stretches: list[_Stretch], spacing: float, uniform: bool = True
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """xy (K, 2), heading (K,), curvature (K,) and stretch index (K,) every `spacing` m along
    the stretches (uniform: one arc-length grid over all; else each from its own start)."""
    xy, heading, kappa, which = [], [], [], []
    begin = 0.0
    for k, stretch in enumerate(stretches):
        length = stretch.length
        if uniform:
            first = math.ceil(begin / spacing - 1e-9)
            last = math.floor((begin + length) / spacing - 1e-9)
            if k == len(stretches) - 1:
                last = math.floor((begin + length) / spacing + 1e-9)
            u = spacing * np.arange(first, last + 1) - begin
        else:
            u = np.append(np.arange(0.0, length, spacing), length)
        u = u[(u >= -1e-9) & (u <= length + 1e-9)]
        a, b, c = stretch.sample(np.clip(u, 0.0, length))
        xy.append(a)
        heading.append(b)
        kappa.append(c)
        which.append(np.full(len(u), k))
        begin += length
    return (np.concatenate(xy), np.unwrap(np.concatenate(heading)), np.concatenate(kappa),
            np.concatenate(which))


def _lead_in_start(entry: Pose, pieces: list[Clothoid]) -> Pose:
    """The pose from which clothoid `pieces` end at `entry` (integrated backwards)."""
    back = [Clothoid(c.length, -c.kappa1, -c.kappa0) for c in reversed(pieces)]
    reverse = end_pose(Pose(entry.x, entry.y, entry.heading + math.pi, -entry.curvature), back)
    return Pose(reverse.x, reverse.y, reverse.heading - math.pi, -reverse.curvature)


def _window_check(p: AggregateParams, options: PlanOptions, boundary: np.ndarray,
                  stretches: list[_Stretch], state: list[list[float]], heading: float
                  ) -> tuple[float, str, tuple[float, float], float]:
    """(smallest clearance from the boundary of any body (m), which body, where, largest
    |joint angle| (rad)) along `stretches` from chain `state`."""
    xy, _, _, _ = _sample_stretches(stretches, options.spacing, uniform=False)
    q, _ = chain.follow(p, xy, heading, state)
    points = outlines(p, q, options.footprint)
    distance = polygon.signed_distance(boundary, points.reshape(-1, 2)).reshape(
        points.shape[:3])
    k, body, corner = np.unravel_index(int(np.argmin(distance)), distance.shape)
    where = tuple(float(v) for v in points[k, body, corner])
    joints = np.abs(q[:, 2:5] - q[:, 3:6])
    return float(distance[k, body, corner]), BODIES[body], where, float(np.max(joints))


def headland_needed(p: AggregateParams, options: PlanOptions = PlanOptions()
                    ) -> tuple[float, str]:
    """(headland width (m) the aggregate needs to turn between passes perpendicular to a
    straight headland edge, what decides it): the depth past the working edge its bodies reach
    in the shortest turn between the two adjacent strips of the last turn and between strips
    far apart (a corner turn), plus the footprint's clearance."""
    limits = TurnLimits.of(p, options.steering_rate_limit, options.turn_speed,
                           options.steering_margin, options.jackknife_angle)
    lag = header_lag(p)
    entry = default_entry_length(p) if options.entry_length is None else options.entry_length
    w, h = float(np.asarray(p.working_width)), float(np.asarray(p.header_offset))
    worst, what = 0.0, ""
    for gap, name in ((w + 2 * h, "the omega turn between adjacent strips"),
                      (8.0 * limits.radius, "a corner turn between far-apart strips")):
        out = Pose(0.0, lag, math.pi / 2)
        into = Pose(gap, entry - lag, -math.pi / 2)
        turn = turns_between(out, into, limits)[0]
        stretches = [
            _Stretch("pass", 0, "", None, (0, 0), Pose(0.0, lag - 30.0, math.pi / 2),
                     [Clothoid(30.0, 0.0, 0.0)]),
            _Stretch("turn", 0, turn.family, None, (0, 0), out, turn.pieces),
            _Stretch("pass", 1, "", None, (0, 0), into, [Clothoid(entry + 20.0, 0.0, 0.0)]),
        ]
        xy, _, _, _ = _sample_stretches(stretches, options.spacing, uniform=False)
        q, _ = chain.follow(p, xy, math.pi / 2)
        depth = float(np.max(outlines(p, q, options.footprint)[..., 1]))
        if depth > worst:
            worst, what = depth, f"{name} ({turn.family}) reaches {depth:.1f} m past the edge"
    return worst + options.footprint.clearance, what


def longest_edge_line(working_area: np.ndarray, working_width: float) -> np.ndarray:
    """The default first pass: the AB line along the working area's longest edge, run so the
    area lies on its right, half a working width inside it (the strip's left edge on it)."""
    nxt = np.roll(working_area, -1, axis=0)
    k = int(np.argmax(np.linalg.norm(nxt - working_area, axis=1)))
    a, b = nxt[k], working_area[k]   # reversed: the counter-clockwise interior is on the right
    t = (b - a) / np.linalg.norm(b - a)
    right = np.array([t[1], -t[0]])
    return np.stack([a, b]) + 0.5 * working_width * right


def plan_field(field: Field, p: AggregateParams | None = None,
               options: PlanOptions = PlanOptions()) -> FieldPlan:
    """Plan `field` for aggregate `p` (default machine): module docstring. `ValueError` (one
    line) for a headland too narrow to turn in, a field too small for one pass, a split land,
    or a turn no forward path can make inside the boundary."""
    p = AggregateParams.default() if p is None else p
    w = float(np.asarray(p.working_width))
    h = float(np.asarray(p.header_offset))
    limits = TurnLimits.of(p, options.steering_rate_limit, options.turn_speed,
                           options.steering_margin, options.jackknife_angle)
    needed, what = headland_needed(p, options)
    if options.headland_width is None:
        options = dataclasses.replace(options, headland_width=w * math.ceil(needed / w))
    if options.headland_width < needed:
        raise ValueError(f"headland {options.headland_width:.1f} m is narrower than the "
                         f"aggregate needs to turn in: {needed:.1f} m ({what}, + "
                         f"{options.footprint.clearance:.1f} m clearance)")
    working = polygon.inset(field.boundary, options.headland_width,
                            f"field boundary of {field.name!r}")
    reference = (longest_edge_line(working, w) if options.first_pass is None
                 else options.first_pass)
    reach = float(np.max(np.linalg.norm(field.boundary[:, None] - field.boundary[None],
                                        axis=-1))) + 20.0
    first = first_line(reference, reach, options.spacing)
    passes = make_passes(working, first, w, h, options.spacing)
    for pass_ in passes:
        kappa = np.abs(np.asarray(pass_.tractor.curvature))
        if np.max(kappa) > limits.kappa_max:
            k = int(np.argmax(kappa))
            raise ValueError(f"pass {pass_.order}'s tractor line turns with radius "
                             f"{1 / kappa[k]:.2f} m at its arc length "
                             f"{float(np.asarray(pass_.tractor.s)[k]):.1f} m, tighter than the "
                             f"turns' {limits.radius:.2f} m")
    lag = header_lag(p)
    entry = default_entry_length(p) if options.entry_length is None else options.entry_length
    spans = [_work_span(pass_, h, lag) for pass_ in passes]
    stretches = [
        _Stretch("entry", 0, "", passes[0].tractor, (spans[0][0] - entry, spans[0][0]), None, []),
        _Stretch("pass", 0, "", passes[0].tractor, spans[0], None, []),
    ]
    heading0 = stretches[0].sample(np.array([0.0]))[1][0]
    _, state = chain.follow(p, _sample_stretches(stretches, options.spacing, False)[0],
                            heading0)
    turns: list[Turn] = []
    for i in range(len(passes) - 1):
        exit_pose = stretches[-1].end()
        nxt = _Stretch("entry", i + 1, "", passes[i + 1].tractor,
                       (spans[i + 1][0] - entry, spans[i + 1][0]), None, [])
        into = nxt.sample(np.array([0.0]))
        entry_pose = Pose(float(into[0][0, 0]), float(into[0][0, 1]), float(into[1][0]),
                          float(into[2][0]))
        lead_out = transition(exit_pose.curvature, 0.0, limits.sigma_max)
        lead_in = transition(0.0, entry_pose.curvature, limits.sigma_max)
        turn_start = end_pose(exit_pose, lead_out)
        turn_end = _lead_in_start(entry_pose, lead_in)
        following = _Stretch("pass", i + 1, "", passes[i + 1].tractor,
                             (spans[i + 1][0], min(spans[i + 1][1], spans[i + 1][0] + 25.0)),
                             None, [])
        best = None
        for turn in turns_between(Pose(*turn_start[:3]), Pose(*turn_end[:3]), limits):
            candidate = _Stretch("turn", i, turn.family, None, (0, 0), exit_pose,
                                 lead_out + turn.pieces + lead_in)
            clearance, body, where, joint = _window_check(
                p, options, field.boundary, [candidate, nxt, following], state,
                exit_pose.heading)
            if clearance >= options.footprint.clearance and joint <= options.jackknife_angle:
                best = (turn, candidate)
                break
            if best is None or clearance > best[0]:
                best = (clearance, body, where, joint)
        if best is None or not isinstance(best[0], Turn):
            clearance, body, where, joint = best if best else (math.nan, "", (0, 0), 0.0)
            raise ValueError(f"no forward turn from pass {i} to pass {i + 1} keeps the aggregate "
                             f"{options.footprint.clearance:.1f} m inside the boundary within "
                             f"the jackknife angle (best: the {body} {clearance:.2f} m from the "
                             f"boundary at ({where[0]:.1f}, {where[1]:.1f}), joints up to "
                             f"{math.degrees(joint):.0f} deg): widen the headland "
                             f"({options.headland_width:.1f} m)")
        turn, candidate = best
        turns.append(turn)
        accepted = [candidate, nxt, _Stretch("pass", i + 1, "", passes[i + 1].tractor,
                                             spans[i + 1], None, [])]
        _, state = chain.follow(p, _sample_stretches(accepted, options.spacing, False)[0][1:],
                                exit_pose.heading, state)
        stretches.extend(accepted)
    xy, heading, kappa, which = _sample_stretches(stretches, options.spacing)
    s = options.spacing * np.arange(len(xy))
    path = geometry.Row(s, xy, heading, kappa)
    segments, begin = [], 0.0
    for stretch in stretches:
        segments.append(Segment(stretch.kind, stretch.index, begin, begin + stretch.length,
                                stretch.family))
        begin += stretch.length
    phase = np.where(np.array([stretches[k].kind == "pass" for k in which]), PASS, HEADLAND)
    q, _ = chain.follow(p, xy, float(heading[0]))
    check = check_path(p, q, path, field.boundary, working, limits, options.footprint)
    return FieldPlan(field, working, options, limits, passes, turns, path, which, phase,
                     segments, q, check)


def check_path(p: AggregateParams, q: np.ndarray, path: geometry.Row, boundary: np.ndarray,
               working_area: np.ndarray, limits: TurnLimits,
               footprint: Footprint | None = None) -> Check:
    """The `Check` of the kinematic chain q (K, 6) along `path` (its samples)."""
    points = outlines(p, q, Footprint() if footprint is None else footprint)
    flat = points.reshape(-1, 2)
    distance = polygon.signed_distance(boundary, flat).reshape(points.shape[:3])
    clearance, where = {}, {}
    for b, name in enumerate(BODIES):
        k, corner = np.unravel_index(int(np.argmin(distance[:, b])), distance[:, b].shape)
        clearance[name] = float(distance[k, b, corner])
        where[name] = (float(points[k, b, corner, 0]), float(points[k, b, corner, 1]))
    outside = -polygon.signed_distance(working_area, flat)
    spacing = float(np.asarray(path.s)[1] - np.asarray(path.s)[0])
    alpha, rate = chain.steering_demand(q, spacing, limits.speed, limits.wheelbase)
    kappa = np.asarray(path.curvature)
    return Check(clearance, where, float(max(np.max(outside), 0.0)),
                 float(np.max(np.abs(q[:, 2:5] - q[:, 3:6]))), float(np.max(np.abs(alpha))),
                 float(np.max(np.abs(rate))), float(np.max(np.abs(kappa))),
                 float(np.max(np.abs(np.diff(kappa)) / spacing)))


def require_inside(plan: FieldPlan) -> None:
    """`ValueError` naming the first body that comes closer to the boundary than the
    footprint's clearance (or leaves it), by how much and where."""
    margin = plan.options.footprint.clearance
    for name in BODIES:
        if plan.check.clearance[name] < margin:
            x, y = plan.check.where[name]
            amount = abs(plan.check.clearance[name])
            state = (f"leaves the boundary by {amount:.2f} m" if plan.check.clearance[name] < 0
                     else f"comes within {amount:.2f} m of the boundary")
            raise ValueError(f"the {name} {state} at ({x:.1f}, {y:.1f}) (clearance "
                             f"{margin:.2f} m required)")
