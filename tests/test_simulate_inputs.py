"""simulate(): input checking, alpha per step, default float32 precision (simulate and an env
episode against float64), paper start-up."""

import json
import math
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hemp_env
from hemp_env.analysis.paper import reproduce
from hemp_env.envs.common.env_params import make_env_params
from hemp_env.envs.straight import core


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


EPISODE_STEPS = 200


def episode_command(k: int) -> float:
    """Open-loop steering command of the precision episode: the trim angle (-0.80 deg) plus a
    sweep of +-9 deg; the nominal aggregate drifts to 1.1 m of header error without leaving
    the corridor."""
    return -0.0267 + 0.3 * math.sin(0.2 * k)


COMMANDS = [episode_command(k) for k in range(EPISODE_STEPS)]

FLOAT32_SCRIPT = f"""
import json, numpy as np, jax, jax.numpy as jnp, hemp_env
from hemp_env.envs.straight import core
from hemp_env.envs.common.env_params import make_env_params
t = hemp_env.simulate(hemp_env.AggregateParams.default(), np.pi / 40, 10.0)
params = make_env_params("nominal")
obs, state = core.reset(jax.random.key(0), params)
physics, header, ended = [np.asarray(state.physics).tolist()], [], False
for k, command in enumerate({COMMANDS!r}):
    command = jnp.asarray(np.float32(command))
    obs, state, _, terminated, _, info = core.step(jax.random.key(k), state, command, params)
    physics.append(np.asarray(state.physics).tolist())
    header.append(float(info["header_error"]))
    ended = ended or bool(terminated)
print(json.dumps({{"dtype": str(t.q.dtype), "q": np.asarray(t.q[-1]).tolist(),
                  "env_dtype": str(state.physics.dtype), "obs_dtype": str(obs.dtype),
                  "physics": physics, "header": header, "ended": ended,
                  "energy": float(state.traction_energy)}}))
"""


@pytest.fixture(scope="module")
def float32_run():
    """One fresh process without x64 (the package's default precision) runs the float32 side of
    both precision checks: `simulate` and an env episode."""
    out = subprocess.run([sys.executable, "-c", FLOAT32_SCRIPT], capture_output=True, text=True,
                         check=True, timeout=300)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_default_precision_is_float32_and_close_to_float64(p, float32_run):
    """Without x64 (a fresh process) simulate runs in float32 and stays near the float64 run:
    10 s from rest with alpha = pi/40, end state measured within 9.0e-6 (m, rad) of float64
    (x1; the rest within 6.1e-7), bounded at 2e-5 (the float32 spacing at x1 = 13.5 m is 1e-6 m
    and 1000 steps each round their increment)."""
    assert float32_run["dtype"] == "float32"
    reference = np.asarray(hemp_env.simulate(p, np.pi / 40, 10.0).q[-1])
    np.testing.assert_allclose(float32_run["q"], reference, rtol=0, atol=2e-5)


def test_env_episode_in_float32_follows_float64(float32_run):
    """200 control steps (20 s) of the deterministic `nominal` scenario under the same
    open-loop command sequence, float32 in a fresh process against float64 here.

    Tolerances, each about 4-6x the difference measured: x1 4e-4 m (measured 1.3e-5 m; x1 grows
    to 31 m, where the float32 spacing is 1.9e-6 m, and every step adds its increment with a
    rounding: 200 half-spacings are 1.9e-4 m), y1 and the header error 6e-6 m (measured 1.2e-6
    and 1.1e-6 m), body angles 3e-7 rad (measured 5.2e-8), velocities and yaw rates 7e-7
    (m/s, rad/s; measured 1.4e-7), tyre slip states 1e-7 rad (measured 1.3e-8), traction energy
    2e-6 relative (measured 3.7e-7 of 296 kJ).
    A float32 path that lost precision somewhere (a constant or an accumulation held in lower
    precision, a cancelling sum) misses these by orders of magnitude."""
    assert float32_run["env_dtype"] == "float32" and float32_run["obs_dtype"] == "float32"
    assert not float32_run["ended"]
    params = make_env_params("nominal")
    _, state = core.reset(jax.random.key(0), params)
    physics, header = [np.asarray(state.physics)], []
    for k, command in enumerate(COMMANDS):
        command = jnp.asarray(np.float32(command))
        _, state, _, terminated, _, info = core.step(jax.random.key(k), state, command, params)
        assert not bool(terminated)
        physics.append(np.asarray(state.physics))
        header.append(float(info["header_error"]))
    physics = np.stack(physics)
    assert physics.dtype == np.float64
    assert np.ptp(header) > 0.5  # the episode really moves the header across the row
    single = np.asarray(float32_run["physics"])
    difference = np.abs(single - physics).max(axis=0)
    assert difference[0] < 4e-4
    assert difference[1] < 6e-6
    assert np.all(difference[2:6] < 3e-7)
    assert np.all(difference[6:12] < 7e-7)
    assert np.all(difference[12:] < 1e-7)
    assert np.max(np.abs(np.asarray(float32_run["header"]) - header)) < 6e-6
    assert float32_run["energy"] == pytest.approx(float(state.traction_energy), rel=2e-6)


def test_paper_start_up_behaviour(p, tmp_path):
    """Paper, Figs. 2-3: speed settled after about 2 s and 1.5-2 m; beta1, beta2 grow fastest."""
    summary = reproduce(p, tmp_path, duration=10.0, plots=False)["alpha_pi40"]
    assert 1.5 <= summary.settle_time <= 2.5
    assert 1.5 <= summary.settle_distance <= 2.0
    assert abs(summary.y1_at_settle) < 0.15  # y1 practically constant during start-up
    assert summary.growth_order[:2] == (1, 2)
    assert all(b > 0 for b in summary.beta_final_deg)  # all body angles grow with alpha > 0
    assert (tmp_path / "paper_summary.json").is_file()
