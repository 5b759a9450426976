"""Field geometry (hemp_env.envs.field.planning): pass offsets against a hand computation, turn
curvature bounds and continuity, the kinematic chain against the model's kinematics and the steady
turn, the boundary check of the whole aggregate, the bad fields refused, GeoJSON round trip."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from hemp_env.envs.field.outlines import BODIES, outlines
from hemp_env.envs.field.planning import (
    PlanOptions,
    field_from_points,
    plan_field,
    read_field,
    require_inside,
    write_geojson,
)
from hemp_env.envs.field.planning.chain import follow, steady_joints
from hemp_env.envs.field.planning.curves import Pose, end_pose
from hemp_env.envs.field.planning.plan import check_path, headland_needed
from hemp_env.envs.field.planning.polygon import inset, signed_area
from hemp_env.envs.field.planning.turns import TurnLimits, _turn_ends, cc_turn, turns_between
from hemp_env.physics.kinematics import axle_points, header_point, joints
from hemp_env.physics.params import AggregateParams

P = AggregateParams.default()
HEADLAND = 27.0


@pytest.fixture(scope="module")
def plan():
    """A 60 m x 100 m rectangle with a 27 m headland: a working area 6 m x 46 m, four passes."""
    field = field_from_points([(0, 0), (60, 0), (60, 100), (0, 100)], "rectangle")
    return plan_field(field, P, PlanOptions(headland_width=HEADLAND))


def test_pass_offsets_match_a_hand_computation(plan):
    """Working area x in [27, 33]. The first pass runs south along its longest (east) edge, the
    area on its right, its strip's left edge on the edge: header line x = 33 - B/2 = 32.05;
    strips every B = 1.9 m to the west until x = 27 is covered: 32.05, 30.15, 28.25, 26.35 (the
    last strip's right edge at 25.4 m, its left at 27.3 m). Worked clockwise round the land:
    strips 0, 3, 1, 2, southwards, northwards, ...; the tractor's line 1 m left of the header
    line (east when going south, west going north); each pass works the 46 m between the
    headland edges."""
    strips = [(p.strip, p.direction) for p in plan.passes]
    assert strips == [(0, 1), (3, -1), (1, 1), (2, -1)]
    expected_header_x = {0: 32.05, 1: 30.15, 2: 28.25, 3: 26.35}
    for p in plan.passes:
        header_x = np.asarray(p.header.xy)[:, 0]
        tractor_x = np.asarray(p.tractor.xy)[:, 0]
        np.testing.assert_allclose(header_x, expected_header_x[p.strip], atol=1e-9)
        south = np.cos(np.asarray(p.header.heading)[0] + math.pi / 2) > 0.99
        assert south == (p.direction == 1)
        np.testing.assert_allclose(tractor_x, expected_header_x[p.strip] + (1.0 if south
                                                                              else -1.0),
                                   atol=1e-9)
        assert p.length == pytest.approx(100 - 2 * HEADLAND, abs=1e-6)
    by_strip = {p.strip: p for p in plan.passes}
    for j in range(1, 4):  # strip j's left cut edge is strip j - 1's right edge
        left_j = by_strip[j].strip_polygon[:, 0]
        right_prev = by_strip[j - 1].strip_polygon[:, 0]
        east_edge_j = left_j.max()
        west_edge_prev = right_prev.min()
        assert east_edge_j == pytest.approx(west_edge_prev, abs=1e-9)
        assert np.ptp(by_strip[j].strip_polygon[:, 0]) == pytest.approx(1.9, abs=1e-9)


def test_turn_curvature_is_bounded_and_continuous(plan):
    """|kappa| <= kappa_max and |dkappa/ds| <= sigma_max = 0.8 alpha_dot_max / (L v) on the
    whole path (no jump anywhere: passes and turns join with zero curvature), and the kinematic
    chain following it asks for less steering and steering rate than the actuator has."""
    limits = plan.limits
    assert limits.sigma_max == pytest.approx(0.8 * math.radians(25.0) / (2.37 * 1.54),
                                             rel=1e-6)
    kappa = np.asarray(plan.path.curvature)
    spacing = float(plan.path.s[1] - plan.path.s[0])
    assert np.max(np.abs(kappa)) <= limits.kappa_max * (1 + 1e-9)
    assert np.max(np.abs(np.diff(kappa))) / spacing <= limits.sigma_max * (1 + 1e-6)
    assert np.max(np.abs(kappa)) > 0.99 * limits.kappa_max        # the turns use the limit
    assert plan.check.max_steering < P.max_steering_angle
    assert plan.check.max_steering_rate < math.radians(25.0)
    assert plan.check.max_joint < math.radians(40.0)
    step = np.linalg.norm(np.diff(np.asarray(plan.path.xy), axis=0), axis=1)
    np.testing.assert_allclose(step, spacing, rtol=1e-3)          # one arc-length grid
    assert {p for p in plan.phase} == {0, 1}


def test_cc_turns_reach_their_goal():
    """The closed-form end of a CC turn equals the integrated one, and every turn found
    between two poses ends on the goal pose."""
    limits = TurnLimits.of(P, math.radians(25.0), 1.54)
    for delta in (0.1, 0.9, 2.5, 5.9):
        for sign in (1, -1):
            end = end_pose(Pose(0.0, 0.0, 0.0), cc_turn(sign, delta, limits))
            dx, dy, _ = _turn_ends(sign, np.array([delta]), limits)
            assert (end.x, end.y, end.heading) == pytest.approx((dx[0], dy[0], sign * delta),
                                                                abs=1e-9)
    goal = Pose(3.0, -6.0, math.pi)
    found = turns_between(Pose(0.0, 0.0, 0.0), goal, limits)
    assert {t.family for t in found} >= {"LRL", "RSR"}
    for t in found:
        end = end_pose(Pose(0.0, 0.0, 0.0), t.pieces)
        assert (end.x, end.y) == pytest.approx((goal.x, goal.y), abs=1e-6)
        assert math.cos(end.heading - goal.heading) == pytest.approx(1.0, abs=1e-9)


def test_chain_places_the_bodies_as_the_model_and_settles_to_the_steady_turn():
    """The outlines sit on the model's points (`kinematics`): the header's and the hitch
    mechanism's rectangles are centred on the header point and the hitch axle, the
    harvester's starts at the tractor hitch O2; C1 driven round a circle of 12 m, the
    tractrix chain settles to `steady_joints`' angles."""
    rng = np.random.default_rng(0)
    q = np.column_stack([rng.normal(size=(5, 2)) * 10, rng.normal(size=(5, 4)) * 0.3])
    points = outlines(P, q)
    header = points[:, BODIES.index("header")].mean(axis=1)
    np.testing.assert_allclose(header, np.asarray(header_point(P, q.T)).T, atol=1e-9)
    hitch = points[:, BODIES.index("hitch")].mean(axis=1)
    np.testing.assert_allclose(hitch, np.moveaxis(np.asarray(axle_points(P, q.T)), -1, 0)[:, 3],
                               atol=1e-9)
    harvester_front = points[:, BODIES.index("harvester"), 1]  # its front edge's midpoint
    np.testing.assert_allclose(harvester_front,
                               np.moveaxis(np.asarray(joints(P, q.T)), -1, 0)[:, 0], atol=1e-9)
    radius = 12.0
    angle = np.arange(0.0, 3 * 2 * np.pi * radius, 0.05) / radius
    xy = radius * np.column_stack([np.sin(angle), 1 - np.cos(angle)])
    path_q, _ = follow(P, xy, 0.0)
    beta = path_q[-1, 2:6]
    np.testing.assert_allclose(np.abs(beta[:-1] - beta[1:]), steady_joints(P, radius)[0],
                               atol=2e-3)


def test_boundary_check_passes_and_fails_with_the_body_and_place(plan):
    """Every body stays the clearance inside the boundary on the plan; checked against the
    working area instead (the headland taken away), the tractor is reported leaving it, by how
    much and where."""
    require_inside(plan)
    assert min(plan.check.clearance.values()) >= plan.options.footprint.clearance
    assert 0 < plan.check.headland_used < HEADLAND
    tight = dataclasses.replace(plan, check=check_path(P, plan.q, plan.path, plan.working_area,
                                                       plan.working_area, plan.limits))
    with pytest.raises(ValueError, match=r"the tractor leaves the boundary by \d+\.\d\d m at "):
        require_inside(tight)


def test_a_headland_too_narrow_to_turn_in_is_refused():
    needed, what = headland_needed(P)
    assert "omega" in what
    field = field_from_points([(0, 0), (60, 0), (60, 100), (0, 100)])
    with pytest.raises(ValueError, match=rf"headland 20.0 m is narrower than the aggregate needs "
                                         rf"to turn in: {needed:.1f} m"):
        plan_field(field, P, PlanOptions(headland_width=20.0))


@pytest.mark.parametrize("points, message", [
    ([(0, 0), (10, 10), (10, 0), (0, 10)], r"self-intersecting: edge 0 \(0.00, 0.00\)-\(10.00, "
                                           r"10.00\) crosses edge 2 .* at \(5.00, 5.00\)"),
    ([(0, 0), (10, 0), (np.nan, 5)], r"vertex 2 is not finite"),
    ([(0, 0), (10, 0), (10, 0.0001)], r"at least 3 distinct vertices"),
    ([(0, 0), (10, 0), (20, 0)], r"zero area"),
])
def test_bad_fields_are_refused_with_one_line(points, message):
    with pytest.raises(ValueError, match=message) as err:
        field_from_points(points, "bad")
    assert "\n" not in str(err.value)


def test_a_field_too_small_for_the_headland_is_refused():
    field = field_from_points([(0, 0), (50, 0), (50, 50), (0, 50)], "small")
    with pytest.raises(ValueError, match=r"offset 26.60 m inwards collapses its edge 0 .*too "
                                         r"small or too narrow"):
        plan_field(field, P, PlanOptions(headland_width=26.6))


def test_winding_is_normalised_and_concave_corners_are_rounded():
    clockwise = [(0, 0), (0, 100), (55, 92), (110, 100), (110, 0)]   # bent-in north edge
    field = field_from_points(clockwise)
    assert signed_area(field.boundary) > 0
    assert {tuple(v) for v in field.boundary} == {tuple(map(float, v)) for v in clockwise}
    inner = inset(field.boundary, 10.0)
    near_vertex = np.linalg.norm(inner - np.array([55.0, 92.0]), axis=1)
    assert np.sum(np.abs(near_vertex - 10.0) < 1e-9) >= 3            # an arc of radius 10
    perimeter = np.sum(np.linalg.norm(np.roll(field.boundary, -1, axis=0) - field.boundary,
                                      axis=1))
    assert signed_area(inner) == pytest.approx(          # A - d P + ~4 d^2 at the mitres
        signed_area(field.boundary) - 10.0 * perimeter + 4 * 10.0 ** 2, rel=0.02)


def test_geojson_round_trip_and_shipped_fields(tmp_path):
    """The shipped trapezoid reads back as the local polygon it was written from; writing and
    reading it again keeps its local coordinates within 1 micrometre."""
    field = read_field("trapezoid")
    np.testing.assert_allclose(field.boundary, [(0, 0), (110, 0), (96, 165), (8, 172)],
                               atol=2e-4)
    again = read_field(write_geojson(field, tmp_path / "again.geojson"))
    np.testing.assert_allclose(again.boundary, field.boundary, atol=1e-6)
    assert again.origin == pytest.approx(field.origin)
    for name in ("rectangle", "concave_edge"):
        assert read_field(name).area > 1.5e4
    holes = json.loads((tmp_path / "again.geojson").read_text())
    ring = holes["geometry"]["coordinates"][0]
    holes["geometry"]["coordinates"].append(ring[:4] + ring[:1])
    (tmp_path / "holes.geojson").write_text(json.dumps(holes))
    with pytest.raises(ValueError, match="1 hole"):
        read_field(tmp_path / "holes.geojson")


def test_random_fields_are_reproducible_and_shaped_as_the_shipped_ones():
    """`random:SEED`: a skewed rectangle within the documented sizes, half of them with a bent
    (reflex) south edge; the same seed gives the same field; bad seeds are refused."""
    from hemp_env.envs.field.params import as_field
    from hemp_env.envs.field.planning.boundary import (
        RANDOM_FIELD_BEND,
        RANDOM_FIELD_LENGTH,
        RANDOM_FIELD_SKEW,
        RANDOM_FIELD_WIDTH,
        random_field,
    )

    sizes = []
    for seed in range(12):
        field = read_field(f"random:{seed}")
        assert field.name == f"random:{seed}"
        np.testing.assert_array_equal(field.boundary, random_field(seed).boundary)
        np.testing.assert_array_equal(as_field(f"random:{seed}").boundary, field.boundary)
        assert signed_area(field.boundary) > 0  # stored counter-clockwise
        sizes.append(len(field.boundary))
        span = np.ptp(field.boundary, axis=0)
        assert RANDOM_FIELD_WIDTH[0] - 2 * RANDOM_FIELD_SKEW <= span[0] <= (
            RANDOM_FIELD_WIDTH[1] + 2 * RANDOM_FIELD_SKEW)
        assert RANDOM_FIELD_LENGTH[0] - 2 * RANDOM_FIELD_SKEW <= span[1] <= (
            RANDOM_FIELD_LENGTH[1] + 2 * RANDOM_FIELD_SKEW)
    assert set(sizes) == {4, 5}
    bent = next(read_field(f"random:{s}") for s in range(12) if sizes[s] == 5)
    south = bent.boundary[np.argsort(bent.boundary[:, 1])[:3]]
    assert 0 < np.ptp(south[:, 1]) <= RANDOM_FIELD_BEND + 2 * RANDOM_FIELD_SKEW
    assert not np.allclose(read_field("random:1").boundary, read_field("random:2").boundary)
    for bad in ("random:-1", "random:x", "random:"):
        with pytest.raises(ValueError, match="integer seed"):
            read_field(bad)
    with pytest.raises(ValueError, match="integer >= 0"):
        random_field(-2)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_random_fields_plan_inside_their_boundary(seed):
    """Random fields plan with the default machine and options, every body inside."""
    plan = plan_field(read_field(f"random:{seed}"))
    require_inside(plan)
    assert len(plan.passes) > 10
