"""The MPC baseline (`agents.control.mpc`): the LQI law when no constraint binds, its
constraints, its state estimate and its preview on curved rows."""

from __future__ import annotations

import numpy as np
import pytest

from agents.control.lqr import LQRPolicy
from agents.control.mpc import KalmanFilter, MPCPolicy
from agents.control.qp_check import exact_qp, relative_gap
from agents.evaluation.rollout import run_episodes
from hemp_env.envs.common.env_params import make_env_params
from hemp_env.envs.curved.params import make_row_env_params


@pytest.fixture(scope="module")
def field():
    return make_env_params("typical")


def _observations(n: int, size: int = 17, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    obs = np.zeros((n, size))
    obs[:, :17] = 0.01 * rng.standard_normal((n, 17))
    obs[:, 13] = 1.54
    return obs


def test_unconstrained_mpc_is_the_lqi_law(field):
    """First step of an episode (the estimate is the measurement), small errors (no
    constraint binds), a straight row: the receding-horizon solution with the LQI cost-to-go
    is the LQI action."""
    obs = _observations(8)
    lqi, _ = LQRPolicy(field, integral_weight=1.0).predict(obs)
    mpc, _ = MPCPolicy(field).predict(obs)
    np.testing.assert_allclose(mpc, lqi, atol=2e-5)


def test_command_increments_respect_the_steering_rate(field):
    """A large header error: LQI would jump the command; the MPC moves it by at most the
    steering rate limit times ctrl_dt per step, and keeps |u| <= 1."""
    obs = _observations(4)
    obs[:, 0] = np.array([0.8, -0.8, 1.2, -1.2])      # y1
    obs[:, 1] = np.array([0.2, -0.2, 0.3, -0.3])      # heading
    obs[:, 16] = np.array([0.5, -0.5, 1.0, -1.0])     # header error
    obs[:, 15] = 0.2
    policy = MPCPolicy(field)
    u, state = policy.predict(obs)
    step = float(np.asarray(field.steering_rate_limit)) * 0.1 / np.radians(30.0)
    assert np.all(np.abs(u[:, 0] - 0.2) <= step + 1e-6)
    lqi, _ = LQRPolicy(field, integral_weight=1.0).predict(obs)
    assert np.max(np.abs(lqi[:, 0] - 0.2)) > 2 * step  # the constraint did bind
    assert state.plan.shape == (4, policy.horizon) and np.all(np.abs(u) <= 1.0)


def test_filter_and_episode_starts(field):
    """The Kalman filter's gain is a contraction, the state is reset where an episode starts,
    and bad settings are refused."""
    policy = MPCPolicy(field, horizon=10, iterations=5)
    assert isinstance(policy.filter, KalmanFilter)
    assert np.max(np.abs(np.linalg.eigvals(np.eye(12) - policy.filter.gain))) < 1.0
    obs = _observations(2)
    _, state = policy.predict(obs)
    _, state = policy.predict(obs + 0.01, state, np.array([False, False]))
    _, fresh = policy.predict(obs, state, np.array([True, False]))
    # env 0 restarts its integral with this step's header error, env 1 keeps accumulating
    assert fresh.integral[0] == pytest.approx(0.1 * obs[0, 16], rel=1e-9)
    assert fresh.integral[1] == pytest.approx(state.integral[1] + 0.1 * obs[1, 16], rel=1e-9)
    with pytest.raises(ValueError, match="horizon and iterations"):
        MPCPolicy(field, horizon=0)


def test_mpc_follows_a_curved_row_with_the_preview():
    """Nominal arc of 40 m, one episode of 25 s: no termination and the header within 5 cm
    in the last 8 s."""
    params = make_row_env_params("arc:40", "nominal", episode_duration=25.0)
    batch = run_episodes(MPCPolicy(params, horizon=20, iterations=10), params, [0])
    assert not batch.terminated.any()
    late = batch.valid & (np.arange(batch.valid.shape[1]) > 170)
    assert np.sqrt(np.mean(batch.header_error[late] ** 2)) < 0.05


def test_offset_free_mpc_holds_an_arc_at_the_speed_driven():
    """Nominal arc of 40 m: the offset-free MPC regulates about the steady turn of the row's
    curvature at the speed driven, with the header error's model mismatch as an output
    disturbance, so its steady header error is under 1 mm, at the design's speed and on a
    machine that drives at 60 % of it (designed on the default one)."""
    design = make_row_env_params("arc:40", "nominal", episode_duration=50.0)
    slow = make_row_env_params("arc:40", "nominal", episode_duration=50.0,
                               aggregate={"drive_no_load_speed": 0.6 * 1.65},
                               initial_speed=0.6 * 1.54)
    policy = MPCPolicy(design, horizon=20, iterations=10, integral_weight=0.0,
                       offset_free=True)
    for params in (design, slow):
        batch = run_episodes(policy, params, [0])
        assert not batch.terminated.any()
        late = slice(400, None)
        assert np.max(np.abs(batch.header_error[0, late])) < 1e-3, params.env.initial_speed


def test_offset_free_header_bias_learns_from_rtk_fixed_readings_only():
    """With the fix quality observed, the offset-free MPC's output disturbance moves on an
    RTK-fixed reading (4) and holds while the fix is float (5) or invalid (0)."""
    params = make_env_params("typical", observe_fix_quality=True)
    policy = MPCPolicy(params, horizon=5, iterations=2, integral_weight=0.0, offset_free=True)
    obs = _observations(3, size=18)
    obs[:, 17] = 4.0
    _, state = policy.predict(obs)
    obs[:, 16] += 0.05  # a header error the model does not explain
    obs[:, 17] = [4.0, 5.0, 0.0]
    _, after = policy.predict(obs, state, np.zeros(3, bool))
    moved = after.header_bias - state.header_bias
    assert abs(moved[0]) > 1e-4 and moved[1] == 0.0 and moved[2] == 0.0


def test_offset_free_mpc_removes_a_constant_side_force():
    """A constant cross-slope (drawn per episode with std 3 deg; no noise, no other
    disturbance): without the integral the plain MPC keeps a steady header error of centimetres,
    the offset-free MPC (disturbance states in its filter, the target they imply, no integral)
    holds the header within 1 mm after 20 s."""
    import math

    from agents.control.mpc import disturbance_inputs, target

    params = make_env_params("nominal", disturbance={"slope_offset_std": math.radians(3.0)},
                             episode_duration=30.0)
    settings = {"horizon": 20, "iterations": 10, "integral_weight": 0.0}
    offset_free = MPCPolicy(params, offset_free=True, **settings)
    # the disturbance model is observable from the full-state measurement, and the target
    # puts the linear header error at zero
    A, B_d = offset_free.model.A, disturbance_inputs(offset_free.model)
    pair = np.block([[np.eye(12) - A, -B_d], [np.eye(12), np.zeros((12, 6))]])
    assert np.linalg.matrix_rank(pair) == 18
    x_s, _ = target(offset_free.model, B_d)
    np.testing.assert_allclose(offset_free.model.header_row @ x_s, 0.0, atol=1e-12)
    late = slice(200, None)
    plain = run_episodes(MPCPolicy(params, **settings), params, [0, 1])
    steady = np.abs(plain.header_error[:, late]).min(axis=1)
    assert np.all(steady > 0.01)
    batch = run_episodes(offset_free, params, [0, 1])
    assert not batch.terminated.any()
    assert np.max(np.abs(batch.header_error[:, late])) < 1e-3


@pytest.mark.parametrize("offset_free", [False, True])
def test_plan_is_the_exact_qp_optimum_where_rate_and_range_bind(field, offset_free):
    """States far off the row with the last command near full lock: the rate bound binds on
    the first increments and the range |u| <= 1 (a hard bound) further on. The MPC's plan is
    the optimum of an independent interior-point solve to 1e-6 relative cost, and its reported
    KKT residual is within its tolerance."""
    recorded = []

    class Recording(MPCPolicy):
        def solve(self, *inputs):
            outputs = super().solve(*inputs)
            recorded.append((inputs, tuple(np.asarray(a) for a in outputs)))
            return outputs

    settings = {"integral_weight": 0.0, "offset_free": True} if offset_free else {}
    policy = Recording(field, **settings)
    obs = _observations(6, seed=3)
    obs[:, 0] = np.array([1.0, -1.0, 0.6, -0.6, 0.3, 0.9])      # y1 (m)
    obs[:, 16] = obs[:, 0]                                       # header error (m)
    obs[:, 15] = np.array([-0.9, 0.9, -0.95, 0.95, 0.0, -0.5])  # last command, near full lock
    _, state = policy.predict(obs)
    (z0, _, _, kappa, kappa_header, u_shift), (plan, _, residual, iterations) = recorded[-1]
    q, constant, lower, upper = policy.qp(z0, kappa, kappa_header, u_shift)
    P, C = policy.hessian, policy.constraints
    rate_bound = range_bound = 0
    for i in range(obs.shape[0]):
        optimum = exact_qp(P, q[i], C, lower[i], upper[i])
        h = policy.horizon
        on_bound = np.minimum(np.abs(C @ optimum - lower[i]), np.abs(C @ optimum - upper[i]))
        rate_bound += bool(np.any(on_bound[:h] < 1e-9))
        range_bound += bool(np.any(on_bound[h:] < 1e-9))
        assert relative_gap(P, q[i], constant[i], plan[i], optimum) <= 1e-6
        # within the bounds to the ADMM's primal residual (1e-6 of full lock at most)
        assert np.all(C @ plan[i] >= lower[i] - 1e-6) and np.all(C @ plan[i] <= upper[i] + 1e-6)
    assert rate_bound >= 3 and range_bound >= 2
    assert np.all(residual <= policy.tolerance) and np.all(iterations < policy.iterations)
    np.testing.assert_array_equal(state.residual, residual)
