"""External validation: the tractor alone against the linear bicycle model (textbook result).

Towed bodies made negligible (masses and inertias x 1e-3, no stalk draft), the aggregate is a
two-axle vehicle, and its steady yaw rate under a steering angle delta is the linear bicycle
model's (e.g. Gillespie, Fundamentals of Vehicle Dynamics, 1992, ch. 6; Wong, Theory of Ground
Vehicles, 2008, ch. 5):

    r = u delta (1 - s f_r / c_f) / (L + s K u^2 / g),   K = 1 / c_f - 1 / c_r,

with the understeer gradient K (rad) from the cornering stiffness per unit load c_f, c_r (here
k_y = c N, so W / C = 1 / c), the lateral part of the steered axle's rolling resistance
(f_r N_f sin delta, the factor 1 - f_r / c_f) and the slip-angle regularisation of the model
(`speed_eps`: alpha = atan(v_lat / sqrt(u^2 + eps^2)), i.e. cornering stiffness / s with
s = sqrt(1 + eps^2 / u^2)). Its lateral/yaw eigenvalues follow from the same stiffnesses.
The comparison holds with the turn-slip law of the turning resistance (`turn_slip_saturation`
> 0); the bore torque law (`turn_slip_saturation = 0`, a dry-friction moment at any speed) is
shown against it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from reference_mechanics import kinematic_turn_radii

import hemp_env
from hemp_env.analysis.linear import linearise
from hemp_env.physics.forces import turning_resistance_moment
from hemp_env.physics.kinematics import axle_points, point_velocities
from hemp_env.physics.operating_point import OperatingPoint
from hemp_env.physics.statics import static_axle_loads

TURN_SLIP = 6.7  # 1/m: about 1 / (contact-patch half-length of 0.15 m)
CASES = {"working": (1.65, np.pi / 40), "transport": (8.5, 0.01)}  # drive setting m/s, delta rad


def tractor_alone(turn_slip: float, drive: float) -> hemp_env.AggregateParams:
    p = hemp_env.AggregateParams.default()
    towed = jnp.asarray([1.0, 1e-3, 1e-3, 1e-3])
    return p.replace(m=p.m * towed, I=p.I * towed, stalk_p0=0.0, stalk_p1=0.0,
                     drive_no_load_speed=drive, turn_slip_saturation=turn_slip,
                     relaxation_length=(0.0,) * 5)  # the bicycle model's tyres have no lag


def bicycle_yaw_rate(p: hemp_env.AggregateParams, u: float, delta: float) -> float:
    cf, cr = (float(c) for c in p.cornering_coeff[:2])
    s = np.sqrt(1.0 + (float(p.speed_eps) / u) ** 2)
    understeer = 1.0 / cf - 1.0 / cr
    return u * delta * (1.0 - s * float(p.rolling_resistance) / cf) / (
        float(p.tractor_wheelbase) + s * understeer * u ** 2 / float(p.gravity))


def steady_turn(p: hemp_env.AggregateParams, delta: float) -> tuple[float, float]:
    """(forward speed m/s, yaw rate rad/s) after 40 s from straight motion at 1.5 m/s."""
    q0, qd0 = hemp_env.straight_motion_state(1.5)
    traj = hemp_env.simulate(p, delta, 40.0, q0=q0, qd0=qd0)
    assert abs(float(traj.qd[-1, 2] - traj.qd[-500, 2])) < 1e-9  # steady
    return float(traj.speed[-1]), float(traj.qd[-1, 2])


@pytest.mark.parametrize("case", list(CASES))
def test_steady_yaw_gain_is_the_bicycle_models(case):
    drive, delta = CASES[case]
    p = tractor_alone(TURN_SLIP, drive)
    u, r = steady_turn(p, delta)
    assert r == pytest.approx(bicycle_yaw_rate(p, u, delta), rel=0.03)  # measured 0.02 / 0.15 %


def test_bore_torque_law_understeers_a_rolling_tractor():
    """The dry-friction moment at rolling speed: about 20 % below the bicycle model's gain at
    working speed (the reason for the turn-slip law)."""
    drive, delta = CASES["working"]
    p = tractor_alone(0.0, drive)
    u, r = steady_turn(p, delta)
    assert r / bicycle_yaw_rate(p, u, delta) < 0.85  # measured 0.80


@pytest.mark.parametrize("speed", [1.6, 8.5])
def test_lateral_and_yaw_eigenvalues_are_the_bicycle_models(speed):
    p = tractor_alone(TURN_SLIP, 1.65)
    eigenvalues = np.linalg.eigvals(np.asarray(jax.jit(linearise)(
        p, OperatingPoint(speed=speed)).A))
    loads = np.asarray(static_axle_loads(p))
    s = np.sqrt(1.0 + (float(p.speed_eps) / speed) ** 2)
    cf, cr = (float(p.cornering_coeff[k]) * loads[k] / s for k in (0, 1))
    m, inertia, a = float(p.m[0]), float(p.I[0]), float(p.a[0])
    b = float(p.tractor_wheelbase) - a
    bicycle = np.array([[-(cf + cr) / (m * speed), -speed - (a * cf - b * cr) / (m * speed)],
                        [-(a * cf - b * cr) / (inertia * speed),
                         -(a * a * cf + b * b * cr) / (inertia * speed)]])
    for z in np.linalg.eigvals(bicycle):
        nearest = eigenvalues[np.argmin(np.abs(eigenvalues - z))]
        assert abs(nearest - z) < 0.05 * abs(z)  # measured below 0.1 %


def test_turn_slip_law_limits():
    """At standstill the bore torque; rolling, ~ omega / (phi_s v) for small turn slip, fading
    with speed; saturated at the bore torque for large turn slip."""
    limit, eps = 2000.0, 0.05
    omega = jnp.asarray(0.02)
    standstill = turning_resistance_moment(omega, limit, eps, 0.0, TURN_SLIP)
    assert float(standstill) == pytest.approx(-limit * np.tanh(0.02 / eps), rel=1e-12)
    for v in (1.5, 3.0):
        moment = float(turning_resistance_moment(omega, limit, eps, v, TURN_SLIP))
        assert moment == pytest.approx(-limit * 0.02 / (eps + TURN_SLIP * v), rel=1e-3)
    spin = turning_resistance_moment(jnp.asarray(50.0), limit, eps, 1.5, TURN_SLIP)
    assert float(spin) == pytest.approx(-limit, rel=1e-3)
    bore = turning_resistance_moment(omega, limit, eps, 1.5, 0.0)
    assert float(bore) == float(standstill)


def test_whole_aggregate_turns_near_the_kinematic_yaw_rate():
    """Default parameters (relaxed tyres, turn-slip law), steering pi/40 at working speed: the
    steady yaw rate is within 5 % of the slip-free kinematic u tan(delta) / L (measured 0.984x;
    the bore torque law gave 0.834x). Off-tracking of the towed axles inside the tractor's rear
    axle, measured 0.154 m (harvester), 0.182 m (hitch mechanism), 0.346 m (trailer) against
    0.126, 0.141 and 0.312 m kinematically (slip-free chain): the side slip the offset draft and
    the rolling resistance need carries each axle a little further in; pinned within 10 %."""
    p = hemp_env.AggregateParams.default()
    q0, qd0 = hemp_env.straight_motion_state(1.5)
    delta = np.pi / 40
    traj = hemp_env.simulate(p, delta, 40.0, q0=q0, qd0=qd0)
    u, r = float(traj.speed[-1]), float(traj.qd[-1, 2])
    np.testing.assert_allclose(np.asarray(traj.qd[-1, 2:6]), r, rtol=1e-6)  # all bodies turn
    wheelbase = float(p.tractor_wheelbase)
    assert 0.95 < r / (u * np.tan(delta) / wheelbase) < 1.0
    speeds = np.linalg.norm(np.asarray(point_velocities(p, traj.q[-1], traj.qd[-1],
                                                        axle_points)), axis=1)
    radius = speeds / r
    radii = kinematic_turn_radii(p, delta)
    kinematic = radii[1] - radii[2:]
    np.testing.assert_allclose(kinematic, [0.126, 0.141, 0.312], atol=1e-3)
    np.testing.assert_allclose(radius[1] - radius[2:], [0.154, 0.182, 0.346], rtol=0.1)
