"""Design optimisation: improvement within bounds, margin kept, result reproducible and saved.

The optimisation itself compiles a forward-mode derivative of two 60 s simulations (about a
minute on two cores) and is marked slow: run it with `pytest -m slow`.
"""

import numpy as np
import pytest

from hemp_env import AggregateParams
from hemp_env.analysis.design import flatten
from hemp_env.analysis.optimize import HEADER_SIGNAL, optimise, result_markdown
from hemp_env.analysis.response import response
from hemp_env.analysis.sensitivity import METRICS, metrics_jacobian
from hemp_env.physics.operating_point import OperatingPoint

DURATION = 60.0  # s, as in the response tests (one compiled simulation length)
NAMES = ("header_behind", "harvester_axle")
LOWER, UPPER = (1.0, 2.6), (2.0, 3.4)


@pytest.fixture(scope="module")
def result():
    history = []
    r = optimise(AggregateParams.default(), NAMES, LOWER, UPPER, duration=DURATION,
                 max_iterations=6, callback=lambda *a: history.append(a))
    return r, history


@pytest.mark.slow
def test_optimiser_improves_within_bounds_and_keeps_the_margin(result):
    r, history = result
    assert r.best_objective <= r.default_objective == 1.0
    assert r.best_objective < 0.99  # a shorter header arm must help
    assert np.all(r.best_values >= np.asarray(LOWER)) and np.all(r.best_values <= UPPER)
    assert r.best_decay_rate >= r.min_decay_rate == pytest.approx(1.5 / 4.0)
    assert len(history) == r.evaluations and all(np.all(np.isfinite(h[1])) for h in history)
    np.testing.assert_allclose(r.best_objective, np.mean(r.best_rms / r.default_rms))
    assert "Improvement of the objective" in result_markdown(r)


@pytest.mark.slow
def test_recommended_design_reproduces_its_objective(result, tmp_path):
    """Re-simulate the recommended design from its saved file: same RMS header deviation
    and decay rate as the optimiser reported."""
    r, _ = result
    path = r.params.save(tmp_path / "recommended.toml")
    loaded = AggregateParams.load(path)
    assert loaded.to_dict() == r.params.to_dict()
    op = OperatingPoint()
    metrics, *_ = metrics_jacobian(flatten(loaded, op))
    assert float(metrics[METRICS.index("decay_rate")]) == pytest.approx(r.best_decay_rate)
    for k, scenario in enumerate(r.scenarios):
        header = response(loaded, op, scenario, DURATION).signals[:, HEADER_SIGNAL]
        assert np.sqrt(np.mean(header**2)) == pytest.approx(r.best_rms[k], rel=1e-9)


def test_optimiser_rejects_bad_input():
    p = AggregateParams.default()
    with pytest.raises(ValueError, match="below its upper"):
        optimise(p, ["harvester_axle"], [3.0], [2.0])
    with pytest.raises(ValueError, match="outside its bounds"):
        optimise(p, ["harvester_axle"], [3.0], [3.5])
    with pytest.raises(ValueError, match="unknown design variable"):
        optimise(p, ["header_length"], [1.0], [2.0])
    with pytest.raises(ValueError, match="not designable"):
        optimise(p, ["speed"], [1.0], [2.0])
    with pytest.raises(ValueError, match="one \\(lower, upper\\) pair"):
        optimise(p, ["harvester_axle", "a[1]"], [2.0], [3.0])
    with pytest.raises(ValueError, match="unknown scenario"):
        optimise(p, ["harvester_axle"], [2.0], [3.0], scenarios=["hail"])
    with pytest.raises(ValueError, match="max_decay_distance"):
        optimise(p, ["harvester_axle"], [2.0], [3.0], max_decay_distance=-1.0)
