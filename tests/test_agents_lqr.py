"""LQR: trim, linear model against the env's own step, closed-loop stability, nonlinear tracking."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from agents.control.lqr import (
    LQR_STATE_NAMES,
    LQRPolicy,
    LQRWeights,
    design_lqr,
    linearise,
    lqr_state,
    straight_trim,
)
from agents.evaluation.rollout import run_episodes
from hemp_env.envs.common.env_params import make_env_params
from hemp_env.envs.common.rewards import RewardParams, reward_terms
from hemp_env.physics.dynamics import state_derivative
from hemp_env.physics.forces import FieldConditions
from hemp_env.physics.statics import static_axle_loads

SEEDS = [920_000, 920_001, 920_002, 920_003]
_RATE = jax.jit(state_derivative)


@pytest.fixture(scope="module")
def field():
    return make_env_params("typical")


@pytest.fixture(scope="module")
def model(field):
    return linearise(field)


def test_trim_is_steady_straight_motion(field):
    """The trim speed against a hand computation: the governor's draft force
    phi N_rear tanh(k (v_0 - v) / (phi N_rear)) balances the rolling resistance of all axles,
    f_r (m1 + ... + m4) g, and the stalk draft B (p0 + p1 v), with the rear load raised by the
    drawbar transfer P h / L of the towed units' resistance P (their rolling resistance and
    the stalk draft): v = 1.5391 m/s (fixed-point iteration); the trim's crab angles change
    that by 1.4e-4 (measured), bound 1e-3."""
    p = field.aggregate
    trim = straight_trim(p)
    rate = _RATE(p, jnp.asarray(trim.state()), jnp.asarray(trim.alpha),
                 FieldConditions.nominal())
    assert float(jnp.max(jnp.abs(rate[6:]))) < 1e-9  # no acceleration of any coordinate
    assert trim.alpha < 0 < trim.beta[0]  # steer right against the right-hand header draft
    weight = float(np.sum(np.asarray(p.m))) * float(p.gravity)
    loads = np.asarray(static_axle_loads(p))
    speed = 1.5
    for _ in range(30):
        draft = float(p.working_width) * (float(p.stalk_p0) + float(p.stalk_p1) * speed)
        resistance = float(p.rolling_resistance) * weight + draft
        towed = float(p.rolling_resistance) * float(np.sum(loads[2:])) + draft
        rear = loads[1] + towed * float(p.drawbar_height) / float(p.tractor_wheelbase)
        limit = float(p.adhesion) * rear
        speed = (float(p.drive_no_load_speed)
                 - limit / float(p.drive_governor_slope) * math.atanh(resistance / limit))
    assert speed == pytest.approx(1.5391, abs=1e-4)
    assert trim.speed == pytest.approx(speed, rel=1e-3)
    assert abs(trim.y1) < 0.01  # the header runs on its strip when C1 is on the line


@pytest.mark.slow
def test_trim_agrees_with_the_analysis_package(field):
    from hemp_env.physics.trim import solve_trim

    ours = straight_trim(field.aggregate)
    theirs = solve_trim(field.aggregate, hold_drive=True)
    np.testing.assert_allclose(ours.beta, np.asarray(theirs.beta), atol=1e-9)
    assert ours.alpha == pytest.approx(float(theirs.alpha), abs=1e-9)
    assert ours.speed == pytest.approx(float(theirs.speed), rel=1e-9)


def _nonlinear_step(params, model, dx, du):
    """LQR state after one control step of the nonlinear equations of motion from the trim plus
    dx under the command u* + du: the actuator's lag integrated with the physics in the same
    RK4 stages of each substep, as the env does (its rate limit is not reached by small
    changes)."""
    x = model.x_trim + dx
    state = jnp.asarray(np.concatenate([[0.0], x]))  # physics (12,) then alpha
    target = (model.u_trim + du) * float(params.aggregate.max_steering_angle)
    dt, conditions = params.sim_dt, FieldConditions.nominal()
    tau = float(params.steering_time_constant)

    def rate(s):
        physics = _RATE(params.aggregate, s[:12], s[12], conditions)
        return jnp.concatenate([physics, ((target - s[12]) / tau)[None]])

    for _ in range(params.n_substeps):
        k1 = rate(state)
        k2 = rate(state + 0.5 * dt * k1)
        k3 = rate(state + 0.5 * dt * k2)
        k4 = rate(state + dt * k3)
        state = state + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.asarray(state)[1:]


def test_linear_model_predicts_the_nonlinear_step():
    """The LQR's design model is the lag-free tyre model (the 12 states (q, qd) it observes;
    the env's relaxed tyres are a model error the closed loop tolerates, see the tests below).
    One control step of those nonlinear equations with the env's actuator, integrated together by
    RK4 in 4 substeps of 0.025 s, from the trim plus a small perturbation matches A dx + B du."""
    params = make_env_params("nominal", integrator="rk4",
                             aggregate={"relaxation_length": (0.0,) * 5})
    assert params.n_substeps == 4
    model = linearise(params)
    dx = np.zeros(len(LQR_STATE_NAMES))
    dx[LQR_STATE_NAMES.index("y1")] = 0.002
    dx[LQR_STATE_NAMES.index("beta2")] = 0.0004
    dx[LQR_STATE_NAMES.index("beta1_rate")] = 0.001
    dx[LQR_STATE_NAMES.index("alpha")] = 0.0003
    du = 0.002
    response = (_nonlinear_step(params, model, dx, du)
                - _nonlinear_step(params, model, 0 * dx, 0.0))
    predicted = model.A @ dx + model.B[:, 0] * du
    np.testing.assert_allclose(predicted, response, rtol=0.02, atol=1e-8)


def test_closed_loop_linear_model_is_stable(model, field):
    for integral in (0.0, 1.0):
        design = design_lqr(model, LQRWeights.from_reward(field, integral=integral))
        assert design.spectral_radius < 1.0
        # the open loop has the neutral lateral-position and heading modes on the unit circle
    open_loop = np.max(np.abs(np.linalg.eigvals(model.A)))
    assert open_loop == pytest.approx(1.0, abs=1e-6)


def test_weights_are_the_curvature_of_the_reward(field):
    """The LQR stage cost is the quadratic expansion of the reward's loss at perfect tracking:
    each weight (as `design_lqr` spreads them: the joint weight over three angles, the rate
    weight over four yaw rates) equals minus the second derivative of the env reward along
    that error, here by central differences of `reward_terms` (step 1e-3 of each scale). The
    design takes the default kernel reward's weights on the task reward's `-v2` params too."""
    weights = LQRWeights.from_reward(field)
    assert weights == LQRWeights.from_reward(field.replace(reward=RewardParams.default()))
    rp = RewardParams.default()
    reward = jax.jit(reward_terms)

    def curvature(slot: int, scale: float) -> float:
        def value(x: float) -> float:
            e = np.zeros(11)
            e[slot] = x
            out, _ = reward(rp, e[0], e[1], e[2], jnp.asarray(e[3:6]), jnp.asarray(e[6:10]),
                            e[10], jnp.asarray(False))
            return float(out)

        h = 1e-3 * scale
        return -(value(h) - 2.0 * value(0.0) + value(-h)) / h**2

    expected = {"header": (0, weights.header), "lateral": (1, weights.lateral),
                "heading": (2, weights.heading), "joint": (4, weights.joint / 3.0),
                "rate": (8, weights.rate / 4.0), "smooth": (10, weights.smooth)}
    for name, (slot, weight) in expected.items():
        scale = float(getattr(rp, f"{name}_scale"))
        assert curvature(slot, scale) == pytest.approx(weight, rel=1e-5), name
    with pytest.raises(ValueError, match="LQR weight 'header'"):
        design_lqr(linearise(field), LQRWeights(**{**weights.__dict__, "header": -1.0}))


def test_lqr_keeps_the_nonlinear_env_on_the_row(field):
    """Header RMS on these seeds, measured: LQR 0.0384 m, LQI 0.0239 m."""
    for integral, bound in ((0.0, 0.048), (1.0, 0.03)):
        policy = LQRPolicy(field, integral_weight=integral)
        batch = run_episodes(policy, field, SEEDS)
        assert not batch.terminated.any()
        steps = batch.valid.copy()
        steps[:, 0] = False
        assert np.sqrt(np.mean(batch.header_error[steps] ** 2)) < bound


def test_lqr_recovers_from_a_lateral_offset():
    params = make_env_params("nominal", disturbance={"init_lateral": 0.5})
    batch = run_episodes(LQRPolicy(params), params, SEEDS)  # four initial offsets
    assert np.all(np.abs(batch.lateral_offset[:, 0]) > 0.02)
    # after 60 s the offsets (up to 1.04 m) have decayed to 2e-10 m and 1.3e-10 rad
    assert np.all(np.abs(batch.header_error[:, -1]) < 1e-8)
    trim = straight_trim(params.aggregate)
    assert np.all(np.abs(batch.heading[:, -1] - trim.beta[0]) < 1e-8)


def test_lqr_state_from_observation_inverts_the_speed(field, model):
    obs = np.zeros((1, 17))
    obs[0, 1] = 0.01  # beta1
    obs[0, 8] = 0.05  # y1_rate
    obs[0, 13] = 1.5  # forward speed along the tractor axis
    x = lqr_state(obs)[0]
    x1_rate, y1_rate = x[5], x[6]
    assert x1_rate * math.cos(0.01) + y1_rate * math.sin(0.01) == pytest.approx(1.5)
