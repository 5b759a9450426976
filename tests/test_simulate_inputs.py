"""simulate(): input checking, alpha per step, default float32 precision, paper start-up."""

import json
import subprocess
import sys

import numpy as np
import pytest

import hemp_env
from hemp_env.analysis.paper import reproduce


@pytest.fixture(scope="module")
def p():
    return hemp_env.AggregateParams.default()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"q0": [0, 0, np.nan, 0, 0, 0]}, "q0 contains NaN"),
        ({"qd0": [np.inf, 0, 0, 0, 0, 0]}, "qd0 contains NaN or infinite"),
        ({"q0": [0, 0, 0]}, r"q0 must have shape \(6,\)"),
        ({"alpha": np.nan}, "alpha contains NaN"),
        ({"alpha": np.zeros(7)}, r"alpha must be a scalar or have shape \(10,\)"),
        ({"duration": -1.0}, "duration must be a finite positive"),
        ({"duration": float("nan")}, "duration must be a finite positive"),
        ({"dt": 0.0}, "dt must be a finite positive"),
        ({"duration": 0.001}, "shorter than one step"),
    ],
)
def test_bad_inputs_raise_clear_errors(p, kwargs, message):
    args = {"alpha": 0.0, "duration": 0.1} | kwargs
    with pytest.raises(ValueError, match=message):
        hemp_env.simulate(p, **args)


def test_alpha_per_step_is_applied_step_by_step(p):
    q0, qd0 = hemp_env.straight_motion_state(1.5)
    alpha = np.concatenate([np.zeros(100), np.full(100, 0.1)])
    traj = hemp_env.simulate(p, alpha, 2.0, q0=q0, qd0=qd0)
    assert traj.t.shape == (201,) and traj.q.shape == (201, 6) and traj.alpha.shape == (200,)
    assert traj.joint_angles.shape == (201, 3) and traj.speed.shape == (201,)
    constant = hemp_env.simulate(p, 0.0, 1.0, q0=q0, qd0=qd0)
    np.testing.assert_allclose(np.asarray(traj.q[:101]), np.asarray(constant.q), atol=1e-12)
    assert float(traj.qd[-1, 2]) > 0.02  # the left steer made the tractor yaw left


def test_default_precision_is_float32_and_close_to_float64(p, tmp_path):
    """Without x64 (a fresh process) simulate runs in float32 and stays near the float64 run."""
    script = (
        "import json, numpy as np, hemp_env\n"
        "t = hemp_env.simulate(hemp_env.AggregateParams.default(), np.pi / 40, 10.0)\n"
        "print(json.dumps({'dtype': str(t.q.dtype), 'q': np.asarray(t.q[-1]).tolist()}))\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         check=True, timeout=300)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["dtype"] == "float32"
    reference = np.asarray(hemp_env.simulate(p, np.pi / 40, 10.0).q[-1])
    np.testing.assert_allclose(result["q"], reference, atol=2e-3)


def test_paper_start_up_behaviour(p, tmp_path):
    """Paper, Figs. 2-3: speed settled after about 2 s and 1.5-2 m; beta1, beta2 grow fastest."""
    summary = reproduce(p, tmp_path, duration=10.0, plots=False)["alpha_pi40"]
    assert 1.5 <= summary.settle_time <= 2.5
    assert 1.5 <= summary.settle_distance <= 2.0
    assert abs(summary.y1_at_settle) < 0.15  # y1 practically constant during start-up
    assert summary.growth_order[:2] == (1, 2)
    assert all(b > 0 for b in summary.beta_final_deg)  # all body angles grow with alpha > 0
    assert (tmp_path / "paper_summary.json").is_file()
