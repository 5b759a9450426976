"""Vmapped sweeps: agreement with single-point evaluation, maps, critical speed."""

import numpy as np
import pytest

from hemp_env import AggregateParams
from hemp_env.analysis import plots
from hemp_env.analysis.design import flatten
from hemp_env.analysis.sensitivity import METRICS
from hemp_env.analysis.sweep import evaluate_points, speed_sweep, sweep_grid
from hemp_env.physics.operating_point import OperatingPoint

CHUNK = 8  # every batched call in this module uses this shape: one compilation

# A trailer with its mass centre near its rear axle, a large yaw inertia and no turning
# resistance sways at speed: its straight motion loses stability (found with speed_sweep).
SWAYING = dict(turn_resistance_arm=[0.0] * 4, a=[1.45, 2.6, 1.3, 3.1],
               I=[4500.0, 3500.0, 120.0, 20000.0])


@pytest.fixture(scope="module")
def grid():
    p = AggregateParams.default()
    calls = []
    result = sweep_grid(p, OperatingPoint(), "harvester_axle", np.linspace(2.5, 3.5, 3),
                        "trailer_axle", np.linspace(2.4, 4.0, 4), chunk_size=CHUNK,
                        progress=calls.append)
    return p, result, calls


def test_grid_sweep_matches_single_point_evaluation(grid):
    p, result, calls = grid
    assert result.metrics.shape == (4, 3, len(METRICS)) and result.valid.all()
    assert sum(calls) == 13 and len(calls) == 2  # 12 grid points + the default, 2 chunks
    assert result.default == (2.9, 3.2)
    iy, ix = 2, 1  # trailer_axle 3.4667, harvester_axle 3.0
    point = p.replace(harvester_axle=result.x[ix], trailer_axle=result.y[iy])
    points = np.stack([flatten(point, OperatingPoint()), flatten(p, OperatingPoint())])
    single = evaluate_points(points, CHUNK).metrics
    np.testing.assert_allclose(result.metrics[iy, ix], single[0], rtol=1e-12)
    np.testing.assert_allclose(result.default_metrics, single[1], rtol=1e-12)
    # the slowest (trailer) mode: longer trailer wheelbase -> slower decay
    decay = result.metrics[..., METRICS.index("decay_rate")]
    assert np.all(np.diff(decay[:, ix]) < 0)


def test_stability_map_is_written(grid, tmp_path):
    _, result, _ = grid
    path = plots.stability_map(result, "decay_rate", tmp_path / "map.png")
    assert path.stat().st_size > 10_000
    with pytest.raises(ValueError, match="unknown metric"):
        plots.stability_map(result, "speed", tmp_path / "bad.png")


def test_invalid_geometry_is_marked_not_evaluated():
    """A trailer mass centre far behind its axle lifts the hitch axle: NaN, not a number."""
    p = AggregateParams.default()
    result = sweep_grid(p, OperatingPoint(), "a[3]", [1.6, 4.5], "speed", [1.0, 1.5],
                        chunk_size=CHUNK)
    assert result.valid[:, 0].all() and not result.valid[:, 1].any()
    assert np.all(np.isnan(result.metrics[:, 1]))


def test_critical_speed_of_a_swaying_trailer(tmp_path):
    p = AggregateParams.default().replace(**SWAYING)
    result = speed_sweep(p, None, np.linspace(1.0, 9.0, 8), chunk_size=CHUNK)
    assert result.critical_speed is not None
    critical = result.critical_speed
    below, above = evaluate_points(
        np.stack([flatten(p, OperatingPoint(speed=s)) for s in
                  (critical - 0.01, critical + 0.01)]), CHUNK).metrics[:, 0]
    assert below > 0 > above
    assert abs(below) < 5e-3 and abs(above) < 5e-3  # refined, not just bracketed
    assert plots.speed_plot(result, tmp_path / "speed.png").exists()
    # the default aggregate stays stable over the same range
    assert speed_sweep(AggregateParams.default(), None, np.linspace(1.0, 9.0, 8),
                       chunk_size=CHUNK).critical_speed is None


def test_sweep_rejects_bad_input():
    p = AggregateParams.default()
    with pytest.raises(ValueError, match="unknown design variable"):
        sweep_grid(p, None, "hitch_length", [1, 2], "speed", [1, 2])
    with pytest.raises(ValueError, match="at least 2"):
        sweep_grid(p, None, "a[1]", [1.0], "speed", [1, 2])
    with pytest.raises(ValueError, match="increasing"):
        speed_sweep(p, None, [2.0, 1.0])
