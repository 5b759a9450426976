"""Design optimisation: a known optimum, improvement within bounds, margin kept, result
reproducible and saved.

The default run optimises over 10 s responses; its metrics Jacobian is the one compiled for
tests/test_analysis_sensitivity.py (about 20 s, paid once per session). The 60 s optimisation
and its reproduction from the saved file are marked slow: run them with `pytest -m slow`.
"""

import jax.numpy as jnp
import numpy as np
import pytest

from hemp_env import AggregateParams
from hemp_env.analysis.design import flat_index, flatten, parse_variables
from hemp_env.analysis.optimize import (
    HEADER_SIGNAL,
    header_rms_jvp,
    optimise,
    result_markdown,
    stacked_disturbances,
)
from hemp_env.analysis.response import DISTURBANCES, RESPONSE_DT, response
from hemp_env.analysis.sensitivity import METRICS, metrics_jacobian
from hemp_env.physics.operating_point import OperatingPoint

DURATION = 60.0  # s, as in the response tests (one compiled simulation length)
FAST_DURATION = 10.0  # s, the default-run optimisation
NAMES = ("header_behind", "harvester_axle")
LOWER, UPPER = (1.0, 2.6), (2.0, 3.4)


def direct_objective(values, duration: float) -> tuple[np.ndarray, float]:
    """Header RMS per scenario (S,) and decay rate of the default aggregate with NAMES set to
    `values`, evaluated without the optimiser (its objective is their mean ratio to the
    default's RMS)."""
    op = OperatingPoint()
    flat = np.array(flatten(AggregateParams.default(), op))
    columns = [flat_index(v) for v in parse_variables(NAMES)]
    flat[columns] = values
    metrics, _, trim, trim_jac, _ = metrics_jacobian(flat)
    rms, _ = header_rms_jvp(jnp.asarray(flat), trim, jnp.asarray(np.eye(flat.size)[columns]),
                            jnp.asarray(np.asarray(trim_jac)[:, columns].T),
                            stacked_disturbances(op, DISTURBANCES, duration), RESPONSE_DT)
    return np.asarray(rms), float(metrics[METRICS.index("decay_rate")])


@pytest.mark.slow  # 30-40 s; the default run keeps the suite under 10 minutes
def test_optimiser_reaches_the_known_optimum_of_the_header_arm():
    """A case with a known optimum. The stalk draft acts along the harvester axis at the
    header, so the header's position along that axis (`header_behind`) does not enter the
    dynamics: the decay rate does not depend on it, and the header's deviation from the
    tractor axis, hence its RMS under either disturbance, is linear and increasing in it
    (both checked here). For any `harvester_axle` the optimum therefore has the header arm at
    its lower bound, and the optimiser must reach at least the improvement of the arm alone,
    J(1.0 m, 2.9 m) = 0.671 over 10 s, evaluated directly."""
    rms, decay = zip(*(direct_objective([arm, 2.9], FAST_DURATION) for arm in (1.0, 1.5, 2.0)),
                     strict=True)
    np.testing.assert_allclose(rms[1], 0.5 * (rms[0] + rms[2]), rtol=1e-6)  # linear
    assert np.all(rms[2] > rms[0])  # and increasing
    assert decay[0] == pytest.approx(decay[1], rel=1e-12)
    arm_alone = float(np.mean(rms[0] / rms[1]))
    assert arm_alone == pytest.approx(0.671, abs=1e-3)

    history = []
    r = optimise(AggregateParams.default(), NAMES, LOWER, UPPER, duration=FAST_DURATION,
                 max_iterations=5, callback=lambda *a: history.append(a))
    assert r.best_values[0] == pytest.approx(LOWER[0], abs=1e-9)
    assert LOWER[1] <= r.best_values[1] <= UPPER[1]
    assert r.best_objective <= arm_alone + 1e-5  # SLSQP stops within its ftol of 1e-6
    np.testing.assert_allclose(r.default_rms, rms[1], rtol=1e-12)
    best_rms, best_decay = direct_objective(r.best_values, FAST_DURATION)
    np.testing.assert_allclose(r.best_rms, best_rms, rtol=1e-12)
    assert r.best_decay_rate == pytest.approx(best_decay, rel=1e-12)
    assert r.best_decay_rate >= r.min_decay_rate
    assert len(history) == r.evaluations >= 2


@pytest.fixture(scope="module")
def result():
    history = []
    r = optimise(AggregateParams.default(), NAMES, LOWER, UPPER, duration=DURATION,
                 max_iterations=6, callback=lambda *a: history.append(a))
    return r, history


@pytest.mark.slow
def test_optimiser_improves_within_bounds_and_keeps_the_margin(result):
    """Over 60 s: the header arm goes to its lower bound (see the known-optimum test) and the
    objective reaches at least the arm's improvement alone, evaluated directly."""
    r, history = result
    rms, _ = direct_objective([LOWER[0], 2.9], DURATION)
    arm_alone = float(np.mean(rms / r.default_rms))
    assert arm_alone < 0.8
    assert r.best_values[0] == pytest.approx(LOWER[0], abs=1e-9)
    assert r.best_objective <= arm_alone + 1e-5
    assert np.all(r.best_values >= np.asarray(LOWER)) and np.all(r.best_values <= UPPER)
    assert r.best_decay_rate >= r.min_decay_rate == pytest.approx(1.5 / 4.0)
    assert len(history) == r.evaluations and all(np.all(np.isfinite(h[1])) for h in history)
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
