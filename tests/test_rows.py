"""Row geometry (hemp_env.envs.curved: geometry, row_files, projection): built-ins against
analytic curves, waypoint rows against the circle they sample, the jitted Frenet projection against
a brute-force nearest-point search on the dense polyline, bad rows, and random rows reproducible
from their seed."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hemp_env.envs.curved import geometry, projection, row_files
from hemp_env.physics.params import AggregateParams


def test_arc_lies_on_its_circle():
    row = geometry.arc(25.0, length=60.0)
    centre = np.array([0.0, 25.0])
    np.testing.assert_allclose(np.linalg.norm(row.xy - centre, axis=1), 25.0, atol=1e-9)
    assert row.heading[-1] == pytest.approx(60.0 / 25.0, rel=1e-12)
    assert row.length == pytest.approx(60.0)
    right = geometry.arc(-25.0, length=60.0)
    assert right.xy[-1, 1] < 0 and right.heading[-1] == pytest.approx(-2.4)


def test_clothoid_and_s_curve_shapes():
    row = geometry.clothoid(50.0, straight_length=20.0, transition=30.0, length=100.0)
    k = row.curvature
    assert np.all(k[row.s <= 20.0] == 0) and k[-1] == pytest.approx(1 / 50.0)
    # heading gained over the transition: the integral of a linear ramp
    i = np.searchsorted(row.s, 50.0)
    assert row.heading[i] == pytest.approx(0.5 * 30.0 / 50.0, rel=1e-6)
    s = geometry.s_curve(40.0, length=200.0)
    assert np.max(s.curvature) == pytest.approx(1 / 40.0, rel=1e-3)
    assert abs(s.heading[-1]) < 1e-9  # the left and right bends cancel


def test_random_row_is_reproducible_and_bounded():
    a, b = geometry.random_row(7), geometry.random_row(7)
    np.testing.assert_array_equal(a.xy, b.xy)
    assert not np.allclose(geometry.random_row(8).xy, a.xy)
    assert np.max(np.abs(a.curvature)) <= 1 / 40.0 + 1e-12
    assert np.max(np.abs(np.diff(a.curvature))) / geometry.SPACING <= 1 / 400.0 + 1e-9
    assert np.all(a.curvature[a.s < 1e-9] == 0)
    geometry.check_followable(a, AggregateParams())


def test_mixed_pool_holds_straights_arcs_and_random_rows():
    """`row="mixed"`: a quarter straight, a quarter arcs within `MIXED_ARC_CURVATURE` (either
    sign), the rest the random pool's rows; reproducible from its seed, and its held-out pool
    is the same kind of pool from the held-out seed."""
    from agents.common.episodes import HELD_OUT_ROW_SEED
    from agents.common.tasks import held_out
    from hemp_env.envs.curved.params import MIXED_ARC_CURVATURE, make_row_env_params, mixed_rows

    pool = mixed_rows(3, 12)
    low, high = MIXED_ARC_CURVATURE
    signs = set()
    for i, row in enumerate(pool):
        if i % 4 == 0:
            assert np.all(row.curvature == 0)
        elif i % 4 == 1:
            kappa = np.unique(row.curvature)
            assert kappa.size == 1 and low <= abs(kappa[0]) <= high
            signs.add(np.sign(kappa[0]))
        else:
            np.testing.assert_array_equal(row.xy, geometry.random_row((3, i), length=150.0).xy)
    assert signs == {-1.0, 1.0}
    np.testing.assert_array_equal(mixed_rows(3, 12)[1].xy, pool[1].xy)
    params = make_row_env_params("mixed", "nominal", row_seed=3, pool_size=12)
    assert params.source == ("mixed", 3, 12)
    assert held_out(params).source == ("mixed", HELD_OUT_ROW_SEED, 12)
    with pytest.raises(ValueError, match="takes no radius"):
        make_row_env_params("mixed:40", "nominal")


def test_waypoints_of_a_circle_give_its_curvature_and_length():
    angles = np.linspace(0.0, np.pi / 2, 12)
    points = 30.0 * np.stack([np.sin(angles), 1.0 - np.cos(angles)], axis=1)
    row = geometry.from_waypoints(points)
    assert row.length == pytest.approx(30.0 * np.pi / 2, rel=1e-3)
    inner = (row.s > 5.0) & (row.s < row.length - 5.0)
    np.testing.assert_allclose(row.curvature[inner], 1 / 30.0, rtol=0.02)
    np.testing.assert_allclose(np.diff(row.s), geometry.SPACING)


def _brute_force(xy: np.ndarray, point: np.ndarray) -> tuple[float, float]:
    """(arc length, signed lateral) of the nearest point on the whole polyline."""
    seg = np.diff(xy, axis=0)
    t = np.clip(np.sum((point - xy[:-1]) * seg, axis=1) / np.sum(seg * seg, axis=1), 0, 1)
    foot = xy[:-1] + t[:, None] * seg
    j = int(np.argmin(np.sum((point - foot) ** 2, axis=1)))
    tangent = seg[j] / np.linalg.norm(seg[j])
    offset = point - foot[j]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(seg, axis=1))])
    return s[j] + t[j] * np.linalg.norm(seg[j]), tangent[0] * offset[1] - tangent[1] * offset[0]


def test_projection_equals_brute_force_search():
    row = geometry.s_curve(30.0, length=120.0)
    table = geometry.as_arrays(row, jnp.float64)
    project = jax.jit(projection.project, static_argnames="window")
    rng = np.random.default_rng(3)
    for _ in range(40):
        s_true = rng.uniform(1.0, 119.0)
        k = int(s_true / geometry.SPACING)
        normal = np.array([-np.sin(row.heading[k]), np.cos(row.heading[k])])
        point = row.xy[k] + rng.uniform(-2.0, 2.0) * normal
        guess = s_true + rng.uniform(-3.0, 3.0)  # the previous step's arc length, roughly
        got = project(table, jnp.asarray(point), jnp.asarray(guess), window=50)
        s_ref, lateral_ref = _brute_force(row.xy, point)
        assert float(got.s) == pytest.approx(s_ref, abs=1e-3)  # chord vs arc: ~1e-6 m
        assert float(got.lateral) == pytest.approx(lateral_ref, abs=1e-9)
        assert float(got.heading) == pytest.approx(row.heading[k], abs=0.02)
    # left of a left-turning arc is inside it; beyond the end the last segment extends
    arc = geometry.as_arrays(geometry.arc(20.0, length=30.0), jnp.float64)
    inside = projection.project(arc, jnp.asarray([0.0, 1.0]), jnp.asarray(0.0))
    assert float(inside.lateral) == pytest.approx(1.0, abs=1e-4)  # the chords: sagitta
    line = geometry.as_arrays(geometry.straight(10.0), jnp.float64)
    beyond = projection.project(line, jnp.asarray([12.0, -0.5]), jnp.asarray(10.0))
    assert float(beyond.s) == pytest.approx(12.0) and float(beyond.lateral) == pytest.approx(-0.5)


@pytest.mark.parametrize("points, message", [
    (np.zeros((1, 2)), "at least 2 distinct waypoints, got 1"),
    (np.array([[0.0, 0.0], [np.nan, 1.0]]), "waypoint 1 is not finite"),
    (np.zeros((4, 2)), "at least 2 distinct waypoints, got 1 (3 repeated fixes dropped)"),
    (np.array([[5.0, 1.0], [5.0, 1.004]]), "got 1 (1 repeated fixes dropped)"),  # zero length
    (np.zeros((3, 3)), "shape (K, 2)"),
])
def test_bad_waypoints(points, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        geometry.from_waypoints(points)


def test_row_files_and_followability(tmp_path):
    path = tmp_path / "row.csv"
    path.write_text("x,y\n0,0\n10,0.5\n20,2\n30,4.5\n")
    row = row_files.read_csv(path)
    assert row.xy[0].tolist() == [0.0, 0.0] and row.length > 30.0
    with pytest.raises(ValueError, match="cannot read row file"):
        row_files.read_csv(tmp_path / "missing.csv")
    (tmp_path / "bad.csv").write_text("x,y\n0,zero\n")
    with pytest.raises(ValueError, match="not a CSV of x, y numbers"):
        row_files.read_csv(tmp_path / "bad.csv")
    p = AggregateParams()
    assert geometry.min_turning_radius(p) == pytest.approx(2.37 / np.tan(np.radians(30.0)))
    # the ramp to 1/3 1/m over 5 m passes 1/4.10 1/m at 30 + 5 x 3 / 4.10 = 33.65 m
    with pytest.raises(ValueError, match=r"at arc length 33.7 m is tighter than the "
                                         r"aggregate's minimum turning radius 4.10 m"):
        geometry.check_followable(geometry.clothoid(3.0, straight_length=30.0, transition=5.0,
                                            length=50.0), p)


def test_geojson_row_in_a_local_metric_frame(tmp_path):
    """A LineString due east then north-east from 50 N, 30 E: one degree of longitude there
    is 71.70 km (WGS84), so 0.001 deg is 71.70 m; the projected row starts at the origin."""
    import json

    coordinates = [[30.0, 50.0], [30.001, 50.0], [30.002, 50.0003]]
    feature = {"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {}, "geometry": {"type": "Point",
                                                          "coordinates": [30, 50]}},
        {"type": "Feature", "properties": {"row": 1},
         "geometry": {"type": "LineString", "coordinates": coordinates}}]}
    path = tmp_path / "row.geojson"
    path.write_text(json.dumps(feature))
    row = row_files.read_geojson(path)
    np.testing.assert_allclose(row.xy[0], [0.0, 0.0], atol=1e-9)
    east = np.argmin(np.abs(row.xy[:, 0] - 71.7))
    assert abs(row.xy[east, 1]) < 0.2  # still on the eastward leg
    assert row.length == pytest.approx(71.70 + np.hypot(71.70, 33.36), rel=0.01)
    (tmp_path / "none.geojson").write_text(json.dumps({"type": "Point",
                                                       "coordinates": [30, 50]}))
    with pytest.raises(ValueError, match="holds no GeoJSON LineString"):
        row_files.read_geojson(tmp_path / "none.geojson")
    (tmp_path / "far.geojson").write_text(json.dumps(
        {"type": "LineString", "coordinates": [[30, 50], [200, 50]]}))
    with pytest.raises(ValueError, match="not finite WGS84"):
        row_files.read_geojson(tmp_path / "far.geojson")
    (tmp_path / "broken.geojson").write_text("{not json")
    with pytest.raises(ValueError, match="cannot read row file"):
        row_files.read_geojson(tmp_path / "broken.geojson")


def test_repeated_fixes_are_dropped_and_counted(tmp_path):
    """A tractor standing still logs the same fix again: dropped, counted, the row unchanged."""
    track = np.array([[0.0, 0.0], [10.0, 0.5], [20.0, 2.0], [30.0, 4.5]])
    stopped = np.insert(track, 2, [track[1], track[1] + 0.004, track[1]], axis=0)
    kept, dropped = geometry.drop_repeated(stopped)
    assert dropped == 3 and np.array_equal(kept, track)
    np.testing.assert_allclose(geometry.from_waypoints(stopped).xy,
                               geometry.from_waypoints(track).xy)
    path = tmp_path / "stopped.csv"
    path.write_text("x,y\n" + "\n".join(f"{x},{y}" for x, y in stopped) + "\n")
    row, count = row_files.read_row(path)
    assert count == 3 and row.length == pytest.approx(geometry.from_waypoints(track).length)


@pytest.mark.parametrize("name", ["field_row_3", "field_row_7"])
def test_shipped_rows(name):
    from hemp_env.envs.curved.params import make_row_env_params, make_rows

    path = row_files.SHIPPED_ROWS[name]
    assert path.suffix == {"field_row_3": ".csv", "field_row_7": ".geojson"}[name]
    row, dropped = row_files.read_row(path)
    assert 150.0 < row.length < 300.0 and dropped > 0  # a recorded-looking row with a stop
    curvature = np.abs(np.asarray(row.curvature))
    assert 1 / 100 < curvature.max() < 1 / 30  # curved, and within the agents' training range
    geometry.check_followable(row, AggregateParams())
    by_name, label, count = make_rows(name)
    by_path, _, _ = make_rows(str(path))
    assert label == name and count == dropped
    np.testing.assert_allclose(by_name[0].xy, by_path[0].xy)
    params = make_row_env_params(name)
    assert params.dropped_fixes == dropped and params.source[0] == name


def test_shipped_row_in_the_env_and_misspelt_names():
    import gymnasium as gym

    import hemp_env

    env = gym.make(hemp_env.ROW_ENV_ID, row="field_row_7")
    _, info = env.reset(seed=0)
    assert info["dropped_fixes"] == row_files.read_row(row_files.SHIPPED_ROWS["field_row_7"])[1]
    with pytest.raises(ValueError, match="did you mean 'field_row_7'"):
        gym.make(hemp_env.ROW_ENV_ID, row="field_row7")
