"""Autodiff sensitivities against finite differences; ranked tables; design-variable input.

`metrics_jacobian` (second derivatives of the dynamics, about 20 s of compile time on two
cores) is checked by the slow run, `pytest -m slow`: along three design variables (every
stability metric and the trim, whose implicit-function derivatives it contains), along all of
CHECKED, the separately compiled `trim_jacobian` of the CLI's `trim` command (another 10 s of
compile time) and the ranked tables. The default run checks the design-variable input.
"""

import numpy as np
import pytest

from hemp_env import AggregateParams
from hemp_env.analysis.design import (
    FLAT_SIZE,
    OperatingPoint,
    check_bounds,
    default_variables,
    design_points,
    flat_index,
    flatten,
    parse_variable,
    parse_variables,
    unflatten,
)
from hemp_env.analysis.sensitivity import (
    METRICS,
    metrics_jacobian,
    ranked_markdown,
    ranked_rows,
    sensitivities,
    trim_jacobian,
)

CHECKED = ("trailer_axle", "harvester_axle", "header_offset", "a[1]", "m[3]",
           "cornering_coeff[2]", "speed", "stalk_density")


@pytest.fixture(scope="module")
def base():
    return np.asarray(flatten(AggregateParams.default(), OperatingPoint()))


@pytest.fixture(scope="module")
def at_default(base):
    """(metrics, jacobian, trim, trim jacobian, trim residual) at the default design."""
    metrics, jac, trim, trim_jac, summary = metrics_jacobian(base)
    return (np.asarray(metrics), np.asarray(jac), np.asarray(trim), np.asarray(trim_jac),
            float(summary.trim_residual))


def central_differences(base: np.ndarray, name: str) -> tuple[int, np.ndarray, np.ndarray]:
    """(flat index k, d metrics / d x_k, d trim / d x_k) by central differences (h = 1e-6 x_k)."""
    k = flat_index(parse_variable(name))
    h = 1e-6 * abs(base[k])
    up, down = base.copy(), base.copy()
    up[k] += h
    down[k] -= h
    m_up, _, t_up, _, _ = metrics_jacobian(up)
    m_down, _, t_down, _, _ = metrics_jacobian(down)
    return (k, (np.asarray(m_up) - np.asarray(m_down)) / (2 * h),
            (np.asarray(t_up) - np.asarray(t_down)) / (2 * h))


@pytest.mark.slow
def test_trim_derivatives_match_finite_differences(base):
    """Implicit-function derivatives of the trim (steering angle, body angles, drive) from
    `trim_jacobian`; the default run checks the same derivatives inside `metrics_jacobian`."""
    trim, jac, residual = (np.asarray(x) for x in trim_jacobian(base))
    assert residual < 1e-6 and np.all(np.isfinite(jac))
    for name in CHECKED:
        k = flat_index(parse_variable(name))
        h = 1e-6 * abs(base[k])
        up, down = base.copy(), base.copy()
        up[k] += h
        down[k] -= h
        fd = (np.asarray(trim_jacobian(up)[0]) - np.asarray(trim_jacobian(down)[0])) / (2 * h)
        np.testing.assert_allclose(jac[:, k], fd, rtol=1e-5, atol=1e-10, err_msg=name)
    # speed is imposed: only the speed entry moves with it, by exactly one
    speed = flat_index(parse_variable("speed"))
    assert jac[6, speed] == pytest.approx(1.0) and np.all(jac[6, :speed] == 0.0)


FAST = ("trailer_axle", "harvester_axle", "speed")  # the top-ranked variables of the README


# slow: second derivatives' compile; the default run checks gradients through the step
# (test_gradients.py)
@pytest.mark.slow
def test_metric_gradients_match_finite_differences_along_three_variables(base, at_default):
    """The autodiff sensitivities of every stability metric (decay rate and distance, snaking
    damping and frequency, settling distances) and of the trim (implicit function theorem)
    along three design variables equal central differences of the same metrics (rtol 1e-4, as
    in the slow test). The decay
    rate's elasticity to speed is about 1 (measured 1.032): the slowest mode is a kinematic
    towed-unit mode whose decay per metre hardly depends on speed."""
    metrics, jac, trim, trim_jac, residual = at_default
    assert np.all(np.isfinite(jac)) and np.all(np.isfinite(metrics))
    scale = np.abs(metrics)
    for name in FAST:
        k, fd, fd_trim = central_differences(base, name)
        assert np.max(np.abs(fd) * abs(base[k]) / scale) > 0.1, name  # metrics really move
        np.testing.assert_allclose(jac[:, k], fd, rtol=1e-4,
                                   atol=1e-6 * np.max(scale) / abs(base[k]), err_msg=name)
        np.testing.assert_allclose(trim_jac[:, k], fd_trim, rtol=1e-4, atol=1e-10,
                                   err_msg=name)
    decay, speed = METRICS.index("decay_rate"), flat_index(parse_variable("speed"))
    assert jac[decay, speed] * base[speed] / metrics[decay] == pytest.approx(1.0, abs=0.05)
    # speed is imposed: only the trim's speed entry moves with it, by exactly one
    assert trim_jac[6, speed] == pytest.approx(1.0) and np.all(trim_jac[6, :speed] == 0.0)
    assert residual < 1e-6


@pytest.mark.slow
def test_gradients_match_finite_differences(base, at_default):
    metrics, jac, trim, trim_jac, _ = at_default
    assert np.all(np.isfinite(jac)) and np.all(np.isfinite(trim_jac))
    for name in CHECKED:
        k, fd, fd_trim = central_differences(base, name)
        scale = np.abs(metrics) / abs(base[k])  # metric change per unit relative change
        np.testing.assert_allclose(jac[:, k], fd, rtol=1e-4, atol=1e-6 * np.max(scale),
                                   err_msg=name)
        np.testing.assert_allclose(trim_jac[:, k], fd_trim, rtol=1e-4, atol=1e-10,
                                   err_msg=name)


@pytest.mark.slow
def test_ranked_table_and_elasticities(base, at_default):
    p, op = AggregateParams.default(), OperatingPoint()
    result = sensitivities(p, op)
    assert result.names == default_variables()
    metrics = at_default[0]
    np.testing.assert_allclose(result.metrics, metrics)
    for metric in ("decay_rate", "settling_distance[header]"):
        rows = ranked_rows(result, metric)
        magnitudes = [abs(r["elasticity"]) for r in rows]
        assert magnitudes == sorted(magnitudes, reverse=True)
        m = METRICS.index(metric)
        for r in rows[:5]:  # against d ln(metric) / d ln(variable) by central differences
            k = flat_index(parse_variable(r["variable"]))
            h = 1e-6
            up, down = base.copy(), base.copy()
            up[k] *= np.exp(h)
            down[k] *= np.exp(-h)
            log_up = np.log(abs(float(metrics_jacobian(up)[0][m])))
            log_down = np.log(abs(float(metrics_jacobian(down)[0][m])))
            assert r["elasticity"] == pytest.approx((log_up - log_down) / (2 * h), rel=1e-4,
                                                    abs=1e-6), r["variable"]
        table = ranked_markdown(result, metric, top=5)
        assert table.count("\n|") == 7 and rows[0]["variable"] in table
    # The slowest mode is a kinematic towed-unit mode: its decay per metre travelled hardly
    # depends on speed, so the decay rate (per second) is nearly proportional to speed.
    speed = result.names.index("speed")
    # (measured 1.032 with the present force laws)
    assert result.elasticity[METRICS.index("decay_rate"), speed] == pytest.approx(1.0, abs=0.05)


def test_design_variables_reject_bad_names_and_bounds():
    with pytest.raises(ValueError, match="unknown design variable"):
        parse_variable("wheelbase")
    with pytest.raises(ValueError, match="out of range"):
        parse_variable("a[4]")
    with pytest.raises(ValueError, match="name one component"):
        parse_variable("m")
    with pytest.raises(ValueError, match="scalar"):
        parse_variable("speed[0]")
    with pytest.raises(ValueError, match="named twice"):
        parse_variables(["a[1]", "a[1]"])
    variables = parse_variables(["harvester_axle"])
    with pytest.raises(ValueError, match="below its upper"):
        check_bounds(variables, [3.0], [2.0])
    with pytest.raises(ValueError, match="finite"):
        check_bounds(variables, [float("nan")], [2.0])
    with pytest.raises(ValueError, match="outside its bounds"):
        check_bounds(variables, [1.0], [2.0], start=[2.9])
    with pytest.raises(ValueError, match="unknown metric"):
        ranked_rows(None, "settling_time")
    with pytest.raises(ValueError, match="speed"):
        OperatingPoint.checked(speed=-1.0)


def test_flat_vector_round_trip():
    p = AggregateParams.default().replace(header_offset=0.7)
    op = OperatingPoint(speed=2.0, stalk_density=1.2, slope=0.05)
    flat = flatten(p, op)
    assert flat.shape == (FLAT_SIZE,)
    p2, op2 = unflatten(flat)
    assert p2.to_dict() == p.to_dict()
    assert (float(op2.speed), float(op2.stalk_density), float(op2.slope)) == (2.0, 1.2, 0.05)
    points = design_points(flat, parse_variables(["a[1]", "speed"]), [[2.5, 1.0], [2.7, 3.0]])
    assert points.shape == (2, FLAT_SIZE)
    assert points[1, flat_index(parse_variable("a[1]"))] == 2.7
    assert points[0, flat_index(parse_variable("speed"))] == 1.0
